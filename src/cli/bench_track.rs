//! `marionette bench --tracking`: the whole tracking loop per frame (upload,
//! skin, back-projection, the cell grid, CAMshift for the head and both
//! hands, the read-back of their results, Kalman filters and the periodic
//! Haar re-detection), on the GPU and on the engine's CPU twins, side by
//! side in one run.
//!
//! Frames come from the synthetic performer, rendered before timing starts
//! and played forwards then backwards so the motion stays continuous. Two
//! frames are in flight: the next frame is uploaded while this one's
//! kernels run (`Tracker::step_ahead`); the rest waits, since each frame's
//! CAMshift windows come from the Kalman update of the frame before. Then
//! each part of the GPU path (upload, back-projection with the skin test
//! and the grid, CAMshift, and the skin mask with morphology that only the
//! face-search frames run) runs alone on the last frame
//! (`GpuPerception::profile`), to say where the time goes.

use std::time::Instant;

use anyhow::Context as _;
use marionette_engine::{AdapterReport, Gpu};
use marionette_host::Frame;
use marionette_host::synth::{Background, Performer, Script, SynthConfig};
use marionette_host::track::faces::face_finder;
use marionette_host::track::perception::{CpuPerception, GpuPerception};
use marionette_host::track::tracker::{Perception, Tracker, TrackerConfig};

/// Distinct frames rendered per size (the loop plays them back and forth).
const RENDERED: u64 = 90;
/// Submissions per part when profiling the GPU path's parts.
const PROFILE_REPEATS: usize = 20;

#[derive(Debug, serde::Serialize)]
struct PathResult {
    /// "gpu" or "cpu-twins".
    path: &'static str,
    /// Median wall-clock milliseconds per frame.
    ms: f64,
    /// 1000 / ms.
    fps: f64,
    /// The slowest timed frame (the periodic face re-detection in a region).
    max_ms: f64,
    /// The first frame: the face search over the whole frame (as after a loss).
    first_ms: f64,
    /// Frames in which all three parts were estimated.
    all_parts: usize,
}

#[derive(Debug, serde::Serialize)]
struct SizeResult {
    width: u32,
    height: u32,
    paths: Vec<PathResult>,
    /// The GPU path's parts on the last frame, each in a submission of its
    /// own: (part, median wall-clock ms).
    gpu_parts: Vec<(&'static str, f64)>,
}

#[derive(Debug, serde::Serialize)]
struct Report<'a> {
    adapter: &'a AdapterReport,
    face_finder: &'static str,
    frames: usize,
    warmup: usize,
    in_flight: usize,
    results: Vec<SizeResult>,
}

fn render(width: u32, height: u32) -> anyhow::Result<Vec<Frame>> {
    let fps = SynthConfig::default().fps;
    // Skip the opening rest: the hands move from the first timed frame.
    let start = (fps * 1.2) as u64;
    let cfg = SynthConfig {
        width,
        height,
        fps,
        script: Script::builtin("default").context("the default script")?,
        background: Background::Textured,
        noise: 2.0,
        frames: Some(start + RENDERED),
        ..SynthConfig::default()
    };
    let performer = Performer::new(cfg)?;
    (start..start + RENDERED).map(|i| Ok(performer.render(i)?.0)).collect()
}

/// Which of `n` rendered frames the loop plays at step `k`: forwards, then
/// backwards, and again.
fn played(n: usize, k: usize) -> usize {
    let period = (2 * n).saturating_sub(2).max(1);
    let j = k % period;
    if j < n { j } else { period - j }
}

/// Times `count` tracked frames after `warmup`.
fn time_path(
    path: &'static str,
    perception: &mut dyn Perception,
    frames: &[Frame],
    warmup: usize,
    count: usize,
    json: bool,
) -> anyhow::Result<PathResult> {
    let (w, h) = (frames[0].width, frames[0].height);
    let mut tracker = Tracker::new(w, h, TrackerConfig::default());
    let dt = 1.0 / 30.0;
    let mut ms = Vec::with_capacity(count);
    let (mut all, mut first_ms) = (0, 0.0);
    let bar = super::progress::frames_bar(Some((warmup + count) as u64), json);
    for k in 0..warmup + count {
        // Forwards then backwards, on a clock that keeps running.
        let at = |k: usize| {
            let mut frame = frames[played(frames.len(), k)].clone();
            frame.index = k as u64;
            frame.timestamp = k as f64 * dt;
            frame
        };
        let (frame, next) = (at(k), at(k + 1));
        let t0 = Instant::now();
        let line = tracker.step_ahead(perception, &frame, Some(&next))?;
        let elapsed = t0.elapsed().as_secs_f64() * 1e3;
        if k == 0 {
            first_ms = elapsed;
        }
        if k >= warmup {
            ms.push(elapsed);
            all += usize::from(line.head.is_some() && line.right_hand.is_some() && line.left_hand.is_some());
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let max_ms = ms.iter().copied().fold(0.0, f64::max);
    let median = super::bench::median(&mut ms);
    Ok(PathResult { path, ms: median, fps: 1e3 / median, max_ms, first_ms, all_parts: all })
}

pub fn run(gpu: &Gpu, sizes: &[(u32, u32)], frames: usize, warmup: usize, json: bool) -> anyhow::Result<()> {
    let mut results = Vec::new();
    let mut finder_name = "";
    for &(w, h) in sizes {
        tracing::info!("tracking bench {w}x{h}: rendering {RENDERED} frames");
        let clip = render(w, h).with_context(|| format!("rendering {w}x{h}"))?;
        let mut paths = Vec::new();
        let faces = face_finder(None)?;
        finder_name = faces.name();
        let mut gp = GpuPerception::new(gpu, w, h, faces)?;
        paths.push(time_path("gpu", &mut gp, &clip, warmup, frames, json).with_context(|| format!("GPU tracking at {w}x{h}"))?);
        let gpu_parts = gp.profile(&clip[played(clip.len(), (warmup + frames).saturating_sub(1))], PROFILE_REPEATS).with_context(|| format!("profiling the GPU parts at {w}x{h}"))?;
        let mut cp = CpuPerception::new(face_finder(None)?);
        paths.push(time_path("cpu-twins", &mut cp, &clip, warmup, frames, json).with_context(|| format!("CPU tracking at {w}x{h}"))?);
        results.push(SizeResult { width: w, height: h, paths, gpu_parts });
    }
    let r = gpu.report();
    if json {
        let report = Report { adapter: r, face_finder: finder_name, frames, warmup, in_flight: 2, results };
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    println!("{}", super::bench::adapter_line(r));
    println!(
        "tracking loop (head + both hands, {finder_name} face finder): {frames} frames after {warmup} warm-up, 2 in flight; wall-clock medians"
    );
    println!("(max: the slowest timed frame, a periodic face re-detection; first: the whole-frame face search of frame 0)");
    println!("{:<11} {:>10} {:>9} {:>9} {:>9} {:>9} {:>14}", "size", "path", "ms/frame", "fps", "max ms", "first ms", "3 parts seen");
    for res in &results {
        for p in &res.paths {
            println!(
                "{:<11} {:>10} {:>9.3} {:>9.1} {:>9.1} {:>9.1} {:>14}",
                format!("{}x{}", res.width, res.height),
                p.path,
                p.ms,
                p.fps,
                p.max_ms,
                p.first_ms,
                format!("{}/{frames}", p.all_parts)
            );
        }
    }
    println!("GPU path, each part of the last frame alone (median of {PROFILE_REPEATS} submissions, wall clock, ms):");
    for res in &results {
        let parts: Vec<String> = res.gpu_parts.iter().map(|(name, ms)| format!("{name} {ms:.3}")).collect();
        println!("  {}x{}: {}", res.width, res.height, parts.join(", "));
    }
    Ok(())
}
