//! The Interpretation Level: the paper's three sets of gestures recognised
//! online from the hands' world points, one event per performance.
//!
//! - **Set 1** (Cohen's 24 planar oscillations) and the oscillating gestures
//!   of Set 3 (`hungry`, `bye_bye`): Cohen's oscillator fitted by least
//!   squares ([`oscillator`]) over the last two periods finds a rhythm; the
//!   fit then predicts each next position, and the performance ends when
//!   the hand leaves the prediction. The whole performance is fitted once
//!   more, and the ellipse's geometry names it.
//! - **Holds** (`point`, `speak_louder`, `be_quiet`): a hand still for half a
//!   second, named by where it is held against the head and the shoulder.
//!   The event comes once the hold has lasted, not at the return.
//!
//! Nothing is emitted for motion that fits none of these, for a rhythm of
//! under two cycles, or while both hands perform together.
//! docs/gestures.md has the model, its thresholds and how they were chosen.

pub mod body;
pub mod eval;
pub mod oscillator;
pub mod vocabulary;

use std::collections::VecDeque;

use glam::DVec3;
use serde::{Deserialize, Serialize};

pub use body::{BodyModel, Geometry};
use oscillator::{Oscillation, PlanePoint, fit_at, fit_best, period_grid};
pub use vocabulary::Vocabulary;

use crate::track::WorldPoints;

/// Errors of the Interpretation Level.
#[derive(Debug, thiserror::Error)]
pub enum GestureError {
    /// A vocabulary file that cannot be used.
    #[error("vocabulary {what}: {reason}")]
    Vocabulary { what: String, reason: String },
    /// A gesture events file that cannot be read.
    #[error("{what}: {reason}")]
    Events { what: String, reason: String },
}

/// The person's hand, as in the tracker's output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Hand {
    Right,
    Left,
}

impl Hand {
    pub const BOTH: [Hand; 2] = [Hand::Right, Hand::Left];

    pub fn name(self) -> &'static str {
        match self {
            Hand::Right => "right",
            Hand::Left => "left",
        }
    }

    fn index(self) -> usize {
        match self {
            Hand::Right => 0,
            Hand::Left => 1,
        }
    }

    fn other(self) -> Hand {
        match self {
            Hand::Right => Hand::Left,
            Hand::Left => Hand::Right,
        }
    }
}

/// One recognised performance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GestureEvent {
    pub gesture: String,
    pub set: u8,
    pub hand: Hand,
    /// Seconds on the source's clock.
    pub t_start: f64,
    pub t_end: f64,
    /// 0..1: the fit's explained variance, lowered near a class boundary
    /// (docs/gestures.md).
    pub confidence: f64,
    /// The vocabulary's command; `null` when it maps to none.
    pub command: Option<String>,
    /// `point` only: the unit vector in {W} of the ray from the head to the hand.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<[f64; 3]>,
    /// `point` only: the ray's azimuth, degrees counter-clockwise from +x
    /// (toward the camera) seen from above; positive to the person's left.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub azimuth_deg: Option<f64>,
    /// `point` only: the ray's elevation above the horizontal, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elevation_deg: Option<f64>,
}

/// The recogniser's thresholds (docs/gestures.md explains each).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    /// Explained variance over the last two periods that starts a performance.
    pub r2_start: f64,
    /// Explained variance of a whole performance.
    pub r2_accept: f64,
    /// Cycles a performance must span ("at least two full cycles", less the
    /// fraction its ends can lose).
    pub min_cycles: f64,
    /// The smallest oscillation, semi-major axis, metres.
    pub min_amplitude_m: f64,
    /// Size boundary: a circle's radius or a line's half stroke, metres.
    pub large_m: f64,
    /// Speed boundary: the period, seconds.
    pub slow_s: f64,
    /// Minor over major axis: at least this is a circle, at most `line_ratio` a line.
    pub circle_ratio: f64,
    pub line_ratio: f64,
    /// Consecutive frames off the prediction that end a performance.
    pub end_misses: u32,
    /// A hold: every position of the last `hold_s` within `still_m` of
    /// their mean (metres); its event comes then.
    pub still_m: f64,
    pub hold_s: f64,
}

impl Default for Thresholds {
    fn default() -> Self {
        Self {
            r2_start: 0.85,
            r2_accept: 0.8,
            min_cycles: 1.75,
            min_amplitude_m: 0.03,
            large_m: 0.10,
            slow_s: 1.2,
            circle_ratio: 0.5,
            line_ratio: 0.3,
            end_misses: 3,
            still_m: 0.008,
            hold_s: 0.5,
        }
    }
}

/// Periods searched for a rhythm, seconds: from a quick wave to the slowest circle.
const PERIOD_MIN_S: f64 = 0.3;
const PERIOD_MAX_S: f64 = 3.6;
/// Seconds of history kept: the longest performance the final fit sees.
const HISTORY_S: f64 = 24.0;

/// One frame of the recogniser's input.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GestureFrame {
    pub t: f64,
    pub head: Option<DVec3>,
    pub hands: [Option<DVec3>; 2],
}

impl GestureFrame {
    /// From a track line's world points (head on the body plane, hands on the gesture plane).
    pub fn new(t: f64, world: &WorldPoints) -> Self {
        let v = |p: Option<[f64; 3]>| p.map(DVec3::from_array).filter(|p| p.is_finite());
        Self { t, head: v(world.head), hands: [v(world.right_hand), v(world.left_hand)] }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Rhythm {
    Idle,
    /// `found`: when the rhythm was found.
    Active { start: f64, found: f64, last_hit: f64, misses: u32, model: Oscillation },
}

#[derive(Debug, Clone)]
struct HandState {
    rhythm: Rhythm,
    /// A rhythm is looked for only in windows after this (the last performance's end).
    since: f64,
    /// Spans of recent rhythms (both-hands rule).
    spans: VecDeque<(f64, f64)>,
    /// When the hand became still; whether that hold has had its event.
    still_since: Option<f64>,
    hold_done: bool,
    /// The last rhythm's event: its name and end.
    last_event: Option<(String, f64)>,
}

impl HandState {
    fn new() -> Self {
        Self { rhythm: Rhythm::Idle, since: f64::NEG_INFINITY, spans: VecDeque::new(), still_since: None, hold_done: false, last_event: None }
    }
}

/// The online recogniser: [`Recognizer::push`] once a frame, then
/// [`Recognizer::finish`] at the end of the stream.
#[derive(Debug, Clone)]
pub struct Recognizer {
    geometry: Geometry,
    vocabulary: Vocabulary,
    thresholds: Thresholds,
    grid: Vec<f64>,
    history: VecDeque<GestureFrame>,
    hands: [HandState; 2],
    /// Head heights seen (for the stature), and the last head.
    head_z: Vec<f64>,
    head: Option<DVec3>,
}

impl Recognizer {
    pub fn new(geometry: Geometry, vocabulary: Vocabulary) -> Self {
        Self::with_thresholds(geometry, vocabulary, Thresholds::default())
    }

    pub fn with_thresholds(geometry: Geometry, vocabulary: Vocabulary, thresholds: Thresholds) -> Self {
        Self {
            geometry,
            vocabulary,
            thresholds,
            grid: period_grid(PERIOD_MIN_S, PERIOD_MAX_S, 36),
            history: VecDeque::new(),
            hands: [HandState::new(), HandState::new()],
            head_z: Vec::new(),
            head: None,
        }
    }

    pub fn thresholds(&self) -> &Thresholds {
        &self.thresholds
    }

    /// The body as seen so far; `None` before the first head.
    pub fn body(&self) -> Option<BodyModel> {
        let head = self.head?;
        let mut z = self.head_z.clone();
        z.sort_by(f64::total_cmp);
        let median = z.get(z.len() / 2).copied().unwrap_or(head.z);
        Some(BodyModel::new(DVec3::new(head.x, self.head_y(), median), self.geometry.stature))
    }

    /// The head's centre line: its mean y over the last second (the body's sway).
    fn head_y(&self) -> f64 {
        let now = self.history.back().map_or(0.0, |f| f.t);
        let ys: Vec<f64> = self.history.iter().rev().take_while(|f| f.t > now - 1.0).filter_map(|f| f.head.map(|h| h.y)).collect();
        if ys.is_empty() { self.head.map_or(0.0, |h| h.y) } else { ys.iter().sum::<f64>() / ys.len() as f64 }
    }

    /// One frame in; the events it completes out (times on the frame's clock).
    pub fn push(&mut self, frame: GestureFrame) -> Vec<GestureEvent> {
        if !frame.t.is_finite() || self.history.back().is_some_and(|f| frame.t <= f.t) {
            tracing::debug!("gesture frame at t = {} out of order: skipped", frame.t);
            return Vec::new();
        }
        if let Some(h) = frame.head {
            self.head = Some(h);
            if self.head_z.len() < 600 {
                self.head_z.push(h.z);
            }
        }
        self.history.push_back(frame);
        while self.history.front().is_some_and(|f| f.t < frame.t - HISTORY_S) {
            self.history.pop_front();
        }
        let mut out = Vec::new();
        for hand in Hand::BOTH {
            out.extend(self.rhythm_step(hand, frame.t));
            out.extend(self.hold_step(hand, frame.t));
        }
        out
    }

    /// The end of the stream: performances still going end at their last fitted frame.
    pub fn finish(&mut self) -> Vec<GestureEvent> {
        let mut out = Vec::new();
        for hand in Hand::BOTH {
            if let Rhythm::Active { start, last_hit, .. } = self.hands[hand.index()].rhythm {
                out.extend(self.end_rhythm(hand, start, last_hit));
            }
        }
        out
    }

    /// The hand's plane points in `[t0, t1]`, u measured from the head's centre line.
    fn points(&self, hand: Hand, t0: f64, t1: f64) -> Vec<PlanePoint> {
        let y0 = self.head_y();
        self.history
            .iter()
            .filter(|f| f.t >= t0 - 1e-9 && f.t <= t1 + 1e-9)
            .filter_map(|f| f.hands[hand.index()].map(|p| PlanePoint { t: f.t, u: p.y - y0, v: p.z }))
            .collect()
    }

    fn tolerance(&self, model: &Oscillation) -> f64 {
        0.15 * model.ellipse().major + 0.02
    }

    fn rhythm_step(&mut self, hand: Hand, now: f64) -> Option<GestureEvent> {
        let i = hand.index();
        let th = self.thresholds;
        let latest = self.history.back().and_then(|f| f.hands[i]);
        match self.hands[i].rhythm {
            Rhythm::Idle => {
                latest?;
                let since = self.hands[i].since;
                let oldest = self.history.front().map_or(now, |f| f.t);
                let pts = self.points(hand, now - 2.0 * PERIOD_MAX_S, now);
                let times: Vec<f64> = self.history.iter().rev().take_while(|f| f.t >= now - 2.0 * PERIOD_MAX_S).map(|f| f.t).collect();
                let mut best: Option<Oscillation> = None;
                for &p in &self.grid {
                    let t0 = now - 2.0 * p;
                    if t0 < since || t0 < oldest {
                        continue;
                    }
                    let window = &pts[pts.partition_point(|q| q.t < t0 - 1e-9)..];
                    let frames = times.iter().filter(|&&t| t >= t0 - 1e-9).count();
                    if (window.len() as f64) < 0.8 * frames as f64 {
                        continue;
                    }
                    if let Some(f) = fit_at(window, p).filter(|f| f.ellipse().major >= th.min_amplitude_m)
                        && best.is_none_or(|b| f.r2 > b.r2)
                    {
                        best = Some(f);
                    }
                }
                // The fit must hold the newest positions too: a window that
                // still holds the motion before the rhythm fits it loosely there.
                let model = best.filter(|b| b.r2 >= th.r2_start)?;
                let tol = self.tolerance(&model);
                if pts.iter().rev().take_while(|q| q.t > now - 0.2).any(|q| (q.pos() - model.at(q.t)).length() > tol) {
                    return None;
                }
                // And move as it does (the test that follows a rhythm, below).
                if let (Some(last), Some(back)) = (pts.last(), pts.iter().rev().nth(5))
                    && !moves_with(&model, back, last)
                {
                    return None;
                }
                tracing::debug!("{} hand: a rhythm of {:.2} s (r2 {:.3}) at t = {now:.2}", hand.name(), model.period, model.r2);
                self.hands[i].rhythm = Rhythm::Active { start: now - 2.0 * model.period, found: now, last_hit: now, misses: 0, model };
                None
            }
            Rhythm::Active { start, found, last_hit, misses, model } => {
                // The hand where the model has it, and moving as it does over
                // the last five frames (a hand that stops where a circle
                // goes on is caught at once, not when it has fallen behind).
                let y0 = self.head_y();
                let on_plane = |t: f64, p: DVec3| PlanePoint { t, u: p.y - y0, v: p.z };
                let back = self.history.iter().rev().nth(5).and_then(|f| f.hands[i].map(|p| on_plane(f.t, p)));
                let fits = |m: &Oscillation| {
                    latest.map(|p| on_plane(now, p)).is_some_and(|q| {
                        (q.pos() - m.at(now)).length() <= self.tolerance(m) && back.is_none_or(|b| moves_with(m, &b, &q))
                    })
                };
                // Refit on the last 1.25 periods, near the current period: a
                // person's rhythm drifts and speeds up and slows down. In its
                // first period the fit that found it may still hold some of
                // the motion before: a miss then is checked against the refit too.
                let refit = || {
                    let pts = self.points(hand, start.max(now - 1.25 * model.period), now);
                    let near: Vec<f64> = (-2..=2).map(|k| model.period * (1.0 + 0.04 * f64::from(k))).collect();
                    fit_best(&pts, &near).filter(|f| f.r2 >= th.r2_accept)
                };
                let next = if fits(&model) {
                    Some(refit().unwrap_or(model))
                } else if now - found < model.period {
                    refit().filter(|m| m.r2 >= th.r2_start && fits(m))
                } else {
                    None
                };
                if let Some(model) = next {
                    self.hands[i].rhythm = Rhythm::Active { start, found, last_hit: now, misses: 0, model };
                    return None;
                }
                // A hand gone from the image for long ends it too.
                let misses = misses + 1;
                if misses >= th.end_misses || now - last_hit > 0.4 {
                    return self.end_rhythm(hand, start, last_hit);
                }
                self.hands[i].rhythm = Rhythm::Active { start, found, last_hit, misses, model };
                None
            }
        }
    }

    /// A performance found in a window from `start`, followed to `end`:
    /// fitted whole, extended back as far as the fit predicts, checked, named.
    fn end_rhythm(&mut self, hand: Hand, start: f64, end: f64) -> Option<GestureEvent> {
        let i = hand.index();
        self.hands[i].rhythm = Rhythm::Idle;
        self.hands[i].since = end;
        let th = self.thresholds;
        let (start, model) = self.final_fit(hand, start, end)?;
        let spans = &mut self.hands[i].spans;
        spans.push_back((start, end));
        while spans.len() > 8 {
            spans.pop_front();
        }
        let cycles = (end - start) / model.period;
        if cycles < th.min_cycles || model.r2 < th.r2_accept || model.ellipse().major < th.min_amplitude_m {
            tracing::debug!(
                "{} hand: rhythm {start:.2}-{end:.2} s rejected ({cycles:.2} cycles, r2 {:.3})",
                hand.name(),
                model.r2
            );
            return None;
        }
        if self.other_hand_busy(hand, start, end) {
            tracing::debug!("{} hand: rhythm {start:.2}-{end:.2} s with both hands: no event", hand.name());
            return None;
        }
        let (name, confidence) = self.name_rhythm(hand, &model)?;
        // The same rhythm again right after its event: one performance that
        // the hand's path broke in two.
        let again = self.hands[i].last_event.as_ref().is_some_and(|(n, e)| *n == name && start - e < 1.0);
        self.hands[i].last_event = Some((name.clone(), end));
        if again {
            tracing::debug!("{} hand: {name} {start:.2}-{end:.2} s continues the last one: no second event", hand.name());
            return None;
        }
        Some(self.event(&name, hand, start, end, confidence))
    }

    fn final_fit(&self, hand: Hand, start: f64, end: f64) -> Option<(f64, Oscillation)> {
        let fine = |p: f64| -> Vec<f64> { (-4..=4).map(|k| p * (1.0 + 0.0375 * f64::from(k))).collect() };
        let pts = self.points(hand, start, end);
        let guess = fit_best(&pts, &self.grid)?;
        let model = fit_best(&pts, &fine(guess.period))?;
        // Back from the start while the fit predicts the hand. The window
        // the rhythm was found in may also begin a little before it.
        let tol = self.tolerance(&model);
        let before = self.points(hand, start - HISTORY_S, start);
        let earliest = before.iter().rev().take_while(|p| (p.pos() - model.at(p.t)).length() <= tol).last().map_or(start, |p| p.t);
        let pts = self.points(hand, earliest, end);
        let model = fit_best(&pts, &fine(model.period)).unwrap_or(model);
        Some((earliest, model))
    }

    /// Whether the other hand had a rhythm over much of `[start, end]`.
    fn other_hand_busy(&self, hand: Hand, start: f64, end: f64) -> bool {
        let other = &self.hands[hand.other().index()];
        let now = self.history.back().map_or(end, |f| f.t);
        let mut spans: Vec<(f64, f64)> = other.spans.iter().copied().collect();
        if let Rhythm::Active { start: s, .. } = other.rhythm {
            spans.push((s, now));
        }
        let overlap: f64 = spans.iter().map(|&(s, e)| (e.min(end) - s.max(start)).max(0.0)).sum();
        overlap > 0.4 * (end - start)
    }

    /// The vocabulary's name of a fitted performance, and its confidence.
    fn name_rhythm(&self, hand: Hand, m: &Oscillation) -> Option<(String, f64)> {
        let th = self.thresholds;
        let body = self.body()?;
        let e = m.ellipse();
        let ratio = if e.major > 0.0 { e.minor / e.major } else { 0.0 };
        let c = m.centre;
        let side = if hand == Hand::Right { -1.0 } else { 1.0 };
        let slope = e.angle.to_degrees();
        let shoulder = body.shoulder_z();
        // Margins from the class boundaries (log ratios) lower the confidence.
        let soft = |margin: f64| 0.5 + 0.5 * (margin / 0.2).clamp(0.0, 1.0);
        // bye_bye: side to side beside the head, quick.
        if c.y >= shoulder - 0.05 && c.x * side >= 0.1 && m.period <= 1.1 && slope.abs() <= 35.0 && ratio <= 0.6 {
            return Some(("bye_bye".into(), m.r2 * soft((1.1 / m.period).ln())));
        }
        // hungry: small circles in front of the stomach.
        let radius = 0.5 * (e.major + e.minor);
        if ratio >= 0.4 && e.major < th.large_m && c.x.abs() <= 0.15 && c.y <= shoulder - 0.25 && c.y >= shoulder - 0.7 {
            return Some(("hungry".into(), m.r2 * soft((th.large_m / e.major).ln())));
        }
        if !(PERIOD_MIN_S + 0.1..=PERIOD_MAX_S + 0.4).contains(&m.period) {
            return None;
        }
        let speed = if m.period >= th.slow_s { "slow" } else { "fast" };
        let speed_margin = (m.period / th.slow_s).ln().abs();
        let (shape, size, shape_margin) = if ratio >= th.circle_ratio {
            let sense = if e.turning > 0.0 { "ccw" } else { "cw" };
            (format!("circle_{sense}"), radius, (ratio / th.circle_ratio).ln())
        } else if ratio <= th.line_ratio {
            let dir = if slope.abs() < 22.5 {
                "horizontal"
            } else if slope.abs() > 67.5 {
                "vertical"
            } else if slope > 0.0 {
                "diagonal_up"
            } else {
                "diagonal_down"
            };
            // Distance of the slope from the nearest 22.5-degree boundary.
            let b = ((slope.abs() % 45.0) - 22.5).abs().to_radians();
            (format!("line_{dir}"), e.major, b.min((th.line_ratio / ratio.max(1e-3)).ln()))
        } else {
            tracing::debug!("{} hand: an ellipse of ratio {ratio:.2}: neither a circle nor a line", hand.name());
            return None;
        };
        let size_name = if size >= th.large_m { "large" } else { "small" };
        let size_margin = (size / th.large_m).ln().abs();
        let confidence = m.r2 * soft(speed_margin) * soft(size_margin) * soft(shape_margin);
        Some((format!("{shape}_{size_name}_{speed}"), confidence))
    }

    fn event(&self, name: &str, hand: Hand, t_start: f64, t_end: f64, confidence: f64) -> GestureEvent {
        GestureEvent {
            gesture: name.to_string(),
            set: vocabulary::set_of(name).unwrap_or(0),
            hand,
            t_start,
            t_end,
            confidence: confidence.clamp(0.0, 1.0),
            command: self.vocabulary.command(name).map(str::to_string),
            direction: None,
            azimuth_deg: None,
            elevation_deg: None,
        }
    }

    /// The hand's still span ending now: its mean and spread, or `None` when it moved.
    fn still(&self, hand: Hand, now: f64) -> Option<(DVec3, f64)> {
        let th = self.thresholds;
        let i = hand.index();
        let recent: Vec<DVec3> =
            self.history.iter().rev().take_while(|f| f.t > now - th.hold_s - 1e-9).filter_map(|f| f.hands[i]).collect();
        if recent.len() < 5 {
            return None;
        }
        let mean = recent.iter().sum::<DVec3>() / recent.len() as f64;
        let spread = recent.iter().map(|p| (*p - mean).length()).fold(0.0, f64::max);
        (spread <= th.still_m).then_some((mean, spread))
    }

    fn hold_step(&mut self, hand: Hand, now: f64) -> Option<GestureEvent> {
        let i = hand.index();
        let th = self.thresholds;
        if matches!(self.hands[i].rhythm, Rhythm::Active { .. }) {
            self.hands[i].still_since = None;
            return None;
        }
        let Some((_, spread)) = self.still(hand, now) else {
            self.hands[i].still_since = None;
            self.hands[i].hold_done = false;
            return None;
        };
        let since = *self.hands[i].still_since.get_or_insert(now - th.hold_s);
        // A hold that began before the hand's last rhythm ended is that rhythm's last turn.
        if self.hands[i].hold_done || since < self.hands[i].since {
            return None;
        }
        self.hands[i].hold_done = true;
        // The hold's place: its mean since it began.
        let pts: Vec<DVec3> = self.history.iter().filter(|f| f.t >= since).filter_map(|f| f.hands[i]).collect();
        let at = pts.iter().sum::<DVec3>() / pts.len().max(1) as f64;
        let confidence = 1.0 - 0.5 * spread / th.still_m;
        let (name, dir) = self.name_hold(hand, at, since)?;
        let mut ev = self.event(&name, hand, since, now, confidence);
        if let Some(d) = dir {
            ev.direction = Some(d.to_array());
            ev.azimuth_deg = Some(d.y.atan2(d.x).to_degrees());
            ev.elevation_deg = Some(d.z.clamp(-1.0, 1.0).asin().to_degrees());
        }
        Some(ev)
    }

    /// What a hand held at `at` (on the gesture plane) since `since` means,
    /// with the pointing direction for `point`.
    fn name_hold(&self, hand: Hand, at: DVec3, since: f64) -> Option<(String, Option<DVec3>)> {
        let body = self.body()?;
        let g = &self.geometry;
        let side = if hand == Hand::Right { -1.0 } else { 1.0 };
        // Near the face the hand is about a face's depth in front of the body plane.
        let near = g.at_depth(at, 0.08)?;
        let (du, dv) = (near.y - body.head.y, near.z - body.head.z);
        let face = body.face_height();
        if du.abs() < 0.06 && dv < 0.25 * face && dv > -1.2 * face {
            return Some(("be_quiet".into(), None));
        }
        if du * side >= 0.06 && du * side <= 0.2 && dv.abs() <= 1.0 * face {
            return Some(("speak_louder".into(), None));
        }
        // Pointing: reached out (the hand came from 20 cm away or more in
        // the second before; a small slow line's turns are still too, but
        // its hand was never that far), raised to the chest or above, out on
        // its own side, the other hand down (not crossed with it, joined to
        // it or busy).
        let raised = at.z >= body.shoulder_z() - 0.3;
        let i = hand.index();
        let reached = self
            .history
            .iter()
            .filter(|f| f.t >= since - 1.0 && f.t <= since - 0.4)
            .filter_map(|f| f.hands[i])
            .any(|p| (p - at).length() >= 0.2);
        let other = self.history.back().and_then(|f| f.hands[hand.other().index()]);
        let other_down = other.is_none_or(|o| o.z < body.shoulder_z() - 0.4);
        if reached && raised && (at.y - body.head.y) * side >= 0.12 && other_down {
            let shoulder = body.shoulder(hand == Hand::Right);
            let p = g.on_sphere(at, shoulder, body::POINTING_EXTENSION * body.reach())?;
            let dir = (p - body.head).try_normalize()?;
            return Some(("point".into(), Some(dir)));
        }
        None
    }
}

/// Whether the hand went from `back` to `now` as the model does, within
/// 1 cm and a quarter of the model's own displacement.
fn moves_with(m: &Oscillation, back: &PlanePoint, now: &PlanePoint) -> bool {
    let want = m.at(now.t) - m.at(back.t);
    ((now.pos() - back.pos()) - want).length() <= 0.01 + 0.25 * want.length()
}

#[cfg(test)]
mod tests;
