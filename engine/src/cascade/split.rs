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
//! each searching a contiguous run of the pyramid's levels: at first about
//! the same number of windows each ([`split_levels`]), then runs of about
//! the same cost as the workers' times of the frame before say. The
//! candidates are those of one [`GpuCascade`] (the same set, tested on the
//! shared photos; a device's own order already depends on its atomic
//! appends).

use std::sync::Arc;
use std::sync::mpsc;
use std::thread::JoinHandle;

use super::gpu::GpuCascade;
use super::{Cascade, CascadeError, DetectParams, Rect, ScaleLevel, scale_levels};
use crate::{Gpu, GpuError, GpuOptions};

/// Windows a level searches (its grid of origins).
fn windows(l: &ScaleLevel) -> u64 {
    let (cols, rows) = l.grid();
    u64::from(cols) * u64::from(rows)
}

/// `levels` cut into `parts` contiguous runs (some may be empty) of about
/// the same number of windows each, in order.
pub fn split_levels(levels: &[ScaleLevel], parts: usize) -> Vec<&[ScaleLevel]> {
    let costs: Vec<f64> = levels.iter().map(|l| windows(l) as f64).collect();
    split_by_cost(&costs, parts).into_iter().map(|r| &levels[r]).collect()
}

/// Index ranges cutting `costs` into `parts` contiguous runs of about the
/// same total each: a level goes to the run its cost's midpoint falls in.
fn split_by_cost(costs: &[f64], parts: usize) -> Vec<std::ops::Range<usize>> {
    let parts = parts.max(1);
    let total: f64 = costs.iter().sum();
    let mut out = Vec::with_capacity(parts);
    let (mut start, mut seen) = (0, 0.0);
    for k in 1..parts {
        let goal = total * k as f64 / parts as f64;
        let mut end = start;
        while end < costs.len() && seen + costs[end] / 2.0 < goal {
            seen += costs[end];
            end += 1;
        }
        out.push(start..end);
        start = end;
    }
    out.push(start..costs.len());
    out
}

/// What a level's windows cost, learnt from the workers' times: a run's
/// milliseconds spread over its levels by their windows. Kept for one set
/// of levels (a frame size and parameters); a new set starts from windows
/// alone.
#[derive(Debug, Default)]
struct Costs {
    levels: Vec<ScaleLevel>,
    /// Milliseconds a window, per level; `None` until a run measured it.
    per_window: Vec<Option<f64>>,
}

impl Costs {
    /// The estimated cost of each level (unmeasured levels at the mean
    /// rate of the measured ones, or at 1 a window before any).
    fn estimate(&mut self, levels: &[ScaleLevel]) -> Vec<f64> {
        if self.levels != levels {
            self.levels = levels.to_vec();
            self.per_window = vec![None; levels.len()];
        }
        let known: Vec<f64> = self.per_window.iter().flatten().copied().collect();
        let mean = if known.is_empty() { 1.0 } else { known.iter().sum::<f64>() / known.len() as f64 };
        levels.iter().zip(&self.per_window).map(|(l, r)| windows(l) as f64 * r.unwrap_or(mean)).collect()
    }

    /// A run of levels took `ms`.
    fn learn(&mut self, run: std::ops::Range<usize>, ms: f64) {
        let w: u64 = self.levels[run.clone()].iter().map(windows).sum();
        if w > 0 && ms.is_finite() {
            for r in &mut self.per_window[run] {
                *r = Some(ms / w as f64);
            }
        }
    }
}

struct Job {
    rgb: Arc<[u8]>,
    width: u32,
    height: u32,
    levels: Vec<ScaleLevel>,
}

/// The run's candidates and its milliseconds.
type Reply = Result<(Vec<Rect>, f64), CascadeError>;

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
    costs: Costs,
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
                        let t = std::time::Instant::now();
                        let out = gc
                            .detect_raw_rgb_levels(&gpu, &job.rgb, job.width, job.height, &job.levels)
                            .map(|rects| (rects, t.elapsed().as_secs_f64() * 1e3));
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
        Ok(Self { cascade: cascade.clone(), workers, adapter, costs: Costs::default() })
    }

    /// The adapter the workers run on (each has its own device of it).
    pub fn adapter_name(&self) -> &str {
        &self.adapter
    }

    /// The cores of the workers, in the order their runs of levels go.
    pub fn cpus(&self) -> Vec<usize> {
        self.workers.iter().map(|w| w.cpu).collect()
    }

    /// [`GpuCascade::detect_raw_rgb`], the levels split between the workers,
    /// which run at once; the workers' candidates one after the other,
    /// smallest windows first. The first frame of a size splits the levels
    /// by their windows ([`split_levels`]); each later one by what the
    /// levels cost the frame before (each worker's time spread over its
    /// levels), so that on a video the workers finish together.
    pub fn detect_raw_rgb(&mut self, rgb: &[u8], width: u32, height: u32, params: &DetectParams) -> Result<Vec<Rect>, CascadeError> {
        super::cpu::check_rgb(rgb, width, height)?;
        let levels = scale_levels(&self.cascade, width, height, params)?;
        let runs = split_by_cost(&self.costs.estimate(&levels), self.workers.len());
        let rgb: Arc<[u8]> = Arc::from(rgb);
        let mut first_err = None;
        let mut sent = Vec::with_capacity(runs.len());
        for (w, run) in self.workers.iter().zip(runs) {
            if run.is_empty() {
                continue;
            }
            let job = Job { rgb: Arc::clone(&rgb), width, height, levels: levels[run.clone()].to_vec() };
            match w.jobs.as_ref().map(|jobs| jobs.send(job)) {
                Some(Ok(())) => sent.push((w, run)),
                _ => {
                    first_err.get_or_insert(CascadeError::from(dead(w.cpu)));
                }
            }
        }
        // Every reply of a job sent is collected before an error returns,
        // so that no worker's answer is left for the next frame.
        let mut out = Vec::new();
        for (w, run) in sent {
            match w.replies.recv().map_err(|_| CascadeError::from(dead(w.cpu))).and_then(|r| r) {
                Ok((rects, ms)) => {
                    tracing::debug!(cpu = w.cpu, levels = ?run, ms, "split worker's run");
                    out.extend(rects);
                    self.costs.learn(run, ms);
                }
                Err(e) => {
                    first_err.get_or_insert(e);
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

#[cfg(test)]
mod tests {
    use super::*;

    fn level(scan: u32) -> ScaleLevel {
        ScaleLevel {
            scale: 1.0,
            width: scan + 23,
            height: scan + 23,
            ystep: 1,
            scan_width: scan,
            scan_height: scan,
            win_width: 24,
            win_height: 24,
            image_width: 640,
            image_height: 480,
        }
    }

    #[test]
    fn costs_split_evenly_and_move_work_away_from_a_slow_run() {
        // Eight levels of 100 windows each.
        let levels: Vec<ScaleLevel> = (0..8).map(|_| level(10)).collect();
        let mut costs = Costs::default();
        let first = split_by_cost(&costs.estimate(&levels), 2);
        assert_eq!(first, vec![0..4, 4..8]);
        // The first run took three times as long a window: it gets fewer levels.
        costs.learn(0..4, 30.0);
        costs.learn(4..8, 10.0);
        // Costs 30, 30, 30, 30, 10, 10, 10, 10: halves at 80, level 2 mostly below.
        assert_eq!(split_by_cost(&costs.estimate(&levels), 2), vec![0..3, 3..8]);
        // Other levels (another frame size) start over from windows.
        let other: Vec<ScaleLevel> = (0..4).map(|_| level(20)).collect();
        assert_eq!(split_by_cost(&costs.estimate(&other), 2), vec![0..2, 2..4]);
        // More parts than levels: the extra runs are empty, all levels kept.
        let runs = split_by_cost(&[1.0, 1.0], 4);
        assert_eq!(runs.iter().map(|r| r.len()).sum::<usize>(), 2);
        assert_eq!(runs.len(), 4);
    }
}
