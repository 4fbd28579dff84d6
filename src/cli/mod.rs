//! Subcommands of the `marionette` binary, one module each.

mod bench;
mod bench_track;
mod detect;
mod eval;
mod info;
mod synth;
mod probe;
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
    /// Print the GPU adapter (name, backend, device type) and its key limits.
    Info(info::Args),
    /// Detect faces (or any OpenCV cascade's objects) in images, as OpenCV's detectMultiScale.
    Detect(detect::Args),
    /// Score a track against a truth file: centre errors, tracked share, identity swaps.
    Eval(eval::Args),
    /// Write the skin mask of an image (YCrCb box, 3x3 open+close; --raw: box only).
    Skin(skin::Args),
    /// Per-stage milliseconds and frames per second at 640x480, 1280x720, 1920x1080.
    Bench(bench::Args),
    /// Render the synthetic performer: Y4M video, truth JSON lines, IMU log.
    Synth(synth::Args),
    /// Open a frame source and report its size, rate and frame count (--y4m converts it).
    Probe(probe::Args),
    /// Track the head and both hands (the main job); --calib adds {W} and the marionette control space.
    Track(track::Args),
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Info(a) => info::run(a),
        Command::Detect(a) => detect::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Skin(a) => skin::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Probe(a) => probe::run(a),
        Command::Track(a) => track::run(a),
    }
}

/// Driver settings that must be in the environment before a device is
/// made, for commands that want them; call it first in `main`, before any
/// thread exists. `detect --cpus` runs llvmpipe's compute inline on each
/// device's own thread (`LP_NUM_THREADS=0`, unless the variable is set):
/// each split worker's device is confined to one core, where llvmpipe's
/// worker threads only add hand-offs. On the README's 2-core machine, in
/// 13 alternating pairs, the split took 0.86 of its time at 1280x720
/// (median; faster in all 13) and 0.95 at 640x480 (faster in 9); one
/// device on one core gained nothing. Other drivers ignore the variable.
pub fn prepare_env(cli: &Cli) {
    let split = matches!(&cli.command, Command::Detect(a) if a.splits());
    if split && std::env::var_os("LP_NUM_THREADS").is_none() {
        set_env("LP_NUM_THREADS", "0");
    }
}

#[expect(unsafe_code, reason = "std::env::set_var: sound while the process has one thread, which prepare_env's caller ensures")]
fn set_env(key: &str, value: &str) {
    // SAFETY: called from `main` before any thread is spawned (the only
    // caller is prepare_env, whose contract says so), so nothing reads the
    // environment meanwhile.
    unsafe { std::env::set_var(key, value) };
}

pub fn init_logging(verbose: u8) {
    let default = match verbose {
        0 => "warn,wgpu_hal::gles=off",
        1 => "info,wgpu_hal::gles=off",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init();
}

/// The error and its causes on one line.
pub fn one_line(e: &anyhow::Error) -> String {
    e.chain().map(|c| c.to_string()).collect::<Vec<_>>().join(": ")
}
