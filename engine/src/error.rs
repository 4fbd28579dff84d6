//! Errors of the GPU engine.

/// Everything that can go wrong between the engine and the GPU.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No adapter at all: no Vulkan/GL driver (install `mesa-vulkan-drivers`
    /// for lavapipe) or `WGPU_BACKEND` names a backend that is not there.
    #[error("no GPU adapter found ({0}); for a software adapter install mesa-vulkan-drivers (lavapipe)")]
    NoAdapter(String),
    /// `WGPU_ADAPTER_NAME` (or `--adapter`) matched none of the adapters.
    #[error("no GPU adapter's name contains {wanted:?}; adapters seen: {seen:?}")]
    AdapterNotFound { wanted: String, seen: Vec<String> },
    /// The adapter cannot give the limits the kernels need.
    #[error("GPU adapter {adapter:?} lacks required limits: {}", short.join("; "))]
    Limits { adapter: String, short: Vec<String> },
    #[error("could not open the GPU device: {0}")]
    RequestDevice(String),
    #[error("shader {label}: {message}")]
    Shader { label: String, message: String },
    #[error("GPU validation error: {0}")]
    Validation(String),
    #[error("GPU out of memory: {0}")]
    OutOfMemory(String),
    #[error("GPU device lost: {0}")]
    DeviceLost(String),
    #[error("GPU poll failed: {0}")]
    Poll(String),
    #[error("GPU buffer map failed: {0}")]
    Map(String),
    /// An option (an environment variable or a setting) has a value the
    /// engine does not understand.
    #[error("bad value for {name}: {reason}")]
    Option { name: &'static str, reason: String },
    /// A caller passed a size or buffer that does not fit the kernel.
    #[error("invalid input to {kernel}: {reason}")]
    Input { kernel: &'static str, reason: String },
}
