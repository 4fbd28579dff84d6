//! The Gesture Perception pipeline of the paper (Fig. 5), source -> engine
//! -> host -> output: the Human Tracking Module gives image-space boxes, the
//! Projection Module puts them in the world frame {W} (head on the vertical
//! body plane, hands on the gesture plane, the vertical from the IMU's
//! gravity), and the Motor/Model level maps them to the marionette control
//! space.

use glam::DVec2;
use marionette_calib::{CameraPose, Calibration, FaceObservation};

use crate::imu::ImuSource;
use crate::imu::gravity::GravityFilter;
use crate::track::tracker::{Perception, Tracker};
use crate::track::{PartBox, TrackLine, WorldPoints};
use crate::{Frame, HostError, mcs};

/// Where the camera's tilt comes from.
#[derive(Debug)]
pub enum Tilt {
    /// The calibration file's pitch/roll, or level.
    Fixed,
    /// The gravity filter's estimate at each frame's time (a whole IMU log,
    /// filtered before the run: [`GravityFilter::from_log`]).
    Gravity(Box<GravityFilter>),
    /// A streaming IMU (a serial port): before each frame the samples that
    /// arrived are fed to the filter and its latest estimate is used (a live
    /// camera's frames and the port are both on the host's clock, now).
    Live(Box<LiveImu>),
}

/// A streaming IMU and its gravity filter.
#[derive(Debug)]
pub struct LiveImu {
    pub source: ImuSource,
    pub filter: GravityFilter,
    /// Why the stream ended, once it has: tracking goes on with the last
    /// estimate (the tilt of a robot's camera rarely changes while the
    /// robot stands still), and the reason is logged once.
    pub ended: Option<String>,
}

impl LiveImu {
    pub fn new(source: ImuSource, filter: GravityFilter) -> Self {
        Self { source, filter, ended: None }
    }

    /// Feeds every sample that arrived since the last call to the filter.
    pub fn poll(&mut self) {
        if self.ended.is_some() {
            return;
        }
        match self.source.drain() {
            Ok(samples) => {
                for s in &samples {
                    self.filter.update(s);
                }
            }
            Err(e) => {
                tracing::error!("IMU stream ended: {e}; keeping the last gravity estimate");
                self.ended = Some(e.to_string());
            }
        }
    }
}

/// The Projection Module: image points to {W}.
#[derive(Debug)]
pub struct Projection {
    pub calibration: Calibration,
    pub tilt: Tilt,
    /// The person's distance D, fixed once known (file, or the first face).
    distance: Option<f64>,
    /// The face azimuth theta_CF, averaged over the face detections so far
    /// (exponentially, a quarter each); `None` before the first.
    theta_cf: Option<f64>,
}

impl Projection {
    pub fn new(calibration: Calibration, tilt: Tilt) -> Self {
        Self { distance: calibration.person_distance_m, calibration, tilt, theta_cf: None }
    }

    /// The camera's centre in {W}, (D, 0, H), once the distance is known.
    pub fn camera_centre(&self) -> Option<glam::DVec3> {
        self.distance.map(|d| glam::DVec3::new(d, 0.0, self.calibration.camera_height_m))
    }

    /// Takes a face detection at the head (the detector's rect `[x, y, w, h]`
    /// and the head's box) into the face azimuth theta_CF of the MCS.
    pub fn observe_face(&mut self, rect: [f64; 4], head: &PartBox) {
        if let Some(t) = mcs::face_azimuth_from_boxes(rect, head) {
            self.theta_cf = Some(self.theta_cf.map_or(t, |a| 0.75 * a + 0.25 * t));
        }
    }

    /// The camera's pitch and roll (radians) at time `t`: the IMU's
    /// estimate, else the calibration file's, else level.
    pub fn tilt(&mut self, t: f64) -> (f64, f64) {
        let estimate = match &mut self.tilt {
            Tilt::Fixed => None,
            Tilt::Gravity(g) => g.at(t),
            Tilt::Live(live) => {
                live.poll();
                live.filter.latest()
            }
        };
        estimate.map_or_else(|| self.calibration.default_tilt(), |e| (e.pitch, e.roll))
    }

    /// The camera pose at time `t`, or `None` while the distance is unknown.
    pub fn pose(&mut self, t: f64, head: Option<&PartBox>) -> Result<Option<CameraPose>, HostError> {
        let tilt = self.tilt(t);
        self.pose_at(tilt, head)
    }

    /// [`Projection::pose`] with the tilt already known.
    fn pose_at(&mut self, (pitch, roll): (f64, f64), head: Option<&PartBox>) -> Result<Option<CameraPose>, HostError> {
        if self.distance.is_none() {
            // The person stands still (the paper's premise): estimate D from
            // the first tracked face and keep it.
            if let Some(h) = head {
                let face = FaceObservation { centre_px: DVec2::new(h.x, h.y), width_px: h.w.min(h.h) };
                self.distance = Some(self.calibration.distance(pitch, roll, Some(face))?.0);
            }
        }
        let Some(d) = self.distance else { return Ok(None) };
        Ok(Some(self.calibration.pose(d, pitch, roll)?))
    }

    /// Fills `line.world` and `line.mcs`.
    pub fn apply(&mut self, line: &mut TrackLine) -> Result<(), HostError> {
        let tilt = self.tilt(line.t);
        self.apply_at(line, tilt)
    }

    /// [`Projection::apply`] with the tilt at the line's time already known
    /// ([`Projection::tilt`]).
    pub fn apply_at(&mut self, line: &mut TrackLine, tilt: (f64, f64)) -> Result<(), HostError> {
        let Some(pose) = self.pose_at(tilt, line.head.as_ref())? else {
            line.world = Some(WorldPoints::default());
            return Ok(());
        };
        let world = crate::world::world_points(line, &pose, &self.calibration)?;
        line.mcs = mcs::mcs_vector(&world, self.theta_cf);
        line.world = Some(world);
        Ok(())
    }
}

/// Tracker + engine + optional projection.
#[derive(Debug)]
pub struct Pipeline<P: Perception> {
    pub tracker: Tracker,
    pub perception: P,
    pub projection: Option<Projection>,
}

impl<P: Perception> Pipeline<P> {
    /// One frame in, one line out.
    pub fn process(&mut self, frame: &Frame) -> Result<TrackLine, HostError> {
        self.process_ahead(frame, None)
    }

    /// [`Pipeline::process`] knowing the next frame: the GPU starts on it
    /// while this one is tracked (a file or stream read ahead; a live camera
    /// should not wait for its next frame).
    pub fn process_ahead(&mut self, frame: &Frame, next: Option<&Frame>) -> Result<TrackLine, HostError> {
        // One tilt a frame, for the face search and the projection. A
        // camera rolled by r shows the upright world turned by -r: the face
        // search turns it back.
        let tilt = self.projection.as_mut().map(|p| p.tilt(frame.timestamp));
        if let Some((_, roll)) = tilt {
            self.perception.set_upright(Some(-roll.to_degrees()));
        }
        let mut line = self.tracker.step_ahead(&mut self.perception, frame, next)?;
        if let (Some(p), Some(f), Some(head)) = (self.projection.as_mut(), self.tracker.face_now(), line.head.as_ref()) {
            p.observe_face([f.x, f.y, f.width, f.height].map(f64::from), head);
        }
        if let (Some(p), Some(tilt)) = (self.projection.as_mut(), tilt) {
            p.apply_at(&mut line, tilt)?;
        }
        Ok(line)
    }
}

#[cfg(test)]
mod tests {
    use marionette_calib::Intrinsics;

    use super::*;
    use crate::track::PartState;

    #[test]
    fn the_face_azimuth_averages_the_detections_into_the_mcs() {
        let calib = Calibration::new(Intrinsics::ideal(640, 480, 525.0), 1.2).unwrap();
        let mut p = Projection::new(calib, Tilt::Fixed);
        let head = PartBox { x: 320.0, y: 150.0, w: 40.0, h: 50.0, angle: 0.0, state: PartState::Tracked };
        // Face features centred on the head's skin: facing the camera.
        p.observe_face([300.0, 130.0, 40.0, 40.0], &head);
        assert_eq!(p.theta_cf, Some(0.0));
        // Turned to the person's left: the features move to the image's right.
        let turned = mcs::face_azimuth_from_boxes([306.0, 130.0, 40.0, 40.0], &head).unwrap();
        assert!(turned > 0.0);
        p.observe_face([306.0, 130.0, 40.0, 40.0], &head);
        assert!((p.theta_cf.unwrap() - 0.25 * turned).abs() < 1e-12);
        assert_eq!(p.camera_centre(), None, "no distance yet");
        let mut line = TrackLine {
            frame: 0,
            t: 0.0,
            head: Some(head),
            right_hand: Some(PartBox { x: 260.0, y: 300.0, ..head }),
            left_hand: Some(PartBox { x: 380.0, y: 300.0, ..head }),
            world: None,
            mcs: None,
            person: None,
        };
        p.apply(&mut line).unwrap();
        assert_eq!(line.mcs.unwrap()[0], p.theta_cf.unwrap());
        let c = p.camera_centre().unwrap();
        assert!(c.x > 1.0 && c.y == 0.0 && c.z == 1.2, "{c}");
    }
}
