//! The embedder's entry point: a [`Pipeline`] put together by a
//! [`PipelineBuilder`] from the same parts `marionette track` uses (the
//! tracker, the engine's perception, the face finder and, with a
//! calibration, the projection into the world frame and the marionette
//! control space).
//!
//! ```no_run
//! use marionette_host::embed::Pipeline;
//! use marionette_host::source::{SourceOptions, frames, open_source};
//!
//! # fn main() -> Result<(), marionette_host::HostError> {
//! let gpu = marionette_engine::Gpu::new()?;
//! let mut source = open_source("synth", &SourceOptions::default())?;
//! let mut pipeline = Pipeline::builder()
//!     .calibration_file("rig.toml")
//!     .build(&gpu, source.width(), source.height())?;
//! for frame in frames(&mut *source) {
//!     let line = pipeline.process(&frame?)?;
//!     println!("{} {:?} {:?}", line.frame, line.head, line.mcs);
//! }
//! # Ok(())
//! # }
//! ```
//!
//! [`Pipeline`] is one type for both engines: its two variants hold the
//! generic [`pipeline::Pipeline`] on the GPU or on the CPU twins, so that
//! each frame runs monomorphic code behind a single `match`.

use std::path::PathBuf;
use std::time::Instant;

use marionette_calib::Calibration;
use marionette_engine::Gpu;

use crate::imu::ImuSpec;
use crate::imu::gravity::{GravityConfig, GravityFilter};
use crate::imu::serial::{ImuSource, parse_spec};
use crate::pipeline::{self, LiveImu, Projection, Tilt};
use crate::track::TrackLine;
use crate::track::faces;
use crate::track::perception::{CpuPerception, FaceFinder, GpuPerception, SkinBlobFaces};
use crate::track::tracker::{Tracker, TrackerConfig};
use crate::{Frame, HostError};

/// Source -> engine -> tracker -> (projection): one frame in, one
/// [`TrackLine`] out. Made by [`Pipeline::builder`].
///
/// The variants are the generic [`pipeline::Pipeline`] on each engine, for
/// callers that need its parts (the perception's GPU, a profile).
#[derive(Debug)]
#[expect(
    clippy::large_enum_variant,
    reason = "one pipeline per stream, made once and never in a collection; a box would be one more pointer to follow every frame"
)]
pub enum Pipeline {
    /// The engine's GPU kernels ([`PipelineBuilder::build`]).
    Gpu(pipeline::Pipeline<GpuPerception>),
    /// The engine's CPU twins ([`PipelineBuilder::build_cpu`]).
    Cpu(pipeline::Pipeline<CpuPerception>),
}

impl Pipeline {
    /// A builder with the defaults of `marionette track`: no calibration
    /// (image-space boxes only), the default Haar cascade (else the
    /// skin-blob face finder, with a warning), [`TrackerConfig::default`].
    pub fn builder() -> PipelineBuilder {
        PipelineBuilder::default()
    }

    /// One frame in, one line out.
    pub fn process(&mut self, frame: &Frame) -> Result<TrackLine, HostError> {
        self.process_ahead(frame, None)
    }

    /// [`Pipeline::process`] knowing the next frame: the GPU starts on it
    /// while this one is tracked (a file or stream read one frame ahead; a
    /// live camera should not wait for its next frame). The line is the
    /// same as without it.
    pub fn process_ahead(&mut self, frame: &Frame, next: Option<&Frame>) -> Result<TrackLine, HostError> {
        match self {
            Self::Gpu(p) => p.process_ahead(frame, next),
            Self::Cpu(p) => p.process_ahead(frame, next),
        }
    }

    /// The tracker (its configuration and state).
    pub fn tracker(&self) -> &Tracker {
        match self {
            Self::Gpu(p) => &p.tracker,
            Self::Cpu(p) => &p.tracker,
        }
    }

    /// The projection into the world frame, when built with a calibration.
    pub fn projection(&self) -> Option<&Projection> {
        match self {
            Self::Gpu(p) => p.projection.as_ref(),
            Self::Cpu(p) => p.projection.as_ref(),
        }
    }

    /// Whether the perception runs on the GPU (else on the CPU twins).
    pub fn is_gpu(&self) -> bool {
        matches!(self, Self::Gpu(_))
    }
}

impl From<pipeline::Pipeline<GpuPerception>> for Pipeline {
    fn from(p: pipeline::Pipeline<GpuPerception>) -> Self {
        Self::Gpu(p)
    }
}

impl From<pipeline::Pipeline<CpuPerception>> for Pipeline {
    fn from(p: pipeline::Pipeline<CpuPerception>) -> Self {
        Self::Cpu(p)
    }
}

/// Where the calibration comes from.
#[derive(Debug, Clone)]
enum CalibrationFrom {
    Value(Box<Calibration>),
    File(PathBuf),
}

/// Options of a [`Pipeline`]; [`PipelineBuilder::build`] (GPU) or
/// [`PipelineBuilder::build_cpu`] makes it. Files (calibration, IMU log,
/// cascade) are read by the build, which reports what is wrong with them.
///
/// ```no_run
/// # fn main() -> Result<(), marionette_host::HostError> {
/// let gpu = marionette_engine::Gpu::new()?;
/// let pipeline = marionette_host::embed::Pipeline::builder()
///     .calibration_file("rig.toml")
///     .imu("imu.csv")
///     .build(&gpu, 640, 480)?;
/// # Ok(())
/// # }
/// ```
#[derive(Debug, Clone, Default)]
#[must_use = "a builder makes nothing until .build() or .build_cpu()"]
pub struct PipelineBuilder {
    calibration: Option<CalibrationFrom>,
    imu: Option<String>,
    cascade: Option<PathBuf>,
    skin_faces: bool,
    config: TrackerConfig,
}

impl PipelineBuilder {
    /// The rig's calibration: each line gets `world` (the parts in {W}) and
    /// `mcs` (the marionette control space vector).
    pub fn calibration(mut self, calibration: Calibration) -> Self {
        self.calibration = Some(CalibrationFrom::Value(Box::new(calibration)));
        self
    }

    /// [`PipelineBuilder::calibration`] from a calibration TOML
    /// (`marionette track --calib`), read by the build.
    pub fn calibration_file(mut self, path: impl Into<PathBuf>) -> Self {
        self.calibration = Some(CalibrationFrom::File(path.into()));
        self
    }

    /// The camera's tilt from an IMU, as `marionette track --imu` names it:
    /// a log file (CSV `t,ax,ay,az,gx,gy,gz`, on the video's clock) or
    /// `serial:PATH[:BAUD[:PROTO]]` (a live stream, on the host's clock).
    /// Needs a calibration (its `camera_from_imu`). Without one, the tilt
    /// is the calibration's fixed pitch and roll.
    pub fn imu(mut self, spec: impl Into<String>) -> Self {
        self.imu = Some(spec.into());
        self
    }

    /// The face cascade XML: a path, or a file name in
    /// `/usr/share/opencv4/haarcascades`. It must load. Without it:
    /// `$MARIONETTE_CASCADE`, else `haarcascade_frontalface_default.xml`,
    /// else the skin-blob finder with a warning.
    pub fn cascade(mut self, path: impl Into<PathBuf>) -> Self {
        self.cascade = Some(path.into());
        self
    }

    /// Find the face as the highest face-shaped skin blob instead of with
    /// the Haar cascade (`marionette track --skin-faces`); it overrides
    /// [`PipelineBuilder::cascade`].
    pub fn skin_faces(mut self, on: bool) -> Self {
        self.skin_faces = on;
        self
    }

    /// The tracker's tuning (default: [`TrackerConfig::default`]).
    pub fn tracker_config(mut self, config: TrackerConfig) -> Self {
        self.config = config;
        self
    }

    /// The pipeline on `gpu` for frames of `width` x `height`.
    pub fn build(self, gpu: &Gpu, width: u32, height: u32) -> Result<Pipeline, HostError> {
        check_size(width, height)?;
        let projection = self.projection()?;
        let perception = GpuPerception::new(gpu, width, height, self.face_finder()?)?;
        let tracker = Tracker::new(width, height, self.config);
        Ok(Pipeline::Gpu(pipeline::Pipeline { tracker, perception, projection }))
    }

    /// The pipeline on the engine's CPU twins (`marionette track --cpu`),
    /// for frames of `width` x `height`.
    pub fn build_cpu(self, width: u32, height: u32) -> Result<Pipeline, HostError> {
        check_size(width, height)?;
        let projection = self.projection()?;
        let perception = CpuPerception::new(self.face_finder()?);
        let tracker = Tracker::new(width, height, self.config);
        Ok(Pipeline::Cpu(pipeline::Pipeline { tracker, perception, projection }))
    }

    fn face_finder(&self) -> Result<Box<dyn FaceFinder>, HostError> {
        if self.skin_faces {
            return Ok(Box::new(SkinBlobFaces));
        }
        faces::face_finder(self.cascade.as_deref())
    }

    /// The projection, with the tilt from the IMU if one is named.
    fn projection(&self) -> Result<Option<Projection>, HostError> {
        let calibration = match &self.calibration {
            None => {
                return match &self.imu {
                    None => Ok(None),
                    Some(imu) => Err(HostError::Invalid(format!(
                        "IMU {imu:?} needs a calibration (its camera_from_imu): set .calibration(..) or .calibration_file(..)"
                    ))),
                };
            }
            Some(CalibrationFrom::Value(c)) => **c,
            Some(CalibrationFrom::File(path)) => Calibration::load(path)?,
        };
        let tilt = match &self.imu {
            None => Tilt::Fixed,
            Some(imu) => {
                let spec = parse_spec(imu)?;
                let mut source = ImuSource::open(&spec, Instant::now())?;
                match spec {
                    // A log arrives whole, on the video's clock: filter it
                    // once and look up each frame's time.
                    ImuSpec::Log(_) => {
                        let samples = source.drain()?;
                        let filter = GravityFilter::from_log(&samples, GravityConfig::default(), calibration.camera_from_imu)?;
                        Tilt::Gravity(Box::new(filter))
                    }
                    // A port streams: each frame takes what has arrived.
                    ImuSpec::Serial(_) => {
                        let filter = GravityFilter::new(GravityConfig::default(), calibration.camera_from_imu)?;
                        Tilt::Live(Box::new(LiveImu::new(source, filter)))
                    }
                }
            }
        };
        Ok(Some(Projection::new(calibration, tilt)))
    }
}

fn check_size(width: u32, height: u32) -> Result<(), HostError> {
    if width == 0 || height == 0 {
        return Err(HostError::Invalid(format!("frame size {width}x{height}: both sides must be at least 1")));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::{SourceOptions, frames, open_source};

    /// The synthetic performer's first `n` frames.
    fn synth(n: usize) -> (u32, u32, Vec<Frame>) {
        let mut source = open_source("synth", &SourceOptions::default()).unwrap();
        let (w, h) = (source.width(), source.height());
        (w, h, frames(&mut *source).take(n).collect::<Result<_, _>>().unwrap())
    }

    fn run(pipeline: &mut Pipeline, frames: &[Frame]) -> Vec<TrackLine> {
        frames.iter().map(|f| pipeline.process(f).unwrap()).collect()
    }

    #[test]
    fn built_pipeline_tracks_like_one_assembled_by_hand() {
        let (w, h, frames) = synth(40);
        let mut built = Pipeline::builder().skin_faces(true).build_cpu(w, h).unwrap();
        assert!(!built.is_gpu() && built.projection().is_none());
        let mut by_hand = Pipeline::from(pipeline::Pipeline {
            tracker: Tracker::new(w, h, TrackerConfig::default()),
            perception: CpuPerception::new(Box::new(SkinBlobFaces)),
            projection: None,
        });
        let lines = run(&mut built, &frames);
        assert_eq!(lines, run(&mut by_hand, &frames));
        assert!(lines.iter().any(|l| l.head.is_some()), "the performer's head is found");
        assert!(lines.iter().all(|l| l.world.is_none() && l.mcs.is_none()));
    }

    #[test]
    fn gpu_pipeline_tracks_like_the_cpu_twins() {
        let Some(gpu) = marionette_engine::testing::test_gpu() else { return };
        let (w, h, frames) = synth(30);
        let mut gpu_p = Pipeline::builder().skin_faces(true).build(gpu, w, h).unwrap();
        assert!(gpu_p.is_gpu());
        let mut cpu_p = Pipeline::builder().skin_faces(true).build_cpu(w, h).unwrap();
        let lines: Vec<_> = frames.iter().enumerate().map(|(i, f)| gpu_p.process_ahead(f, frames.get(i + 1)).unwrap()).collect();
        assert_eq!(lines, run(&mut cpu_p, &frames));
    }

    #[test]
    fn calibration_adds_world_points() {
        let (w, h, frames) = synth(10);
        let calibration = Calibration::from_file(&marionette_calib::CalibFile::from_toml_str(CALIB, "test").unwrap(), "test").unwrap();
        let mut p = Pipeline::builder().calibration(calibration).skin_faces(true).build_cpu(w, h).unwrap();
        assert!(matches!(p.projection(), Some(Projection { tilt: Tilt::Fixed, .. })));
        assert!(run(&mut p, &frames).iter().all(|l| l.world.is_some()));
    }

    #[test]
    fn calibration_file_and_imu_log_give_the_tilt() {
        let dir = std::env::temp_dir().join(format!("marionette-embed-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (calib, imu) = (dir.join("rig.toml"), dir.join("imu.csv"));
        std::fs::write(&calib, CALIB).unwrap();
        let performer = crate::synth::Performer::new(crate::synth::SynthConfig::default()).unwrap();
        crate::imu::write_log(&imu, &performer.imu_samples(Some(1.0))).unwrap();
        let (w, h, frames) = synth(10);
        let mut p = Pipeline::builder().calibration_file(&calib).imu(imu.to_string_lossy()).skin_faces(true).build_cpu(w, h).unwrap();
        assert!(matches!(p.projection(), Some(Projection { tilt: Tilt::Gravity(_), .. })));
        let lines = run(&mut p, &frames);
        assert!(lines.iter().all(|l| l.world.is_some()));
        assert!(lines.iter().any(|l| l.mcs.is_some()), "the tracked parts map to the control space");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_options_are_errors() {
        let imu_alone = Pipeline::builder().imu("imu.csv").skin_faces(true).build_cpu(64, 48).unwrap_err();
        assert!(imu_alone.to_string().contains("needs a calibration"), "{imu_alone}");
        let missing = Pipeline::builder().calibration_file("/nonexistent/rig.toml").build_cpu(64, 48).unwrap_err();
        assert!(missing.to_string().contains("/nonexistent/rig.toml"), "{missing}");
        let cascade = Pipeline::builder().cascade("/nonexistent/cascade.xml").build_cpu(64, 48).unwrap_err();
        assert!(cascade.to_string().contains("cascade.xml"), "{cascade}");
        assert!(Pipeline::builder().skin_faces(true).build_cpu(0, 48).is_err());
    }

    /// A calibration of the synthetic performer's camera, the person at 2.5 m.
    const CALIB: &str = "[camera]\nwidth = 640\nheight = 480\nfx = 525.0\nfy = 525.0\ncx = 319.5\ncy = 239.5\nheight_m = 1.2\n[person]\ndistance_m = 2.5\n";
}
