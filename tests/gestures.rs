//! Gesture recognition end to end (issue 24): rendered performers tracked
//! on the engine's CPU twins, projected with the performer's calibration,
//! recognised, and scored against the truth's labels.
//!
//! The scenes are held out from the recogniser's tuning (its unit tests use
//! other seeds, the exact hands and no rendering): their own seeds, faces,
//! skin tones, backgrounds and distances from 2 to 3 m, both hands first.

#![expect(clippy::expect_used, reason = "test helpers: a failure is the test failing")]

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;

use marionette::host::embed::Pipeline;
use marionette::host::gestures::eval::{GestureScore, score, truth_gestures};
use marionette::host::gestures::{Geometry, GestureEvent, GestureFrame, Recognizer, Vocabulary, vocabulary};
use marionette::host::synth::{Background, Performer, Script, SynthConfig};

fn shared() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared")
}

/// Events and their score for one scene.
fn perform(cfg: SynthConfig) -> (Vec<GestureEvent>, GestureScore) {
    let perf = Performer::new(cfg).expect("performer");
    // A fixed camera's tilt goes in its calibration (no IMU here).
    let mut file = perf.calibration_file();
    file.camera.pitch_deg = Some(perf.config().pitch_deg);
    file.camera.roll_deg = Some(perf.config().roll_deg);
    let calib = marionette::calib::Calibration::from_file(&file, "synth").expect("calibration");
    let (w, h) = (perf.config().width, perf.config().height);
    let mut pipeline = Pipeline::builder().calibration(calib).build_cpu(w, h).expect("pipeline");
    let mut rec: Option<Recognizer> = None;
    let (mut truth, mut events) = (Vec::new(), Vec::new());
    for i in 0..perf.frame_count() {
        let (frame, t) = perf.render(i).expect("render");
        let line = pipeline.process(&frame).expect("frame");
        let projection = pipeline.projection().expect("a calibration");
        if rec.is_none()
            && let Some(geometry) = Geometry::from_projection(projection)
        {
            rec = Some(Recognizer::new(geometry, Vocabulary::builtin().expect("vocabulary")));
        }
        if let (Some(r), Some(world)) = (rec.as_mut(), line.world.as_ref()) {
            events.extend(r.push(GestureFrame::new(line.t, world)));
        }
        truth.push(t);
    }
    events.extend(rec.expect("the face was found").finish());
    let s = score(&truth_gestures(&truth), &events);
    (events, s)
}

fn scene(script: &str, seed: u64, distance_m: f64, f: impl FnOnce(&mut SynthConfig)) -> SynthConfig {
    let mut cfg = SynthConfig {
        script: Script::builtin(script).expect("builtin script"),
        seed,
        styled: true,
        distance_m,
        noise: 2.0,
        background: Background::Textured,
        ..SynthConfig::default()
    };
    f(&mut cfg);
    cfg
}

#[test]
fn the_vocabulary_performed_by_three_performers() {
    let faces = shared().join("faces/images");
    let scenes = [
        scene("vocabulary", 41, 2.0, |_| {}),
        scene("vocabulary_left", 42, 3.0, |c| {
            c.face = Some(faces.join("fr_obama.png"));
            c.face_box = Some([342, 59, 300, 405]);
        }),
        scene("vocabulary", 43, 2.6, |c| {
            c.skin = Some(5);
            c.background = Background::Cluttered;
            c.pitch_deg = -4.0;
        }),
    ];
    let results: Vec<(Vec<GestureEvent>, GestureScore)> = std::thread::scope(|s| {
        let handles: Vec<_> = scenes.into_iter().map(|c| s.spawn(move || perform(c))).collect();
        handles.into_iter().map(|h| h.join().expect("scene")).collect()
    });
    let mut total: BTreeMap<String, [usize; 4]> = BTreeMap::new();
    let mut right: BTreeMap<String, usize> = BTreeMap::new();
    let mut angles = Vec::new();
    for (i, (events, s)) in results.iter().enumerate() {
        eprintln!("scene {i}: {}", serde_json::to_string(&s.sets).expect("json"));
        for (set, sc) in &s.sets {
            let t = total.entry(set.clone()).or_default();
            t[0] += sc.performed;
            t[1] += sc.recognised;
            t[2] += sc.events;
            t[3] += sc.correct;
        }
        for (truth, row) in &s.confusion {
            if let Some(n) = row.get(truth) {
                *right.entry(truth.clone()).or_default() += n;
            }
            for (got, n) in row.iter().filter(|(g, _)| *g != truth) {
                eprintln!("scene {i}: {truth} -> {got} ({n})");
            }
        }
        angles.extend(s.pointing_mean_deg);
        let _ = events;
    }
    for (set, [performed, recognised, events, correct]) in &total {
        let recall = *recognised as f64 / *performed as f64;
        let precision = *correct as f64 / (*events).max(1) as f64;
        assert!(recall >= 0.95, "set {set}: recall {recall:.3} ({recognised} of {performed})");
        assert!(precision >= 0.97, "set {set}: precision {precision:.3} ({correct} of {events})");
    }
    // Each of Cohen's 24 with its shape, size and speed, by most performers.
    for name in vocabulary::set1_names() {
        assert!(right.get(&name).copied().unwrap_or(0) >= 2, "{name} recognised {} times of 3", right.get(&name).copied().unwrap_or(0));
    }
    let mean = angles.iter().sum::<f64>() / angles.len().max(1) as f64;
    eprintln!("pointing error per scene {angles:.2?}, mean {mean:.2} deg");
    assert!(!angles.is_empty() && mean < 5.0, "pointing error {mean:.2} deg ({angles:?})");
}

#[test]
fn no_event_for_rest_sway_fidgeting_crossing_or_both_hands() {
    let scenes = [
        scene("idle", 51, 2.3, |c| c.body_sway_m = 0.04),
        scene("both_hands", 52, 2.8, |_| {}),
        scene("crossings", 53, 2.5, |c| c.background = Background::Cluttered),
    ];
    let results: Vec<(String, Vec<GestureEvent>)> = std::thread::scope(|s| {
        let handles: Vec<_> = scenes.into_iter().map(|c| s.spawn(move || (c.script.name.clone(), perform(c).0))).collect();
        handles.into_iter().map(|h| h.join().expect("scene")).collect()
    });
    for (name, events) in results {
        assert!(events.is_empty(), "{name}: {events:#?}");
    }
}

fn marionette(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_marionette")).args(args).output().expect("marionette runs")
}

#[test]
fn run_prints_the_demo_s_gestures_and_typed_lines() {
    let out = marionette(&["run"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    // The demo: one gesture of each kind its script performs, in order.
    let names = ["circle_cw_large_slow", "line_horizontal_small_fast", "point", "bye_bye", "speak_louder", "line_vertical_large_slow", "hungry"];
    assert_eq!(lines.len(), names.len(), "{text}");
    for (line, name) in lines.iter().zip(names) {
        assert!(line.contains(name) && line.contains(" hand  -> "), "{line}");
    }
    assert!(lines[0].starts_with("00:0") && lines[0].contains("right hand  -> turn_right"), "{}", lines[0]);

    let out = marionette(&["run", "--json", "--frame-lines", "--frames", "5"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Vec<serde_json::Value> =
        String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).expect("json line")).collect();
    assert_eq!(v.len(), 5);
    assert!(v.iter().all(|l| l["type"] == "frame" && l["mcs"].is_array() && l["world"].is_object()), "{v:?}");
}

#[test]
fn gestures_needs_metres_and_a_good_vocabulary() {
    let dir = std::env::temp_dir().join(format!("marionette-gestures-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let image = shared().join("faces/images/fr_obama.png");
    let out = marionette(&["gestures", image.to_str().expect("path")]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--calib") && err.lines().count() == 1, "{err}");

    let vocab = dir.join("bad.toml");
    std::fs::write(&vocab, "version = 1\n[[gesture]]\nname = \"circle_cw_large_slow\"\ncommand = \"spin\"\n[[gesture]]\nname = \"moonwalk\"\ncommand = \"x\"\n")
        .expect("write");
    let out = marionette(&["gestures", "synth:point", "--vocabulary", vocab.to_str().expect("path")]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml") && err.contains("line 6") && err.contains("moonwalk"), "{err}");

    // A good file changes the command; the events score against the truth.
    std::fs::write(&vocab, "version = 1\n[[gesture]]\nname = \"point\"\ncommand = \"look_there\"\n").expect("write");
    let out = marionette(&["gestures", "synth:point", "--json", "--vocabulary", vocab.to_str().expect("path")]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let events = vocabulary_events(&out.stdout);
    assert_eq!(events.len(), 2, "{events:?}");
    assert!(events.iter().all(|e| e.gesture == "point" && e.command.as_deref() == Some("look_there") && e.direction.is_some()));
    let (ev, truth) = (dir.join("events.jsonl"), dir.join("truth.jsonl"));
    std::fs::write(&ev, &out.stdout).expect("write");
    let video = dir.join("point.y4m");
    let out = marionette(&["synth", "-o", video.to_str().expect("path"), "--truth", truth.to_str().expect("path"), "--script", "point", "--size", "64x48"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = marionette(&["eval", truth.to_str().expect("path"), ev.to_str().expect("path"), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).expect("score");
    assert_eq!(s["sets"]["2"]["recall"], 1.0, "{s}");
    assert!(s["pointing_mean_deg"].as_f64().expect("an angle") < 10.0, "{s}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn vocabulary_events(stdout: &[u8]) -> Vec<GestureEvent> {
    marionette::host::gestures::eval::read_events(&String::from_utf8_lossy(stdout), "stdout").expect("events")
}

#[test]
fn pointing_directions_of_held_out_performers() {
    let faces = shared().join("faces/images");
    let scenes: Vec<SynthConfig> = (0..6u32)
        .map(|k| {
            scene("point", 71 + u64::from(k), 2.0 + 0.2 * f64::from(k), |c| {
                if k % 2 == 1 {
                    c.face = Some(faces.join("fr_obama.png"));
                    c.face_box = Some([342, 59, 300, 405]);
                }
                c.skin = Some(k as usize % 6);
            })
        })
        .collect();
    let results: Vec<(Vec<GestureEvent>, GestureScore)> = std::thread::scope(|s| {
        let handles: Vec<_> = scenes.into_iter().map(|c| s.spawn(move || perform(c))).collect();
        handles.into_iter().map(|h| h.join().expect("scene")).collect()
    });
    let mut angles = Vec::new();
    for (i, (events, s)) in results.iter().enumerate() {
        assert_eq!(s.sets["2"].recall, Some(1.0), "scene {i}: {events:#?}");
        assert_eq!(s.sets["2"].precision, Some(1.0), "scene {i}: {events:#?}");
        angles.push(s.pointing_mean_deg.expect("points"));
    }
    let mean = angles.iter().sum::<f64>() / angles.len() as f64;
    eprintln!("pointing error per scene (two points each) {angles:.2?}, mean {mean:.2} deg");
    assert!(mean < 5.0, "pointing error {mean:.2} deg");
}
