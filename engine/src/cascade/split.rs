//! One face detection split between several devices, each on one CPU core:
//! for software adapters on machines where handing work between cores is
//! slow.
//!
//! On llvmpipe every submission and every dispatch hands work between
//! threads (the caller, lavapipe's queue thread, llvmpipe's workers), and
//! on a virtual machine a hand-off between two cores costs tens of
//! microseconds where one on the same core costs one or two. A detection
//! makes about a thousand small dispatches (a tiled pass per tile), so on
//! a 2-core virtual machine it ran faster on one core than on two (docs/performance.md).
//! [`SplitCascade`] keeps both: one worker thread per core, pinned there
//! before it creates its own device (whose driver threads inherit the pin).
//! A frame's levels are cut into contiguous chunks of decreasing size
//! ([`chunk_levels`]: about four a worker, the largest windows' first),
//! and each worker takes the next chunk as soon as it finishes one, so
//! that the workers finish within about a small chunk of each other
//! whatever slows one core down during the frame (on a shared machine a
//! core's speed changes from frame to frame, which no split fixed before
//! the frame can follow). A worker uploads the frame and turns it gray
//! once a frame, for all its chunks
//! ([`GpuCascade::detect_raw_rgb_levels_of_frame`]), and keeps a plan for
//! every chunk. The candidates are those of one [`GpuCascade`] (the same
//! set, tested on the shared photos), chunk after chunk.

use std::sync::atomic::{AtomicUsize, Ordering};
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

/// Chunks a frame's levels are cut into for `workers` workers.
fn chunk_count(workers: usize) -> usize {
    4 * workers.max(1) + 1
}

/// `levels` cut into contiguous chunks, in order, for `workers` workers
/// that take them one after the other: [`chunk_count`] chunks at most,
/// whose shares of the windows fall off linearly (n, n - 1, ..., 1 parts
/// of n (n + 1) / 2), so that the last chunks taken are small. A level goes
/// to the chunk its windows' midpoint falls in; chunks left empty by a
/// large level are dropped.
pub fn chunk_levels(levels: &[ScaleLevel], workers: usize) -> Vec<&[ScaleLevel]> {
    let costs: Vec<f64> = levels.iter().map(|l| windows(l) as f64).collect();
    let n = chunk_count(workers);
    let whole = (n * (n + 1) / 2) as f64;
    let mut marks = Vec::with_capacity(n);
    let mut parts = 0.0;
    for k in 0..n {
        parts += (n - k) as f64;
        marks.push(parts / whole);
    }
    cut_at(&costs, &marks).into_iter().filter(|r| !r.is_empty()).map(|r| &levels[r]).collect()
}

/// Index ranges cutting `costs` into contiguous runs that end where the
/// running total reaches each of `marks` (fractions of the total, rising to
/// 1): a level goes to the run its cost's midpoint falls in.
fn cut_at(costs: &[f64], marks: &[f64]) -> Vec<std::ops::Range<usize>> {
    let total: f64 = costs.iter().sum();
    let mut out = Vec::with_capacity(marks.len());
    let (mut start, mut seen) = (0, 0.0);
    for (k, &m) in marks.iter().enumerate() {
        let mut end = start;
        if k + 1 == marks.len() {
            end = costs.len();
        } else {
            while end < costs.len() && seen + costs[end] / 2.0 < total * m {
                seen += costs[end];
                end += 1;
            }
        }
        out.push(start..end);
        start = end;
    }
    out
}

/// One frame for a worker: its chunks, of which it takes the next one
/// (`next`, shared by every worker of the frame) until none is left.
struct Job {
    /// The caller's frame number ([`GpuCascade::detect_raw_rgb_levels_of_frame`]).
    seq: u64,
    rgb: Arc<[u8]>,
    width: u32,
    height: u32,
    chunks: Arc<Vec<Vec<ScaleLevel>>>,
    next: Arc<AtomicUsize>,
}

/// The candidates of each chunk the worker took, and its milliseconds.
type Reply = Result<(Vec<(usize, Vec<Rect>)>, f64), CascadeError>;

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
    /// Frames detected so far (each frame's number for the workers).
    frames: u64,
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
        let workers_n = cpus.len();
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
                        let mut gc = GpuCascade::new(&gpu, &cascade)?;
                        // A plan for every chunk a worker may take.
                        gc.set_spare_plans(chunk_count(workers_n));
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
                        let mut taken = Vec::new();
                        let out = loop {
                            let i = job.next.fetch_add(1, Ordering::Relaxed);
                            let Some(levels) = job.chunks.get(i) else {
                                break Ok((taken, t.elapsed().as_secs_f64() * 1e3));
                            };
                            match gc.detect_raw_rgb_levels_of_frame(&gpu, job.seq, &job.rgb, job.width, job.height, levels) {
                                Ok(rects) => taken.push((i, rects)),
                                // The other workers take the chunks left.
                                Err(e) => break Err(e),
                            }
                        };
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
        Ok(Self { cascade: cascade.clone(), workers, adapter, frames: 0 })
    }

    /// The adapter the workers run on (each has its own device of it).
    pub fn adapter_name(&self) -> &str {
        &self.adapter
    }

    /// The cores of the workers, in the order their runs of levels go.
    pub fn cpus(&self) -> Vec<usize> {
        self.workers.iter().map(|w| w.cpu).collect()
    }

    /// [`GpuCascade::detect_raw_rgb`], the frame's levels in chunks
    /// ([`chunk_levels`]) that the workers, which run at once, take one
    /// after the other as they finish; the candidates chunk after chunk,
    /// smallest windows first.
    pub fn detect_raw_rgb(&mut self, rgb: &[u8], width: u32, height: u32, params: &DetectParams) -> Result<Vec<Rect>, CascadeError> {
        super::cpu::check_rgb(rgb, width, height)?;
        let levels = scale_levels(&self.cascade, width, height, params)?;
        let chunks: Vec<Vec<ScaleLevel>> = chunk_levels(&levels, self.workers.len()).into_iter().map(<[ScaleLevel]>::to_vec).collect();
        let (chunks, next) = (Arc::new(chunks), Arc::new(AtomicUsize::new(0)));
        let seq = self.frames;
        self.frames += 1;
        let rgb: Arc<[u8]> = Arc::from(rgb);
        let mut first_err = None;
        let mut sent = Vec::with_capacity(self.workers.len());
        for w in self.workers.iter().take(chunks.len()) {
            let job = Job { seq, rgb: Arc::clone(&rgb), width, height, chunks: Arc::clone(&chunks), next: Arc::clone(&next) };
            match w.jobs.as_ref().map(|jobs| jobs.send(job)) {
                Some(Ok(())) => sent.push(w),
                _ => {
                    first_err.get_or_insert(CascadeError::from(dead(w.cpu)));
                }
            }
        }
        // Every reply of a job sent is collected before an error returns,
        // so that no worker's answer is left for the next frame.
        let mut found: Vec<Option<Vec<Rect>>> = vec![None; chunks.len()];
        for w in sent {
            match w.replies.recv().map_err(|_| CascadeError::from(dead(w.cpu))).and_then(|r| r) {
                Ok((taken, ms)) => {
                    tracing::debug!(cpu = w.cpu, chunks = ?taken.iter().map(|t| t.0).collect::<Vec<_>>(), ms, "split worker's chunks");
                    for (i, rects) in taken {
                        if let Some(slot) = found.get_mut(i) {
                            *slot = Some(rects);
                        }
                    }
                }
                Err(e) => {
                    first_err.get_or_insert(e);
                }
            }
        }
        if let Some(e) = first_err {
            return Err(e);
        }
        // No worker failed, so every chunk was taken (a worker stops only
        // when none is left).
        if found.iter().any(Option::is_none) {
            return Err(GpuError::Option { name: "CPU affinity", reason: "a chunk of the frame's levels was not searched".into() }.into());
        }
        Ok(found.into_iter().flatten().flatten().collect())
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
    fn cuts_follow_the_marks_and_keep_every_level() {
        // Ten levels of the same cost; marks at 0.3, 0.5, 1.
        assert_eq!(cut_at(&[1.0; 10], &[0.3, 0.5, 1.0]), vec![0..3, 3..5, 5..10]);
        // A level whose midpoint passes a mark goes to the next run.
        assert_eq!(cut_at(&[4.0, 1.0, 1.0], &[0.3, 1.0]), vec![0..0, 0..3]);
        assert_eq!(cut_at(&[], &[0.5, 1.0]), vec![0..0, 0..0]);
        // Chunks of the same levels for 2 workers: in order, complete,
        // non-empty, at most 9, the first the largest.
        let levels: Vec<ScaleLevel> = (0..30).map(|k| level(200 - 6 * k)).collect();
        let chunks = chunk_levels(&levels, 2);
        assert_eq!(chunks.concat(), levels);
        assert!(chunks.len() <= 9 && chunks.len() >= 6, "{} chunks", chunks.len());
        assert!(chunks.iter().all(|c| !c.is_empty()));
        let w: Vec<u64> = chunks.iter().map(|c| c.iter().map(windows).sum()).collect();
        assert!(w[0] > 2 * w[w.len() - 1], "{w:?}");
    }
}
