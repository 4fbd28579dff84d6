//! `marionette track [SOURCE]`: the main job. Tracks the head and both
//! hands and, with `--calib`, puts them in the world frame and the
//! marionette control space. Without SOURCE it reads the camera
//! `/dev/video0` when the `camera` feature is built and one is attached,
//! else the embedded synthetic performer.

use std::io::Write;
use std::time::Instant;

use anyhow::Context;
use marionette_host::imu::gravity::{GravityConfig, GravityFilter};
use marionette_host::imu::ImuSpec;
use marionette_host::pipeline::{LiveImu, Pipeline, Projection, Tilt};
use marionette_host::source::{SourceOptions, frames, open_source, parse_size};
use marionette_host::track::faces;
use marionette_host::track::perception::{CpuPerception, FaceFinder, GpuPerception, SkinBlobFaces};
use marionette_host::track::tracker::{Perception, Tracker, TrackerConfig};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Frame source: image, directory, .y4m, `-` (raw RGB24 on stdin),
    /// /dev/videoN, or `synth[:SCRIPT]`. Default: /dev/video0 if attached
    /// (built with `--features camera`), else the synthetic performer.
    source: Option<String>,
    /// Frame size of a raw stdin stream, WxH.
    #[arg(long)]
    size: Option<String>,
    /// Frame rate of a raw stream or a directory.
    #[arg(long)]
    fps: Option<f64>,
    /// Print one JSON line per frame (else a progress summary on stderr).
    #[arg(long)]
    json: bool,
    /// Calibration TOML: adds "world" and "mcs" to every line.
    #[arg(long)]
    calib: Option<std::path::PathBuf>,
    /// IMU: a log file (CSV t,ax,ay,az,gx,gy,gz) or serial:PATH[:BAUD[:PROTO]].
    #[arg(long, requires = "calib")]
    imu: Option<String>,
    /// Stop after this many frames.
    #[arg(long)]
    frames: Option<u64>,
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
    /// Run on this CPU core only, the GPU device's threads too (a software
    /// adapter on a machine whose cores hand work over slowly; see the
    /// README's "One core or two"). Like `taskset -c N`.
    #[arg(long)]
    pin_cpu: Option<usize>,
}

fn default_source() -> String {
    if cfg!(feature = "camera") && std::path::Path::new("/dev/video0").exists() {
        "/dev/video0".into()
    } else {
        "synth".into()
    }
}

fn face_finder(args: &Args) -> anyhow::Result<Box<dyn FaceFinder>> {
    if args.skin_faces {
        return Ok(Box::new(SkinBlobFaces));
    }
    Ok(faces::face_finder(args.cascade.as_deref())?)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let spec = args.source.clone().unwrap_or_else(default_source);
    let options = SourceOptions { size: args.size.as_deref().map(parse_size).transpose()?, fps: args.fps };
    let mut source = open_source(&spec, &options)?;
    let (w, h) = (source.width(), source.height());
    let projection = match &args.calib {
        None => None,
        Some(path) => {
            let calibration = marionette_calib::Calibration::load(path)?;
            let tilt = match &args.imu {
                None => Tilt::Fixed,
                Some(imu) => {
                    let spec = marionette_host::imu::serial::parse_spec(imu)?;
                    let mut src = marionette_host::imu::serial::ImuSource::open(&spec, Instant::now())?;
                    match spec {
                        // A log arrives whole, on the video's clock: filter it
                        // once and look up each frame's time.
                        ImuSpec::Log(_) => {
                            let samples = src.drain()?;
                            let filter = GravityFilter::from_log(&samples, GravityConfig::default(), calibration.camera_from_imu)?;
                            Tilt::Gravity(Box::new(filter))
                        }
                        // A port streams: each frame takes what has arrived.
                        ImuSpec::Serial(_) => {
                            let filter = GravityFilter::new(GravityConfig::default(), calibration.camera_from_imu)?;
                            Tilt::Live(Box::new(LiveImu::new(src, filter)))
                        }
                    }
                }
            };
            Some(Projection::new(calibration, tilt))
        }
    };
    let tracker = Tracker::new(w, h, TrackerConfig::default());
    // Pinned before the device is made: its driver threads inherit it.
    if let Some(cpu) = args.pin_cpu {
        marionette_engine::affinity::pin_current_thread(cpu)?;
    }
    if args.cpu {
        let p = CpuPerception::new(face_finder(&args)?);
        drive(Pipeline { tracker, perception: p, projection }, &mut *source, &args, &spec)
    } else {
        let gpu = marionette_engine::Gpu::new()?;
        let p = GpuPerception::new(&gpu, w, h, face_finder(&args)?)?;
        drive(Pipeline { tracker, perception: p, projection }, &mut *source, &args, &spec)
    }
}

fn drive<P: Perception>(
    mut pipeline: Pipeline<P>,
    source: &mut dyn marionette_host::source::FrameSource,
    args: &Args,
    spec: &str,
) -> anyhow::Result<()> {
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let start = Instant::now();
    let mut n = 0u64;
    // Files and streams are read one frame ahead so the GPU can start on it;
    // a live camera is not (that would wait a frame period for the next one).
    let live = spec.starts_with("/dev/video");
    let mut frames = frames(source);
    // A frame read ahead, or the error reading it (reported after the frame
    // before it is out: nothing is lost).
    let mut next = if live { None } else { frames.next() };
    loop {
        if args.frames.is_some_and(|max| n >= max) {
            break;
        }
        let Some(frame) = next.take().or_else(|| frames.next()) else { break };
        let frame = frame?;
        if !live && args.frames.is_none_or(|max| n + 1 < max) {
            next = frames.next();
        }
        let ahead = next.as_ref().and_then(|r| r.as_ref().ok());
        let line = pipeline.process_ahead(&frame, ahead).with_context(|| format!("{spec}: frame {}", frame.index))?;
        if args.json {
            serde_json::to_writer(&mut out, &line)?;
            out.write_all(b"\n")?;
        }
        n += 1;
    }
    out.flush()?;
    let secs = start.elapsed().as_secs_f64();
    if !args.json {
        eprintln!("{spec}: {n} frames in {secs:.2} s ({:.1} frames/s)", n as f64 / secs.max(1e-9));
    }
    Ok(())
}
