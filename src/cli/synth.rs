//! `marionette synth`: renders the synthetic performer to a Y4M video, a
//! truth file (JSON lines) and an IMU log (CSV).

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use marionette_host::source::{Y4mChroma, Y4mWriter, Y4mWriterOptions, parse_size};
use marionette_host::synth::{Background, Performer, SKIN_TONES, Script, SynthConfig};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output video (Y4M).
    #[arg(short, long)]
    output: PathBuf,
    /// Truth file: one JSON line per frame (boxes, 3-D points in {W}, gesture label).
    #[arg(long)]
    truth: Option<PathBuf>,
    /// IMU log (CSV `t,ax,ay,az,gx,gy,gz`, video clock).
    #[arg(long)]
    imu: Option<PathBuf>,
    /// Calibration TOML for `marionette track --calib`: the camera's
    /// intrinsics and height, the IMU mount, the person's distance and the
    /// gesture plane; never the tilt (that comes from the IMU log).
    #[arg(long)]
    calib: Option<PathBuf>,
    /// A builtin script (default, demo, vocabulary, vocabulary_left, idle, both_hands, rest, circles, lines, wave,
    /// point, ear, mouth, cross, crossings, touch, occlusions, quick, one_raised) or a TOML file.
    #[arg(long, default_value = "default")]
    script: String,
    /// Perform each gesture in the seed's own style: sizes, periods and
    /// pointing directions vary within their classes.
    #[arg(long)]
    styled: bool,
    /// plain, textured or cluttered.
    #[arg(long, default_value = "plain")]
    background: Background,
    /// Frames to render (default: the script's length).
    #[arg(long)]
    frames: Option<u64>,
    #[arg(long, default_value = "640x480")]
    size: String,
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Camera distance from the person's body plane, metres.
    #[arg(long, default_value_t = 2.5)]
    distance: f64,
    /// Camera height above the ground, metres.
    #[arg(long, default_value_t = 1.2)]
    camera_height: f64,
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pitch_deg: f64,
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    roll_deg: f64,
    /// Slow camera sway amplitude, degrees (gravity in the IMU log follows it).
    #[arg(long, default_value_t = 0.0)]
    sway_deg: f64,
    /// The gesture plane's x, metres.
    #[arg(long, default_value_t = 0.35)]
    gesture_plane: f64,
    /// Gaussian pixel noise, standard deviation in 8-bit levels.
    #[arg(long, default_value_t = 0.0)]
    noise: f64,
    /// Lighting change over time, relative amplitude (0.2 = +-10 %).
    #[arg(long, default_value_t = 0.0)]
    lighting: f64,
    /// Motion blur: sub-frames averaged over half a frame interval (0 = off).
    #[arg(long, default_value_t = 0)]
    motion_blur: u32,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Skin tone: light, fair, medium, tan, brown, dark (default: chosen by the seed).
    #[arg(long)]
    skin: Option<String>,
    /// A face image (PNG/JPEG, the face filling it, or --face-box of it)
    /// instead of the procedural face; the hands take its cheeks' colour,
    /// varied by the seed.
    #[arg(long)]
    face: Option<PathBuf>,
    /// The face's rectangle X,Y,W,H (pixels) in --face.
    #[arg(long, value_name = "X,Y,W,H", value_parser = parse_box)]
    face_box: Option<[u32; 4]>,
    /// A photograph behind the person (scaled to cover the frame; the part
    /// shown is chosen by the seed) instead of --background.
    #[arg(long, value_name = "IMAGE")]
    background_image: Option<PathBuf>,
    /// The head's roll, degrees (positive: its top toward the image's right), within ±30.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    head_tilt_deg: f64,
    /// Radial lens distortion K1 (OpenCV's model; --calib carries it).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    k1: f64,
    /// Radial lens distortion K2.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    k2: f64,
    /// Camera bumps: jolts of the pitch and roll up to this many degrees
    /// every 1.5 to 3 s, dying out in half a second (the IMU log follows).
    #[arg(long, default_value_t = 0.0)]
    bump_deg: f64,
    /// The resting hands' offset X,Y,Z from the usual rest pose, metres (x
    /// toward the camera, y outward, z up; mirrored for the left hand).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_offset, allow_hyphen_values = true)]
    rest_offset: Option<[f64; 3]>,
    /// Lateral sway of the upper body, metres (idle swaying).
    #[arg(long, default_value_t = 0.0)]
    body_sway: f64,
    /// IMU sample rate, Hz.
    #[arg(long, default_value_t = 200.0)]
    imu_rate: f64,
    /// 4:2:0 chroma instead of 4:4:4.
    #[arg(long)]
    yuv420: bool,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let (width, height) = parse_size(&a.size)?;
    let skin = match &a.skin {
        None => None,
        Some(name) => Some(SKIN_TONES.iter().position(|(n, _)| n == name).with_context(|| {
            format!("unknown skin tone {name:?} ({})", SKIN_TONES.map(|(n, _)| n).join(", "))
        })?),
    };
    let cfg = SynthConfig {
        width,
        height,
        fps: a.fps,
        frames: a.frames,
        distance_m: a.distance,
        camera_height_m: a.camera_height,
        pitch_deg: a.pitch_deg,
        roll_deg: a.roll_deg,
        sway_deg: a.sway_deg,
        gesture_plane_m: a.gesture_plane,
        background: a.background,
        noise: a.noise,
        lighting: a.lighting,
        motion_blur: a.motion_blur,
        seed: a.seed,
        skin,
        face: a.face.clone(),
        face_box: a.face_box,
        background_image: a.background_image.clone(),
        head_tilt_deg: a.head_tilt_deg,
        lens_k: [a.k1, a.k2],
        bump_deg: a.bump_deg,
        rest_offset_m: a.rest_offset.unwrap_or_default(),
        script: Script::load(&a.script)?,
        styled: a.styled,
        body_sway_m: a.body_sway,
        imu_rate_hz: a.imu_rate,
        ..SynthConfig::default()
    };
    let perf = Performer::new(cfg)?;
    let n = perf.frame_count();
    let options = Y4mWriterOptions {
        chroma: if a.yuv420 { Y4mChroma::C420jpeg } else { Y4mChroma::C444 },
        ..Y4mWriterOptions::default()
    }
    .with_fps(a.fps)?;
    let mut video = Y4mWriter::create(&a.output, width, height, options)?;
    let mut truth = match &a.truth {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => None,
    };
    let bar = super::progress::frames_bar(Some(n), false);
    let start = std::time::Instant::now();
    for i in 0..n {
        let (frame, line) = perf.render(i)?;
        video.write_frame(&frame)?;
        if let (Some(w), Some(p)) = (truth.as_mut(), &a.truth) {
            serde_json::to_writer(&mut *w, &line)?;
            w.write_all(b"\n").with_context(|| format!("writing {}", p.display()))?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    video.finish()?;
    if let (Some(mut w), Some(p)) = (truth, &a.truth) {
        w.flush().with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(p) = &a.imu {
        marionette_host::imu::write_log(p, &perf.imu_samples(None))?;
    }
    if let Some(p) = &a.calib {
        let origin = p.display().to_string();
        let text = perf.calibration_file().to_toml_string(&origin)?;
        std::fs::write(p, text).with_context(|| format!("writing {origin}"))?;
    }
    tracing::info!(
        "{n} frames {width}x{height} in {:.2} s ({:.2} ms/frame)",
        start.elapsed().as_secs_f64(),
        start.elapsed().as_secs_f64() * 1e3 / n.max(1) as f64
    );
    eprintln!("wrote {n} frames to {}", a.output.display());
    Ok(())
}

/// `X,Y,W,H` in pixels.
fn parse_box(s: &str) -> Result<[u32; 4], String> {
    super::numbers(s, "X,Y,W,H in pixels")
}

/// `X,Y,Z` in metres.
fn parse_offset(s: &str) -> Result<[f64; 3], String> {
    super::numbers(s, "X,Y,Z in metres")
}
