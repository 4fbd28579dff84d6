//! Scores a track against a truth file (both JSON lines of [`TrackLine`];
//! the truth's extra fields are ignored).
//!
//! Per part, over the frames where the truth has the part (visible or
//! occluded): mean and 95th-percentile centre error in pixels, the share of
//! frames our track reports the part as `tracked`, the share it reports any
//! estimate, identity swaps (a hand reported nearer the other hand's truth),
//! the error while the truth says `occluded`, the frames it took to be
//! `tracked` again after each occlusion ended, and the frames it took to be
//! `tracked` at all: the head from its first visible frame, a hand from its
//! first visible frame once the face is found (a hand at rest included).

use std::collections::BTreeMap;

use serde::Serialize;

use super::{Part, PartState, TrackLine};

/// The score of one part.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct PartScore {
    /// Frames where the truth has the part and it is not occluded.
    pub visible_frames: usize,
    /// Frames where the truth says the part is occluded.
    pub occluded_frames: usize,
    /// Centre error over visible frames that have an estimate, px.
    pub mean_error_px: Option<f64>,
    pub p95_error_px: Option<f64>,
    pub max_error_px: Option<f64>,
    /// Share of visible frames reported `tracked`.
    pub tracked_share: f64,
    /// Share of visible frames with any estimate.
    pub estimated_share: f64,
    /// Error while occluded (frames with an estimate), px.
    pub occluded_mean_error_px: Option<f64>,
    pub occluded_max_error_px: Option<f64>,
    /// Frames from the end of each occlusion until reported `tracked`
    /// (`None` for an occlusion after which it never was).
    pub reacquire_frames: Vec<Option<usize>>,
    /// Times a hand's estimate switched to lying nearer the other hand's truth.
    pub identity_swaps: usize,
    /// Visible frames before the part was first reported `tracked`: the
    /// head's from its first visible frame, a hand's from its first visible
    /// frame once our track has the head (`None`: never tracked).
    pub acquire_frames: Option<usize>,
}

/// The score of a whole track.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Score {
    pub frames: usize,
    /// Truth frames with no track line of the same index.
    pub missing_frames: usize,
    pub parts: BTreeMap<&'static str, PartScore>,
}

fn centre(line: &TrackLine, p: Part) -> Option<(f64, f64)> {
    line.part(p).map(|b| (b.x, b.y))
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
}

/// The 95th percentile by the nearest-rank method.
fn p95(sorted: &[f64]) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let rank = ((0.95 * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    Some(sorted[rank - 1])
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Scores `track` against `truth`, matching lines by frame index.
pub fn score(truth: &[TrackLine], track: &[TrackLine]) -> Score {
    let by_frame: BTreeMap<u64, &TrackLine> = track.iter().map(|l| (l.frame, l)).collect();
    let mut out = Score { frames: truth.len(), ..Score::default() };
    out.missing_frames = truth.iter().filter(|t| !by_frame.contains_key(&t.frame)).count();
    for part in Part::ALL {
        let other = match part {
            Part::RightHand => Some(Part::LeftHand),
            Part::LeftHand => Some(Part::RightHand),
            Part::Head => None,
        };
        let mut s = PartScore::default();
        let mut errors = Vec::new();
        let mut occluded_errors = Vec::new();
        let (mut tracked, mut estimated) = (0usize, 0usize);
        let mut swapped = false;
        // Frames since an occlusion ended, while not yet re-acquired.
        let mut waiting: Option<usize> = None;
        let mut was_occluded = false;
        // Visible frames counted towards acquisition, until it happens.
        let (mut before, mut acquired) = (0usize, false);
        let mut face_found = part == Part::Head;
        for t in truth {
            let line = by_frame.get(&t.frame);
            face_found |= line.is_some_and(|l| l.head.is_some());
            let Some(tb) = t.part(part) else {
                was_occluded = false;
                continue;
            };
            let ours = line.and_then(|l| l.part(part).copied());
            let occluded = tb.state == PartState::Occluded;
            if !acquired && face_found && !occluded {
                if ours.is_some_and(|b| b.state == PartState::Tracked) {
                    acquired = true;
                    s.acquire_frames = Some(before);
                } else {
                    before += 1;
                }
            }
            if was_occluded && !occluded {
                waiting = Some(0);
            }
            was_occluded = occluded;
            if let Some(w) = waiting.as_mut() {
                if ours.is_some_and(|b| b.state == PartState::Tracked) {
                    s.reacquire_frames.push(Some(*w));
                    waiting = None;
                } else {
                    *w += 1;
                }
            }
            if occluded {
                s.occluded_frames += 1;
                if let Some(b) = ours {
                    occluded_errors.push(dist((b.x, b.y), (tb.x, tb.y)));
                }
            } else {
                s.visible_frames += 1;
                if let Some(b) = ours {
                    estimated += 1;
                    if b.state == PartState::Tracked {
                        tracked += 1;
                    }
                    errors.push(dist((b.x, b.y), (tb.x, tb.y)));
                }
            }
            // Judged on visible frames only: hands that swap while merged
            // (a crossing) show it when they part.
            if let (Some(to), Some(b), false) = (other.and_then(|o| centre(t, o)), ours, occluded) {
                let now = dist((b.x, b.y), to) < dist((b.x, b.y), (tb.x, tb.y));
                if now && !swapped {
                    s.identity_swaps += 1;
                }
                swapped = now;
            }
        }
        if waiting.is_some() {
            s.reacquire_frames.push(None);
        }
        errors.sort_by(f64::total_cmp);
        s.mean_error_px = mean(&errors);
        s.p95_error_px = p95(&errors);
        s.max_error_px = errors.last().copied();
        s.occluded_mean_error_px = mean(&occluded_errors);
        s.occluded_max_error_px = occluded_errors.iter().copied().reduce(f64::max);
        if s.visible_frames > 0 {
            s.tracked_share = tracked as f64 / s.visible_frames as f64;
            s.estimated_share = estimated as f64 / s.visible_frames as f64;
        }
        out.parts.insert(part.name(), s);
    }
    out
}

/// Reads JSON lines of [`TrackLine`] (unknown fields ignored; blank lines skipped).
pub fn read_lines(text: &str, what: &str) -> Result<Vec<TrackLine>, crate::HostError> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| crate::HostError::Source {
                what: format!("{what} line {}", i + 1),
                reason: e.to_string(),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::PartBox;

    fn b(x: f64, y: f64, state: PartState) -> Option<PartBox> {
        Some(PartBox { x, y, w: 20.0, h: 20.0, angle: 0.0, state })
    }

    fn line(frame: u64, head: Option<PartBox>, rh: Option<PartBox>, lh: Option<PartBox>) -> TrackLine {
        TrackLine { frame, t: frame as f64 / 30.0, head, right_hand: rh, left_hand: lh, world: None, mcs: None, person: None }
    }

    #[test]
    fn errors_shares_and_percentiles() {
        use PartState::Tracked as T;
        let truth: Vec<_> = (0..20).map(|i| line(i, b(100.0, 50.0, T), b(50.0, 200.0, T), None)).collect();
        let track: Vec<_> = (0..20)
            .map(|i| {
                let dx = if i == 19 { 10.0 } else { 1.0 };
                line(i, b(100.0 + dx, 50.0, T), if i < 10 { b(50.0, 203.0, T) } else { None }, None)
            })
            .collect();
        let s = score(&truth, &track);
        let head = &s.parts["head"];
        assert_eq!(head.visible_frames, 20);
        assert!((head.mean_error_px.unwrap() - (19.0 + 10.0) / 20.0).abs() < 1e-12);
        assert_eq!(head.p95_error_px, Some(1.0));
        assert_eq!(head.max_error_px, Some(10.0));
        let rh = &s.parts["right_hand"];
        assert!((rh.tracked_share - 0.5).abs() < 1e-12);
        assert_eq!(s.parts["left_hand"].visible_frames, 0);
    }

    #[test]
    fn swaps_occlusions_and_reacquisition() {
        use PartState::{Occluded as O, Predicted as P, Tracked as T};
        let mut truth = Vec::new();
        let mut track = Vec::new();
        for i in 0..30u64 {
            let occl = (10..15).contains(&i);
            truth.push(line(i, None, b(100.0, 100.0, if occl { O } else { T }), b(300.0, 100.0, T)));
            // Ours: right hand held while occluded, predicted two frames after,
            // then tracked; then at frame 25 it jumps onto the left hand.
            let rh = if i >= 25 {
                b(299.0, 100.0, T)
            } else if occl {
                b(104.0, 100.0, O)
            } else if (15..17).contains(&i) {
                b(101.0, 100.0, P)
            } else {
                b(100.0, 100.0, T)
            };
            track.push(line(i, None, rh, b(300.0, 100.0, T)));
        }
        let s = score(&truth, &track);
        let rh = &s.parts["right_hand"];
        assert_eq!(rh.occluded_frames, 5);
        assert_eq!(rh.occluded_max_error_px, Some(4.0));
        assert_eq!(rh.reacquire_frames, vec![Some(2)]);
        assert_eq!(rh.identity_swaps, 1);
        assert_eq!(s.parts["left_hand"].identity_swaps, 0);
    }

    /// Hands that cross while merged (both occluded) and come out the wrong
    /// way round: one swap each, seen when they part.
    #[test]
    fn a_swap_made_while_merged_counts_when_the_hands_part() {
        use PartState::{Occluded as O, Tracked as T};
        let (mut truth, mut track) = (Vec::new(), Vec::new());
        for i in 0..20u64 {
            let merged = (5..10).contains(&i);
            let st = if merged { O } else { T };
            // The truth crosses at the merge; ours stays where it was.
            let (r, l) = if i < 7 { (100.0, 300.0) } else { (300.0, 100.0) };
            truth.push(line(i, None, b(r, 100.0, st), b(l, 100.0, st)));
            track.push(line(i, None, b(100.0, 100.0, st), b(300.0, 100.0, st)));
        }
        let s = score(&truth, &track);
        assert_eq!(s.parts["right_hand"].identity_swaps, 1);
        assert_eq!(s.parts["left_hand"].identity_swaps, 1);
    }

    /// The head counts from its first visible frame; a hand from the frame
    /// our track first has the head, at rest or not; never is `None`.
    #[test]
    fn frames_until_acquisition() {
        use PartState::{Predicted as P, Tracked as T};
        let truth: Vec<_> = (0..12).map(|i| line(i, b(100.0, 50.0, T), b(50.0, 200.0, T), b(150.0, 200.0, T))).collect();
        let track: Vec<_> = (0..12u64)
            .map(|i| {
                let head = if i >= 3 { b(100.0, 50.0, if i == 3 { P } else { T }) } else { None };
                let rh = if i >= 7 { b(50.0, 200.0, T) } else { None };
                line(i, head, rh, None)
            })
            .collect();
        let s = score(&truth, &track);
        assert_eq!(s.parts["head"].acquire_frames, Some(4));
        assert_eq!(s.parts["right_hand"].acquire_frames, Some(4));
        assert_eq!(s.parts["left_hand"].acquire_frames, None);
    }

    #[test]
    fn bad_lines_name_the_line() {
        let e = read_lines("{\"frame\":0,\"t\":0,\"head\":null,\"right_hand\":null,\"left_hand\":null}\nnot json", "truth.jsonl")
            .expect_err("second line is garbage");
        assert!(e.to_string().contains("truth.jsonl line 2"), "{e}");
    }
}
