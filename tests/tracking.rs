//! Tracking on synthetic performers (issue 4): the tracker's output scored
//! against the performer's exact truth.
//!
//! Most scenes run on the engine's CPU twins (the engine's parity tests
//! prove them identical to the GPU kernels) to keep the suite fast on
//! lavapipe; one scene runs on both and must give the same track.

#![expect(clippy::expect_used, reason = "test helpers: a failure is the test failing")]

use marionette_host::synth::{Background, Performer, Script, SynthConfig};
use marionette_host::track::TrackLine;
use marionette_host::track::eval::{Score, score};
use marionette_host::track::faces::HaarFaces;
use marionette_host::track::perception::{CpuPerception, FaceFinder, GpuPerception, SkinBlobFaces};
use marionette_engine::camshift::Criteria;
use marionette_host::track::tracker::{Measurement, Perception, Rect, Request, Search, Tracker, TrackerConfig};

fn run(cfg: &SynthConfig, perception: &mut dyn Perception, frames: Option<u64>) -> (Vec<TrackLine>, Vec<TrackLine>) {
    let performer = Performer::new(cfg.clone()).expect("performer");
    let (w, h) = (performer.config().width, performer.config().height);
    let mut tracker = Tracker::new(w, h, TrackerConfig::default());
    let (mut truth, mut track) = (Vec::new(), Vec::new());
    let n = frames.unwrap_or(performer.frame_count()).min(performer.frame_count());
    // One frame read ahead, as `marionette track` does for files.
    let mut next = (n > 0).then(|| performer.render(0).expect("render"));
    for i in 0..n {
        let (frame, t) = next.take().expect("the frame read ahead");
        next = (i + 1 < n).then(|| performer.render(i + 1).expect("render"));
        track.push(tracker.step_ahead(perception, &frame, next.as_ref().map(|(f, _)| f)).expect("step"));
        truth.push(t.track);
    }
    (truth, track)
}

fn scene(script: &str, background: Background, seed: u64) -> SynthConfig {
    SynthConfig {
        script: Script::builtin(script).expect("builtin script"),
        background,
        seed,
        noise: 2.0,
        ..SynthConfig::default()
    }
}

/// The tracker's face detector: OpenCV's default frontal-face cascade
/// (Debian's opencv-data, which `.ci/setup` installs).
fn haar() -> Box<dyn FaceFinder> {
    Box::new(HaarFaces::locate(None).expect("haarcascade_frontalface_default.xml (install opencv-data)"))
}

fn scored(cfg: &SynthConfig) -> Score {
    let mut p = CpuPerception::new(haar());
    let (truth, track) = run(cfg, &mut p, None);
    let s = score(&truth, &track);
    eprintln!("{}: {}", cfg.script.name, serde_json::to_string(&s).expect("json"));
    s
}

/// "Speak louder": the right hand goes to the ear, stays, leaves. The
/// paper's tracker lost the hand into the head here.
#[test]
fn hand_to_ear_keeps_both_hands() {
    let s = scored(&scene("ear", Background::Textured, 1));
    let rh = &s.parts["right_hand"];
    let lh = &s.parts["left_hand"];
    assert!(rh.occluded_frames > 10, "the script must occlude the right hand: {rh:?}");
    assert_eq!(rh.identity_swaps + lh.identity_swaps, 0);
    let occl = rh.occluded_mean_error_px.expect("estimates while occluded");
    assert!(occl <= 15.0, "occluded right hand mean error {occl:.1} px");
    assert!(rh.reacquire_frames.iter().all(|r| r.is_some_and(|n| n <= 5)), "re-acquisition {:?}", rh.reacquire_frames);
    let head = &s.parts["head"];
    let (hm, h95) = (head.mean_error_px.expect("head seen"), head.p95_error_px.expect("head seen"));
    assert!(hm <= 3.0 && h95 <= 8.0, "head error mean {hm:.2} px, p95 {h95:.2} px");
    // The hand at the ear pulls CAMshift off the head; the face detector
    // still finds the face beside it.
    assert!(head.tracked_share >= 0.95, "head tracked on {:.1} % of the frames", 100.0 * head.tracked_share);
    for (name, p) in [("right", rh), ("left", lh)] {
        let mean = p.mean_error_px.expect("visible frames");
        assert!(mean <= 4.0, "{name} hand mean error {mean:.2} px");
        assert!(p.estimated_share > 0.95, "{name} hand estimated on {:.0}% of frames", 100.0 * p.estimated_share);
    }
    assert_acceptance("ear, textured", &s);
}

/// Counts the frames measured with regions of interest.
struct CountRegions<'a> {
    inner: &'a mut dyn Perception,
    with_regions: usize,
}

impl Perception for CountRegions<'_> {
    fn load(&mut self, frame: &marionette_host::Frame) -> Result<(), marionette_host::HostError> {
        self.inner.load(frame)
    }
    fn faces(&mut self, frame: &marionette_host::Frame, search: Search) -> Result<Vec<Rect>, marionette_host::HostError> {
        self.inner.faces(frame, search)
    }
    fn learn(&mut self, frame: &marionette_host::Frame, face: Rect) -> Result<(), marionette_host::HostError> {
        self.inner.learn(frame, face)
    }
    fn measure(
        &mut self,
        request: &Request,
        criteria: &Criteria,
        next: Option<&marionette_host::Frame>,
    ) -> Result<Measurement, marionette_host::HostError> {
        self.with_regions += usize::from(!request.region_list().is_empty());
        self.inner.measure(request, criteria, next)
    }
}

/// The GPU path and the CPU twins give the same track, frame for frame
/// (with the skin-blob face finder, the fallback without a cascade), on
/// frames with and without regions of interest.
#[test]
fn gpu_and_cpu_twins_track_identically() {
    let Some(gpu) = marionette_engine::testing::test_gpu() else { return };
    // 640 wide: the skin colour test inside the back-projection, which
    // counts the grid; 636 wide: the raw skin bits, then the back-projection
    // with the grid; 638 wide: the raw byte mask, a face-cleared copy, then
    // the grid.
    for width in [640, 636, 638] {
        let cfg = SynthConfig { width, ..scene("ear", Background::Plain, 2) };
        let mut cpu = CpuPerception::new(Box::new(SkinBlobFaces));
        let mut gpu_p = GpuPerception::new(gpu, cfg.width, cfg.height, Box::new(SkinBlobFaces)).expect("gpu perception");
        let mut counted = CountRegions { inner: &mut gpu_p, with_regions: 0 };
        let (_, a) = run(&cfg, &mut cpu, Some(40));
        let (_, b) = run(&cfg, &mut counted, Some(40));
        assert_eq!(a.len(), 40);
        assert!(a.iter().any(|l| l.right_hand.is_some() && l.left_hand.is_some()), "{width}: hands were acquired");
        assert!((3..=37).contains(&counted.with_regions), "{width}: {} of 40 frames with regions (at least 3 each way)", counted.with_regions);
        assert_eq!(a, b, "{width} wide");
    }
}


/// Hands crossing in front of the body: identities survive the merge.
#[test]
fn crossing_hands_keep_their_identities() {
    let s = scored(&scene("cross", Background::Plain, 3));
    let (rh, lh) = (&s.parts["right_hand"], &s.parts["left_hand"]);
    assert!(rh.occluded_frames + lh.occluded_frames > 0, "the script must merge the hands");
    assert_eq!(rh.identity_swaps + lh.identity_swaps, 0, "{rh:?} {lh:?}");
    for p in [rh, lh] {
        assert!(p.estimated_share > 0.95);
        assert!(p.reacquire_frames.iter().all(|r| r.is_some_and(|n| n <= 5)), "re-acquisition {:?}", p.reacquire_frames);
    }
    assert_acceptance("cross, plain", &s);
}

/// The acceptance for one scene: over the frames where a part is
/// visible, mean centre error <= 3 px (head) and <= 4 px (hands), 95th
/// percentile <= 8 px, and `tracked` on at least 95 % of them; no identity
/// swap; an occluded hand within 15 px of the truth while occluded;
/// re-acquired within 5 frames of separation.
fn assert_acceptance(what: &str, s: &Score) {
    let head = &s.parts["head"];
    let (hm, h95) = (head.mean_error_px.expect("head seen"), head.p95_error_px.expect("head seen"));
    assert!(hm <= 3.0 && h95 <= 8.0, "{what}: head error mean {hm:.2} px, p95 {h95:.2} px");
    for (name, p) in &s.parts {
        assert!(p.tracked_share >= 0.95, "{what}: {name} tracked on {:.1} % of its visible frames", 100.0 * p.tracked_share);
    }
    for name in ["right_hand", "left_hand"] {
        let p = &s.parts[name];
        let (m, p95) = (p.mean_error_px.expect("hand seen"), p.p95_error_px.expect("hand seen"));
        assert!(m <= 4.0 && p95 <= 8.0, "{what}: {name} error mean {m:.2} px, p95 {p95:.2} px");
        assert_eq!(p.identity_swaps, 0, "{what}: {name} swapped identities");
        if let Some(max) = p.occluded_max_error_px {
            assert!(max <= 15.0, "{what}: {name} up to {max:.1} px from the truth while occluded");
        }
        assert!(
            p.reacquire_frames.iter().all(|r| r.is_some_and(|n| n <= 5)),
            "{what}: {name} re-acquired after {:?} frames",
            p.reacquire_frames
        );
    }
}

/// A performer this project did not draw: a photographed face (its hands
/// in its cheeks' colour), a photo behind, lens distortion, the crossings
/// script (arms crossed and held, either hand in front, 6 and 3 cm apart).
/// The hand behind the other arm keeps its identity.
#[test]
fn arms_crossed_on_a_photographed_performer() {
    let Some(shared) = marionette_engine::testing::shared_dir() else { return };
    let faces = shared.join("faces/images");
    let cfg = SynthConfig {
        face: Some(faces.join("fr_obama.png")),
        face_box: Some([342, 59, 300, 405]),
        background_image: Some(faces.join("sk_gravel.png")),
        distance_m: 2.67,
        camera_height_m: 1.02,
        pitch_deg: 7.3,
        roll_deg: -4.0,
        lens_k: [-0.206, 0.042],
        ..scene("crossings", Background::Plain, 112)
    };
    let s = scored(&cfg);
    let (rh, lh) = (&s.parts["right_hand"], &s.parts["left_hand"]);
    assert!(rh.occluded_frames > 30 && lh.occluded_frames > 30, "the script must hide each hand: {rh:?} {lh:?}");
    assert_eq!(rh.identity_swaps + lh.identity_swaps, 0, "{rh:?} {lh:?}");
    for (name, p) in [("right", rh), ("left", lh)] {
        let (m, p95) = (p.mean_error_px.expect("hand seen"), p.p95_error_px.expect("hand seen"));
        assert!(m <= 4.0 && p95 <= 8.0, "{name} hand error mean {m:.2} px, p95 {p95:.2} px");
        assert!(p.tracked_share >= 0.95, "{name} hand tracked on {:.1} % of its visible frames", 100.0 * p.tracked_share);
    }
}

/// Hands held together then parted: they go back to their own sides
/// (a touch is not a crossing), on a background with skin-coloured clutter.
#[test]
fn touching_hands_part_to_their_own_sides() {
    let cfg = scene("touch", Background::Cluttered, 11);
    let s = scored(&cfg);
    let (rh, lh) = (&s.parts["right_hand"], &s.parts["left_hand"]);
    assert!(rh.occluded_frames > 20 && lh.occluded_frames > 20, "the script must hold the hands together");
    assert_acceptance("touch, cluttered", &s);
}

/// The whole default script (circles, lines, waving, pointing, hand to
/// ear, crossing, touching) on a textured background, a seed not tuned on.
#[test]
fn the_default_script_meets_the_acceptance() {
    let mut cfg = scene("default", Background::Textured, 23);
    cfg.lighting = 0.2;
    assert_acceptance("default, textured, seed 23", &scored(&cfg));
}

/// Every occlusion case in one script, with skin-coloured clutter.
#[test]
fn occlusions_on_clutter_meet_the_acceptance() {
    assert_acceptance("occlusions, cluttered", &scored(&scene("occlusions", Background::Cluttered, 5)));
}

/// A person 2.9 m away (smaller hands, 4-pixel grid cells matter more):
/// touching and crossing are still told apart.
#[test]
fn a_far_person_touching_and_crossing() {
    let tan = marionette_host::synth::SKIN_TONES.iter().position(|(n, _)| *n == "tan").expect("tan skin tone");
    for script in ["touch", "cross"] {
        let mut cfg = scene(script, Background::Cluttered, 31);
        cfg.distance_m = 2.9;
        cfg.skin = Some(tan);
        assert_acceptance(&format!("{script} at 2.9 m"), &scored(&cfg));
    }
}
