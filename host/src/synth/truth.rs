//! The synthetic performer's truth file: one JSON line per frame with the
//! fields of the tracker's [`TrackLine`] (boxes of the head and both hands,
//! the 3-D points in {W} under `world`) plus the gesture label and the
//! camera's true pose.

use std::io::BufRead;

use serde::{Deserialize, Serialize};

use crate::track::TrackLine;

use super::SynthError;

/// The camera's true pose for a frame (for checking gravity and 3-D stages).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TruthCamera {
    pub distance_m: f64,
    pub height_m: f64,
    pub pitch_deg: f64,
    pub roll_deg: f64,
}

/// One truth line. The part boxes follow [`crate::track::PartBox`]: centre
/// (x, y) in pixels is the projection of the part's 3-D point (for the
/// head the face centre, for a hand the palm centre), w and h the full axes
/// of the part's skin ellipse, `angle` the degrees its h axis is turned
/// clockwise on screen from the image's vertical. A part is `null` when its
/// centre is outside the image; a hand is `occluded` when its skin region
/// overlaps (or touches) the face or the other hand, else `tracked`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthLine {
    #[serde(flatten)]
    pub track: TrackLine,
    /// What the performer is doing: a gesture of the vocabulary
    /// (`circle_cw_large_slow`, `point`, `bye_bye`, ...), `both_` and a name
    /// for both hands performing it, or `rest`, `move`, `fidget`, `cross`, `touch`.
    pub gesture: String,
    /// The hand that performs `gesture`: "right", "left" or "both"; absent
    /// for rest, moves and motions outside the vocabulary.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hand: Option<super::script::HandSel>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<TruthCamera>,
}

/// Reads a truth file (JSON lines); errors name the line.
pub fn read_truth(reader: impl BufRead, name: &str) -> Result<Vec<TruthLine>, SynthError> {
    let mut out = Vec::new();
    for (i, line) in reader.lines().enumerate() {
        let line = line.map_err(|e| SynthError::Io { what: format!("{name} line {}", i + 1), reason: e.to_string() })?;
        if line.trim().is_empty() {
            continue;
        }
        let t = serde_json::from_str(&line)
            .map_err(|e| SynthError::Io { what: format!("{name} line {}", i + 1), reason: e.to_string() })?;
        out.push(t);
    }
    Ok(out)
}
