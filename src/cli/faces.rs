//! `marionette faces enrol|identify|list|remove`: the godfather database.
//! Faces are found with the same cascade as `detect` (the largest face of
//! each image or frame), or taken whole with `--crop`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use marionette_engine::cascade::{self, Cascade, DetectParams, gpu::GpuCascade};
use marionette_engine::{Gpu, GpuOptions};
use marionette_host::Frame;
use marionette_host::faces::{Godfathers, Gray, Method, Placement};
use marionette_host::source::{SourceOptions, frames, open_source};

use super::detect::Detector;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, clap::Subcommand)]
enum Command {
    /// Add a person (or more faces of one) from images, a video or a camera.
    #[command(after_help = "Examples:\n  marionette faces enrol --db godfathers.db anna anna1.jpg anna2.jpg\n  marionette faces enrol --db godfathers.db ben ben.mp4 --samples 10\n  marionette faces enrol --db godfathers.db s1 orl/s1/1.pgm orl/s1/2.pgm --crop")]
    Enrol(EnrolArgs),
    /// Name the faces in images or frames: a godfather, or a stranger.
    #[command(after_help = "Example:\n  marionette faces identify --db godfathers.db group.jpg --json")]
    Identify(IdentifyArgs),
    /// The enrolled people, their samples and the stranger threshold.
    List(DbArg),
    /// Remove a person and their samples.
    Remove(RemoveArgs),
}

#[derive(Debug, clap::Args)]
struct DbArg {
    /// The godfather database file.
    #[arg(long)]
    db: PathBuf,
    /// JSON instead of readable lines.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, clap::Args)]
struct Finding {
    /// Each image or frame already is a face crop: take it whole.
    #[arg(long)]
    crop: bool,
    /// Face cascade XML (as for `detect`).
    #[arg(long)]
    cascade: Option<PathBuf>,
    /// Detect on the CPU twin instead of the GPU.
    #[arg(long)]
    cpu: bool,
    /// Stop each source after this many frames.
    #[arg(long)]
    frames: Option<u64>,
}

#[derive(Debug, clap::Args)]
struct EnrolArgs {
    /// The godfather database file (made if missing).
    #[arg(long)]
    db: PathBuf,
    /// The person's name.
    name: String,
    /// Images (PNG, JPEG, PGM), directories of frames, videos, /dev/videoN.
    #[arg(required = true)]
    inputs: Vec<String>,
    /// Faces to take from each video or camera: frames at least half a
    /// second apart, spread over the clip.
    #[arg(long, default_value_t = 10)]
    samples: usize,
    /// A known stranger, never named: anyone's faces, so that face space and
    /// the threshold learn what strangers look like (one godfather needs some).
    #[arg(long)]
    stranger: bool,
    /// How faces are compared; set when the database is made.
    #[arg(long, value_enum)]
    method: Option<MethodArg>,
    #[command(flatten)]
    find: Finding,
}

#[derive(Debug, clap::Args)]
struct IdentifyArgs {
    /// The godfather database file.
    #[arg(long)]
    db: PathBuf,
    /// Images, directories of frames, videos, /dev/videoN.
    #[arg(required = true)]
    inputs: Vec<String>,
    /// Name a face under this distance, instead of the calibrated threshold.
    #[arg(long)]
    threshold: Option<f64>,
    /// One JSON line per image: {"image", "faces": [{"rect", "name", "distance"}]} ("frame" too for videos).
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    find: Finding,
}

#[derive(Debug, clap::Args)]
struct RemoveArgs {
    /// The godfather database file.
    #[arg(long)]
    db: PathBuf,
    name: String,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum MethodArg {
    /// Fisherfaces of gray levels, Gabor magnitudes and LBP histograms.
    Fisher,
    /// The paper's eigenfaces.
    Eigen,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Command::Enrol(a) => enrol(a),
        Command::Identify(a) => identify(a),
        Command::List(a) => list(&a),
        Command::Remove(a) => remove(&a),
    }
}

/// Finds faces in frames: the cascade on the GPU (or its CPU twin), or
/// the whole frame with `--crop`.
struct Finder {
    cascade: Cascade,
    detector: Detector,
    crop: bool,
}

impl Finder {
    fn new(f: &Finding) -> anyhow::Result<Self> {
        let path = cascade::locate(f.cascade.as_deref(), cascade::DEFAULT_CASCADE)?;
        let cascade = Cascade::from_file(&path)?;
        let detector = if f.crop || f.cpu {
            Detector::Cpu
        } else {
            let gpu = Gpu::with_options(&GpuOptions::default())?;
            let gc = GpuCascade::new(&gpu, &cascade)?;
            Detector::Gpu(gpu, gc)
        };
        Ok(Self { cascade, detector, crop: f.crop })
    }

    /// Every face of `frame`, largest first, as detector boxes.
    fn faces(&mut self, frame: &Frame) -> anyhow::Result<Vec<[i32; 4]>> {
        let (w, h) = (frame.width, frame.height);
        if self.crop {
            return Ok(vec![[0, 0, w as i32, h as i32]]);
        }
        let params = DetectParams { scale_factor: 1.1, min_neighbors: 3, min_size: (24, 24), max_size: None };
        let raw = self.detector.raw(&self.cascade, None, &frame.rgb, w, h, &params)?;
        let mut faces = cascade::group_rectangles(&raw, params.min_neighbors, cascade::GROUP_EPS);
        faces.sort_by_key(|f| std::cmp::Reverse(i64::from(f[2]) * i64::from(f[3])));
        Ok(faces)
    }

    /// Where the canonical crop of `face` lies.
    fn placement(&self, frame: &Frame, face: [i32; 4]) -> Placement {
        if self.crop { Placement::whole(frame.width as usize, frame.height as usize) } else { Placement::from_box(face, 0.0) }
    }
}

fn open_db(path: &Path) -> anyhow::Result<Godfathers> {
    Godfathers::open(path).with_context(|| format!("{} (make one with `marionette faces enrol`)", path.display()))
}

fn enrol(a: EnrolArgs) -> anyhow::Result<()> {
    let mut db = Godfathers::open_or_new(&a.db)?;
    let mut finder = Finder::new(&a.find)?;
    let mut crops = Vec::new();
    for input in &a.inputs {
        let mut source = open_source(input, &SourceOptions::default())?;
        let single = source.len_hint() == Some(1);
        let endless = source.len_hint().is_none();
        // Candidate faces half a second apart; then `samples` spread over them.
        let mut found: Vec<(String, Vec<u8>)> = Vec::new();
        let mut last_t = f64::NEG_INFINITY;
        let max = a.find.frames.unwrap_or(u64::MAX);
        for frame in frames(&mut *source).take(usize::try_from(max).unwrap_or(usize::MAX)) {
            let frame = frame?;
            if frame.timestamp - last_t < 0.5 {
                continue;
            }
            let Some(&face) = finder.faces(&frame)?.first() else { continue };
            last_t = frame.timestamp;
            let gray = frame.gray();
            let crop = Godfathers::crop(&Gray::new(&gray, frame.width as usize, frame.height as usize)?, &finder.placement(&frame, face))?;
            let what = if single { input.clone() } else { format!("{input} frame {}", frame.index) };
            found.push((what, crop));
            // A camera never ends: stop once there is plenty to choose from.
            if endless && found.len() >= 4 * a.samples {
                break;
            }
        }
        if found.is_empty() {
            anyhow::bail!("{input}: no face found{}", if a.find.crop { "" } else { " (pass --crop if it is a face crop)" });
        }
        let take = if single { 1 } else { a.samples.clamp(1, found.len()) };
        let picked: Vec<_> = (0..take).map(|i| i * found.len() / take).collect();
        tracing::info!("{input}: {} face(s) found, {take} taken", found.len());
        crops.extend(found.into_iter().enumerate().filter(|(i, _)| picked.contains(i)).map(|(_, c)| c));
    }
    if let Some(m) = a.method {
        let method = match m {
            MethodArg::Fisher => Method::Fisher,
            MethodArg::Eigen => Method::Eigen,
        };
        if db.people().is_empty() || method != db.method() {
            db.set_method(method)?;
        }
    }
    let n = crops.len();
    db.add(&a.name, crops)?;
    if a.stranger {
        db.mark_stranger(a.name.trim())?;
    }
    db.learn()?;
    db.save(&a.db)?;
    let threshold = db.model().and_then(|m| m.threshold).map_or_else(|| "none yet (enrol a second person)".into(), |t| format!("{t:.3}"));
    println!(
        "{}: enrolled {}{} with {n} face(s); {} people, stranger threshold {threshold}",
        a.db.display(),
        a.name.trim(),
        if a.stranger { " (a known stranger)" } else { "" },
        db.people().len()
    );
    Ok(())
}

#[derive(serde::Serialize)]
struct FaceLine {
    rect: [i32; 4],
    name: Option<String>,
    distance: f64,
}

#[derive(serde::Serialize)]
struct ImageLine<'a> {
    image: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    frame: Option<u64>,
    faces: Vec<FaceLine>,
}

fn identify(a: IdentifyArgs) -> anyhow::Result<()> {
    let db = open_db(&a.db)?;
    let mut finder = Finder::new(&a.find)?;
    for input in &a.inputs {
        let mut source = open_source(input, &SourceOptions::default())?;
        let single = source.len_hint() == Some(1);
        let max = a.find.frames.unwrap_or(u64::MAX);
        for frame in frames(&mut *source).take(usize::try_from(max).unwrap_or(usize::MAX)) {
            let frame = frame?;
            let gray = frame.gray();
            let g = Gray::new(&gray, frame.width as usize, frame.height as usize)?;
            let mut faces = Vec::new();
            for face in finder.faces(&frame)? {
                let who = db.identify(&g, &finder.placement(&frame, face), a.threshold)?;
                faces.push(FaceLine { rect: face, name: who.name, distance: who.distance });
            }
            let line = ImageLine { image: input, frame: (!single).then_some(frame.index), faces };
            if a.json {
                println!("{}", serde_json::to_string(&line)?);
            } else {
                let at = line.frame.map_or_else(String::new, |f| format!(" frame {f}"));
                println!("{input}{at}: {} face(s)", line.faces.len());
                for f in &line.faces {
                    let [x, y, w, h] = f.rect;
                    println!("  x {x} y {y} w {w} h {h}: {} (distance {:.3})", f.name.as_deref().unwrap_or("a stranger"), f.distance);
                }
            }
        }
    }
    Ok(())
}

#[derive(serde::Serialize)]
struct ListLine<'a> {
    name: &'a str,
    /// A known stranger, never named.
    stranger: bool,
    samples: Vec<&'a str>,
}

fn list(a: &DbArg) -> anyhow::Result<()> {
    let db = open_db(&a.db)?;
    let people: Vec<ListLine> = db
        .people()
        .iter()
        .enumerate()
        .map(|(i, name)| ListLine { name, stranger: db.strangers().contains(name), samples: db.samples().iter().filter(|s| s.person == i).map(|s| s.source.as_str()).collect() })
        .collect();
    let threshold = db.model().and_then(|m| m.threshold);
    if a.json {
        let doc = serde_json::json!({ "method": db.method(), "threshold": threshold, "people": people });
        println!("{doc}");
        return Ok(());
    }
    let method = match db.method() {
        Method::Fisher => "Fisherfaces of gray levels, Gabor magnitudes and LBP histograms",
        Method::Eigen => "eigenfaces",
    };
    println!("{}: {} people, {method}", a.db.display(), people.len());
    match threshold {
        Some(t) => println!("stranger threshold {t:.3}, calibrated on {} left-out faces", db.model().map_or(0, |m| m.impostors.len())),
        None => println!("no stranger threshold yet: enrol a second person"),
    }
    for p in &people {
        let role = if p.stranger { " (a known stranger)" } else { "" };
        println!("  {}{role}: {} face(s): {}", p.name, p.samples.len(), p.samples.join(", "));
    }
    Ok(())
}

fn remove(a: &RemoveArgs) -> anyhow::Result<()> {
    let mut db = open_db(&a.db)?;
    db.remove(&a.name)?;
    db.save(&a.db)?;
    println!("{}: removed {}; {} people left", a.db.display(), a.name, db.people().len());
    Ok(())
}
