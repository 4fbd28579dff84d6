//! Scoring gesture events against the synthetic performer's truth labels:
//! recall and precision per set, a confusion table, and the pointing
//! direction's error.
//!
//! A truth performance is a run of frames with one vocabulary label and
//! hand. An event matches the performance of its hand that overlaps it
//! most in time; it is correct when the names agree. Each performance
//! counts once: a second event on it is a false one. An event over no
//! performance (rest, fidgeting, both hands) is false too.

use std::collections::BTreeMap;

use glam::DVec3;
use serde::Serialize;

use super::{Geometry, GestureError, GestureEvent, GestureFrame, Hand, vocabulary};
use crate::synth::script::HandSel;
use crate::synth::{Performer, SynthError, TruthLine};

/// One performance in the truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TruthGesture {
    pub gesture: String,
    pub set: u8,
    pub hand: Hand,
    pub t_start: f64,
    pub t_end: f64,
    /// `point`: the mean unit ray from the head to the hand.
    pub direction: Option<[f64; 3]>,
}

/// The vocabulary performances of a truth file, in time order.
pub fn truth_gestures(truth: &[TruthLine]) -> Vec<TruthGesture> {
    let mut out: Vec<TruthGesture> = Vec::new();
    let mut rays = DVec3::ZERO;
    let mut prev: Option<(String, HandSel)> = None;
    for line in truth {
        let key = line.hand.map(|h| (line.gesture.clone(), h));
        let hand = match line.hand {
            Some(HandSel::Right) => Some(Hand::Right),
            Some(HandSel::Left) => Some(Hand::Left),
            _ => None,
        };
        let set = vocabulary::set_of(&line.gesture);
        let t = line.track.t;
        if key != prev {
            close_point(&mut out, rays);
            rays = DVec3::ZERO;
            if let (Some(hand), Some(set)) = (hand, set) {
                out.push(TruthGesture { gesture: line.gesture.clone(), set, hand, t_start: t, t_end: t, direction: None });
            }
            prev = key;
        }
        if let (Some(last), Some(_), Some(_)) = (out.last_mut(), hand, set)
            && last.t_start <= t
        {
            last.t_end = t;
            let w = line.track.world.as_ref();
            let head = w.and_then(|w| w.head).map(DVec3::from_array);
            let p = w.and_then(|w| if last.hand == Hand::Right { w.right_hand } else { w.left_hand }).map(DVec3::from_array);
            if let (Some(h), Some(p)) = (head, p) {
                rays += (p - h).normalize_or_zero();
            }
        }
    }
    close_point(&mut out, rays);
    out
}

/// A `point` just ended takes the mean of its rays as its direction.
fn close_point(out: &mut [TruthGesture], rays: DVec3) {
    if let Some(last) = out.last_mut().filter(|g| g.gesture == "point" && g.direction.is_none()) {
        last.direction = rays.try_normalize().map(|d| d.to_array());
    }
}

/// The performer's exact hands as a perfect 2-D tracker would give them
/// (each on the camera ray through it, at the gesture plane; the head on
/// the body plane), with the camera's geometry and the truth lines: the
/// recogniser's input without tracking's errors.
pub fn perfect_frames(perf: &Performer) -> Result<(Geometry, Vec<GestureFrame>, Vec<TruthLine>), SynthError> {
    let c = perf.config();
    let geometry = Geometry { camera: DVec3::new(c.distance_m, 0.0, c.camera_height_m), gesture_plane: c.gesture_plane_m, stature: None };
    let plane = |p: Option<[f64; 3]>| p.and_then(|p| geometry.at_depth(DVec3::from_array(p), geometry.gesture_plane));
    let mut frames = Vec::new();
    let mut truth = Vec::new();
    for i in 0..perf.frame_count() {
        let line = perf.truth(i)?;
        let w = line.track.world.unwrap_or_default();
        frames.push(GestureFrame { t: line.track.t, head: w.head.map(DVec3::from_array), hands: [plane(w.right_hand), plane(w.left_hand)] });
        truth.push(line);
    }
    Ok((geometry, frames, truth))
}

/// For each rhythm's event (`emitted`: the time of the frame it came out
/// at, and the event), the seconds from its performance's end (the first
/// frame past its label, `frame_s` after its last) to then: negative when
/// it came before. Holds come during the hold and are left out.
pub fn rhythm_latencies(performances: &[TruthGesture], emitted: &[(f64, GestureEvent)], frame_s: f64) -> Vec<(String, f64)> {
    emitted
        .iter()
        .filter(|(_, e)| !vocabulary::HOLDS.contains(&e.gesture.as_str()))
        .filter_map(|(t, e)| {
            let p = performances.iter().find(|p| p.hand == e.hand && p.gesture == e.gesture && p.t_end >= e.t_start)?;
            Some((e.gesture.clone(), t - (p.t_end + frame_s)))
        })
        .collect()
}

/// Recall and precision of one set.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SetScore {
    /// Truth performances, and how many an event named rightly.
    pub performed: usize,
    pub recognised: usize,
    /// Events, and how many were right.
    pub events: usize,
    pub correct: usize,
    pub recall: Option<f64>,
    pub precision: Option<f64>,
}

/// The score of a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct GestureScore {
    /// By set: "1", "2", "3".
    pub sets: BTreeMap<String, SetScore>,
    /// Truth name (or "none") -> event name (or "none") -> count.
    pub confusion: BTreeMap<String, BTreeMap<String, usize>>,
    /// Mean and worst angle between a correct `point`'s direction and the truth's, degrees.
    pub pointing_mean_deg: Option<f64>,
    pub pointing_max_deg: Option<f64>,
    /// Seconds from a performance's end to its event's `t_end`, correct
    /// events with a rhythm (holds end when their event comes): mean and worst.
    pub end_delay_mean_s: Option<f64>,
    pub end_delay_max_s: Option<f64>,
}

/// Scores `events` against `truth`.
pub fn score(truth: &[TruthGesture], events: &[GestureEvent]) -> GestureScore {
    let mut s = GestureScore::default();
    for set in 1..=3u8 {
        s.sets.insert(set.to_string(), SetScore::default());
    }
    let mut used = vec![false; truth.len()];
    let mut angles = Vec::new();
    let mut delays = Vec::new();
    let mut confuse = |truth: &str, event: &str| {
        *s.confusion.entry(truth.to_string()).or_default().entry(event.to_string()).or_default() += 1;
    };
    for t in truth {
        if let Some(set) = s.sets.get_mut(&t.set.to_string()) {
            set.performed += 1;
        }
    }
    for e in events {
        if let Some(set) = s.sets.get_mut(&e.set.to_string()) {
            set.events += 1;
        }
        let overlap = |t: &TruthGesture| e.t_end.min(t.t_end) - e.t_start.max(t.t_start);
        let best = truth
            .iter()
            .enumerate()
            .filter(|(_, t)| t.hand == e.hand && overlap(t) > 0.0)
            .max_by(|a, b| overlap(a.1).total_cmp(&overlap(b.1)));
        let Some((i, t)) = best.filter(|(i, _)| !used[*i]) else {
            confuse("none", &e.gesture);
            continue;
        };
        used[i] = true;
        confuse(&t.gesture, &e.gesture);
        if t.gesture != e.gesture {
            continue;
        }
        if let Some(set) = s.sets.get_mut(&t.set.to_string()) {
            set.recognised += 1;
            set.correct += 1;
        }
        if let (Some(a), Some(b)) = (e.direction, t.direction) {
            let dot = DVec3::from_array(a).normalize_or_zero().dot(DVec3::from_array(b));
            angles.push(dot.clamp(-1.0, 1.0).acos().to_degrees());
        }
        if !vocabulary::HOLDS.contains(&t.gesture.as_str()) {
            delays.push(e.t_end - t.t_end);
        }
    }
    for (i, t) in truth.iter().enumerate() {
        if !used[i] {
            confuse(&t.gesture, "none");
        }
    }
    for set in s.sets.values_mut() {
        set.recall = (set.performed > 0).then(|| set.recognised as f64 / set.performed as f64);
        set.precision = (set.events > 0).then(|| set.correct as f64 / set.events as f64);
    }
    let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    let max = |v: &[f64]| v.iter().copied().reduce(f64::max);
    s.pointing_mean_deg = mean(&angles);
    s.pointing_max_deg = max(&angles);
    s.end_delay_mean_s = mean(&delays);
    s.end_delay_max_s = max(&delays);
    s
}

/// Reads gesture events, one JSON object a line: `marionette gestures
/// --json` output, or `run --json`'s lines of `"type": "gesture"` (other
/// types are skipped). Errors name the line.
pub fn read_events(text: &str, what: &str) -> Result<Vec<GestureEvent>, GestureError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let bad = |reason: String| GestureError::Events { what: format!("{what} line {}", i + 1), reason };
        let v: serde_json::Value = serde_json::from_str(line).map_err(|e| bad(e.to_string()))?;
        match v.get("type").and_then(|t| t.as_str()) {
            None | Some("gesture") => out.push(serde_json::from_value(v).map_err(|e| bad(e.to_string()))?),
            Some(_) => {}
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth(name: &str, hand: Hand, t0: f64, t1: f64) -> TruthGesture {
        TruthGesture { gesture: name.into(), set: vocabulary::set_of(name).unwrap(), hand, t_start: t0, t_end: t1, direction: None }
    }

    fn event(name: &str, hand: Hand, t0: f64, t1: f64) -> GestureEvent {
        GestureEvent {
            gesture: name.into(),
            set: vocabulary::set_of(name).unwrap(),
            hand,
            t_start: t0,
            t_end: t1,
            confidence: 0.9,
            command: None,
            direction: None,
            azimuth_deg: None,
            elevation_deg: None,
        }
    }

    #[test]
    fn matches_count_once_and_confusions_are_tabled() {
        let truth = vec![
            truth("circle_cw_large_slow", Hand::Right, 1.0, 6.0),
            truth("point", Hand::Left, 7.0, 8.5),
            truth("bye_bye", Hand::Right, 9.0, 11.0),
        ];
        let events = vec![
            event("circle_cw_large_slow", Hand::Right, 1.2, 6.1),
            // Same performance again: false.
            event("circle_cw_large_slow", Hand::Right, 5.0, 6.2),
            // The wrong hand's performance: none there.
            event("point", Hand::Right, 7.2, 7.8),
            event("line_horizontal_small_fast", Hand::Right, 9.1, 10.9),
        ];
        let s = score(&truth, &events);
        let set1 = &s.sets["1"];
        assert_eq!((set1.performed, set1.recognised, set1.events, set1.correct), (1, 1, 3, 1));
        assert_eq!(s.sets["2"].recall, Some(0.0));
        assert_eq!(s.sets["2"].precision, Some(0.0));
        assert_eq!(s.sets["3"].recall, Some(0.0));
        assert_eq!(s.confusion["bye_bye"]["line_horizontal_small_fast"], 1);
        assert_eq!(s.confusion["none"]["circle_cw_large_slow"], 1);
        assert_eq!(s.confusion["point"]["none"], 1);
        assert!((s.end_delay_mean_s.unwrap() - 0.1).abs() < 1e-9);
    }

    #[test]
    fn events_files_read_both_forms_and_name_bad_lines() {
        let e = event("point", Hand::Left, 1.0, 1.5);
        let plain = serde_json::to_string(&e).unwrap();
        let typed = plain.replacen('{', "{\"type\":\"gesture\",", 1);
        let text = format!("{plain}\n{{\"type\":\"frame\",\"frame\":0}}\n{typed}\n");
        assert_eq!(read_events(&text, "ev.jsonl").unwrap(), vec![e.clone(), e]);
        let err = read_events("{\"gesture\":1}\n", "bad.jsonl").unwrap_err().to_string();
        assert!(err.contains("bad.jsonl line 1"), "{err}");
    }
}
