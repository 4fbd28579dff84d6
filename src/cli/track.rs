//! `marionette track [SOURCE]`: the main job. Tracks the head and both
//! hands and, with `--calib`, puts them in the world frame and the
//! marionette control space. Without SOURCE it reads the camera
//! `/dev/video0` when the `camera` feature is built and one is attached,
//! else the embedded synthetic performer.

use std::io::Write;
use std::time::Instant;

use anyhow::Context;
use marionette_host::embed::Pipeline;
use marionette_host::Frame;
use marionette_host::faces::{Gate, Godfathers};
use marionette_host::source::{FrameSource, ReadAhead, SourceOptions, open_source, parse_size};

use super::defaults::Machine;
use super::progress;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub input: Input,
    /// Print one JSON line per frame (else a progress summary on stderr).
    #[arg(long)]
    json: bool,
}

/// The source, the calibration and the engine: what `track`, `gestures` and `run` share.
#[derive(Debug, clap::Args)]
pub struct Input {
    /// Frame source: image, directory, .y4m, a video file (.mp4, .mkv, ...;
    /// through ffmpeg on PATH), `-` (Y4M on stdin, else raw RGB24 with
    /// --size), /dev/videoN, or `synth[:SCRIPT]`. Default: /dev/video0 if attached
    /// (built with `--features camera`), else the synthetic performer.
    pub source: Option<String>,
    /// Frame size of a raw stdin stream, WxH.
    #[arg(long)]
    size: Option<String>,
    /// Frame rate of a raw stream or a directory.
    #[arg(long)]
    fps: Option<f64>,
    /// Calibration TOML: adds "world" and "mcs" to every line.
    #[arg(long)]
    pub calib: Option<std::path::PathBuf>,
    /// IMU: a log file (CSV t,ax,ay,az,gx,gy,gz) or serial:PATH[:BAUD[:PROTO]].
    #[arg(long, requires = "calib")]
    imu: Option<String>,
    /// Stop after this many frames.
    #[arg(long)]
    pub frames: Option<u64>,
    /// Run the engine's CPU twins instead of the GPU.
    #[arg(long)]
    cpu: bool,
    /// Face cascade XML (a path, or a file name in /usr/share/opencv4/haarcascades);
    /// else $MARIONETTE_CASCADE, else haarcascade_frontalface_default.xml.
    #[arg(long)]
    cascade: Option<std::path::PathBuf>,
    /// Find the face as the highest face-shaped skin blob instead of with the
    /// Haar cascade (the fallback when no cascade file is installed).
    #[arg(long)]
    skin_faces: bool,
    /// Run the tracker and its device on this CPU core only, and decode on
    /// the others. The default on a software adapter with several cores
    /// pins to the first allowed core (docs/performance.md).
    #[arg(long, conflicts_with = "no_pin")]
    pin_cpu: Option<usize>,
    /// Never pin: the tracker and the device's threads run on any core.
    #[arg(long)]
    no_pin: bool,
    /// Godfather database (`marionette faces enrol`): each line gains
    /// "person", who the tracked face is.
    #[arg(long)]
    godfathers: Option<std::path::PathBuf>,
    /// Hands, and so gestures, only for a recognised godfather.
    #[arg(long, requires = "godfathers")]
    godfathers_only: bool,
    /// Name a face under this distance instead of the database's calibrated threshold.
    #[arg(long, requires = "godfathers")]
    godfather_threshold: Option<f64>,
}

impl Input {
    /// Whether the tracker may be pinned to one core: asked for with
    /// `--pin-cpu`, or left to the default.
    pub fn may_pin(&self) -> bool {
        self.pin_cpu.is_some() || !(self.cpu || self.no_pin)
    }
}

/// Where the tracker and the decoder run.
#[derive(Debug)]
struct Placement {
    /// The core the tracker and its device are pinned to.
    tracker: Option<usize>,
    /// Whether frames are decoded on a thread of their own, and its core.
    decoder: Option<Option<usize>>,
}

/// The placement no flag says (see `super::defaults`): on a software
/// adapter with several cores, the tracker and its device on the first
/// core and decoding on the second; elsewhere decoding on a thread of its
/// own wherever there is a second core. A live camera is read as its
/// frames come, on the tracker's thread.
fn placement(args: &Input, live: bool) -> anyhow::Result<Placement> {
    let cpus = marionette_engine::affinity::allowed_cpus();
    let decoder_core = |tracker: usize| cpus.iter().copied().find(|&c| c != tracker);
    let threaded = !live && cpus.len() > 1;
    if let Some(core) = args.pin_cpu {
        tracing::info!("tracker pinned to CPU {core} (--pin-cpu)");
        return Ok(Placement { tracker: Some(core), decoder: threaded.then(|| decoder_core(core)) });
    }
    if args.cpu || args.no_pin {
        return Ok(Placement { tracker: None, decoder: threaded.then_some(None) });
    }
    let machine = Machine::probe(&marionette_engine::GpuOptions::default())?;
    if machine.software_multicore() {
        let core = machine.cpus[0];
        let decoder = threaded.then(|| decoder_core(core));
        tracing::info!(
            "{} is a software adapter: tracker and device pinned to CPU {core}, decoding on {} (LP_NUM_THREADS={}); --no-pin to leave them free",
            machine.adapter,
            decoder.flatten().map_or_else(|| "the same thread".to_owned(), |c| format!("CPU {c}")),
            Machine::lp_threads()
        );
        return Ok(Placement { tracker: Some(core), decoder });
    }
    tracing::info!(
        "{} ({}): no pinning; decoding on {}",
        machine.adapter,
        if machine.software { "software, one core" } else { "hardware" },
        if threaded { "a thread of its own" } else { "the tracker's thread" }
    );
    Ok(Placement { tracker: None, decoder: threaded.then_some(None) })
}

fn default_source() -> String {
    if cfg!(feature = "camera") && std::path::Path::new("/dev/video0").exists() {
        "/dev/video0".into()
    } else {
        "synth".into()
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let opened = open(&args.input, default_source(), None)?;
    let json = args.json;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let done = drive(opened, args.input.frames, json, |line, _| {
        if json {
            serde_json::to_writer(&mut out, line)?;
            out.write_all(b"\n")?;
        }
        Ok(())
    });
    // What was tracked is out before any error is reported.
    out.flush()?;
    done
}

/// A pipeline and its source, opened.
pub struct Opened {
    pub pipeline: Pipeline,
    /// With `--godfathers`: who the tracked person is.
    pub gate: Option<Gate>,
    pub source: Box<dyn FrameSource>,
    pub spec: String,
    pub live: bool,
}

/// Opens the source (`default` without one) and builds the pipeline;
/// `calibration` when the caller made one (the synthetic performer's own).
pub fn open(
    args: &Input,
    default: String,
    calibration: Option<marionette_calib::Calibration>,
) -> anyhow::Result<Opened> {
    let spec = args.source.clone().unwrap_or(default);
    let options = SourceOptions { size: args.size.as_deref().map(parse_size).transpose()?, fps: args.fps };
    let live = spec.starts_with("/dev/video");
    let place = placement(args, live)?;
    let source: Box<dyn FrameSource> = match place.decoder {
        Some(core) => Box::new(ReadAhead::spawn(&spec, &options, core)?),
        None => open_source(&spec, &options)?,
    };
    let (w, h) = (source.width(), source.height());
    let mut builder = Pipeline::builder().skin_faces(args.skin_faces);
    if let Some(path) = &args.calib {
        builder = builder.calibration_file(path);
    } else if let Some(c) = calibration {
        builder = builder.calibration(c);
    }
    if let Some(imu) = &args.imu {
        builder = builder.imu(imu);
    }
    if let Some(cascade) = &args.cascade {
        builder = builder.cascade(cascade);
    }
    // Pinned before the device is made: its driver threads inherit it.
    if let Some(cpu) = place.tracker {
        marionette_engine::affinity::pin_current_thread(cpu)?;
    }
    let pipeline = if args.cpu {
        builder.build_cpu(w, h)?
    } else {
        builder.build(&marionette_engine::Gpu::new()?, w, h)?
    };
    let gate = match &args.godfathers {
        Some(path) => {
            let db = Godfathers::open(path).with_context(|| format!("--godfathers {}", path.display()))?;
            tracing::info!("godfathers: {} ({} people){}", path.display(), db.people().len(), if args.godfathers_only { ", hands only for them" } else { "" });
            Some(Gate::new(db, args.godfather_threshold, args.godfathers_only)?)
        }
        None => None,
    };
    Ok(Opened { pipeline, gate, source, spec, live })
}

/// Runs every frame (up to `max`) through the pipeline and hands each line
/// to `each`; a progress bar unless `quiet`, and the rate at the end.
pub fn drive(
    opened: Opened,
    max: Option<u64>,
    quiet: bool,
    mut each: impl FnMut(&marionette_host::track::TrackLine, &Pipeline) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let Opened { mut pipeline, mut gate, mut source, spec, live } = opened;
    let source = &mut *source;
    let max = max.unwrap_or(u64::MAX);
    let bar = progress::frames_bar(source.len_hint().map(|n| n.min(max)), quiet);
    let start = Instant::now();
    let mut n = 0u64;
    // Two frames whose buffers are reused: this one and the one read ahead
    // (files and streams are read one frame ahead so the GPU can start on
    // it; a live camera is not, that would wait a frame period).
    let mut frame = Frame::default();
    let mut ahead = Frame::default();
    let mut have = n < max && source.read_into(&mut frame)?;
    while have {
        // The error reading the next frame is reported after this frame is
        // out: nothing is lost.
        let mut failed = None;
        let mut have_ahead = false;
        if !live && n + 1 < max {
            match source.read_into(&mut ahead) {
                Ok(b) => have_ahead = b,
                Err(e) => failed = Some(e),
            }
        }
        let mut line = pipeline
            .process_ahead(&frame, have_ahead.then_some(&ahead))
            .with_context(|| format!("{spec}: frame {}", frame.index))?;
        if let Some(g) = gate.as_mut() {
            g.apply(&mut line, &frame, pipeline.tracker().face_now()).with_context(|| format!("{spec}: frame {}: face recognition", frame.index))?;
        }
        each(&line, &pipeline)?;
        n += 1;
        bar.inc(1);
        if let Some(e) = failed {
            return Err(e.into());
        }
        if live {
            have = n < max && source.read_into(&mut frame)?;
        } else {
            std::mem::swap(&mut frame, &mut ahead);
            have = have_ahead;
        }
    }
    bar.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    let summary = format!("{spec}: {n} frames in {secs:.2} s ({:.1} frames/s)", n as f64 / secs.max(1e-9));
    if quiet {
        tracing::info!("{summary}");
    } else {
        eprintln!("{summary}");
    }
    Ok(())
}
