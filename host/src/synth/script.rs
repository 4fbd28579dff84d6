//! Gesture scripts: what the performer's hands do, as a list of gestures in
//! TOML (or a builtin name), compiled into a timeline of phases with 3-D
//! hand trajectories in the world frame {W} and a label per phase.
//!
//! ```toml
//! name = "mine"
//! [[gesture]]
//! kind = "circle"        # rest | circle | line | wave | point | ear | mouth | stomach
//!                        # | cross | touch | fidget | perform
//! hand = "right"         # right | left | both (circle, line, wave, point, ear, mouth, stomach)
//! size = "large"         # small | large (circle, line)
//! speed = "slow"         # slow | fast (circle, line, wave)
//! cycles = 2             # repetitions (circle, line, wave, stomach)
//! clockwise = true       # as the camera sees it (circle, stomach)
//! [[gesture]]
//! kind = "line"
//! hand = "left"
//! direction = "vertical" # horizontal | vertical | diagonal_up ("/") | diagonal_down ("\")
//! [[gesture]]
//! kind = "ear"           # "speak louder": to the ear, stay `hold_s`, leave
//! hold_s = 1.5
//! [[gesture]]
//! kind = "perform"       # any gesture of the vocabulary by its name
//! name = "line_diagonal_down_small_fast"
//! hand = "left"
//! ```
//!
//! Planar gestures (circles, lines, waving) keep the hand on the gesture
//! plane x = d; pointing reaches out of it; at the ear and over the mouth
//! the hand overlaps the face in the image; the stomach's circles are close
//! in front of the body. Between gestures the hands move with minimum-jerk
//! profiles (label `move`). Each phase's label is the vocabulary's name of
//! what one hand performs (`circle_cw_large_slow`, `point`, `bye_bye`, ...),
//! `both_` and that name when both hands perform it, else `rest`, `move`,
//! `cross`, `touch` or `fidget`.
//!
//! A performer with a style seed ([`Timeline::compile_styled`]) performs
//! each gesture in its own way: sizes, periods and pointing directions vary
//! within their classes (a large circle stays large, a fast one fast).

use std::f64::consts::TAU;

use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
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

/// A line's direction as the camera sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    #[default]
    Horizontal,
    Vertical,
    /// "/": rising toward the image's right.
    #[serde(alias = "diagonal")]
    DiagonalUp,
    /// "\\": falling toward the image's right.
    DiagonalDown,
}

impl Direction {
    pub fn name(self) -> &'static str {
        match self {
            Direction::Horizontal => "horizontal",
            Direction::Vertical => "vertical",
            Direction::DiagonalUp => "diagonal_up",
            Direction::DiagonalDown => "diagonal_down",
        }
    }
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
        /// Clockwise as the camera sees it (with both hands, the right
        /// hand's; the left mirrors it).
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
    #[serde(alias = "bye_bye")]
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
    /// "Be quiet": the hand goes over the mouth, stays, leaves.
    Mouth {
        #[serde(default)]
        hand: HandSel,
        #[serde(default = "hold_default")]
        hold_s: f64,
    },
    /// "Hungry": small circles with the hand on the stomach.
    Stomach {
        #[serde(default)]
        hand: HandSel,
        #[serde(default = "three")]
        cycles: f64,
        #[serde(default)]
        clockwise: bool,
    },
    /// Both hands fidget about the rest pose, a few centimetres, not in any rhythm.
    Fidget {
        #[serde(default = "two")]
        duration_s: f64,
        #[serde(default = "fidget_default")]
        amplitude_m: f64,
    },
    /// A gesture of the vocabulary by name (`circle_cw_large_slow`,
    /// `point`, `hungry`, ...); `cycles` and `hold_s` as for its kind.
    Perform {
        name: String,
        #[serde(default)]
        hand: HandSel,
        #[serde(default)]
        cycles: Option<f64>,
        #[serde(default)]
        hold_s: Option<f64>,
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

fn three() -> f64 {
    3.0
}

fn fidget_default() -> f64 {
    0.03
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
pub const BUILTIN_SCRIPTS: [&str; 19] = [
    "default", "rest", "circles", "lines", "wave", "point", "ear", "cross", "crossings", "touch", "occlusions", "quick",
    "one_raised", "demo", "vocabulary", "vocabulary_left", "idle", "both_hands", "mouth",
];

impl Gesture {
    /// The gesture a vocabulary name stands for (see [`Gesture::Perform`]).
    pub fn named(name: &str, hand: HandSel, cycles: Option<f64>, hold_s: Option<f64>) -> Option<Self> {
        let cycles_or = |c: f64| cycles.unwrap_or(c);
        let hold = hold_s.unwrap_or(1.5);
        match name {
            "point" => return Some(Gesture::Point { hand, hold_s: hold }),
            "speak_louder" => return Some(Gesture::Ear { hand, hold_s: hold }),
            "be_quiet" => return Some(Gesture::Mouth { hand, hold_s: hold }),
            "hungry" => return Some(Gesture::Stomach { hand, cycles: cycles_or(3.0), clockwise: false }),
            "bye_bye" => return Some(Gesture::Wave { hand, speed: Speed::Fast, cycles: cycles_or(4.0) }),
            _ => {}
        }
        let (rest, speed) = name.rsplit_once('_')?;
        let (shape, size) = rest.rsplit_once('_')?;
        let size = match size {
            "large" => Size::Large,
            "small" => Size::Small,
            _ => return None,
        };
        let speed = match speed {
            "slow" => Speed::Slow,
            "fast" => Speed::Fast,
            _ => return None,
        };
        // At least two full cycles, with some to spare.
        let cycles = cycles_or(if speed == Speed::Slow { 2.5 } else { 3.0 });
        let line = |direction| Some(Gesture::Line { hand, size, speed, direction, cycles });
        match shape {
            "circle_cw" => Some(Gesture::Circle { hand, size, speed, cycles, clockwise: true }),
            "circle_ccw" => Some(Gesture::Circle { hand, size, speed, cycles, clockwise: false }),
            "line_horizontal" => line(Direction::Horizontal),
            "line_vertical" => line(Direction::Vertical),
            "line_diagonal_up" => line(Direction::DiagonalUp),
            "line_diagonal_down" => line(Direction::DiagonalDown),
            _ => None,
        }
    }
}

/// A script performing `names` one after the other from rest, alternating
/// the hands from `first`.
fn performances(names: &[String], first: HandSel) -> Vec<Gesture> {
    let other = if first == HandSel::Left { HandSel::Right } else { HandSel::Left };
    let mut g = vec![Gesture::Rest { duration_s: 0.8 }];
    for (i, name) in names.iter().enumerate() {
        let hand = if i % 2 == 0 { first } else { other };
        g.push(Gesture::Perform { name: name.clone(), hand, cycles: None, hold_s: None });
        g.push(Gesture::Rest { duration_s: 0.8 });
    }
    g
}

/// The whole vocabulary: Set 1, then Set 2, then Set 3.
fn vocabulary_names() -> Vec<String> {
    crate::gestures::vocabulary::names()
}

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
        let named = |names: &[&str]| performances(&names.iter().map(|n| n.to_string()).collect::<Vec<_>>(), HandSel::Right);
        let gestures = match name {
            "rest" => vec![Rest { duration_s: 3.0 }],
            "circles" => vec![
                Rest { duration_s: 0.5 },
                c(HandSel::Right, Size::Large, Speed::Slow, 2.0, false),
                c(HandSel::Left, Size::Small, Speed::Fast, 3.0, false),
                c(HandSel::Both, Size::Large, Speed::Fast, 2.0, false),
                c(HandSel::Right, Size::Small, Speed::Slow, 1.0, true),
                Rest { duration_s: 0.5 },
            ],
            "lines" => vec![
                Rest { duration_s: 0.5 },
                l(HandSel::Right, Size::Large, Speed::Slow, Direction::Horizontal, 2.0),
                l(HandSel::Left, Size::Small, Speed::Fast, Direction::Vertical, 3.0),
                l(HandSel::Both, Size::Large, Speed::Fast, Direction::DiagonalUp, 2.0),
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
                c(HandSel::Left, Size::Small, Speed::Fast, 3.0, false),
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
            // The main job's demonstration: gestures of all three sets, and
            // motion that means nothing.
            "demo" => {
                let mut g = named(&["circle_cw_large_slow", "line_horizontal_small_fast", "point", "bye_bye"]);
                g.push(Fidget { duration_s: 2.0, amplitude_m: 0.03 });
                g.extend(named(&["speak_louder", "line_vertical_large_slow", "hungry"]).into_iter().skip(1));
                g
            }
            "vocabulary" => performances(&vocabulary_names(), HandSel::Right),
            "vocabulary_left" => performances(&vocabulary_names(), HandSel::Left),
            "mouth" => named(&["be_quiet"]),
            // Nothing a person means: rest, fidgeting, crossing the hands.
            "idle" => vec![
                Rest { duration_s: 2.0 },
                Fidget { duration_s: 4.0, amplitude_m: 0.03 },
                Rest { duration_s: 1.0 },
                x(0.8, HandSel::Right, 0.05),
                Fidget { duration_s: 3.0, amplitude_m: 0.04 },
                Touch { hold_s: 0.8 },
                Rest { duration_s: 1.5 },
            ],
            // Both hands performing together: no one hand's gesture.
            "both_hands" => vec![
                Rest { duration_s: 0.5 },
                c(HandSel::Both, Size::Large, Speed::Slow, 3.0, true),
                Rest { duration_s: 0.5 },
                l(HandSel::Both, Size::Large, Speed::Fast, Direction::Horizontal, 3.0),
                Rest { duration_s: 0.5 },
                c(HandSel::Both, Size::Small, Speed::Fast, 3.0, false),
                Rest { duration_s: 0.5 },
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
    /// Fidgeting about `centre`: two incommensurate sinusoids per axis
    /// (y and z; x at half the amplitude), faded in and out over the phase.
    Wobble { centre: DVec3, amplitude: f64, duration: f64, phase: f64 },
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
            Traj::Wobble { centre, amplitude, duration, phase } => {
                let t = tau * duration;
                let w = |f: f64, p: f64| (TAU * f * t + p).sin();
                let fade = (std::f64::consts::PI * tau).sin().powi(2);
                let y = 0.6 * w(0.37, phase) + 0.4 * w(0.93, 2.1 * phase + 1.0);
                let z = 0.6 * w(0.53, 1.7 * phase + 2.0) + 0.4 * w(1.29, 0.6 * phase + 0.5);
                let x = 0.5 * w(0.71, phase + 3.0);
                centre + DVec3::new(x, y, z) * amplitude * fade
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
    /// The hand that performs the labelled gesture (`Both` for `both_`
    /// labels); `None` for rest, moves and the other motions.
    pub hand: Option<HandSel>,
    pub right: Traj,
    pub left: Traj,
    /// Uneven speed: the phase's time runs as `tau + warp sin(2 pi tau) / (2 pi)`,
    /// so the hands move `1 + warp cos(2 pi tau)` times as fast, the same
    /// start and end (0: even).
    pub warp: f64,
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
    pub hand: Option<HandSel>,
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
    /// The performer's style: `None` performs every gesture at its nominal size and period.
    style: Option<ChaCha8Rng>,
}

impl Builder<'_> {
    fn push(&mut self, duration: f64, label: &str, hand: Option<HandSel>, right: Traj, left: Traj) {
        if duration <= 0.0 {
            return;
        }
        self.right = right.end();
        self.left = left.end();
        self.phases.push(Phase { start: self.t, duration, label: label.to_string(), hand, right, left, warp: 0.0 });
        self.t += duration;
    }

    /// Moves both hands to their next start points (label `move`) when they are not there.
    fn move_to(&mut self, right: DVec3, left: DVec3) {
        let dist = (right - self.right).length().max((left - self.left).length());
        if dist < 0.005 {
            return;
        }
        let dur = (0.35 + dist / 0.9).clamp(0.4, 1.3);
        let (r0, l0) = (self.right, self.left);
        self.push(dur, "move", None, Traj::Move { from: r0, to: right }, Traj::Move { from: l0, to: left });
    }

    /// A factor in `lo..hi` from the performer's style, 1 without one.
    fn vary(&mut self, lo: f64, hi: f64) -> f64 {
        self.style.as_mut().map_or(1.0, |r| r.random_range(lo..hi))
    }

    /// A size of its class, varied within it by the style: the nominal
    /// `small` or `large`, times 0.7-1.1 or 0.8-1.15.
    fn class_size(&mut self, size: Size, small: f64, large: f64) -> f64 {
        match size {
            Size::Small => small * self.vary(0.7, 1.1),
            Size::Large => large * self.vary(0.8, 1.15),
        }
    }

    /// A period of its class, varied within it by the style: the nominal
    /// `slow` or `fast`, times 0.8-1.2 or 0.7-0.98.
    fn class_period(&mut self, speed: Speed, slow: f64, fast: f64) -> f64 {
        match speed {
            Speed::Slow => slow * self.vary(0.8, 1.2),
            Speed::Fast => fast * self.vary(0.7, 0.98),
        }
    }

    /// A phase where the selected hands follow `right` (for the right hand)
    /// and `left` (for the left hand), the others holding at rest. Both
    /// hands get the `both_` label.
    fn gesture(&mut self, hand: HandSel, label: &str, duration: f64, right: Traj, left: Traj) {
        let r = if hand.uses(true) { right } else { Traj::Hold(self.body.rest(true)) };
        let l = if hand.uses(false) { left } else { Traj::Hold(self.body.rest(false)) };
        self.move_to(r.start(), l.start());
        let label = if hand == HandSel::Both { format!("both_{label}") } else { label.to_string() };
        self.push(duration, &label, Some(hand), r, l);
        // A styled performer's rhythm is uneven: up to 15 % faster and slower in turn.
        let warp = if self.style.is_some() { self.vary(0.0, 0.15) } else { 0.0 };
        if let Some(p) = self.phases.last_mut() {
            p.warp = warp;
        }
    }

    /// To `target` (the right hand's; mirrored for the left), stay `hold`, back to rest.
    fn visit(&mut self, hand: HandSel, label: &str, target: DVec3, hold: f64) {
        let body = self.body;
        let r_to = if hand.uses(true) { target } else { body.rest(true) };
        let l_to = if hand.uses(false) { mirror(target) } else { body.rest(false) };
        self.move_to(body.rest(true), body.rest(false));
        let label = if hand == HandSel::Both { format!("both_{label}") } else { label.to_string() };
        let (r0, l0) = (self.right, self.left);
        let h = Some(hand);
        self.push(0.9, &label, h, Traj::Move { from: r0, to: r_to }, Traj::Move { from: l0, to: l_to });
        self.push(hold, &label, h, Traj::Hold(r_to), Traj::Hold(l_to));
        self.push(0.9, &label, h, Traj::Move { from: r_to, to: body.rest(true) }, Traj::Move {
            from: l_to,
            to: body.rest(false),
        });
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
        Traj::Wobble { centre, amplitude, duration, phase } => Traj::Wobble { centre: mirror(centre), amplitude, duration, phase },
    }
}

/// `t` moved to the other side of the body without mirroring its motion:
/// a circle keeps its turning sense and a line its slope as the camera sees them.
fn other_side(t: Traj) -> Traj {
    match t {
        Traj::Circle { centre, radius, a0, turns } => {
            Traj::Circle { centre: mirror(centre), radius, a0: std::f64::consts::PI - a0, turns }
        }
        Traj::Osc { a, b, cycles, arc } => {
            let shift = DVec3::new(0.0, -2.0 * (a.y + b.y) / 2.0, 0.0);
            Traj::Osc { a: a + shift, b: b + shift, cycles, arc }
        }
        other => mirror_traj(other),
    }
}

/// For a single hand: the right hand's `traj` and the left's on its own side
/// with the same motion as the camera sees it; for both hands, mirrored.
fn sides(hand: HandSel, traj: Traj) -> (Traj, Traj) {
    if hand == HandSel::Both { (traj, mirror_traj(traj)) } else { (traj, other_side(traj)) }
}

impl Timeline {
    /// Compiles a script for a body whose gesture plane is at x = `plane`,
    /// every gesture at its nominal size and period.
    pub fn compile(script: &Script, body: &Body) -> Result<Self, SynthError> {
        Self::build(script, body, None)
    }

    /// [`Timeline::compile`] for a performer with a style of their own
    /// (seeded): sizes, periods and pointing directions vary within their
    /// classes.
    pub fn compile_styled(script: &Script, body: &Body, style_seed: u64) -> Result<Self, SynthError> {
        Self::build(script, body, Some(ChaCha8Rng::seed_from_u64(style_seed ^ 0x5EED_57A1_E000_0001)))
    }

    fn build(script: &Script, body: &Body, style: Option<ChaCha8Rng>) -> Result<Self, SynthError> {
        let mut b = Builder { body, t: 0.0, right: body.rest(true), left: body.rest(false), phases: Vec::new(), style };
        let bad = |reason: String| SynthError::Script { what: script.name.clone(), reason };
        for (i, g) in script.gestures.iter().enumerate() {
            let g = match g {
                Gesture::Perform { name, hand, cycles, hold_s } => Gesture::named(name, *hand, *cycles, *hold_s)
                    .ok_or_else(|| bad(format!("gesture {}: {name:?} is not a gesture of the vocabulary", i + 1)))?,
                other => other.clone(),
            };
            b.add(&g, i).map_err(|reason| bad(format!("gesture {} ({g:?}): {reason}", i + 1)))?;
        }
        Ok(Self { phases: b.phases })
    }
}

impl Builder<'_> {
    /// Appends gesture number `i` (for fidgeting's phases).
    fn add(&mut self, g: &Gesture, i: usize) -> Result<(), String> {
        let body = self.body;
        let d = body.gesture_plane;
        let positive = |v: f64, what: &str| {
            if v.is_finite() && v > 0.0 && v < 600.0 { Ok(v) } else { Err(format!("{what} must be in (0, 600), got {v}")) }
        };
        match *g {
            Gesture::Rest { duration_s } => {
                let dur = positive(duration_s, "duration_s")?;
                self.move_to(body.rest(true), body.rest(false));
                self.push(dur, "rest", None, Traj::Hold(body.rest(true)), Traj::Hold(body.rest(false)));
            }
            Gesture::Fidget { duration_s, amplitude_m } => {
                let dur = positive(duration_s, "duration_s")?;
                if !(amplitude_m.is_finite() && (0.0..=0.1).contains(&amplitude_m)) {
                    return Err(format!("amplitude_m must be in 0..0.1 m, got {amplitude_m}"));
                }
                self.move_to(body.rest(true), body.rest(false));
                let phase = 1.3 * i as f64;
                let w = |centre, phase| Traj::Wobble { centre, amplitude: amplitude_m, duration: dur, phase };
                self.push(dur, "fidget", None, w(body.rest(true), phase), w(body.rest(false), phase + 2.4));
            }
            Gesture::Circle { hand, size, speed, cycles, clockwise } => {
                let cycles = positive(cycles, "cycles")?;
                let radius = self.class_size(size, 0.08, 0.17);
                let period = self.class_period(speed, 2.4, 1.1);
                let centre = DVec3::new(d, -0.24, body.shoulder_z - 0.22);
                // A positive angle runs from +y (the image's right) toward
                // +z (up): counter-clockwise as the camera sees it.
                let turns = if clockwise { -cycles } else { cycles };
                let traj = Traj::Circle { centre, radius, a0: std::f64::consts::PI, turns };
                let label = format!("circle_{}_{}_{}", if clockwise { "cw" } else { "ccw" }, size_name(size), speed_name(speed));
                let (r, l) = sides(hand, traj);
                self.gesture(hand, &label, cycles * period, r, l);
            }
            Gesture::Line { hand, size, speed, direction, cycles } => {
                let cycles = positive(cycles, "cycles")?;
                let len = self.class_size(size, 0.14, 0.34);
                let period = self.class_period(speed, 2.2, 1.0);
                let c = DVec3::new(d, -0.26, body.shoulder_z - 0.23);
                let dir = match direction {
                    Direction::Horizontal => DVec3::Y,
                    Direction::Vertical => DVec3::Z,
                    Direction::DiagonalUp => DVec3::new(0.0, 1.0, 1.0).normalize(),
                    Direction::DiagonalDown => DVec3::new(0.0, 1.0, -1.0).normalize(),
                };
                let traj = Traj::Osc { a: c - dir * len / 2.0, b: c + dir * len / 2.0, cycles, arc: 0.0 };
                let label = format!("line_{}_{}_{}", direction.name(), size_name(size), speed_name(speed));
                let (r, l) = sides(hand, traj);
                self.gesture(hand, &label, cycles * period, r, l);
            }
            Gesture::Wave { hand, speed, cycles } => {
                let cycles = positive(cycles, "cycles")?;
                let period = match speed {
                    Speed::Slow => 0.9,
                    Speed::Fast => 0.5,
                } * self.vary(0.85, 1.1);
                let swing = 0.07 * self.vary(0.8, 1.2);
                let c = DVec3::new(d * 0.8, -0.33, body.face_z + 0.02);
                let traj = Traj::Osc { a: c - DVec3::Y * swing, b: c + DVec3::Y * swing, cycles, arc: -0.02 };
                self.gesture(hand, "bye_bye", cycles * period, traj, mirror_traj(traj));
            }
            Gesture::Stomach { hand, cycles, clockwise } => {
                let cycles = positive(cycles, "cycles")?;
                let radius = 0.05 * self.vary(0.8, 1.2);
                let period = 1.0 * self.vary(0.8, 1.3);
                // Close in front of the belly, a little to the hand's side.
                let centre = DVec3::new(0.15, -0.04, body.shoulder_z - 0.42);
                let turns = if clockwise { -cycles } else { cycles };
                let traj = Traj::Circle { centre, radius, a0: std::f64::consts::PI, turns };
                let (r, l) = sides(hand, traj);
                self.gesture(hand, "hungry", cycles * period, r, l);
            }
            Gesture::Point { hand, hold_s } => {
                let hold = positive(hold_s, "hold_s")?;
                let p = match self.style.is_some() {
                    // Outward and forward, from a little below to above the
                    // shoulder, the arm nearly straight.
                    true => {
                        let az = self.vary(-80.0, -15.0).to_radians();
                        let el = self.vary(-20.0, 30.0).to_radians();
                        let reach = (body.upper_arm + body.forearm) * self.vary(0.9, 1.0);
                        body.shoulder(true, 0.0) + DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()) * reach
                    }
                    false => DVec3::new(d + 0.2, -0.42, body.shoulder_z - 0.05),
                };
                self.gesture(hand, "point", hold, Traj::Hold(p), Traj::Hold(mirror(p)));
            }
            Gesture::Ear { hand, hold_s } => {
                let hold = positive(hold_s, "hold_s")?;
                // In front of the ear: the hand overlaps the face's side in the image.
                let ear = DVec3::new(0.07, -(body.face_half_width + 0.035), body.face_z);
                self.visit(hand, "speak_louder", ear, hold);
            }
            Gesture::Mouth { hand, hold_s } => {
                let hold = positive(hold_s, "hold_s")?;
                // The palm over the mouth, in front of the face's lower half.
                let mouth = DVec3::new(0.1, -0.01, body.face_z - 0.05);
                self.visit(hand, "be_quiet", mouth, hold);
            }
            Gesture::Cross { hold_s, front, behind_m } => {
                let hold = positive(hold_s, "hold_s")?;
                if !(behind_m.is_finite() && (0.0..=0.3).contains(&behind_m)) {
                    return Err(format!("behind_m must be in 0..0.3 m, got {behind_m}"));
                }
                let (r_x, l_x) = match front {
                    HandSel::Right => (d, d - behind_m),
                    HandSel::Left => (d - behind_m, d),
                    HandSel::Both => return Err("front must be right or left".into()),
                };
                let z = body.shoulder_z - 0.25;
                let r_start = DVec3::new(r_x, -0.22, z);
                let l_start = DVec3::new(l_x, 0.22, z - 0.03);
                let r_end = DVec3::new(r_x, 0.13, z + 0.02);
                let l_end = DVec3::new(l_x, -0.13, z - 0.05);
                self.move_to(r_start, l_start);
                self.push(1.0, "cross", None, Traj::Move { from: r_start, to: r_end }, Traj::Move { from: l_start, to: l_end });
                self.push(hold, "cross", None, Traj::Hold(r_end), Traj::Hold(l_end));
                self.push(1.0, "cross", None, Traj::Move { from: r_end, to: r_start }, Traj::Move { from: l_end, to: l_start });
            }
            Gesture::Touch { hold_s } => {
                let hold = positive(hold_s, "hold_s")?;
                let z = body.shoulder_z - 0.22;
                let r_start = DVec3::new(d, -0.25, z);
                let r_touch = DVec3::new(d, -0.045, z);
                self.move_to(r_start, mirror(r_start));
                self.push(0.8, "touch", None, Traj::Move { from: r_start, to: r_touch }, Traj::Move {
                    from: mirror(r_start),
                    to: mirror(r_touch),
                });
                self.push(hold, "touch", None, Traj::Hold(r_touch), Traj::Hold(mirror(r_touch)));
                self.push(0.8, "touch", None, Traj::Move { from: r_touch, to: r_start }, Traj::Move {
                    from: mirror(r_touch),
                    to: mirror(r_start),
                });
            }
            Gesture::Perform { .. } => return Err("a named gesture is resolved before it is built".into()),
        }
        Ok(())
    }
}

impl Timeline {
    /// Seconds from the first phase's start to the last one's end.
    pub fn duration(&self) -> f64 {
        self.phases.last().map(|p| p.start + p.duration).unwrap_or(0.0)
    }

    /// The hands and label at time `t` (held at the last pose after the end).
    pub fn at(&self, t: f64) -> Option<Pose> {
        let idx = self.phases.partition_point(|p| p.start + p.duration <= t).min(self.phases.len().checked_sub(1)?);
        let p = &self.phases[idx];
        let mut tau = if p.duration > 0.0 { ((t - p.start) / p.duration).clamp(0.0, 1.0) } else { 1.0 };
        tau += p.warp * (TAU * tau).sin() / TAU;
        Some(Pose { right: p.right.at(tau), left: p.left.at(tau), label: p.label.clone(), hand: p.hand })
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
        for ph in tl.phases.iter().filter(|p| p.label.contains("circle")) {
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
