//! `marionette detect INPUT...`: OpenCV-compatible Haar/LBP face detection
//! on any frame source (images, directories, Y4M, video files, raw streams,
//! cameras, the synthetic performer). On the GPU the whole detection runs there: one
//! frame upload, gray, scale pyramid, integrals and cascade, and only the
//! candidate list comes back.

use std::path::PathBuf;

use anyhow::Context;
use marionette_engine::cascade::{self, Cascade, DetectParams, gpu::GpuCascade, split::SplitCascade};
use marionette_engine::{Gpu, GpuOptions};
use marionette_host::source::{SourceOptions, frames, open_source, parse_size};

use marionette_host::track::tracker::Rect;
use marionette_host::track::turn;

use super::defaults::Machine;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Frame sources: images (PNG or JPEG), directories of numbered frames,
    /// .y4m, video files (.mp4, .mkv, .avi, .mov, ...; through ffmpeg on
    /// PATH), .rgb/.raw (with --size), `-` (Y4M on stdin, else raw RGB24
    /// with --size), /dev/videoN, `synth[:SCRIPT]`.
    #[arg(required = true)]
    inputs: Vec<String>,
    /// Frame size of raw streams, WxH.
    #[arg(long)]
    size: Option<String>,
    /// Frame rate of raw streams and directories.
    #[arg(long)]
    fps: Option<f64>,
    /// Stop each source after this many frames.
    #[arg(long)]
    frames: Option<u64>,
    /// Cascade XML (a path, or a file name in /usr/share/opencv4/haarcascades);
    /// else $MARIONETTE_CASCADE, else haarcascade_frontalface_default.xml.
    #[arg(long)]
    cascade: Option<PathBuf>,
    /// How much the image shrinks between scales (OpenCV's scaleFactor).
    #[arg(long, default_value_t = 1.1)]
    scale_factor: f64,
    /// Neighbours a group needs (0 = raw candidates, ungrouped).
    #[arg(long, default_value_t = 3)]
    min_neighbors: u32,
    /// Smallest face side in pixels.
    #[arg(long, default_value_t = 24)]
    min_size: u32,
    /// Largest face side in pixels (default: the image).
    #[arg(long)]
    max_size: Option<u32>,
    /// Fast mode: also reject windows whose standard deviation is below
    /// this many gray levels (default with --fast: FAST_MIN_STDDEV).
    #[arg(long)]
    min_stddev: Option<f64>,
    /// Fast mode: also reject windows with less than this share of skin
    /// pixels (0..1; default with --fast: FAST_MIN_SKIN). For colour cameras.
    #[arg(long)]
    min_skin: Option<f64>,
    /// Fast mode with the default variance floor and skin gate.
    #[arg(long)]
    fast: bool,
    /// Search only this region X,Y,W,H (grown by its size on every side),
    /// e.g. around a face predicted from the previous frame.
    #[arg(long, value_parser = parse_rect)]
    roi: Option<cascade::Rect>,
    /// Evaluate the cascade on the CPU twin instead of the GPU.
    #[arg(long)]
    cpu: bool,
    /// Pick the GPU adapter whose name contains this.
    #[arg(long)]
    adapter: Option<String>,
    /// Split each detection between one device per listed CPU, e.g. 0,1
    /// (`SplitCascade`, the same faces). The default on a software adapter
    /// with several cores, over all of them (docs/performance.md); not with
    /// the skin gate.
    #[arg(long, value_delimiter = ',', conflicts_with = "no_split")]
    cpus: Option<Vec<usize>>,
    /// One device for each detection, even on a software adapter with
    /// several cores.
    #[arg(long)]
    no_split: bool,
    /// Also search the frame turned by these angles (degrees; positive
    /// finds faces whose top leans to the image's right), e.g. 10,-10,20,-20:
    /// faces of tilted heads or a rolled camera, their boxes turned back.
    /// Turned frames show the cascade more false faces: raise
    /// --min-neighbors (the tracker's turned searches use 10). Off, the
    /// faces are OpenCV's.
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    rotations: Option<Vec<f64>>,
    /// One JSON line per image or frame: {"image", "frame", "faces": [[x, y, w, h], ...]}
    /// (and "angles", with --rotations).
    #[arg(long)]
    json: bool,
}

/// Where the cascade runs: one device, one device per CPU (`--cpus`), or
/// the CPU twin (`--cpu`).
#[expect(clippy::large_enum_variant, reason = "one value for the whole run, made once")]
pub(super) enum Detector {
    Gpu(Gpu, GpuCascade),
    Split(SplitCascade),
    Cpu,
}

#[derive(serde::Serialize)]
struct Line<'a> {
    image: &'a str,
    frame: u64,
    faces: &'a [cascade::Rect],
    /// With `--rotations`: the turn each face was found at, degrees.
    #[serde(skip_serializing_if = "Option::is_none")]
    angles: Option<&'a [f64]>,
}

impl Args {
    /// Whether each detection may be split between devices: asked for with
    /// `--cpus`, or left to the default.
    pub fn may_split(&self) -> bool {
        self.cpus.is_some() || !(self.cpu || self.no_split || self.gated())
    }

    /// Whether the skin gate is on, which the split does not run.
    fn gated(&self) -> bool {
        self.fast || self.min_skin.is_some()
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let path = cascade::locate(args.cascade.as_deref(), cascade::DEFAULT_CASCADE)?;
    let mut c = Cascade::from_file(&path)?;
    if let Some(sd) = args.min_stddev.or(args.fast.then_some(cascade::FAST_MIN_STDDEV)) {
        c = c.with_min_stddev(sd)?;
    }
    let params = DetectParams {
        scale_factor: args.scale_factor,
        min_neighbors: args.min_neighbors,
        min_size: (args.min_size, args.min_size),
        max_size: args.max_size.map(|m| (m, m)),
    };
    let gate = args.min_skin.or(args.fast.then_some(cascade::FAST_MIN_SKIN)).map(cascade::SkinGate::new).transpose()?;
    let options = GpuOptions { adapter_name: args.adapter.clone(), ..Default::default() };
    let mut detector = match (&args.cpus, args.cpu) {
        (Some(_), true) => anyhow::bail!("--cpus splits the GPU detection; it does not go with --cpu"),
        (Some(_), false) if gate.is_some() => anyhow::bail!("--cpus does not go with the skin gate (--fast or --min-skin)"),
        (Some(cpus), false) => Detector::Split(SplitCascade::new(&options, &c, cpus)?),
        (None, false) => match default_split(&args, &options)? {
            Some(cpus) => Detector::Split(SplitCascade::new(&options, &c, &cpus)?),
            None => {
                let gpu = Gpu::with_options(&options)?;
                let mut gc = GpuCascade::new(&gpu, &c)?;
                gc.set_skin_gate(&gpu, gate)?;
                Detector::Gpu(gpu, gc)
            }
        },
        (None, true) => Detector::Cpu,
    };
    let options = SourceOptions { size: args.size.as_deref().map(parse_size).transpose()?, fps: args.fps };
    for input in &args.inputs {
        let mut source = open_source(input, &options)?;
        let max = args.frames.map_or(usize::MAX, |m| usize::try_from(m).unwrap_or(usize::MAX));
        for frame in frames(&mut *source).take(max) {
            let frame = frame?;
            let (fw, fh) = (frame.width, frame.height);
            let region = match args.roi {
                Some(r) => cascade::search_region(r, 1.0, fw, fh),
                None => Some([0, 0, fw as i32, fh as i32]),
            };
            // Each face with the turn it was found at (0: upright) and its
            // raw candidates (the strength of its group).
            let mut faces: Vec<(cascade::Rect, f64, usize)> = Vec::new();
            if let Some(region) = region {
                let whole = region == [0, 0, fw as i32, fh as i32];
                let (w, h) = (region[2] as u32, region[3] as u32);
                let rgb: std::borrow::Cow<'_, [u8]> =
                    if whole { (&frame.rgb[..]).into() } else { cascade::crop(&frame.rgb, fw, 3, region)?.into() };
                let at = || format!("{input} frame {}", frame.index);
                let raw = detector.raw(&c, gate.as_ref(), &rgb, w, h, &params).with_context(at)?;
                for g in cascade::group_rectangles(&raw, params.min_neighbors, cascade::GROUP_EPS) {
                    let n = if args.rotations.is_some() { strength(&raw, &g) } else { 0 };
                    faces.push(([g[0] + region[0], g[1] + region[1], g[2], g[3]], 0.0, n));
                }
                let mut turned = Vec::new();
                for &deg in args.rotations.iter().flatten().filter(|&&d| d != 0.0) {
                    turn::turn(&rgb, w, h, 3, deg, &mut turned)?;
                    let raw = detector.raw(&c, gate.as_ref(), &turned, w, h, &params).with_context(at)?;
                    for g in cascade::group_rectangles(&raw, params.min_neighbors, cascade::GROUP_EPS) {
                        let n = strength(&raw, &g);
                        let r = turn::unturn(Rect::new(g[0], g[1], g[2], g[3]), w, h, deg);
                        let f = [r.x + region[0], r.y + region[1], r.width, r.height];
                        // One face found at several turns is kept at the
                        // turn whose group is the strongest.
                        match faces.iter_mut().find(|(k, _, _)| same_face(k, &f)) {
                            Some(kept) if kept.2 < n => *kept = (f, deg, n),
                            Some(_) => {}
                            None => faces.push((f, deg, n)),
                        }
                    }
                }
            }
            faces.sort_unstable_by_key(|f| f.0);
            let (boxes, angles): (Vec<cascade::Rect>, Vec<f64>) = faces.into_iter().map(|(f, deg, _)| (f, deg)).unzip();
            if args.json {
                let angles = args.rotations.is_some().then_some(&angles[..]);
                println!("{}", serde_json::to_string(&Line { image: input, frame: frame.index, faces: &boxes, angles })?);
            } else {
                println!("{input} frame {}: {} face(s)", frame.index, boxes.len());
                for (f, deg) in boxes.iter().zip(&angles) {
                    let turned = if *deg == 0.0 { String::new() } else { format!(" (turned {deg} degrees)") };
                    println!("  x {} y {} w {} h {}{turned}", f[0], f[1], f[2], f[3]);
                }
            }
        }
    }
    Ok(())
}

/// How many raw candidates a grouped face stands for (OpenCV's neighbours).
fn strength(raw: &[cascade::Rect], face: &cascade::Rect) -> usize {
    raw.iter().filter(|r| cascade::similar(r, face, cascade::GROUP_EPS)).count()
}

/// Whether two boxes are one face: sizes within a factor 1.5 and each
/// one's centre inside the other.
fn same_face(a: &cascade::Rect, b: &cascade::Rect) -> bool {
    let inside = |p: &cascade::Rect, q: &cascade::Rect| {
        let (cx, cy) = (2 * p[0] + p[2], 2 * p[1] + p[3]);
        cx >= 2 * q[0] && cx <= 2 * (q[0] + q[2]) && cy >= 2 * q[1] && cy <= 2 * (q[1] + q[3])
    };
    let similar = 2 * a[2].max(b[2]) <= 3 * a[2].min(b[2]);
    similar && inside(a, b) && inside(b, a)
}

impl Detector {
    /// The raw candidates of one image.
    pub(super) fn raw(
        &mut self,
        c: &Cascade,
        gate: Option<&cascade::SkinGate>,
        rgb: &[u8],
        w: u32,
        h: u32,
        params: &DetectParams,
    ) -> anyhow::Result<Vec<cascade::Rect>> {
        Ok(match self {
            Detector::Split(sc) => sc.detect_raw_rgb(rgb, w, h, params)?,
            Detector::Gpu(gpu, gc) => gc.detect_raw_rgb(gpu, rgb, w, h, params)?,
            Detector::Cpu if let Some(gate) = gate => cascade::cpu::detect_raw_rgb_gated(c, rgb, w, h, params, gate)?,
            Detector::Cpu => {
                let mut gray = vec![0u8; (w * h) as usize];
                marionette_engine::pyramid::cpu::rgb_to_gray(rgb, w, h, &mut gray)?;
                cascade::cpu::detect_raw(c, &gray, w, h, params)?
            }
        })
    }
}

/// The CPUs to split each detection between when no flag says: all of them
/// on a software adapter with several cores, else none (one device).
fn default_split(args: &Args, options: &GpuOptions) -> anyhow::Result<Option<Vec<usize>>> {
    if !args.may_split() {
        tracing::info!("one device: {}", if args.no_split { "--no-split" } else { "the skin gate runs on one device" });
        return Ok(None);
    }
    let machine = Machine::probe(options)?;
    if machine.software_multicore() {
        tracing::info!(
            "{} is a software adapter and this process may use CPUs {:?}: each detection is split between one device per CPU (LP_NUM_THREADS={}); --no-split for one device",
            machine.adapter,
            machine.cpus,
            Machine::lp_threads()
        );
        Ok(Some(machine.cpus))
    } else {
        tracing::info!(
            "one device on {} ({}, {} CPU(s))",
            machine.adapter,
            if machine.software { "software" } else { "hardware" },
            machine.cpus.len()
        );
        Ok(None)
    }
}

/// `X,Y,W,H` -> a rect.
fn parse_rect(s: &str) -> Result<cascade::Rect, String> {
    match super::numbers::<i32, 4>(s, "X,Y,W,H")? {
        [x, y, w, h] if w > 0 && h > 0 => Ok([x, y, w, h]),
        _ => Err(format!("{s:?}: expected X,Y,W,H with W, H > 0")),
    }
}
