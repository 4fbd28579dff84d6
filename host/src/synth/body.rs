//! The performer's body in the world frame {W} (metres): where the face,
//! shoulders and rest poses are, and the arm (shoulder, elbow, wrist) for a
//! given hand position by two-link inverse kinematics.

use glam::DVec3;

/// Body dimensions of an adult of about 1.75 m (face and shoulder heights
/// from the usual anthropometric proportions of stature).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Height of the face centre (between the eyes and the mouth).
    pub face_z: f64,
    /// Half the face width (the skin ellipse's semi-minor axis).
    pub face_half_width: f64,
    /// Half the face height (chin to hairline).
    pub face_half_height: f64,
    /// Height of the shoulder joints.
    pub shoulder_z: f64,
    /// |y| of the shoulder joints.
    pub shoulder_y: f64,
    pub upper_arm: f64,
    /// Elbow to the hand's centre.
    pub forearm: f64,
    /// Wrist to the hand's centre.
    pub hand_half_length: f64,
    pub hand_half_width: f64,
    /// x of the gesture plane (the hands' plane for planar gestures).
    pub gesture_plane: f64,
    /// The resting hand's offset from the usual rest pose (x toward the
    /// camera, y outward, z up), metres; mirrored for the left hand.
    pub rest_offset: DVec3,
}

impl Default for Body {
    fn default() -> Self {
        Self {
            face_z: 1.62,
            face_half_width: 0.08,
            face_half_height: 0.11,
            shoulder_z: 1.44,
            shoulder_y: 0.19,
            upper_arm: 0.30,
            forearm: 0.34,
            hand_half_length: 0.085,
            hand_half_width: 0.046,
            gesture_plane: 0.35,
            rest_offset: DVec3::ZERO,
        }
    }
}

/// The arm for one hand position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arm {
    pub shoulder: DVec3,
    pub elbow: DVec3,
    pub wrist: DVec3,
    pub hand: DVec3,
}

impl Body {
    /// Where a hand hangs at rest (beside the hips, slightly in front).
    pub fn rest(&self, right: bool) -> DVec3 {
        let side = if right { -1.0 } else { 1.0 };
        let o = self.rest_offset;
        DVec3::new(0.08 + o.x, side * (0.27 + o.y), self.shoulder_z - 0.56 + o.z)
    }

    /// The face centre on the vertical body plane x = 0.
    pub fn head(&self, sway: f64) -> DVec3 {
        DVec3::new(0.0, sway, self.face_z)
    }

    pub fn shoulder(&self, right: bool, sway: f64) -> DVec3 {
        let side = if right { -1.0 } else { 1.0 };
        DVec3::new(0.0, sway + side * self.shoulder_y, self.shoulder_z)
    }

    /// Two-link IK: the elbow bends down and outward. A target beyond reach
    /// stretches the arm (the hand position is the truth; the arm follows).
    pub fn arm(&self, right: bool, hand: DVec3, sway: f64) -> Arm {
        let side = if right { -1.0 } else { 1.0 };
        let s = self.shoulder(right, sway);
        let v = hand - s;
        let dist = v.length().max(1e-6);
        let n = v / dist;
        let reach = self.upper_arm + self.forearm;
        let k = (dist / (reach * 0.999)).max(1.0);
        let (l1, l2) = (self.upper_arm * k, self.forearm * k);
        let dist = dist.max((l1 - l2).abs() + 1e-6);
        let a = (l1 * l1 - l2 * l2 + dist * dist) / (2.0 * dist);
        let h = (l1 * l1 - a * a).max(0.0).sqrt();
        let pole = DVec3::new(-0.15, side * 0.6, -1.0);
        let perp = (pole - n * pole.dot(n)).try_normalize().unwrap_or(DVec3::new(0.0, side, 0.0));
        let elbow = s + n * a + perp * h;
        let fdir = (hand - elbow).try_normalize().unwrap_or(DVec3::NEG_Z);
        let wrist = hand - fdir * self.hand_half_length;
        Arm { shoulder: s, elbow, wrist, hand }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ik_keeps_segment_lengths_within_reach() {
        let b = Body::default();
        for hand in [b.rest(true), DVec3::new(0.35, -0.3, 1.2), DVec3::new(0.07, -0.115, 1.62)] {
            let arm = b.arm(true, hand, 0.0);
            assert!(((arm.elbow - arm.shoulder).length() - b.upper_arm).abs() < 1e-9);
            assert!(((arm.hand - arm.elbow).length() - b.forearm).abs() < 1e-9);
            assert!(arm.elbow.z < arm.shoulder.z + 0.05, "elbow should hang: {arm:?}");
        }
    }
}
