//! # marionette
//!
//! The facade: one crate to depend on. Its top level holds what an embedder
//! needs to turn frames into track lines: open a source, build a
//! [`Pipeline`] on a [`Gpu`], and process one frame at a time. Each
//! [`TrackLine`] holds the head and hand boxes and, with a [`Calibration`],
//! their points in the world frame and the marionette control space.
//!
//! ```no_run
//! fn main() -> Result<(), marionette::HostError> {
//!     let mut source = marionette::open_source("synth", &marionette::SourceOptions::default())?;
//!     let gpu = marionette::Gpu::new()?;
//!     let mut pipeline = marionette::Pipeline::builder()
//!         .calibration_file("rig.toml")
//!         .build(&gpu, source.width(), source.height())?;
//!     for frame in marionette::frames(&mut *source) {
//!         let line = pipeline.process(&frame?)?;
//!         println!("frame {}: head {:?}, mcs {:?}", line.frame, line.head, line.mcs);
//!     }
//!     Ok(())
//! }
//! ```
//!
//! `examples/track_lines.rs` is the same as a program that prints JSON
//! lines. Below the top level, the three crates are whole: [`engine`] (GPU
//! kernels and their CPU twins), [`host`] (sources, tracking, IMU fusion,
//! marionette mapping) and [`calib`] (calibration geometry).

pub use marionette_calib as calib;
pub use marionette_engine as engine;
pub use marionette_host as host;

pub use marionette_calib::Calibration;
pub use marionette_engine::{Gpu, GpuError};
pub use marionette_host::embed::{Pipeline, PipelineBuilder};
pub use marionette_host::source::{FrameSource, SourceOptions, frames, open_source};
pub use marionette_host::track::TrackLine;
pub use marionette_host::track::tracker::TrackerConfig;
pub use marionette_host::{Frame, HostError};
