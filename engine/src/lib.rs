//! # marionette-engine
//!
//! The GPU half of marionette: one [`Gpu`] context and one module per kernel
//! family. Every kernel has a CPU twin (`cpu` functions in the same module)
//! that mirrors the shader line by line; parity tests compare the two.
//!
//! Data stays on the GPU between stages. Only small results (candidate
//! lists, moments) are read back, unless a caller asks for a full frame.

pub mod affinity;
pub mod backproject;
pub mod camshift;
pub mod cascade;
pub mod cells;
pub mod context;
pub mod error;
pub mod frame;
pub mod integral;
pub mod plane;
pub mod pyramid;
pub mod shaders;
pub mod skin;
pub mod testing;

pub use context::{AdapterReport, DEFAULT_SPIN, Gpu, GpuOptions, WaitPolicy, probe_adapter, required_limits};
/// The wgpu this engine is built on, for callers that record their own passes.
pub use wgpu;
pub use error::GpuError;
pub use frame::GpuFrame;
