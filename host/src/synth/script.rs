//! Gesture scripts: what the performer's hands do, as a list of gestures in
//! TOML (or a builtin name), compiled into a timeline of phases with 3-D
//! hand trajectories in the world frame {W} and a label per phase.
//!
//! ```toml
//! name = "mine"
//! [[gesture]]
//! kind = "circle"        # rest | circle | line | wave | point | ear | cross | touch
//! hand = "right"         # right | left | both (circle, line, wave, point, ear)
//! size = "large"         # small | large (circle, line)
//! speed = "slow"         # slow | fast (circle, line, wave)
//! cycles = 2             # repetitions (circle, line, wave)
//! [[gesture]]
//! kind = "line"
//! hand = "left"
//! direction = "vertical" # horizontal | vertical | diagonal
//! [[gesture]]
//! kind = "ear"           # "speak louder": to the ear, stay `hold_s`, leave
//! hold_s = 1.5
//! ```
//!
//! Planar gestures (circles, lines, waving) keep the hand on the gesture
//! plane x = d; pointing reaches out of it; at the ear the hand is in front
//! of the ear, overlapping the face in the image. Between gestures the hands
//! move with minimum-jerk profiles (label `move`).

use std::f64::consts::TAU;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::SynthError;
use super::body::Body;

/// Which hand(s) a gesture uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HandSel {
    #[default]
    Right,
    Left,
    Both,
}

impl HandSel {
    fn uses(self, right: bool) -> bool {
        matches!((self, right), (HandSel::Both, _) | (HandSel::Right, true) | (HandSel::Left, false))
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Size {
    Small,
    #[default]
    Large,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Speed {
    #[default]
    Slow,
    Fast,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    #[default]
    Horizontal,
    Vertical,
    Diagonal,
}

fn one() -> f64 {
    1.0
}
fn two() -> f64 {
    2.0
}
fn hold_default() -> f64 {
    1.5
}

/// One gesture of a script.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Gesture {
    /// Both hands hang at the sides.
    Rest {
        #[serde(default = "one")]
        duration_s: f64,
    },
    /// Circles in the gesture plane.
    Circle {
        #[serde(default)]
        hand: HandSel,
        #[serde(default)]
        size: Size,
        #[serde(default)]
        speed: Speed,
        #[serde(default = "two")]
        cycles: f64,
        /// Clockwise as the camera sees it (for the right hand; mirrored for the left).
        #[serde(default)]
        clockwise: bool,
    },
    /// Back and forth along a line in the gesture plane.
    Line {
        #[serde(default)]
        hand: HandSel,
        #[serde(default)]
        size: Size,
        #[serde(default)]
        speed: Speed,
        #[serde(default)]
        direction: Direction,
        #[serde(default = "two")]
        cycles: f64,
    },
    /// Bye-bye: the raised hand swings side to side beside the head.
    Wave {
        #[serde(default)]
        hand: HandSel,
        #[serde(default)]
        speed: Speed,
        #[serde(default = "wave_cycles")]
        cycles: f64,
    },
    /// The arm reaches out forward and sideways and holds.
    Point {
        #[serde(default)]
        hand: HandSel,
        #[serde(default = "hold_default")]
        hold_s: f64,
    },
    /// "Speak louder": the hand goes to the ear, stays, leaves.
    Ear {
        #[serde(default)]
        hand: HandSel,
        #[serde(default = "hold_default")]
        hold_s: f64,
    },
    /// The hands cross in front of the chest, hold, uncross; the `front`
    /// hand on the gesture plane, the other `behind_m` behind it (about 0.03:
    /// touching; more: passing a few centimetres apart).
    Cross {
        #[serde(default = "one")]
        hold_s: f64,
        #[serde(default)]
        front: HandSel,
        #[serde(default = "behind_default")]
        behind_m: f64,
    },
    /// The hands meet and touch in front of the chest, hold, part.
    Touch {
        #[serde(default = "one")]
        hold_s: f64,
    },
}

fn behind_default() -> f64 {
    0.04
}

fn wave_cycles() -> f64 {
    4.0
}

/// A gesture script.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Script {
    #[serde(default)]
    pub name: String,
    #[serde(rename = "gesture")]
    pub gestures: Vec<Gesture>,
}

/// The builtin script names.
pub const BUILTIN_SCRIPTS: [&str; 13] = [
    "default", "rest", "circles", "lines", "wave", "point", "ear", "cross", "crossings", "touch", "occlusions", "quick",
    "one_raised",
];

impl Script {
    /// Parses TOML text; `what` names the source in errors.
    pub fn from_toml(text: &str, what: &str) -> Result<Self, SynthError> {
        let s: Script =
            toml::from_str(text).map_err(|e| SynthError::Script { what: what.to_string(), reason: e.to_string() })?;
        if s.gestures.is_empty() {
            return Err(SynthError::Script { what: what.to_string(), reason: "the script has no [[gesture]]".into() });
        }
        Ok(s)
    }

    /// A builtin script by name (see [`BUILTIN_SCRIPTS`]).
    pub fn builtin(name: &str) -> Option<Self> {
        use Gesture::*;
        let c = |hand, size, speed, cycles, clockwise| Circle { hand, size, speed, cycles, clockwise };
        let l = |hand, size, speed, direction, cycles| Line { hand, size, speed, direction, cycles };
        let x = |hold_s, front, behind_m| Cross { hold_s, front, behind_m };
        let gestures = match name {
            "rest" => vec![Rest { duration_s: 3.0 }],
            "circles" => vec![
                Rest { duration_s: 0.5 },
                c(HandSel::Right, Size::Large, Speed::Slow, 2.0, false),
                c(HandSel::Left, Size::Small, Speed::Fast, 3.0, true),
                c(HandSel::Both, Size::Large, Speed::Fast, 2.0, false),
                c(HandSel::Right, Size::Small, Speed::Slow, 1.0, true),
                Rest { duration_s: 0.5 },
            ],
            "lines" => vec![
                Rest { duration_s: 0.5 },
                l(HandSel::Right, Size::Large, Speed::Slow, Direction::Horizontal, 2.0),
                l(HandSel::Left, Size::Small, Speed::Fast, Direction::Vertical, 3.0),
                l(HandSel::Both, Size::Large, Speed::Fast, Direction::Diagonal, 2.0),
                l(HandSel::Right, Size::Small, Speed::Slow, Direction::Vertical, 1.0),
                Rest { duration_s: 0.5 },
            ],
            "wave" => vec![
                Rest { duration_s: 0.5 },
                Wave { hand: HandSel::Right, speed: Speed::Fast, cycles: 4.0 },
                Wave { hand: HandSel::Left, speed: Speed::Slow, cycles: 3.0 },
                Rest { duration_s: 0.5 },
            ],
            "point" => vec![
                Rest { duration_s: 0.5 },
                Point { hand: HandSel::Right, hold_s: 1.5 },
                Point { hand: HandSel::Left, hold_s: 1.5 },
                Rest { duration_s: 0.5 },
            ],
            "ear" => vec![Rest { duration_s: 0.5 }, Ear { hand: HandSel::Right, hold_s: 2.0 }, Rest { duration_s: 0.5 }],
            "cross" => vec![Rest { duration_s: 0.5 }, x(1.0, HandSel::Right, 0.04), Rest { duration_s: 0.5 }],
            "crossings" => vec![
                Rest { duration_s: 0.5 },
                x(0.6, HandSel::Right, 0.06),
                x(0.6, HandSel::Left, 0.06),
                x(0.6, HandSel::Right, 0.03),
                x(0.6, HandSel::Left, 0.03),
                Rest { duration_s: 0.5 },
            ],
            "one_raised" => vec![
                Point { hand: HandSel::Right, hold_s: 2.0 },
                c(HandSel::Right, Size::Large, Speed::Slow, 2.0, false),
                Wave { hand: HandSel::Right, speed: Speed::Fast, cycles: 3.0 },
                Rest { duration_s: 0.5 },
            ],
            "touch" => vec![Rest { duration_s: 0.5 }, Touch { hold_s: 1.0 }, Rest { duration_s: 0.5 }],
            "occlusions" => vec![
                Rest { duration_s: 0.5 },
                Ear { hand: HandSel::Right, hold_s: 1.5 },
                x(0.8, HandSel::Right, 0.04),
                Ear { hand: HandSel::Left, hold_s: 1.0 },
                Touch { hold_s: 0.8 },
                Rest { duration_s: 0.5 },
            ],
            "quick" => vec![
                Rest { duration_s: 0.3 },
                c(HandSel::Right, Size::Large, Speed::Fast, 1.0, false),
                Ear { hand: HandSel::Left, hold_s: 0.5 },
                Rest { duration_s: 0.3 },
            ],
            "default" => vec![
                Rest { duration_s: 1.0 },
                c(HandSel::Right, Size::Large, Speed::Slow, 2.0, false),
                c(HandSel::Left, Size::Small, Speed::Fast, 3.0, true),
                l(HandSel::Right, Size::Large, Speed::Slow, Direction::Horizontal, 2.0),
                l(HandSel::Left, Size::Small, Speed::Fast, Direction::Vertical, 3.0),
                Wave { hand: HandSel::Right, speed: Speed::Fast, cycles: 4.0 },
                Point { hand: HandSel::Left, hold_s: 1.5 },
                Ear { hand: HandSel::Right, hold_s: 2.0 },
                c(HandSel::Both, Size::Large, Speed::Slow, 1.0, false),
                x(1.0, HandSel::Right, 0.04),
                Touch { hold_s: 1.0 },
                Ear { hand: HandSel::Left, hold_s: 1.5 },
                Rest { duration_s: 1.0 },
            ],
            _ => return None,
        };
        Some(Self { name: name.to_string(), gestures })
    }

    /// A builtin name, or else a TOML file's path.
    pub fn load(name_or_path: &str) -> Result<Self, SynthError> {
        if let Some(s) = Self::builtin(name_or_path) {
            return Ok(s);
        }
        let path = std::path::Path::new(name_or_path);
        if !path.exists() {
            return Err(SynthError::Script {
                what: name_or_path.to_string(),
                reason: format!("neither a builtin script ({}) nor a file", BUILTIN_SCRIPTS.join(", ")),
            });
        }
        let text = std::fs::read_to_string(path)
            .map_err(|e| SynthError::Script { what: path.display().to_string(), reason: e.to_string() })?;
        let mut s = Self::from_toml(&text, &path.display().to_string())?;
        if s.name.is_empty() {
            s.name = path.file_stem().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        }
        Ok(s)
    }
}

/// A hand trajectory during one phase (τ in 0..=1 over the phase).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Traj {
    Hold(DVec3),
    /// Minimum-jerk move.
    Move { from: DVec3, to: DVec3 },
    /// `centre + r (0, cos, sin)` in a plane x = const, angle a0 + sign 2π cycles τ.
    Circle { centre: DVec3, radius: f64, a0: f64, turns: f64 },
    /// From `a` to `b` and back, `cycles` times, sinusoidally.
    Osc { a: DVec3, b: DVec3, cycles: f64, arc: f64 },
}

impl Traj {
    pub fn at(&self, tau: f64) -> DVec3 {
        let tau = tau.clamp(0.0, 1.0);
        match *self {
            Traj::Hold(p) => p,
            Traj::Move { from, to } => {
                let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
                from + (to - from) * s
            }
            Traj::Circle { centre, radius, a0, turns } => {
                let a = a0 + TAU * turns * tau;
                centre + DVec3::new(0.0, radius * a.cos(), radius * a.sin())
            }
            Traj::Osc { a, b, cycles, arc } => {
                let ph = TAU * cycles * tau;
                let s = 0.5 - 0.5 * ph.cos();
                // `arc` lifts the middle of the swing (a waving hand pivots at the elbow).
                a + (b - a) * s - DVec3::Z * arc * (1.0 - (2.0 * s - 1.0).powi(2))
            }
        }
    }

    fn start(&self) -> DVec3 {
        self.at(0.0)
    }
    fn end(&self) -> DVec3 {
        self.at(1.0)
    }
}

/// One phase of the timeline.
#[derive(Debug, Clone, PartialEq)]
pub struct Phase {
    pub start: f64,
    pub duration: f64,
    pub label: String,
    pub right: Traj,
    pub left: Traj,
}

/// A compiled script: phases back to back from t = 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Timeline {
    pub phases: Vec<Phase>,
}

/// Hand positions and the label at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct Pose {
    pub right: DVec3,
    pub left: DVec3,
    pub label: String,
}

fn mirror(p: DVec3) -> DVec3 {
    DVec3::new(p.x, -p.y, p.z)
}

struct Builder<'a> {
    body: &'a Body,
    t: f64,
    right: DVec3,
    left: DVec3,
    phases: Vec<Phase>,
}

impl Builder<'_> {
    fn push(&mut self, duration: f64, label: &str, right: Traj, left: Traj) {
        if duration <= 0.0 {
            return;
        }
        self.right = right.end();
        self.left = left.end();
        self.phases.push(Phase { start: self.t, duration, label: label.to_string(), right, left });
        self.t += duration;
    }

    /// Moves both hands to their next start points (label `move`) when they are not there.
    fn move_to(&mut self, right: DVec3, left: DVec3, label: &str) {
        let dist = (right - self.right).length().max((left - self.left).length());
        if dist < 0.005 {
            return;
        }
        let dur = (0.35 + dist / 0.9).clamp(0.4, 1.3);
        let (r0, l0) = (self.right, self.left);
        self.push(dur, label, Traj::Move { from: r0, to: right }, Traj::Move { from: l0, to: left });
    }

    /// A phase where the selected hands follow `traj` (given for the right
    /// hand; mirrored for the left) and the others hold where they are.
    fn gesture(&mut self, hand: HandSel, label: &str, duration: f64, traj: Traj, mirrored: Traj) {
        let r = if hand.uses(true) { traj } else { Traj::Hold(self.body.rest(true)) };
        let l = if hand.uses(false) { mirrored } else { Traj::Hold(self.body.rest(false)) };
        self.move_to(r.start(), l.start(), "move");
        self.push(duration, label, r, l);
    }
}

fn mirror_traj(t: Traj) -> Traj {
    match t {
        Traj::Hold(p) => Traj::Hold(mirror(p)),
        Traj::Move { from, to } => Traj::Move { from: mirror(from), to: mirror(to) },
        Traj::Circle { centre, radius, a0, turns } => {
            // y -> -y: the angle a becomes pi - a.
            Traj::Circle { centre: mirror(centre), radius, a0: std::f64::consts::PI - a0, turns: -turns }
        }
        Traj::Osc { a, b, cycles, arc } => Traj::Osc { a: mirror(a), b: mirror(b), cycles, arc },
    }
}

impl Timeline {
    /// Compiles a script for a body whose gesture plane is at x = `plane`.
    pub fn compile(script: &Script, body: &Body) -> Result<Self, SynthError> {
        let d = body.gesture_plane;
        let mut b = Builder { body, t: 0.0, right: body.rest(true), left: body.rest(false), phases: Vec::new() };
        let bad = |reason: String| SynthError::Script { what: script.name.clone(), reason };
        for (i, g) in script.gestures.iter().enumerate() {
            let positive = |v: f64, what: &str| {
                if v.is_finite() && v > 0.0 && v < 600.0 {
                    Ok(v)
                } else {
                    Err(bad(format!("gesture {} ({g:?}): {what} must be in (0, 600), got {v}", i + 1)))
                }
            };
            match *g {
                Gesture::Rest { duration_s } => {
                    let dur = positive(duration_s, "duration_s")?;
                    b.move_to(body.rest(true), body.rest(false), "move");
                    b.push(dur, "rest", Traj::Hold(body.rest(true)), Traj::Hold(body.rest(false)));
                }
                Gesture::Circle { hand, size, speed, cycles, clockwise } => {
                    let cycles = positive(cycles, "cycles")?;
                    let radius = match size {
                        Size::Small => 0.08,
                        Size::Large => 0.17,
                    };
                    let period = match speed {
                        Speed::Slow => 2.4,
                        Speed::Fast => 1.1,
                    };
                    let centre = DVec3::new(d, -0.24, body.shoulder_z - 0.22);
                    // A positive angle runs from +y (the image's right) toward
                    // +z (up): counter-clockwise as the camera sees it.
                    let turns = if clockwise { -cycles } else { cycles };
                    let traj = Traj::Circle { centre, radius, a0: std::f64::consts::PI, turns };
                    let label = format!("circle_{}_{}", size_name(size), speed_name(speed));
                    b.gesture(hand, &label, cycles * period, traj, mirror_traj(traj));
                }
                Gesture::Line { hand, size, speed, direction, cycles } => {
                    let cycles = positive(cycles, "cycles")?;
                    let len = match size {
                        Size::Small => 0.14,
                        Size::Large => 0.34,
                    };
                    let period = match speed {
                        Speed::Slow => 2.2,
                        Speed::Fast => 1.0,
                    };
                    let c = DVec3::new(d, -0.26, body.shoulder_z - 0.23);
                    let dir = match direction {
                        Direction::Horizontal => DVec3::Y,
                        Direction::Vertical => DVec3::Z,
                        Direction::Diagonal => DVec3::new(0.0, 1.0, 1.0).normalize(),
                    };
                    let traj = Traj::Osc { a: c - dir * len / 2.0, b: c + dir * len / 2.0, cycles, arc: 0.0 };
                    let label = format!(
                        "line_{}_{}_{}",
                        match direction {
                            Direction::Horizontal => "horizontal",
                            Direction::Vertical => "vertical",
                            Direction::Diagonal => "diagonal",
                        },
                        size_name(size),
                        speed_name(speed)
                    );
                    b.gesture(hand, &label, cycles * period, traj, mirror_traj(traj));
                }
                Gesture::Wave { hand, speed, cycles } => {
                    let cycles = positive(cycles, "cycles")?;
                    let period = match speed {
                        Speed::Slow => 0.9,
                        Speed::Fast => 0.5,
                    };
                    let c = DVec3::new(d * 0.8, -0.33, body.face_z + 0.02);
                    let traj = Traj::Osc {
                        a: c - DVec3::Y * 0.07,
                        b: c + DVec3::Y * 0.07,
                        cycles,
                        arc: -0.02,
                    };
                    b.gesture(hand, "wave", cycles * period, traj, mirror_traj(traj));
                }
                Gesture::Point { hand, hold_s } => {
                    let hold = positive(hold_s, "hold_s")?;
                    let p = DVec3::new(d + 0.2, -0.42, body.shoulder_z - 0.05);
                    b.gesture(hand, "point", hold, Traj::Hold(p), Traj::Hold(mirror(p)));
                }
                Gesture::Ear { hand, hold_s } => {
                    let hold = positive(hold_s, "hold_s")?;
                    // In front of the ear: the hand overlaps the face's side in the image.
                    let ear = DVec3::new(0.07, -(body.face_half_width + 0.035), body.face_z);
                    let r_ear = if hand.uses(true) { ear } else { body.rest(true) };
                    let l_ear = if hand.uses(false) { mirror(ear) } else { body.rest(false) };
                    b.move_to(body.rest(true), body.rest(false), "move");
                    let (r0, l0) = (b.right, b.left);
                    b.push(0.9, "speak_louder", Traj::Move { from: r0, to: r_ear }, Traj::Move { from: l0, to: l_ear });
                    b.push(hold, "speak_louder", Traj::Hold(r_ear), Traj::Hold(l_ear));
                    b.push(
                        0.9,
                        "speak_louder",
                        Traj::Move { from: r_ear, to: body.rest(true) },
                        Traj::Move { from: l_ear, to: body.rest(false) },
                    );
                }
                Gesture::Cross { hold_s, front, behind_m } => {
                    let hold = positive(hold_s, "hold_s")?;
                    if !(behind_m.is_finite() && (0.0..=0.3).contains(&behind_m)) {
                        return Err(bad(format!("gesture {} ({g:?}): behind_m must be in 0..0.3 m, got {behind_m}", i + 1)));
                    }
                    let (r_x, l_x) = match front {
                        HandSel::Right => (d, d - behind_m),
                        HandSel::Left => (d - behind_m, d),
                        HandSel::Both => return Err(bad(format!("gesture {} ({g:?}): front must be right or left", i + 1))),
                    };
                    let z = body.shoulder_z - 0.25;
                    let r_start = DVec3::new(r_x, -0.22, z);
                    let l_start = DVec3::new(l_x, 0.22, z - 0.03);
                    let r_end = DVec3::new(r_x, 0.13, z + 0.02);
                    let l_end = DVec3::new(l_x, -0.13, z - 0.05);
                    b.move_to(r_start, l_start, "move");
                    b.push(1.0, "cross", Traj::Move { from: r_start, to: r_end }, Traj::Move { from: l_start, to: l_end });
                    b.push(hold, "cross", Traj::Hold(r_end), Traj::Hold(l_end));
                    b.push(1.0, "cross", Traj::Move { from: r_end, to: r_start }, Traj::Move { from: l_end, to: l_start });
                }
                Gesture::Touch { hold_s } => {
                    let hold = positive(hold_s, "hold_s")?;
                    let z = body.shoulder_z - 0.22;
                    let r_start = DVec3::new(d, -0.25, z);
                    let r_touch = DVec3::new(d, -0.045, z);
                    b.move_to(r_start, mirror(r_start), "move");
                    b.push(0.8, "touch", Traj::Move { from: r_start, to: r_touch }, Traj::Move {
                        from: mirror(r_start),
                        to: mirror(r_touch),
                    });
                    b.push(hold, "touch", Traj::Hold(r_touch), Traj::Hold(mirror(r_touch)));
                    b.push(0.8, "touch", Traj::Move { from: r_touch, to: r_start }, Traj::Move {
                        from: mirror(r_touch),
                        to: mirror(r_start),
                    });
                }
            }
        }
        Ok(Self { phases: b.phases })
    }

    /// Seconds from the first phase's start to the last one's end.
    pub fn duration(&self) -> f64 {
        self.phases.last().map(|p| p.start + p.duration).unwrap_or(0.0)
    }

    /// The hands and label at time `t` (held at the last pose after the end).
    pub fn at(&self, t: f64) -> Option<Pose> {
        let idx = self.phases.partition_point(|p| p.start + p.duration <= t).min(self.phases.len().checked_sub(1)?);
        let p = &self.phases[idx];
        let tau = if p.duration > 0.0 { (t - p.start) / p.duration } else { 1.0 };
        Some(Pose { right: p.right.at(tau), left: p.left.at(tau), label: p.label.clone() })
    }
}

fn size_name(s: Size) -> &'static str {
    match s {
        Size::Small => "small",
        Size::Large => "large",
    }
}

fn speed_name(s: Speed) -> &'static str {
    match s {
        Speed::Slow => "slow",
        Speed::Fast => "fast",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_compiles_and_is_continuous() {
        let body = Body::default();
        for name in BUILTIN_SCRIPTS {
            let s = Script::builtin(name).unwrap();
            let tl = Timeline::compile(&s, &body).unwrap();
            assert!(tl.duration() > 1.0, "{name}");
            let mut prev = tl.at(0.0).unwrap();
            let mut t = 0.0;
            while t < tl.duration() {
                t += 1.0 / 120.0;
                let p = tl.at(t).unwrap();
                // At most ~2.5 m/s: no jumps between phases.
                assert!((p.right - prev.right).length() < 0.025, "{name} t={t} {:?}", p.label);
                assert!((p.left - prev.left).length() < 0.025, "{name} t={t}");
                prev = p;
            }
        }
    }

    #[test]
    fn toml_scripts_parse_and_bad_ones_name_the_problem() {
        let s = Script::from_toml(
            "name = \"t\"\n[[gesture]]\nkind = \"circle\"\nhand = \"left\"\nsize = \"small\"\n[[gesture]]\nkind = \"ear\"\n",
            "t.toml",
        )
        .unwrap();
        assert_eq!(s.gestures.len(), 2);
        assert!(matches!(s.gestures[0], Gesture::Circle { hand: HandSel::Left, size: Size::Small, .. }));
        let e = Script::from_toml("[[gesture]]\nkind = \"juggle\"\n", "bad.toml").unwrap_err();
        assert!(e.to_string().contains("bad.toml"), "{e}");
        let e = Script::from_toml("[[gesture]]\nkind = \"circle\"\ncycles = -1\n", "neg.toml")
            .and_then(|s| Timeline::compile(&s, &Body::default()))
            .unwrap_err();
        assert!(e.to_string().contains("cycles"), "{e}");
        for (bad, what) in [("front = \"both\"", "front must be right or left"), ("behind_m = 0.5", "behind_m must be in 0..0.3")] {
            let e = Script::from_toml(&format!("[[gesture]]\nkind = \"cross\"\n{bad}\n"), "cross.toml")
                .and_then(|s| Timeline::compile(&s, &Body::default()))
                .unwrap_err();
            assert!(e.to_string().contains(what), "{e}");
        }
    }

    #[test]
    fn planar_gestures_stay_on_the_gesture_plane() {
        let body = Body::default();
        let tl = Timeline::compile(&Script::builtin("circles").unwrap(), &body).unwrap();
        let mut moving = 0;
        for ph in tl.phases.iter().filter(|p| p.label.starts_with("circle")) {
            for k in 0..=20 {
                let t = ph.start + ph.duration * f64::from(k) / 20.0;
                let p = tl.at(t).unwrap();
                // The hand that is not at rest draws the circle.
                for (h, rest) in [(p.right, body.rest(true)), (p.left, body.rest(false))] {
                    if (h - rest).length() > 1e-9 {
                        moving += 1;
                        assert!((h.x - body.gesture_plane).abs() < 1e-12, "{h}");
                    }
                }
            }
        }
        assert!(moving > 80);
    }
}
