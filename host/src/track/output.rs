//! The per-frame record `marionette track --json` prints, and the fields of
//! the synthetic performer's truth file share it.

use serde::{Deserialize, Serialize};

/// The three tracked parts of the paper's Human Tracking Module.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Part {
    Head,
    /// The person's right hand: on the image's left when facing the camera.
    RightHand,
    /// The person's left hand: on the image's right when facing the camera.
    LeftHand,
}

impl Part {
    pub const ALL: [Part; 3] = [Part::Head, Part::RightHand, Part::LeftHand];

    pub fn name(self) -> &'static str {
        match self {
            Part::Head => "head",
            Part::RightHand => "right_hand",
            Part::LeftHand => "left_hand",
        }
    }
}

/// How a part's position was obtained this frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PartState {
    /// Measured by CAMshift this frame.
    Tracked,
    /// No measurement this frame; the Kalman prediction stands in.
    Predicted,
    /// Merged with another part (a hand at the ear, hands touching); held
    /// at a physically sensible prediction.
    Occluded,
    /// Not found for too long; re-acquisition is under way.
    Lost,
}

/// A part in image space: the centre of its skin region (for the head: the
/// face) in pixels, the CAMshift box size and orientation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PartBox {
    pub x: f64,
    pub y: f64,
    pub w: f64,
    pub h: f64,
    /// Degrees.
    pub angle: f64,
    pub state: PartState,
}

/// 3-D points in the world frame {W}, metres; `None` where a part is missing.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WorldPoints {
    pub head: Option<[f64; 3]>,
    pub right_hand: Option<[f64; 3]>,
    pub left_hand: Option<[f64; 3]>,
}

/// One frame of tracking output (one JSON line).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackLine {
    pub frame: u64,
    /// Seconds on the source's clock.
    pub t: f64,
    pub head: Option<PartBox>,
    pub right_hand: Option<PartBox>,
    pub left_hand: Option<PartBox>,
    /// With `--calib`: the parts in {W}.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world: Option<WorldPoints>,
    /// With `--calib`: the marionette control space vector
    /// (theta_CF, l_RH, theta_RH, phi_RH, l_LH, theta_LH, phi_LH).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mcs: Option<[f64; 7]>,
    /// With `--godfathers`: who the tracked person is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub person: Option<Person>,
}

/// The person at the head, as face recognition last saw them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Person {
    /// The godfather's name; `None` for a stranger or before the first check.
    pub name: Option<String>,
    /// Face-space distance of the last check; `None` before it.
    pub distance: Option<f64>,
}

impl TrackLine {
    pub fn part(&self, p: Part) -> Option<&PartBox> {
        match p {
            Part::Head => self.head.as_ref(),
            Part::RightHand => self.right_hand.as_ref(),
            Part::LeftHand => self.left_hand.as_ref(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_shape_is_the_documented_one() {
        let line = TrackLine {
            frame: 0,
            t: 0.0,
            head: Some(PartBox { x: 320.5, y: 110.0, w: 48.0, h: 60.0, angle: 0.0, state: PartState::Tracked }),
            right_hand: None,
            left_hand: None,
            world: None,
            mcs: None,
            person: None,
        };
        let v: serde_json::Value = serde_json::to_value(&line).expect("serialises");
        assert_eq!(v["head"]["state"], "tracked");
        assert_eq!(v["head"]["x"], 320.5);
        assert!(v["right_hand"].is_null());
        assert!(v.get("world").is_none());
    }
}
