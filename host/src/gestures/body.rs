//! What the recogniser knows of the person and the camera: the shoulders,
//! the arm's reach and the head's centre line from anthropometric fractions
//! of stature, and rays from the camera centre to re-place a hand that is
//! not on the gesture plane.

use glam::DVec3;
use marionette_calib::person::fraction;

/// Face-centre height over stature (midway between the eyes and the chin).
const FACE_CENTRE: f64 = 0.5 * (fraction::EYE_HEIGHT + fraction::CHIN_HEIGHT);

/// A pointing arm's shoulder-to-palm distance over its full reach: people
/// point with the elbow a little bent. Chosen on the synthetic performer's
/// tuning seeds; docs/gestures.md gives the direction error's sensitivity
/// to it.
pub const POINTING_EXTENSION: f64 = 0.85;

/// The shoulder joint's centre lies this far inside the acromion, metres.
const SHOULDER_INSET_M: f64 = 0.04;

/// The camera and the planes the world points were projected on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// The camera's centre in {W}: (D, 0, H).
    pub camera: DVec3,
    /// x of the gesture plane the hands were projected on.
    pub gesture_plane: f64,
    /// The person's stature when known (the calibration's
    /// `person.stature_m`); else estimated from the head's height.
    pub stature: Option<f64>,
}

/// The person's body, from the head's point and the stature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyModel {
    pub stature: f64,
    /// The head's centre (face centre) on the body plane.
    pub head: DVec3,
}

impl BodyModel {
    /// `head_z` the face centre's height; stature from it unless known.
    pub fn new(head: DVec3, stature: Option<f64>) -> Self {
        let s = stature.unwrap_or(head.z / FACE_CENTRE).clamp(1.2, 2.2);
        Self { stature: s, head }
    }

    pub fn shoulder_z(&self) -> f64 {
        fraction::SHOULDER_HEIGHT * self.stature
    }

    /// The shoulder joint of the right (`right`) or left arm.
    pub fn shoulder(&self, right: bool) -> DVec3 {
        let half = 0.5 * fraction::SHOULDER_WIDTH * self.stature - SHOULDER_INSET_M;
        DVec3::new(0.0, self.head.y + if right { -half } else { half }, self.shoulder_z())
    }

    /// Shoulder joint to the palm's centre with the arm straight.
    pub fn reach(&self) -> f64 {
        (fraction::UPPER_ARM + fraction::FOREARM + 0.5 * fraction::HAND) * self.stature
    }

    /// The face's height scale (chin to eyes), metres.
    pub fn face_height(&self) -> f64 {
        (fraction::EYE_HEIGHT - fraction::CHIN_HEIGHT) * self.stature
    }
}

impl Geometry {
    /// The pipeline's projection as the recogniser sees it, once the
    /// person's distance is known (the stature left to the head's height).
    pub fn from_projection(projection: &crate::pipeline::Projection) -> Option<Self> {
        let camera = projection.camera_centre()?;
        Some(Self { camera, gesture_plane: projection.calibration.gesture_plane_x(), stature: None })
    }

    /// The point on the camera's ray through `p` at depth `x` (x = const plane).
    pub fn at_depth(&self, p: DVec3, x: f64) -> Option<DVec3> {
        let dx = self.camera.x - p.x;
        if dx.abs() < 1e-9 {
            return None;
        }
        Some(self.camera + (p - self.camera) * ((self.camera.x - x) / dx))
    }

    /// A pointing hand: on the ray through `p`, `radius` from `shoulder`,
    /// on the sphere's side facing the camera; where the ray passes farther
    /// than `radius` from the shoulder, the ray's point nearest to it.
    pub fn on_sphere(&self, p: DVec3, shoulder: DVec3, radius: f64) -> Option<DVec3> {
        let dir = (p - self.camera).try_normalize()?;
        let oc = self.camera - shoulder;
        let b = oc.dot(dir);
        let closest = oc.length_squared() - b * b;
        let s = -b - (radius * radius - closest).max(0.0).sqrt();
        (s > 0.0).then(|| self.camera + dir * s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hand_is_re_placed_along_its_ray() {
        let g = Geometry { camera: DVec3::new(2.5, 0.0, 1.2), gesture_plane: 0.35, stature: None };
        let truth = DVec3::new(0.55, -0.5, 1.45);
        // Where the tracker puts it: the ray's hit on the gesture plane.
        let on_plane = g.at_depth(truth, 0.35).unwrap();
        assert!((on_plane.x - 0.35).abs() < 1e-12);
        let back = g.at_depth(on_plane, 0.55).unwrap();
        assert!((back - truth).length() < 1e-9);
        let shoulder = DVec3::new(0.0, -0.19, 1.44);
        let r = (truth - shoulder).length();
        let hand = g.on_sphere(on_plane, shoulder, r).unwrap();
        assert!((hand - truth).length() < 1e-9, "{hand}");
        // Beyond reach: the ray's nearest point, not nothing.
        assert!(g.on_sphere(on_plane, shoulder, 0.1).is_some());
    }

    #[test]
    fn the_body_scales_with_the_head() {
        let b = BodyModel::new(DVec3::new(0.0, 0.02, 1.58), None);
        assert!((b.stature - 1.75).abs() < 0.01, "{b:?}");
        assert!(b.shoulder(true).y < 0.0 && b.shoulder(false).y > 0.0);
        assert!((b.shoulder_z() - 1.43).abs() < 0.01);
        assert!((b.reach() - 0.675).abs() < 0.01);
        assert_eq!(BodyModel::new(DVec3::new(0.0, 0.0, 1.6), Some(1.9)).stature, 1.9);
    }
}
