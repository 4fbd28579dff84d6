//! # marionette-host
//!
//! The CPU side of marionette: frame and IMU sources (the Visual-Inertial
//! Sensor of the paper), the pipeline that drives the GPU engine, the Human
//! Tracking Module's tracks and Kalman filters, gravity fusion, and the
//! mapping to the marionette control space.

pub mod embed;
pub mod error;
pub mod faces;
pub mod frame;
pub mod gestures;
pub mod imu;
pub mod mcs;
pub mod pipeline;
pub mod source;
pub mod synth;
pub mod track;
pub mod world;

pub use error::HostError;
pub use frame::Frame;
