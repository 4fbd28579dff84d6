//! The one GPU context: instance, adapter, device, queue, limits and errors.
//!
//! The path follows wgpu's `hello_compute` example: make an instance without a
//! surface (headless), pick an adapter, ask it for a device with the limits the
//! kernels need, then submit compute passes. What this adds is that nothing
//! here panics: validation errors are caught by error scopes or by the
//! uncaptured-error handler and come back as [`GpuError`].

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::error::GpuError;

/// The largest buffer (and storage binding) the device asks for when the
/// adapter offers more than [`required_limits`].
pub const BUFFER_CEILING: u64 = 1 << 30;

/// Limits every kernel of the engine relies on. A device that cannot give
/// these is refused with [`GpuError::Limits`] rather than failing later.
/// This is the floor: the device asks for more buffer size where the
/// adapter has it, up to [`BUFFER_CEILING`].
pub fn required_limits() -> wgpu::Limits {
    wgpu::Limits {
        // A 1920x1080 RGB frame packed in u32 words, and its integral images
        // (u32 and f32 per pixel, one row and column of padding).
        max_storage_buffer_binding_size: 64 << 20,
        max_buffer_size: 256 << 20,
        max_storage_buffers_per_shader_stage: 8,
        // Lookup tables read at per-invocation addresses live in uniform
        // buffers (the back-projection's hue-saturation table is 49 KiB).
        max_uniform_buffer_binding_size: 64 << 10,
        max_compute_workgroup_storage_size: 16384,
        max_compute_invocations_per_workgroup: 256,
        max_compute_workgroup_size_x: 256,
        max_compute_workgroup_size_y: 256,
        ..wgpu::Limits::downlevel_defaults()
    }
}

/// What the adapter is, for `marionette info`, logs and benchmark tables.
#[derive(Debug, Clone, serde::Serialize)]
pub struct AdapterReport {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    pub driver_info: String,
    pub vendor: u32,
    pub device: u32,
    pub max_storage_buffer_binding_size: u64,
    pub max_buffer_size: u64,
    pub max_compute_workgroup_size: [u32; 3],
    pub max_compute_invocations_per_workgroup: u32,
    pub max_compute_workgroups_per_dimension: u32,
    pub max_compute_workgroup_storage_size: u32,
    pub timestamp_queries: bool,
}

impl AdapterReport {
    /// True for CPU adapters (Mesa lavapipe/llvmpipe, WARP, SwiftShader).
    pub fn is_software(&self) -> bool {
        self.device_type == "Cpu"
    }
}

/// How the host waits for submitted work: in [`Gpu::wait`] and in every
/// read-back.
///
/// A blocking wait sleeps in the driver, and each wake-up then costs the
/// scheduler's latency. On a software adapter every submission and every
/// dispatch also hands work between threads (the queue thread, the
/// rasteriser's workers, the caller), and on a virtual machine an idle core
/// sleeps and wakes slowly. Measured on llvmpipe on a 2-core VM
/// (`engine/examples/load_costs.rs`, "waits"): an empty submission took
/// 0.14-0.21 ms with a blocking wait and 0.06-0.07 ms while the caller polled,
/// and a caller that polls keeps a core awake for the driver's own
/// hand-offs too, so even a long face detection got faster. Spinning is
/// the usual answer for latency (CUDA's default when the cores outnumber
/// the contexts; OpenCV's worker threads also spin before they sleep); the
/// budget bounds the CPU it burns on a long wait, and `Block` is there for
/// callers that would rather leave the core idle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitPolicy {
    /// Sleep in the driver until the work is done.
    Block,
    /// Poll without sleeping, yielding the core between polls, for up to
    /// `budget`; then sleep.
    Spin { budget: Duration },
}

impl WaitPolicy {
    /// The default: spin for up to [`DEFAULT_SPIN`].
    pub const DEFAULT: Self = Self::Spin { budget: DEFAULT_SPIN };

    /// Parses `block`, `spin` (the default budget) or `spin:MICROSECONDS`
    /// (`MARIONETTE_GPU_WAIT`).
    pub fn parse(text: &str) -> Result<Self, GpuError> {
        let bad = || GpuError::Option {
            name: "MARIONETTE_GPU_WAIT",
            reason: format!("{text:?}: want block, spin or spin:MICROSECONDS"),
        };
        match text.trim() {
            "block" => Ok(Self::Block),
            "spin" => Ok(Self::DEFAULT),
            t => {
                let us = t.strip_prefix("spin:").ok_or_else(bad)?;
                let us: u64 = us.parse().map_err(|_| bad())?;
                Ok(Self::Spin { budget: Duration::from_micros(us) })
            }
        }
    }

    /// `MARIONETTE_GPU_WAIT` if set, else [`WaitPolicy::DEFAULT`].
    pub fn from_env() -> Result<Self, GpuError> {
        match std::env::var("MARIONETTE_GPU_WAIT") {
            Ok(v) if !v.trim().is_empty() => Self::parse(&v),
            _ => Ok(Self::DEFAULT),
        }
    }
}

impl Default for WaitPolicy {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// How long a wait spins before it sleeps, by default: longer than one wait
/// of a face detection at 1280x720 on llvmpipe (its longest pass), so that
/// the common waits never sleep; a wait past it (a hung or very slow device)
/// sleeps.
pub const DEFAULT_SPIN: Duration = Duration::from_millis(250);

/// Options for [`Gpu::new`]. The defaults read the environment like wgpu's
/// examples: `WGPU_BACKEND` (e.g. `vulkan`, `gl`), `WGPU_ADAPTER_NAME`
/// (a case-insensitive substring of the adapter's name) and
/// `WGPU_POWER_PREF` (`low` or `high`); and `MARIONETTE_GPU_WAIT` (see
/// [`WaitPolicy::parse`]).
#[derive(Debug, Clone, Default)]
pub struct GpuOptions {
    /// Substring of the adapter name to pick; overrides `WGPU_ADAPTER_NAME`.
    pub adapter_name: Option<String>,
    /// How to wait for the GPU; overrides `MARIONETTE_GPU_WAIT`.
    pub wait: Option<WaitPolicy>,
    /// Leaves `Features::SUBGROUP` off even where the adapter has it, so
    /// that the kernels take their workgroup-memory forms (tests of those).
    pub no_subgroups: bool,
    /// Leaves `Features::SHADER_F64` off even on a CPU adapter that has it,
    /// so that the cascade's variance factor takes the exact integer search
    /// that GPUs run (`rsqrt_rn` in shaders/cascade.wgsl) instead of f64:
    /// the tests of that path on lavapipe.
    pub no_f64: bool,
}

/// The adapter [`Gpu::with_options`] would take, without making a device:
/// what a caller asks before it chooses how to run (the CLI pins its thread
/// and splits detections on a software adapter, and the pinning must come
/// before the device whose driver threads inherit it).
pub fn probe_adapter(options: &GpuOptions) -> Result<wgpu::AdapterInfo, GpuError> {
    pollster::block_on(pick_adapter(options)).map(|a| a.get_info())
}

async fn pick_adapter(options: &GpuOptions) -> Result<wgpu::Adapter, GpuError> {
    // 1. An instance with no display handle: compute only, headless.
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());

    // 2. The adapter: by name if one was asked for, else wgpu's choice.
    let wanted = options
        .adapter_name
        .clone()
        .or_else(|| std::env::var("WGPU_ADAPTER_NAME").ok())
        .filter(|s| !s.is_empty());
    let adapters = instance.enumerate_adapters(wgpu::Backends::all()).await;
    let adapter = match wanted {
        Some(name) => {
            let needle = name.to_lowercase();
            let seen: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
            adapters
                .into_iter()
                .find(|a| a.get_info().name.to_lowercase().contains(&needle))
                .ok_or(GpuError::AdapterNotFound { wanted: name, seen })?
        }
        None => {
            let power_preference = wgpu::PowerPreference::from_env().unwrap_or(wgpu::PowerPreference::HighPerformance);
            instance
                .request_adapter(&wgpu::RequestAdapterOptions {
                    power_preference,
                    force_fallback_adapter: false,
                    compatible_surface: None,
                    apply_limit_buckets: false,
                })
                .await
                .map_err(|e| GpuError::NoAdapter(e.to_string()))?
        }
    };
    Ok(adapter)
}

/// The GPU context that every kernel borrows.
#[derive(Debug, Clone)]
pub struct Gpu {
    pub(crate) device: wgpu::Device,
    pub(crate) queue: wgpu::Queue,
    adapter: wgpu::Adapter,
    report: Arc<AdapterReport>,
    /// Errors that escaped every error scope (the uncaptured-error handler
    /// stores them here; [`Gpu::take_uncaptured_error`] returns them).
    uncaptured: Arc<Mutex<Option<String>>>,
    /// Set by the device-lost callback.
    lost: Arc<Mutex<Option<String>>>,
    wait: WaitPolicy,
    /// Compiled kernels ([`Gpu::kernel`]).
    kernels: Arc<Mutex<KernelCache>>,
}

/// The kernels [`Gpu::kernel`] compiled: by WGSL source, its module and
/// its pipelines by entry point.
#[derive(Default)]
struct KernelCache {
    modules: HashMap<String, (wgpu::ShaderModule, HashMap<String, wgpu::ComputePipeline>)>,
}

impl std::fmt::Debug for KernelCache {
    // Counts, not the sources (each is kilobytes of WGSL).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let pipelines: usize = self.modules.values().map(|(_, p)| p.len()).sum();
        f.debug_struct("KernelCache").field("modules", &self.modules.len()).field("pipelines", &pipelines).finish()
    }
}

impl Gpu {
    /// Creates the context from the environment (see [`GpuOptions`]).
    pub fn new() -> Result<Self, GpuError> {
        Self::with_options(&GpuOptions::default())
    }

    pub fn with_options(options: &GpuOptions) -> Result<Self, GpuError> {
        pollster::block_on(Self::new_async(options))
    }

    async fn new_async(options: &GpuOptions) -> Result<Self, GpuError> {
        let wait = match options.wait {
            Some(w) => w,
            None => WaitPolicy::from_env()?,
        };
        let adapter = pick_adapter(options).await?;

        // 3. Check the limits the kernels need before asking for them, so the
        //    error names the limit instead of a generic device failure.
        let have = adapter.limits();
        let need = required_limits();
        let mut short = Vec::new();
        need.check_limits_with_fail_fn(&have, false, |name, wanted, allowed| {
            short.push(format!("{name}: need {wanted}, adapter allows {allowed}"));
        });
        if !short.is_empty() {
            return Err(GpuError::Limits { adapter: adapter.get_info().name, short });
        }
        // Above the floor, take what the adapter offers for buffer sizes (up
        // to 1 GiB): a 1920x1080 frame's integral pyramid needs about 91 MiB.
        let need = wgpu::Limits {
            max_storage_buffer_binding_size: need
                .max_storage_buffer_binding_size
                .max(have.max_storage_buffer_binding_size.min(BUFFER_CEILING)),
            max_buffer_size: need.max_buffer_size.max(have.max_buffer_size.min(BUFFER_CEILING)),
            ..need
        };
        let mut features = wgpu::Features::empty();
        if adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            features |= wgpu::Features::TIMESTAMP_QUERY;
        }
        // f64 where a CPU adapter has it: the cascade's variance factor
        // (engine::cascade::gpu::f64_rsqrt_source).
        if !options.no_f64
            && adapter.get_info().device_type == wgpu::DeviceType::Cpu
            && adapter.features().contains(wgpu::Features::SHADER_F64)
        {
            features |= wgpu::Features::SHADER_F64;
        }
        // Subgroups where a CPU adapter has them: the cascade's cooperative
        // phases add their lanes' sums with subgroupAdd
        // (engine::cascade::tiles::CoopReduce), the pyramid's strips scan
        // rows with shuffles (engine::pyramid::subgroup_scan_source).
        if !options.no_subgroups
            && adapter.get_info().device_type == wgpu::DeviceType::Cpu
            && adapter.features().contains(wgpu::Features::SUBGROUP)
        {
            features |= wgpu::Features::SUBGROUP;
        }

        // 4. The device and its queue.
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("marionette"),
                required_features: features,
                required_limits: need,
                experimental_features: wgpu::ExperimentalFeatures::disabled(),
                memory_hints: wgpu::MemoryHints::Performance,
                trace: wgpu::Trace::Off,
            })
            .await
            .map_err(|e| GpuError::RequestDevice(e.to_string()))?;

        // 5. Errors become values: nothing the device reports may panic.
        let uncaptured = Arc::new(Mutex::new(None));
        let sink = Arc::clone(&uncaptured);
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            tracing::error!("uncaptured wgpu error: {e}");
            if let Ok(mut slot) = sink.lock() {
                slot.get_or_insert_with(|| e.to_string());
            }
        }));
        let lost = Arc::new(Mutex::new(None));
        let lost_sink = Arc::clone(&lost);
        device.set_device_lost_callback(move |reason, message| {
            if let Ok(mut slot) = lost_sink.lock() {
                slot.get_or_insert_with(|| format!("{reason:?}: {message}"));
            }
        });

        let info = adapter.get_info();
        let limits = device.limits();
        let report = AdapterReport {
            name: info.name.clone(),
            backend: format!("{:?}", info.backend),
            device_type: format!("{:?}", info.device_type),
            driver: info.driver.clone(),
            driver_info: info.driver_info.clone(),
            vendor: info.vendor,
            device: info.device,
            max_storage_buffer_binding_size: limits.max_storage_buffer_binding_size,
            max_buffer_size: limits.max_buffer_size,
            max_compute_workgroup_size: [
                limits.max_compute_workgroup_size_x,
                limits.max_compute_workgroup_size_y,
                limits.max_compute_workgroup_size_z,
            ],
            max_compute_invocations_per_workgroup: limits.max_compute_invocations_per_workgroup,
            max_compute_workgroups_per_dimension: limits.max_compute_workgroups_per_dimension,
            max_compute_workgroup_storage_size: limits.max_compute_workgroup_storage_size,
            timestamp_queries: features.contains(wgpu::Features::TIMESTAMP_QUERY),
        };
        tracing::info!(adapter = %report.name, backend = %report.backend, "GPU ready");
        Ok(Self { device, queue, adapter, report: Arc::new(report), uncaptured, lost, wait, kernels: Arc::default() })
    }

    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// The device's subgroup size where it has subgroups
    /// (`Features::SUBGROUP`) of one size only, as llvmpipe's.
    pub fn subgroup_size(&self) -> Option<u32> {
        let info = self.adapter.get_info();
        (self.device.features().contains(wgpu::Features::SUBGROUP) && info.subgroup_min_size == info.subgroup_max_size)
            .then_some(info.subgroup_min_size)
    }

    pub fn adapter(&self) -> &wgpu::Adapter {
        &self.adapter
    }

    pub fn report(&self) -> &AdapterReport {
        &self.report
    }

    /// Runs `f` inside validation and out-of-memory error scopes and returns
    /// the first error either caught, or the device-lost reason.
    pub fn scoped<T>(&self, f: impl FnOnce() -> T) -> Result<T, GpuError> {
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f();
        let v = pollster::block_on(validation.pop());
        let o = pollster::block_on(oom.pop());
        if let Some(e) = v {
            return Err(GpuError::Validation(e.to_string()));
        }
        if let Some(e) = o {
            return Err(GpuError::OutOfMemory(e.to_string()));
        }
        self.check()?;
        Ok(out)
    }

    /// Returns an error if the device was lost or an error escaped the scopes.
    pub fn check(&self) -> Result<(), GpuError> {
        if let Some(reason) = self.lost.lock().ok().and_then(|s| s.clone()) {
            return Err(GpuError::DeviceLost(reason));
        }
        if let Some(e) = self.take_uncaptured_error() {
            return Err(GpuError::Validation(e));
        }
        Ok(())
    }

    /// The first uncaptured error since the last call, if any.
    pub fn take_uncaptured_error(&self) -> Option<String> {
        self.uncaptured.lock().ok().and_then(|mut s| s.take())
    }

    /// How this context waits for the GPU.
    pub fn wait_policy(&self) -> WaitPolicy {
        self.wait
    }

    /// Returns once all submitted work is done, waiting by the
    /// [`WaitPolicy`].
    pub fn wait(&self) -> Result<(), GpuError> {
        self.wait_until(|| None::<()>).map(|_| ())
    }

    /// Polls the device (which runs the callbacks of finished work) until
    /// `ready` gives a value or the queue is empty, by the [`WaitPolicy`]:
    /// spinning for up to its budget, then blocking until the queue is
    /// empty. Returns `ready`'s value, None if it had none by then.
    pub(crate) fn wait_until<T>(&self, mut ready: impl FnMut() -> Option<T>) -> Result<Option<T>, GpuError> {
        let poll_err = |e: wgpu::PollError| GpuError::Poll(e.to_string());
        if let WaitPolicy::Spin { budget } = self.wait {
            let start = Instant::now();
            loop {
                let status = self.device.poll(wgpu::PollType::Poll).map_err(poll_err)?;
                if let Some(v) = ready() {
                    self.check()?;
                    return Ok(Some(v));
                }
                if status.is_queue_empty() || start.elapsed() >= budget {
                    break;
                }
                std::thread::yield_now();
            }
        }
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(poll_err)?;
        self.check()?;
        Ok(ready())
    }

    /// Compiles a WGSL module inside an error scope.
    pub fn shader(&self, label: &str, source: &str) -> Result<wgpu::ShaderModule, GpuError> {
        self.scoped(|| {
            self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            })
        })
        .map_err(|e| GpuError::Shader { label: label.to_owned(), message: e.to_string() })
    }

    /// Creates a compute pipeline with an automatic layout.
    pub fn compute_pipeline(
        &self,
        label: &str,
        module: &wgpu::ShaderModule,
        entry_point: &str,
    ) -> Result<wgpu::ComputePipeline, GpuError> {
        self.scoped(|| {
            self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: None,
                module,
                entry_point: Some(entry_point),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                cache: None,
            })
        })
        .map_err(|e| GpuError::Shader { label: format!("{label}::{entry_point}"), message: e.to_string() })
    }

    /// The compute pipeline of `entry` in WGSL `source` (automatic layout),
    /// compiled once per device: a later call with the same source and
    /// entry point returns the same pipeline. For kernels whose owners are
    /// made again and again (the cascade's pyramid, once per frame size and
    /// run of levels): on llvmpipe every pipeline is a JIT compilation, and
    /// a pyramid's took about a quarter of a second. Errors as
    /// [`Gpu::shader`] and [`Gpu::compute_pipeline`].
    pub fn kernel(&self, label: &str, source: &str, entry: &str) -> Result<wgpu::ComputePipeline, GpuError> {
        // The lock is not held while compiling, so that threads sharing the
        // device compile other kernels meanwhile (two may compile the same
        // one at once; either result serves). A poisoned lock (a panic
        // elsewhere while it was held) only costs the cache.
        let module = {
            let cache = self.kernels.lock().ok();
            let cached = cache.as_ref().and_then(|c| c.modules.get(source));
            if let Some(p) = cached.and_then(|(_, pipelines)| pipelines.get(entry)) {
                return Ok(p.clone());
            }
            cached.map(|(m, _)| m.clone())
        };
        let module = match module {
            Some(m) => m,
            None => self.shader(label, source)?,
        };
        let pipeline = self.compute_pipeline(label, &module, entry)?;
        if let Ok(mut c) = self.kernels.lock() {
            let (_, pipelines) = c.modules.entry(source.to_owned()).or_insert_with(|| (module, HashMap::new()));
            pipelines.entry(entry.to_owned()).or_insert_with(|| pipeline.clone());
        }
        Ok(pipeline)
    }

    /// Reads a (small) buffer back: copies `src[offset..offset+size]` into a
    /// fresh staging buffer, waits, and returns the bytes. Use it only for
    /// small results (candidate lists, moments) or when a caller asked for a
    /// full frame.
    pub fn read_buffer(&self, src: &wgpu::Buffer, offset: u64, size: u64) -> Result<Vec<u8>, GpuError> {
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
        enc.copy_buffer_to_buffer(src, offset, &staging, 0, size);
        self.queue.submit(Some(enc.finish()));
        map_read(self, &staging, size)
    }
}

/// How long [`map_read`] still looks for its callback after the queue
/// went empty.
const CALLBACK_GRACE: Duration = Duration::from_secs(1);

/// Maps `buffer` (MAP_READ) and copies out its first `size` bytes.
pub(crate) fn map_read(gpu: &Gpu, buffer: &wgpu::Buffer, size: u64) -> Result<Vec<u8>, GpuError> {
    let slice = buffer.slice(..size);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    let mut got = gpu.wait_until(|| rx.try_recv().ok())?;
    // Where threads share the device (the tests do), another thread's poll
    // may have taken this map's callback and run it only after the queue
    // went empty: give it a moment before calling it missing.
    let start = Instant::now();
    while got.is_none() && start.elapsed() < CALLBACK_GRACE {
        gpu.device.poll(wgpu::PollType::Poll).map_err(|e| GpuError::Poll(e.to_string()))?;
        std::thread::yield_now();
        got = rx.try_recv().ok();
    }
    got.ok_or_else(|| GpuError::Map("map callback never ran".into()))?
        .map_err(|e| GpuError::Map(e.to_string()))?;
    let bytes = slice.get_mapped_range().map_err(|e| GpuError::Map(e.to_string()))?.to_vec();
    buffer.unmap();
    Ok(bytes)
}
