//! `marionette bench`: per-stage milliseconds and frames per second on the
//! adapter in use, with frames kept in flight as the live pipeline keeps them.
//!
//! For each size a ring of `--ring` slots (default 3) is allocated, each with
//! its own `GpuFrame` and its own stage buffers. Frame i goes to slot
//! i % ring: the host waits only for that slot's previous submission, uploads
//! the frame (queue.write_buffer), records every stage in its own compute pass
//! and submits, so frame i+1 is uploaded while frame i computes. Nothing is
//! read back but the timestamps, unless `--readback` asks for the last
//! stage's full-frame output. Stage times are GPU timestamp queries where the
//! adapter has them (`gpu.report().timestamp_queries`), else serial
//! wall-clock runs of each stage alone; fps is wall-clock throughput of the
//! pipelined loop. All figures are medians over `--frames` after `--warmup`.
//!
//! # Adding a stage
//!
//! A stage is a [`Stage`] plus a builder in [`STAGES`]:
//!
//! ```ignore
//! struct Haar { kernel: Cascade, per_slot: Vec<CascadeBinding> }
//! impl Stage for Haar {
//!     fn record(&self, pass: &mut wgpu::ComputePass<'_>, slot: usize) {
//!         self.kernel.record(pass, &self.per_slot[slot]);
//!     }
//! }
//! fn haar(gpu: &Gpu, ring: &mut Ring) -> anyhow::Result<Box<dyn Stage>> {
//!     // ring.frames[slot]: the slot's input frame; ring.outputs: buffers that
//!     // earlier stages published (e.g. "skin.mask"), one per slot.
//!     ...
//! }
//! // in STAGES:
//! ("haar", "Haar cascade over all scales", haar),
//! ```
//!
//! Stages run in the order given by `--stages`; a stage that consumes another's
//! output must come after it (its builder finds it in `ring.outputs`).

use std::collections::HashMap;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use marionette_engine::skin::{Skin, SkinBinding, SkinMask, SkinParams};
use marionette_engine::{AdapterReport, Gpu, GpuFrame, GpuOptions};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Frames measured per size (after the warm-up).
    #[arg(long, default_value_t = 200)]
    frames: usize,
    /// Frames run before measuring.
    #[arg(long, default_value_t = 20)]
    warmup: usize,
    /// Stages to run, in order (see --list).
    #[arg(long, value_delimiter = ',', default_value = "skin")]
    stages: Vec<String>,
    /// Frame sizes WxH.
    #[arg(long, value_delimiter = ',', default_value = "640x480,1280x720,1920x1080")]
    sizes: Vec<String>,
    /// Frames in flight (ring slots).
    #[arg(long, default_value_t = 3)]
    ring: usize,
    /// Also read the last stage's full-frame output back every frame.
    #[arg(long)]
    readback: bool,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// List the stages and exit.
    #[arg(long)]
    list: bool,
    /// Time the whole tracking loop (GPU and CPU twins) instead of stages.
    #[arg(long)]
    tracking: bool,
    /// Pick the adapter whose name contains this (else WGPU_ADAPTER_NAME).
    #[arg(long)]
    adapter: Option<String>,
    /// `--stages haar`: the first frame of this source (a photo, a Y4M,
    /// `synth[:SCRIPT]`, ...), resized to each size (default
    /// ../shared/faces/images/feat_multi_face.png, else `synth`).
    #[arg(long)]
    haar_image: Option<String>,
    /// `--stages haar`: where the frames are saved as PNG for OpenCV's side
    /// (engine/benches/opencv_cascade.py).
    #[arg(long, default_value = "target")]
    haar_save: std::path::PathBuf,
    /// `--stages haar`: frames the CPU twin is timed on (0 = skip it).
    #[arg(long, default_value_t = 5)]
    haar_cpu_frames: usize,
}

/// GPU work recorded once per frame for one ring slot.
pub trait Stage {
    /// Records this stage's dispatches for ring slot `slot` into `pass`.
    fn record(&self, pass: &mut wgpu::ComputePass<'_>, slot: usize);
    /// The full-frame output `--readback` copies back, if the stage has one.
    fn output(&self, _slot: usize) -> Option<&wgpu::Buffer> {
        None
    }
}

/// The frames in flight and what stages publish for later stages.
#[derive(Debug)]
pub struct Ring {
    pub width: u32,
    pub height: u32,
    /// One input frame per slot.
    pub frames: Vec<GpuFrame>,
    /// Buffers published by stages, one per slot, by name (e.g. "skin.mask").
    pub outputs: HashMap<&'static str, Vec<wgpu::Buffer>>,
}

type Builder = fn(&Gpu, &mut Ring) -> anyhow::Result<Box<dyn Stage>>;

/// `--stages haar`: how many times the per-kernel profile runs the
/// detection's passes (each step gives its median).
const HAAR_PROFILE_REPEATS: usize = 7;

/// The registry: (name, what it measures, builder).
pub const STAGES: &[(&str, &str, Builder)] = &[
    ("skin", "YCrCb box + 3x3 open/close -> 0/255 mask (publishes skin.mask)", skin_stage),
    ("skin-box", "YCrCb box only, no morphology (the --raw mask)", skin_box_stage),
];

struct SkinStage {
    skin: Skin,
    masks: Vec<SkinMask>,
    bindings: Vec<SkinBinding>,
}

impl Stage for SkinStage {
    fn record(&self, pass: &mut wgpu::ComputePass<'_>, slot: usize) {
        self.skin.record(pass, &self.bindings[slot]);
    }

    fn output(&self, slot: usize) -> Option<&wgpu::Buffer> {
        Some(self.masks[slot].buffer())
    }
}

fn build_skin(gpu: &Gpu, ring: &mut Ring, params: SkinParams, publish: &'static str) -> anyhow::Result<Box<dyn Stage>> {
    let skin = Skin::new(gpu)?;
    let mut masks = Vec::new();
    let mut bindings = Vec::new();
    for frame in &ring.frames {
        let mask = SkinMask::new(gpu, ring.width, ring.height, &params)?;
        bindings.push(skin.bind(gpu, frame, &mask)?);
        masks.push(mask);
    }
    ring.outputs.insert(publish, masks.iter().map(|m| m.buffer().clone()).collect());
    Ok(Box::new(SkinStage { skin, masks, bindings }))
}

fn skin_stage(gpu: &Gpu, ring: &mut Ring) -> anyhow::Result<Box<dyn Stage>> {
    build_skin(gpu, ring, SkinParams::default(), "skin.mask")
}

fn skin_box_stage(gpu: &Gpu, ring: &mut Ring) -> anyhow::Result<Box<dyn Stage>> {
    build_skin(gpu, ring, SkinParams::default().raw(), "skin.box_mask")
}

#[derive(Debug, serde::Serialize)]
struct StageResult {
    name: String,
    /// Median milliseconds per frame.
    ms: f64,
}

#[derive(Debug, serde::Serialize)]
struct SizeResult {
    width: u32,
    height: u32,
    /// Median CPU milliseconds of the upload call (queue.write_buffer).
    upload_ms: f64,
    stages: Vec<StageResult>,
    /// Median GPU milliseconds from the first stage's start to the last's end (timestamps only).
    gpu_frame_ms: Option<f64>,
    /// Wall-clock throughput of the pipelined loop.
    fps: f64,
    frame_ms: f64,
}

#[derive(Debug, serde::Serialize)]
struct Report<'a> {
    adapter: &'a AdapterReport,
    /// "gpu-timestamps" or "serial-wall-clock".
    stage_timing: &'static str,
    frames: usize,
    warmup: usize,
    ring: usize,
    readback: bool,
    results: Vec<SizeResult>,
}

/// The benches' first line: the adapter, and the CPUs this process may run
/// on (its affinity: `taskset -c 0 marionette bench ...` shows 1), since on
/// a software adapter they are the GPU; and llvmpipe's thread count where
/// it is set (`LP_NUM_THREADS=0`, as `detect --cpus` runs: see
/// `cli::prepare_env`).
pub(super) fn adapter_line(r: &AdapterReport) -> String {
    let cpus = marionette_engine::affinity::allowed_cpus().len();
    let lp = std::env::var("LP_NUM_THREADS").map(|v| format!("; LP_NUM_THREADS={v}")).unwrap_or_default();
    format!("adapter: {} ({}, {}); CPUs available to this process: {cpus}{lp}", r.name, r.backend, r.device_type)
}

pub(super) fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

fn parse_size(s: &str) -> anyhow::Result<(u32, u32)> {
    let (w, h) = s.split_once('x').with_context(|| format!("size {s:?} is not WxH"))?;
    let (w, h): (u32, u32) = (w.parse().with_context(|| format!("size {s:?}"))?, h.parse().with_context(|| format!("size {s:?}"))?);
    if w == 0 || h == 0 {
        bail!("size {s:?} is empty");
    }
    Ok((w, h))
}

/// Host frames standing in for a camera: gradients, noise and skin-coloured
/// patches, different per frame (the kernels' cost does not depend on content).
fn host_frames(w: u32, h: u32, n: usize) -> Vec<Vec<u8>> {
    (0..n)
        .map(|k| {
            let mut state = 0x9e37_79b9u32.wrapping_mul(k as u32 + 1);
            let mut rgb = Vec::with_capacity((w * h * 3) as usize);
            for y in 0..h {
                for x in 0..w {
                    state ^= state << 13;
                    state ^= state >> 17;
                    state ^= state << 5;
                    let blob = (x / 64 + y / 48 + k as u32).is_multiple_of(3);
                    let px = if blob {
                        [200u8.wrapping_add((state & 15) as u8), 140, 110]
                    } else {
                        [(x + k as u32) as u8, (y * 2) as u8, (state >> 8) as u8]
                    };
                    rgb.extend_from_slice(&px);
                }
            }
            rgb
        })
        .collect()
}

struct Slot {
    queries: Option<(wgpu::QuerySet, wgpu::Buffer, wgpu::Buffer)>,
    readback: Option<wgpu::Buffer>,
    pending: Option<(wgpu::SubmissionIndex, mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>)>,
}

fn wait_for(gpu: &Gpu, idx: wgpu::SubmissionIndex) -> anyhow::Result<()> {
    gpu.device()
        .poll(wgpu::PollType::Wait { submission_index: Some(idx), timeout: Some(Duration::from_secs(60)) })
        .map_err(|e| anyhow::anyhow!("GPU poll: {e}"))?;
    gpu.check()?;
    Ok(())
}

fn bench_size(gpu: &Gpu, args: &Args, builders: &[(&str, Builder)], w: u32, h: u32) -> anyhow::Result<SizeResult> {
    let ring_len = args.ring.max(1);
    let mut ring = Ring { width: w, height: h, frames: Vec::new(), outputs: HashMap::new() };
    for _ in 0..ring_len {
        ring.frames.push(GpuFrame::new(gpu, w, h)?);
    }
    let stages: Vec<Box<dyn Stage>> = builders.iter().map(|(_, b)| b(gpu, &mut ring)).collect::<anyhow::Result<_>>()?;
    let host = host_frames(w, h, ring_len + 1);
    let timestamps = gpu.report().timestamp_queries;
    let n_queries = 2 * stages.len() as u32;
    let readback_src = if args.readback { stages.iter().rev().find_map(|s| s.output(0)).map(|b| b.size()) } else { None };
    let mut slots: Vec<Slot> = (0..ring_len)
        .map(|_| Slot {
            queries: timestamps.then(|| {
                let set = gpu.device().create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("bench timestamps"),
                    ty: wgpu::QueryType::Timestamp,
                    count: n_queries,
                });
                let size = u64::from(n_queries) * 8;
                let resolve = gpu.device().create_buffer(&wgpu::BufferDescriptor {
                    label: Some("bench resolve"),
                    size,
                    usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                    mapped_at_creation: false,
                });
                let read = gpu.device().create_buffer(&wgpu::BufferDescriptor {
                    label: Some("bench timestamps read"),
                    size,
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                (set, resolve, read)
            }),
            readback: readback_src.map(|size| {
                gpu.device().create_buffer(&wgpu::BufferDescriptor {
                    label: Some("bench readback"),
                    size,
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                })
            }),
            pending: None,
        })
        .collect();
    let period_ns = f64::from(gpu.queue().get_timestamp_period());
    let total = args.warmup + args.frames;
    let mut upload_ms = Vec::new();
    let mut stage_ms: Vec<Vec<f64>> = vec![Vec::new(); stages.len()];
    let mut frame_gpu_ms = Vec::new();
    let mut start = Instant::now();

    // Collects what slot `s` measured once its submission is done.
    let finish = |slot: &mut Slot, measured: bool, stage_ms: &mut Vec<Vec<f64>>, frame_gpu_ms: &mut Vec<f64>| -> anyhow::Result<()> {
        let Some((idx, rx)) = slot.pending.take() else { return Ok(()) };
        wait_for(gpu, idx)?;
        if let Some((_, _, read)) = &slot.queries {
            rx.recv().context("timestamp map callback")?.map_err(|e| anyhow::anyhow!("map timestamps: {e}"))?;
            let ticks: Vec<u64> = {
                let view = read.slice(..).get_mapped_range().map_err(|e| anyhow::anyhow!("timestamps: {e}"))?;
                bytemuck_u64(&view)
            };
            read.unmap();
            if measured {
                for (k, ms) in stage_ms.iter_mut().enumerate() {
                    ms.push(ticks[2 * k + 1].wrapping_sub(ticks[2 * k]) as f64 * period_ns / 1e6);
                }
                if let (Some(first), Some(last)) = (ticks.first(), ticks.last()) {
                    frame_gpu_ms.push(last.wrapping_sub(*first) as f64 * period_ns / 1e6);
                }
            }
        }
        if let Some(rb) = &slot.readback {
            rb.unmap();
        }
        Ok(())
    };

    let mut measured_flags = vec![false; ring_len];
    let bar = super::progress::frames_bar(Some(total as u64), args.json);
    for i in 0..total {
        bar.inc(1);
        if i == args.warmup {
            start = Instant::now();
        }
        let s = i % ring_len;
        finish(&mut slots[s], measured_flags[s], &mut stage_ms, &mut frame_gpu_ms)?;
        let t = Instant::now();
        ring.frames[s].upload(gpu, &host[i % host.len()])?;
        if i >= args.warmup {
            upload_ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let mut enc = gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("bench frame") });
        for (k, stage) in stages.iter().enumerate() {
            let timestamp_writes = slots[s].queries.as_ref().map(|(set, _, _)| wgpu::ComputePassTimestampWrites {
                query_set: set,
                beginning_of_pass_write_index: Some(2 * k as u32),
                end_of_pass_write_index: Some(2 * k as u32 + 1),
            });
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("bench stage"), timestamp_writes });
            stage.record(&mut pass, s);
        }
        if let Some((set, resolve, read)) = &slots[s].queries {
            enc.resolve_query_set(set, 0..n_queries, resolve, 0);
            enc.copy_buffer_to_buffer(resolve, 0, read, 0, u64::from(n_queries) * 8);
        }
        if let (Some(rb), Some(src)) = (&slots[s].readback, stages.iter().rev().find_map(|st| st.output(s))) {
            enc.copy_buffer_to_buffer(src, 0, rb, 0, rb.size());
        }
        let idx = gpu.queue().submit(Some(enc.finish()));
        let (tx, rx) = mpsc::channel();
        if let Some((_, _, read)) = &slots[s].queries {
            read.slice(..).map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r);
            });
        }
        if let Some(rb) = &slots[s].readback {
            rb.slice(..).map_async(wgpu::MapMode::Read, |_| {});
        }
        slots[s].pending = Some((idx, rx));
        measured_flags[s] = i >= args.warmup;
    }
    for (s, slot) in slots.iter_mut().enumerate() {
        finish(slot, measured_flags[s], &mut stage_ms, &mut frame_gpu_ms)?;
    }
    let wall = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    gpu.check()?;

    // Without timestamps: each stage alone, submitted and waited for.
    if !timestamps {
        for (k, stage) in stages.iter().enumerate() {
            for i in 0..args.frames.clamp(1, 50) {
                let t = Instant::now();
                let mut enc = gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("bench stage") });
                {
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("bench stage"), timestamp_writes: None });
                    stage.record(&mut pass, i % ring_len);
                }
                let idx = gpu.queue().submit(Some(enc.finish()));
                wait_for(gpu, idx)?;
                stage_ms[k].push(t.elapsed().as_secs_f64() * 1e3);
            }
        }
    }

    let fps = args.frames as f64 / wall;
    Ok(SizeResult {
        width: w,
        height: h,
        upload_ms: median(&mut upload_ms),
        stages: builders.iter().zip(stage_ms.iter_mut()).map(|((name, _), ms)| StageResult { name: (*name).to_owned(), ms: median(ms) }).collect(),
        gpu_frame_ms: timestamps.then(|| median(&mut frame_gpu_ms)),
        fps,
        frame_ms: 1e3 / fps,
    })
}

fn bytemuck_u64(bytes: &[u8]) -> Vec<u64> {
    bytes.chunks_exact(8).map(|c| u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])).collect()
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.list {
        for (name, what, _) in STAGES {
            println!("{name:<12} {what}");
        }
        println!("{:<12} {}", "haar", haar::WHAT);
        return Ok(());
    }
    if args.frames == 0 {
        bail!("--frames must be at least 1");
    }
    if args.stages.iter().any(|s| s == "haar") {
        if args.stages.len() > 1 {
            bail!("--stages haar runs on its own (detection reads its candidates back every frame)");
        }
        return haar::run(&args);
    }
    let mut builders = Vec::new();
    for name in &args.stages {
        let (n, _, b) = STAGES
            .iter()
            .find(|(n, _, _)| n == name)
            .with_context(|| format!("no stage {name:?}; stages: {}", STAGES.iter().map(|s| s.0).collect::<Vec<_>>().join(", ")))?;
        builders.push((*n, *b));
    }
    let sizes: Vec<(u32, u32)> = args.sizes.iter().map(|s| parse_size(s)).collect::<anyhow::Result<_>>()?;
    let gpu = Gpu::with_options(&GpuOptions { adapter_name: args.adapter.clone(), ..Default::default() })?;
    if args.tracking {
        return super::bench_track::run(&gpu, &sizes, args.frames, args.warmup, args.json);
    }
    let r = gpu.report();
    let mut results = Vec::new();
    for &(w, h) in &sizes {
        tracing::info!("bench {w}x{h}");
        results.push(bench_size(&gpu, &args, &builders, w, h).with_context(|| format!("bench at {w}x{h}"))?);
    }
    let stage_timing = if r.timestamp_queries { "gpu-timestamps" } else { "serial-wall-clock" };
    if args.json {
        let report = Report { adapter: r, stage_timing, frames: args.frames, warmup: args.warmup, ring: args.ring, readback: args.readback, results };
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    println!("{}", adapter_line(r));
    println!(
        "{} frames after {} warm-up, {} in flight, {}; stage ms: {}; medians",
        args.frames,
        args.warmup,
        args.ring,
        if args.readback { "with full-frame readback" } else { "no readback" },
        if r.timestamp_queries { "GPU timestamps" } else { "each stage alone, wall-clock" }
    );
    let mut header = format!("{:<11} {:>9}", "size", "upload");
    for (name, _) in &builders {
        header.push_str(&format!(" {name:>9}"));
    }
    header.push_str(&format!(" {:>9} {:>9} {:>9}", "gpu/frame", "ms/frame", "fps"));
    println!("{header}");
    for res in &results {
        let mut line = format!("{:<11} {:>9.3}", format!("{}x{}", res.width, res.height), res.upload_ms);
        for st in &res.stages {
            line.push_str(&format!(" {:>9.3}", st.ms));
        }
        let gpu_frame = res.gpu_frame_ms.map_or("-".to_owned(), |v| format!("{v:.3}"));
        line.push_str(&format!(" {gpu_frame:>9} {:>9.3} {:>9.1}", res.frame_ms, res.fps));
        println!("{line}");
    }
    Ok(())
}

/// `--stages haar`: face detection per frame, as `marionette detect` runs it.
///
/// Detection does not fit the ring: every frame ends with a read-back of its
/// candidates and grouping on the host, and the next frame's upload waits
/// for it. So each frame is timed from upload to grouped faces (median over
/// `--frames` after `--warmup`), with the default cascade and OpenCV's
/// parameters (scaleFactor 1.1, minNeighbors 3, minSize 24). Then every
/// kernel runs alone (`GpuCascade::profile_rgb`, the sequence
/// [`HAAR_PROFILE_REPEATS`] times, medians) to say where the time goes; the
/// CPU twin is timed on the same frames for reference.
mod haar {
    use std::time::Instant;

    use anyhow::Context as _;
    use marionette_engine::Gpu;
    use marionette_engine::cascade::{self, Cascade, DetectParams, gpu::GpuCascade};

    use super::{Args, GpuOptions, median, parse_size};

    pub const WHAT: &str = "face detection per frame (default cascade, scaleFactor 1.1, minNeighbors 3, minSize 24); runs alone";

    #[derive(Debug, serde::Serialize)]
    struct HaarResult {
        width: u32,
        height: u32,
        frame: String,
        faces: usize,
        /// Median ms per frame: upload, GPU pyramid + cascade, candidate read-back, grouping.
        gpu_ms: f64,
        /// Median ms per frame of the CPU twin (gray + pyramid + cascade + grouping), single thread.
        cpu_twin_ms: Option<f64>,
        /// The fast mode: the variance floor (`Cascade::with_min_stddev`,
        /// FAST_MIN_STDDEV), GPU and CPU twin, and the search restricted to a
        /// region around the first face (grown by its size each side), GPU.
        fast_gpu_ms: f64,
        fast_cpu_twin_ms: Option<f64>,
        fast_faces: usize,
        roi: Option<cascade::Rect>,
        roi_gpu_ms: Option<f64>,
        roi_faces: usize,
        /// The skin gate (`SkinGate`, FAST_MIN_SKIN) alone and with the
        /// variance floor: (faces, GPU ms, CPU twin ms).
        skin_gate: (usize, f64, Option<f64>),
        skin_and_floor: (usize, f64, Option<f64>),
        /// On a software adapter with two or more CPUs: the same detection
        /// split between one device per CPU (`SplitCascade`): (CPUs, faces,
        /// median ms per frame).
        split: Option<(Vec<usize>, usize, f64)>,
        /// Each kernel alone (ms), and survivors after stage 0 and each stage group.
        profile: Vec<(String, f64)>,
        survivors: Vec<u32>,
    }

    /// Runs `raw` (a detection's raw candidates) `warmup + frames` times,
    /// each grouped as `detectMultiScale` groups them, and times the last
    /// `frames` (detection and grouping): the last faces and the times (ms).
    fn timed_faces(
        args: &Args,
        params: &DetectParams,
        mut raw: impl FnMut() -> anyhow::Result<Vec<cascade::Rect>>,
    ) -> anyhow::Result<(Vec<cascade::Rect>, Vec<f64>)> {
        let (mut faces, mut ms) = (Vec::new(), Vec::with_capacity(args.frames));
        let bar = crate::cli::progress::frames_bar(Some((args.warmup + args.frames) as u64), args.json);
        for i in 0..args.warmup + args.frames {
            bar.inc(1);
            let t = Instant::now();
            faces = cascade::group_rectangles(&raw()?, params.min_neighbors, cascade::GROUP_EPS);
            if i >= args.warmup {
                ms.push(t.elapsed().as_secs_f64() * 1e3);
            }
        }
        bar.finish_and_clear();
        Ok((faces, ms))
    }

    fn frame(args: &Args, w: u32, h: u32) -> anyhow::Result<(Vec<u8>, String)> {
        let default = marionette_engine::testing::shared_dir()
            .map(|d| d.join("faces/images/feat_multi_face.png"))
            .filter(|p| p.is_file())
            .map(|p| p.display().to_string());
        let name = args.haar_image.clone().or(default).unwrap_or_else(|| "synth".to_owned());
        let mut source = marionette_host::source::open_source(&name, &marionette_host::source::SourceOptions::default())?;
        let f = source.next_frame()?.with_context(|| format!("{name} gave no frame"))?;
        let img = image::RgbImage::from_raw(f.width, f.height, f.rgb).with_context(|| format!("{name}: frame size"))?;
        let rgb = image::imageops::resize(&img, w, h, image::imageops::FilterType::Triangle);
        std::fs::create_dir_all(&args.haar_save).with_context(|| format!("cannot create {}", args.haar_save.display()))?;
        let out = args.haar_save.join(format!("haar_bench_{w}x{h}.png"));
        rgb.save(&out).with_context(|| format!("cannot write {}", out.display()))?;
        Ok((rgb.into_raw(), format!("{name} resized to {w}x{h} (saved as {})", out.display())))
    }

    pub fn run(args: &Args) -> anyhow::Result<()> {
        let sizes: Vec<(u32, u32)> = args.sizes.iter().map(|s| parse_size(s)).collect::<anyhow::Result<_>>()?;
        let path = cascade::locate(None, cascade::DEFAULT_CASCADE)?;
        let c = Cascade::from_file(&path)?;
        let params = DetectParams { scale_factor: 1.1, min_neighbors: 3, min_size: (24, 24), max_size: None };
        let options = GpuOptions { adapter_name: args.adapter.clone(), ..Default::default() };
        let gpu = Gpu::with_options(&options)?;
        let mut gc = GpuCascade::new(&gpu, &c)?;
        // One device per core: where the adapter is the CPU, and has two.
        let cpus = marionette_engine::affinity::allowed_cpus();
        let mut split = if gpu.report().is_software() && cpus.len() >= 2 {
            Some(cascade::split::SplitCascade::new(&options, &c, &cpus)?)
        } else {
            None
        };
        let mut results = Vec::new();
        for &(w, h) in &sizes {
            let (rgb, name) = frame(args, w, h)?;
            let (mut faces, mut ms) = timed_faces(args, &params, || Ok(gc.detect_raw_rgb(&gpu, &rgb, w, h, &params)?))?;
            let split_result = match split.as_mut() {
                Some(sc) => {
                    let (split_faces, mut split_ms) = timed_faces(args, &params, || Ok(sc.detect_raw_rgb(&rgb, w, h, &params)?))?;
                    if split_faces.len() != faces.len() {
                        anyhow::bail!("{w}x{h}: the split detection found {} faces, one device {}", split_faces.len(), faces.len());
                    }
                    Some((sc.cpus(), split_faces.len(), median(&mut split_ms)))
                }
                None => None,
            };
            let mut gray = vec![0u8; rgb.len() / 3];
            marionette_engine::pyramid::cpu::rgb_to_gray(&rgb, w, h, &mut gray)?;
            let mut cpu_ms = Vec::new();
            for _ in 0..args.haar_cpu_frames {
                let t = Instant::now();
                let mut g = vec![0u8; rgb.len() / 3];
                marionette_engine::pyramid::cpu::rgb_to_gray(&rgb, w, h, &mut g)?;
                let cpu_faces = cascade::cpu::detect(&c, &g, w, h, &params)?;
                cpu_ms.push(t.elapsed().as_secs_f64() * 1e3);
                if cpu_faces.len() != faces.len() {
                    anyhow::bail!("{w}x{h}: the CPU twin found {} faces, the GPU {}", cpu_faces.len(), faces.len());
                }
            }
            // The fast mode: a variance floor, then a region of interest.
            let fc = c.with_min_stddev(cascade::FAST_MIN_STDDEV)?;
            let mut fgc = GpuCascade::new(&gpu, &fc)?;
            let (fast_faces, mut fast_ms) = timed_faces(args, &params, || Ok(fgc.detect_raw_rgb(&gpu, &rgb, w, h, &params)?))?;
            let mut fast_cpu_ms = Vec::new();
            for _ in 0..args.haar_cpu_frames {
                let t = Instant::now();
                let mut g = vec![0u8; rgb.len() / 3];
                marionette_engine::pyramid::cpu::rgb_to_gray(&rgb, w, h, &mut g)?;
                cascade::cpu::detect(&fc, &g, w, h, &params)?;
                fast_cpu_ms.push(t.elapsed().as_secs_f64() * 1e3);
            }
            // The GPU's candidate order varies (atomic appends): pick the same face every run.
            faces.sort_unstable();
            let roi = faces.first().and_then(|f| cascade::search_region(*f, 1.0, w, h));
            let (roi_faces, mut roi_ms) = match roi {
                Some(r) => {
                    let sub = cascade::crop(&rgb, w, 3, r)?;
                    let (found, ms) =
                        timed_faces(args, &params, || Ok(gc.detect_raw_rgb(&gpu, &sub, r[2] as u32, r[3] as u32, &params)?))?;
                    (found.len(), ms)
                }
                None => (0, Vec::new()),
            };
            // The skin gate, alone and with the variance floor.
            let gate = cascade::SkinGate::new(cascade::FAST_MIN_SKIN)?;
            let gated = |cascade: &Cascade, gc: &mut GpuCascade| -> anyhow::Result<(usize, f64, Option<f64>)> {
                gc.set_skin_gate(&gpu, Some(gate))?;
                let (found, mut ms) = timed_faces(args, &params, || Ok(gc.detect_raw_rgb(&gpu, &rgb, w, h, &params)?))?;
                let n = found.len();
                gc.set_skin_gate(&gpu, None)?;
                let mut cpu = Vec::new();
                for _ in 0..args.haar_cpu_frames {
                    let t = Instant::now();
                    let raw = cascade::cpu::detect_raw_rgb_gated(cascade, &rgb, w, h, &params, &gate)?;
                    let cn = cascade::group_rectangles(&raw, params.min_neighbors, cascade::GROUP_EPS).len();
                    cpu.push(t.elapsed().as_secs_f64() * 1e3);
                    if cn != n {
                        anyhow::bail!("{w}x{h} skin gate: the CPU twin found {cn} faces, the GPU {n}");
                    }
                }
                Ok((n, median(&mut ms), (!cpu.is_empty()).then(|| median(&mut cpu))))
            };
            let skin_gate = gated(&c, &mut gc)?;
            let skin_and_floor = gated(&fc, &mut fgc)?;
            let prof = gc.profile_rgb(&gpu, &rgb, w, h, &params, super::HAAR_PROFILE_REPEATS)?;
            results.push(HaarResult {
                width: w,
                height: h,
                frame: name,
                faces: faces.len(),
                gpu_ms: median(&mut ms),
                cpu_twin_ms: (!cpu_ms.is_empty()).then(|| median(&mut cpu_ms)),
                fast_gpu_ms: median(&mut fast_ms),
                fast_cpu_twin_ms: (!fast_cpu_ms.is_empty()).then(|| median(&mut fast_cpu_ms)),
                fast_faces: fast_faces.len(),
                roi,
                roi_gpu_ms: roi.map(|_| median(&mut roi_ms)),
                roi_faces,
                skin_gate,
                skin_and_floor,
                split: split_result,
                profile: prof.steps,
                survivors: prof.survivors,
            });
        }
        let r = gpu.report();
        if args.json {
            println!("{}", serde_json::json!({ "adapter": r, "stage": "haar", "frames": args.frames, "warmup": args.warmup, "results": results }));
            return Ok(());
        }
        println!("{}", super::adapter_line(r));
        println!("haar: {}; {} frames after {} warm-up, medians", WHAT, args.frames, args.warmup);
        for res in &results {
            println!("{}x{}: {}", res.width, res.height, res.frame);
            let cpu = res.cpu_twin_ms.map_or("-".to_owned(), |v| format!("{v:.1}"));
            println!(
                "  {} faces; GPU {:.1} ms/frame ({:.1} fps); CPU twin (1 thread) {cpu} ms/frame",
                res.faces,
                res.gpu_ms,
                1e3 / res.gpu_ms
            );
            if let Some((cpus, n, ms)) = &res.split {
                println!("  split, one device per CPU ({cpus:?}): {n} faces; GPU {ms:.1} ms/frame ({:.1} fps)", 1e3 / ms);
            }
            let fcpu = res.fast_cpu_twin_ms.map_or("-".to_owned(), |v| format!("{v:.1}"));
            println!(
                "  fast mode (min stddev {}): {} faces; GPU {:.1} ms/frame; CPU twin {fcpu} ms/frame",
                cascade::FAST_MIN_STDDEV,
                res.fast_faces,
                res.fast_gpu_ms
            );
            if let (Some(r), Some(ms)) = (res.roi, res.roi_gpu_ms) {
                println!("  region of interest {r:?} around the first face: {} faces; GPU {ms:.1} ms/frame", res.roi_faces);
            }
            for (what, (n, ms, cpu)) in [("skin gate", res.skin_gate), ("skin gate + min stddev", res.skin_and_floor)] {
                let cpu = cpu.map_or("-".to_owned(), |v| format!("{v:.1}"));
                println!(
                    "  {what} (min skin {}): {n} faces; GPU {ms:.1} ms/frame; CPU twin {cpu} ms/frame",
                    cascade::FAST_MIN_SKIN
                );
            }
            println!("  each kernel alone (ms, wall clock, median of {} runs):", super::HAAR_PROFILE_REPEATS);
            for (step, ms) in &res.profile {
                println!("    {ms:>9.2}  {step}");
            }
            println!("  survivors after stage 0 and each stage group: {:?}", res.survivors);
        }
        Ok(())
    }
}
