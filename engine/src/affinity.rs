//! Which CPU cores a thread may run on (Linux), for
//! [`crate::cascade::split`] and the CLI's `track --pin-cpu`: a software
//! adapter's driver threads inherit the affinity of the thread that creates
//! the device, so a device made on a thread pinned to one core keeps all its
//! threads there (docs/performance.md, "One core or two").

use crate::GpuError;

/// The CPUs this process may run on (its affinity mask), in order; on other
/// systems, `0..available_parallelism`.
pub fn allowed_cpus() -> Vec<usize> {
    #[cfg(target_os = "linux")]
    {
        use nix::sched::{CpuSet, sched_getaffinity};
        use nix::unistd::Pid;
        if let Ok(set) = sched_getaffinity(Pid::from_raw(0)) {
            return (0..CpuSet::count()).filter(|&c| set.is_set(c).unwrap_or(false)).collect();
        }
    }
    (0..std::thread::available_parallelism().map_or(1, |n| n.get())).collect()
}

/// Pins the calling thread to `cpu`. An error names the CPU and why (not
/// in this process's mask, or not Linux).
pub fn pin_current_thread(cpu: usize) -> Result<(), GpuError> {
    let bad = |reason: String| GpuError::Option { name: "CPU affinity", reason: format!("CPU {cpu}: {reason}") };
    let allowed = allowed_cpus();
    if !allowed.contains(&cpu) {
        return Err(bad(format!("not among the CPUs this process may run on ({allowed:?})")));
    }
    #[cfg(target_os = "linux")]
    {
        use nix::sched::{CpuSet, sched_setaffinity};
        use nix::unistd::Pid;
        let mut set = CpuSet::new();
        set.set(cpu).map_err(|e| bad(e.to_string()))?;
        sched_setaffinity(Pid::from_raw(0), &set).map_err(|e| bad(e.to_string()))
    }
    #[cfg(not(target_os = "linux"))]
    {
        Err(bad("pinning threads is implemented for Linux only".into()))
    }
}
