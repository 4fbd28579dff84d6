//! What the frame-processing commands run on when no flag says: the fastest
//! configuration for the adapter they get, logged at `-v`
//! (docs/performance.md, "What the defaults choose").
//!
//! On a software adapter (Mesa's lavapipe) with several cores, every
//! hand-off between threads on different cores is slow, so `detect` splits
//! each detection between one device per core and `track` keeps the tracker
//! and its device on one core while the frames are decoded on another. Both
//! run llvmpipe's compute inline on the device's own thread
//! (`LP_NUM_THREADS=0`). A real GPU needs none of it.

use std::path::PathBuf;

use marionette_engine::{GpuOptions, affinity, probe_adapter};

use super::{Cli, Command};

/// Settings that must be in the environment before any device is made
/// (Mesa reads them then). Called first in `main`, while the process has
/// one thread.
pub fn prepare_env(cli: &Cli) {
    // Mesa's window-system code warns on every device when the variable is
    // missing, though compute needs no display: point it at a private
    // directory.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none_or(|v| v.is_empty())
        && let Some(dir) = private_runtime_dir()
    {
        set_env("XDG_RUNTIME_DIR", &dir.to_string_lossy());
    }
    if wants_inline_compute(&cli.command) && std::env::var_os("LP_NUM_THREADS").is_none() {
        set_env("LP_NUM_THREADS", "0");
    }
}

/// Whether the command may end up one device per core (the split
/// detection, the pinned tracker): those run llvmpipe's compute on each
/// device's own thread. Other drivers ignore the variable, so it is set
/// before the adapter is known.
fn wants_inline_compute(command: &Command) -> bool {
    match command {
        Command::Detect(a) => a.may_split(),
        Command::Track(a) => a.input.may_pin(),
        Command::Gestures(a) => a.input.may_pin(),
        Command::Run(a) => a.input.may_pin(),
        _ => false,
    }
}

/// `$TMPDIR/marionette-runtime-<uid>`, made with mode 0700 if missing.
fn private_runtime_dir() -> Option<PathBuf> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt};
    let uid = std::fs::metadata("/proc/self").map(|m| m.uid()).unwrap_or(0);
    let dir = std::env::temp_dir().join(format!("marionette-runtime-{uid}"));
    match std::fs::DirBuilder::new().mode(0o700).create(&dir) {
        Ok(()) => Some(dir),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && dir.is_dir() => Some(dir),
        Err(_) => None,
    }
}

#[expect(unsafe_code, reason = "std::env::set_var: sound while the process has one thread, which prepare_env's caller ensures")]
fn set_env(key: &str, value: &str) {
    // SAFETY: called from `main` before any thread is spawned (prepare_env's
    // contract), so nothing reads the environment meanwhile.
    unsafe { std::env::set_var(key, value) };
}

/// The adapter a command will get and the cores it may use.
#[derive(Debug)]
pub struct Machine {
    pub adapter: String,
    /// A CPU adapter: lavapipe, WARP, SwiftShader.
    pub software: bool,
    /// The CPUs this process may run on.
    pub cpus: Vec<usize>,
}

impl Machine {
    /// Asks for the adapter [`marionette_engine::Gpu::with_options`] would
    /// take, without making a device.
    pub fn probe(options: &GpuOptions) -> anyhow::Result<Self> {
        let info = probe_adapter(options)?;
        Ok(Self {
            adapter: info.name,
            software: info.device_type == wgpu::DeviceType::Cpu,
            cpus: affinity::allowed_cpus(),
        })
    }

    /// A software adapter on more than one core: the case the defaults
    /// change for.
    pub fn software_multicore(&self) -> bool {
        self.software && self.cpus.len() > 1
    }

    /// `LP_NUM_THREADS` as the process sees it, for the log.
    pub fn lp_threads() -> String {
        std::env::var("LP_NUM_THREADS").unwrap_or_else(|_| "unset".into())
    }
}
