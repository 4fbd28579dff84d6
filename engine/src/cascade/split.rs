//! One face detection split between several devices, each on one CPU core:
//! for software adapters on machines where handing work between cores is
//! slow.
//!
//! On llvmpipe every submission and every dispatch hands work between
//! threads (the caller, lavapipe's queue thread, llvmpipe's workers), and
//! on a virtual machine a hand-off between two cores costs tens of
//! microseconds where one on the same core costs one or two. A detection
//! makes about a thousand small dispatches (a tiled pass per tile), so on
//! the 2-core machine of the README it ran faster on one core than on two.
//! [`SplitCascade`] keeps both: one worker thread per core, pinned there
//! before it creates its own device (whose driver threads inherit the pin),
//! each searching a contiguous run of the pyramid's levels, about the same
//! number of windows each ([`split_levels`]). The candidates are those of
//! one [`GpuCascade`] (the same set, tested on the shared photos; a
//! device's own order already depends on its atomic appends).

use std::sync::Arc;
use std::sync::mpsc;
use std::thread::JoinHandle;

use super::gpu::GpuCascade;
use super::{Cascade, CascadeError, DetectParams, Rect, ScaleLevel, scale_levels};
use crate::{Gpu, GpuError, GpuOptions};

/// Windows a level searches (its grid of origins).
fn windows(l: &ScaleLevel) -> u64 {
    let step = l.ystep.max(1);
    u64::from(l.scan_width.div_ceil(step)) * u64::from(l.scan_height.div_ceil(step))
}

/// `levels` cut into `parts` contiguous runs (some may be empty) of about
/// the same number of windows each, in order.
pub fn split_levels(levels: &[ScaleLevel], parts: usize) -> Vec<&[ScaleLevel]> {
    let parts = parts.max(1);
    let total: u64 = levels.iter().map(windows).sum();
    let mut out = Vec::with_capacity(parts);
    let (mut start, mut seen) = (0, 0u64);
    for k in 1..parts {
        // Run k - 1 ends where the windows so far pass k / parts of the total.
        let goal = total * k as u64 / parts as u64;
        let mut end = start;
        while end < levels.len() && seen + windows(&levels[end]) / 2 < goal {
            seen += windows(&levels[end]);
            end += 1;
        }
        out.push(&levels[start..end]);
        start = end;
    }
    out.push(&levels[start..]);
    out
}

struct Job {
    rgb: Arc<[u8]>,
    width: u32,
    height: u32,
    levels: Vec<ScaleLevel>,
}

type Reply = Result<Vec<Rect>, CascadeError>;

struct Worker {
    cpu: usize,
    jobs: Option<mpsc::Sender<Job>>,
    replies: mpsc::Receiver<Reply>,
    thread: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for Worker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Worker").field("cpu", &self.cpu).finish_non_exhaustive()
    }
}

/// A face detector whose work is split between one device per CPU core
/// (see the module docs).
#[derive(Debug)]
pub struct SplitCascade {
    cascade: Cascade,
    workers: Vec<Worker>,
    adapter: String,
}

impl SplitCascade {
    /// One worker per entry of `cpus` (a core may repeat), each pinned to
    /// its core ([`crate::affinity::pin_current_thread`]) with its own
    /// device from `options` and its own [`GpuCascade`] of `cascade`.
    /// Errors: no CPUs, a CPU this process may not run on, or the first
    /// worker's device or cascade error.
    pub fn new(options: &GpuOptions, cascade: &Cascade, cpus: &[usize]) -> Result<Self, CascadeError> {
        if cpus.is_empty() {
            return Err(GpuError::Option { name: "CPU affinity", reason: "a split detection needs at least one CPU".into() }.into());
        }
        let mut workers = Vec::with_capacity(cpus.len());
        let mut adapter = String::new();
        for &cpu in cpus {
            let (job_tx, job_rx) = mpsc::channel::<Job>();
            let (reply_tx, reply_rx) = mpsc::channel::<Reply>();
            let (ready_tx, ready_rx) = mpsc::channel::<Result<String, CascadeError>>();
            let (options, cascade) = (options.clone(), cascade.clone());
            let thread = std::thread::Builder::new()
                .name(format!("marionette-detect-{cpu}"))
                .spawn(move || {
                    let setup = || -> Result<(Gpu, GpuCascade), CascadeError> {
                        crate::affinity::pin_current_thread(cpu)?;
                        let gpu = Gpu::with_options(&options)?;
                        let gc = GpuCascade::new(&gpu, &cascade)?;
                        Ok((gpu, gc))
                    };
                    let (gpu, mut gc) = match setup() {
                        Ok(ok) => {
                            let _ = ready_tx.send(Ok(ok.0.report().name.clone()));
                            ok
                        }
                        Err(e) => {
                            let _ = ready_tx.send(Err(e));
                            return;
                        }
                    };
                    for job in job_rx {
                        let out = gc.detect_raw_rgb_levels(&gpu, &job.rgb, job.width, job.height, &job.levels);
                        if reply_tx.send(out).is_err() {
                            return;
                        }
                    }
                })
                .map_err(|e| GpuError::Option { name: "CPU affinity", reason: format!("CPU {cpu}: cannot start a worker: {e}") })?;
            let worker = Worker { cpu, jobs: Some(job_tx), replies: reply_rx, thread: Some(thread) };
            let ready = ready_rx.recv().map_err(|_| dead(cpu))?;
            workers.push(worker);
            adapter = ready?;
        }
        Ok(Self { cascade: cascade.clone(), workers, adapter })
    }

    /// The adapter the workers run on (each has its own device of it).
    pub fn adapter_name(&self) -> &str {
        &self.adapter
    }

    /// The cores of the workers, in the order their runs of levels go.
    pub fn cpus(&self) -> Vec<usize> {
        self.workers.iter().map(|w| w.cpu).collect()
    }

    /// [`GpuCascade::detect_raw_rgb`], the levels split between the workers
    /// ([`split_levels`]), which run at once; the workers' candidates one
    /// after the other, smallest windows first.
    pub fn detect_raw_rgb(&mut self, rgb: &[u8], width: u32, height: u32, params: &DetectParams) -> Result<Vec<Rect>, CascadeError> {
        super::cpu::check_rgb(rgb, width, height)?;
        let levels = scale_levels(&self.cascade, width, height, params)?;
        let parts = split_levels(&levels, self.workers.len());
        let rgb: Arc<[u8]> = Arc::from(rgb);
        let mut sent = Vec::with_capacity(parts.len());
        for (w, part) in self.workers.iter().zip(&parts) {
            if part.is_empty() {
                sent.push(false);
                continue;
            }
            let job = Job { rgb: Arc::clone(&rgb), width, height, levels: part.to_vec() };
            w.jobs.as_ref().ok_or_else(|| dead(w.cpu))?.send(job).map_err(|_| dead(w.cpu))?;
            sent.push(true);
        }
        // Every reply is collected before the first error returns, so that
        // no worker's answer is left for the next frame.
        let mut out = Vec::new();
        let mut first_err = None;
        for (w, &s) in self.workers.iter().zip(&sent) {
            if s {
                match w.replies.recv().map_err(|_| CascadeError::from(dead(w.cpu))).and_then(|r| r) {
                    Ok(rects) => out.extend(rects),
                    Err(e) => {
                        first_err.get_or_insert(e);
                    }
                }
            }
        }
        first_err.map_or(Ok(out), Err)
    }
}

impl Drop for SplitCascade {
    fn drop(&mut self) {
        for w in &mut self.workers {
            // Closing its queue ends the worker's loop.
            w.jobs = None;
        }
        for w in &mut self.workers {
            if let Some(t) = w.thread.take() {
                let _ = t.join();
            }
        }
    }
}

fn dead(cpu: usize) -> GpuError {
    GpuError::Option { name: "CPU affinity", reason: format!("the detection worker on CPU {cpu} stopped") }
}
