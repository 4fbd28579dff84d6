//! The bridge from calib's f64 geometry to the engine's plane kernel: the
//! camera as plain f32 numbers and the plane table (body plane, gesture
//! plane), and the image points of a frame's parts back-projected into {W}.

use marionette_calib::{Calibration, CameraPose, Intrinsics};
use marionette_engine::plane::{GpuPlane, PlaneCamera, PlaneHit, cpu};

use crate::HostError;
use crate::track::{Part, TrackLine, WorldPoints};

/// Index of the vertical body plane x = 0 (the head) in [`plane_table`].
pub const BODY_PLANE: u32 = 0;
/// Index of the gesture plane x = d (the hands) in [`plane_table`].
pub const GESTURE_PLANE: u32 = 1;

/// The engine's camera for a pose and intrinsics.
pub fn plane_camera(pose: &CameraPose, k: &Intrinsics) -> PlaneCamera {
    let m = pose.world_from_camera;
    let col = |v: glam::DVec3| [v.x as f32, v.y as f32, v.z as f32];
    PlaneCamera {
        fx: k.fx as f32,
        fy: k.fy as f32,
        cx: k.cx as f32,
        cy: k.cy as f32,
        distortion: k.distortion.0.map(|v| v as f32),
        world_from_camera: [col(m.x_axis), col(m.y_axis), col(m.z_axis)],
        centre: col(pose.centre),
    }
}

/// `[body plane x = 0, gesture plane x = d]`, indexed by [`BODY_PLANE`] and
/// [`GESTURE_PLANE`].
pub fn plane_table(calib: &Calibration) -> [GpuPlane; 2] {
    [GpuPlane::x(0.0), GpuPlane::x(calib.gesture_plane_x() as f32)]
}

/// The plane a part lies on: the head on the body plane, hands on the gesture plane.
pub fn plane_of(part: Part) -> u32 {
    match part {
        Part::Head => BODY_PLANE,
        Part::RightHand | Part::LeftHand => GESTURE_PLANE,
    }
}

/// One frame's parts in {W} (CPU twin; for whole trajectories use
/// `engine::plane::PlaneProjector::project` with [`plane_camera`] and
/// [`plane_table`]). A part missing, or whose ray misses its plane, is `None`.
pub fn world_points(line: &TrackLine, pose: &CameraPose, calib: &Calibration) -> Result<WorldPoints, HostError> {
    let cam = plane_camera(pose, &calib.intrinsics);
    let planes = plane_table(calib);
    let mut pixels = Vec::new();
    let mut idx = Vec::new();
    let mut which = Vec::new();
    for part in Part::ALL {
        if let Some(b) = line.part(part) {
            pixels.push([b.x as f32, b.y as f32]);
            idx.push(plane_of(part));
            which.push(part);
        }
    }
    let hits = cpu::backproject(&cam, &planes, &pixels, &idx)?;
    let mut out = WorldPoints::default();
    for (part, h) in which.into_iter().zip(hits) {
        let p = h.point().map(|p| p.map(f64::from));
        match part {
            Part::Head => out.head = p,
            Part::RightHand => out.right_hand = p,
            Part::LeftHand => out.left_hand = p,
        }
    }
    Ok(out)
}

/// Converts hits to points: `None` for flagged ones.
pub fn hit_points(hits: &[PlaneHit]) -> Vec<Option<[f64; 3]>> {
    hits.iter().map(|h| h.point().map(|p| p.map(f64::from))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::{PartBox, PartState};
    use glam::DVec3;

    #[test]
    fn parts_land_on_their_planes() {
        let k = Intrinsics::ideal(640, 480, 525.0);
        let mut calib = Calibration::new(k, 1.2).unwrap();
        calib.gesture_plane_m = Some(0.35);
        let pose = calib.pose(2.5, 0.2, -0.1).unwrap();
        let head = DVec3::new(0.0, 0.02, 1.6);
        let rh = DVec3::new(0.35, -0.3, 1.2);
        let b = |p: DVec3| {
            let px = pose.project(&k, p).unwrap();
            Some(PartBox { x: px.x, y: px.y, w: 30.0, h: 30.0, angle: 0.0, state: PartState::Tracked })
        };
        let line = TrackLine { frame: 0, t: 0.0, head: b(head), right_hand: b(rh), left_hand: None, world: None, mcs: None, person: None };
        let w = world_points(&line, &pose, &calib).unwrap();
        let close = |a: Option<[f64; 3]>, p: DVec3| (DVec3::from_array(a.unwrap()) - p).length() < 1e-5;
        assert!(close(w.head, head) && close(w.right_hand, rh), "{w:?}");
        assert_eq!(w.left_hand, None);
    }
}
