//! Subcommands of the `marionette` binary, one module each.

mod bench;
mod bench_track;
mod defaults;
mod detect;
mod eval;
mod faces;
mod gestures;
mod info;
mod synth;
mod probe;
mod progress;
pub mod source;
mod skin;
mod track;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "marionette", version, about = "GPU gesture perception: head and hands to the marionette control space")]
pub struct Cli {
    /// More logging (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// The whole GP-system (the main job): tracking, 3-D, the marionette control space, gestures and robot commands.
    #[command(after_help = "Examples:\n  marionette run\n  marionette run --json --frame-lines --frames 90\n  marionette run clip.y4m --calib rig.toml --vocabulary mine.toml")]
    Run(gestures::RunArgs),
    /// Recognise the gestures of the paper's three sets: one event per performance.
    #[command(after_help = "Examples:\n  marionette gestures synth:vocabulary --json\n  marionette gestures clip.y4m --calib rig.toml --imu imu.csv --json")]
    Gestures(gestures::GesturesArgs),
    /// Print the GPU adapter (name, backend, device type) and its key limits.
    #[command(after_help = "Example:\n  marionette info\n  WGPU_ADAPTER_NAME=llvmpipe marionette info --json")]
    Info(info::Args),
    /// Detect faces (or any OpenCV cascade's objects) in images, as OpenCV's detectMultiScale.
    #[command(after_help = "Examples:\n  marionette detect synth --frames 1\n  marionette detect feat_multi_face.png --json\n  marionette detect clip.mp4 --frames 30 --json")]
    Detect(detect::Args),
    /// The godfathers: enrol, identify, list and remove the people the robot obeys (eigen/Fisherfaces).
    #[command(after_help = "Examples:\n  marionette faces enrol --db godfathers.db anna anna1.jpg anna2.jpg\n  marionette faces identify --db godfathers.db group.jpg --json\n  marionette faces list --db godfathers.db")]
    Faces(faces::Args),
    /// Score a track against a truth file (centre errors, tracked share, identity swaps), or gesture events (recall, precision, confusions).
    #[command(after_help = "Example:\n  marionette synth -o clip.y4m --truth truth.jsonl --script wave --background cluttered --frames 150\n  marionette track clip.y4m --json > track.jsonl\n  marionette eval truth.jsonl track.jsonl")]
    Eval(eval::Args),
    /// Write the skin mask of an image (YCrCb box, 3x3 open+close; --raw: box only).
    #[command(after_help = "Example:\n  marionette skin grace_hopper.png -o mask.png")]
    Skin(skin::Args),
    /// Per-stage milliseconds and frames per second at 640x480, 1280x720, 1920x1080.
    #[command(after_help = "Examples:\n  marionette bench --tracking --sizes 640x480\n  marionette bench --stages haar --sizes 640x480 --frames 20")]
    Bench(bench::Args),
    /// Render the synthetic performer: Y4M video, truth JSON lines, IMU log.
    #[command(after_help = "Examples:\n  marionette synth -o clip.y4m --truth truth.jsonl --script wave --background cluttered --frames 150\n  marionette synth -o clip.y4m --calib rig.toml --frames 30")]
    Synth(synth::Args),
    /// Open a frame source and report its size, rate and frame count (--y4m converts it).
    #[command(after_help = "Examples:\n  marionette probe clip.mp4\n  marionette probe synth --max-frames 30 --y4m clip.y4m")]
    Probe(probe::Args),
    /// Track the head and both hands (the main job); --calib adds {W} and the marionette control space.
    #[command(after_help = "Examples:\n  marionette track --json --frames 3\n  marionette track clip.y4m --json --calib rig.toml --frames 1\n  ffmpeg -i clip.mkv -f yuv4mpegpipe - | marionette track - --json")]
    Track(track::Args),
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run(a) => gestures::run_main(a),
        Command::Gestures(a) => gestures::run_gestures(a),
        Command::Info(a) => info::run(a),
        Command::Detect(a) => detect::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Faces(a) => faces::run(a),
        Command::Skin(a) => skin::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Probe(a) => probe::run(a),
        Command::Track(a) => track::run(a),
    }
}

pub use defaults::prepare_env;

pub fn init_logging(verbose: u8) {
    let default = match verbose {
        0 => "warn,wgpu_hal::gles=off",
        1 => "info,wgpu_hal::gles=off",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_ansi(ansi).with_writer(std::io::stderr).try_init();
}

/// The error and its causes on one line.
pub fn one_line(e: &anyhow::Error) -> String {
    e.chain().map(|c| c.to_string()).collect::<Vec<_>>().join(": ")
}

/// `N` comma-separated numbers (a clap value parser's core); `want` names
/// them in the error, e.g. "X,Y,W,H in pixels".
fn numbers<T: std::str::FromStr, const N: usize>(s: &str, want: &str) -> Result<[T; N], String>
where
    T::Err: std::fmt::Display,
{
    let v: Vec<T> = s.split(',').map(|p| p.trim().parse::<T>()).collect::<Result<_, _>>().map_err(|e| format!("{s:?}: {e} (want {want})"))?;
    v.try_into().map_err(|_| format!("{s:?}: want {N} numbers {want}"))
}
