//! The recogniser on the synthetic performer's exact hands, put on the
//! gesture plane as a perfect 2-D tracker would (the ray through each hand
//! onto x = d). Tracking's own errors are the end-to-end tests' business.

use glam::DVec3;

use super::eval::{score, truth_gestures};
use super::*;
use crate::synth::{Performer, Script, SynthConfig};

/// The events, their score, and the latest a rhythm's event came out after
/// its performance's end (seconds of the source's clock).
fn recognise(cfg: SynthConfig) -> (Vec<GestureEvent>, eval::GestureScore) {
    let (events, s, _) = recognise_timed(cfg);
    (events, s)
}

fn recognise_timed(cfg: SynthConfig) -> (Vec<GestureEvent>, eval::GestureScore, f64) {
    let perf = Performer::new(cfg).unwrap();
    let (geometry, frames, truth) = eval::perfect_frames(&perf).unwrap();
    let mut rec = Recognizer::new(geometry, Vocabulary::builtin().unwrap());
    let mut emitted = Vec::new();
    for f in &frames {
        emitted.extend(rec.push(*f).into_iter().map(|e| (f.t, e)));
    }
    let performances = truth_gestures(&truth);
    let late = eval::rhythm_latencies(&performances, &emitted, 1.0 / perf.config().fps).iter().map(|l| l.1).fold(f64::MIN, f64::max);
    let mut events: Vec<GestureEvent> = emitted.into_iter().map(|(_, e)| e).collect();
    events.extend(rec.finish());
    let s = score(&performances, &events);
    (events, s, late)
}

fn config(script: &str, seed: u64, distance_m: f64) -> SynthConfig {
    SynthConfig { script: Script::builtin(script).unwrap(), seed, styled: true, distance_m, ..SynthConfig::default() }
}

#[test]
fn every_gesture_of_the_vocabulary_by_either_hand() {
    for (script, seed, d) in [("vocabulary", 1, 2.5), ("vocabulary_left", 2, 2.0), ("vocabulary", 3, 3.0)] {
        let (events, s, late) = recognise_timed(config(script, seed, d));
        // Each rhythm's event within half a second of its performance's end.
        assert!(late < 0.5, "{script} seed {seed}: an event {late:.2} s after its performance");
        for (set, sc) in &s.sets {
            assert_eq!(sc.recall, Some(1.0), "{script} seed {seed}: set {set} {sc:?}\n{:?}\n{events:#?}", s.confusion);
            assert_eq!(sc.precision, Some(1.0), "{script} seed {seed}: set {set} {sc:?}\n{:?}", s.confusion);
        }
    }
}

#[test]
fn nothing_for_rest_fidgeting_crossing_or_both_hands() {
    for script in ["idle", "both_hands", "rest", "crossings", "touch"] {
        for seed in [4, 5] {
            let (events, _) = recognise(config(script, seed, 2.5));
            assert!(events.is_empty(), "{script} seed {seed}: {events:#?}");
        }
    }
}

#[test]
fn pointing_events_come_during_the_hold_with_their_direction() {
    let mut angles = Vec::new();
    for seed in 10..20 {
        let (events, s) = recognise(config("point", seed, 2.0 + 0.1 * (seed - 10) as f64));
        assert_eq!(events.len(), 2, "seed {seed}: {events:#?}");
        for e in &events {
            assert_eq!(e.gesture, "point");
            assert_eq!(e.command.as_deref(), Some("look"));
            let d = DVec3::from_array(e.direction.unwrap());
            assert!((d.length() - 1.0).abs() < 1e-9);
            // Outward on the pointing hand's side: right is -y.
            assert_eq!(d.y < 0.0, e.hand == Hand::Right, "{e:?}");
            assert!((e.azimuth_deg.unwrap() - d.y.atan2(d.x).to_degrees()).abs() < 1e-9);
            assert!((e.elevation_deg.unwrap() - d.z.asin().to_degrees()).abs() < 1e-9);
            assert!((e.t_end - e.t_start - 0.5).abs() < 0.05, "{e:?}");
        }
        angles.push(s.pointing_mean_deg.unwrap());
        eprintln!("seed {seed}: {:.2} deg mean, {:.2} worst", s.pointing_mean_deg.unwrap(), s.pointing_max_deg.unwrap());
    }
    let mean = angles.iter().sum::<f64>() / angles.len() as f64;
    assert!(mean < 5.0, "{mean} deg: {angles:?}");
}
