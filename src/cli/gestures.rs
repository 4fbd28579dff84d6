//! `marionette gestures SOURCE` and `marionette run [SOURCE]`: the whole
//! GP-system, tracking to gesture events and robot commands. `gestures`
//! prints the events; `run`, the main job, prints typed lines (events, and
//! frames with `--frame-lines`).

use std::io::Write;

use anyhow::Context;
use marionette_host::gestures::{Geometry, GestureEvent, GestureFrame, Recognizer, Vocabulary};
use marionette_host::synth::SynthSource;
use marionette_host::track::TrackLine;

use super::track::{Input, drive, open};

#[derive(Debug, clap::Args)]
pub struct GesturesArgs {
    #[command(flatten)]
    pub input: Input,
    /// One JSON line per event (else one readable line per event).
    #[arg(long)]
    json: bool,
    /// Vocabulary TOML: commands for the gestures it names, over the
    /// built-in ones (docs/gestures.md has the schema).
    #[arg(long)]
    vocabulary: Option<std::path::PathBuf>,
}

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub input: Input,
    /// Typed JSON lines: `{"type": "gesture", ...}` per event, and with
    /// --frame-lines `{"type": "frame", ...}` per frame.
    #[arg(long)]
    json: bool,
    /// With --json, a line per frame too (the track line with "world" and "mcs").
    #[arg(long, requires = "json")]
    frame_lines: bool,
    /// Vocabulary TOML, as for `gestures`.
    #[arg(long)]
    vocabulary: Option<std::path::PathBuf>,
}

pub fn run_gestures(args: GesturesArgs) -> anyhow::Result<()> {
    let json = args.json;
    interpret(&args.input, args.vocabulary.as_deref(), "synth".into(), |out, item| {
        if let Item::Event(e) = item {
            if json {
                serde_json::to_writer(&mut *out, e)?;
                out.write_all(b"\n")?;
            } else {
                writeln!(out, "{}", readable(e))?;
            }
            out.flush()?;
        }
        Ok(())
    })
}

pub fn run_main(args: RunArgs) -> anyhow::Result<()> {
    let (json, frames) = (args.json, args.frame_lines);
    interpret(&args.input, args.vocabulary.as_deref(), "synth:demo".into(), |out, item| {
        match item {
            Item::Event(e) if json => {
                serde_json::to_writer(&mut *out, &Typed { kind: "gesture", body: e })?;
                out.write_all(b"\n")?;
                out.flush()?;
            }
            Item::Event(e) => {
                writeln!(out, "{}", readable(e))?;
                out.flush()?;
            }
            Item::Frame(line) if frames => {
                serde_json::to_writer(&mut *out, &Typed { kind: "frame", body: line })?;
                out.write_all(b"\n")?;
            }
            Item::Frame(_) => {}
        }
        Ok(())
    })
}

#[derive(serde::Serialize)]
struct Typed<'a, T: serde::Serialize> {
    #[serde(rename = "type")]
    kind: &'static str,
    #[serde(flatten)]
    body: &'a T,
}

enum Item<'a> {
    Frame(&'a TrackLine),
    Event(&'a GestureEvent),
}

/// `mm:ss.s  gesture  hand  -> command`.
fn readable(e: &GestureEvent) -> String {
    let tenths = (e.t_end.max(0.0) * 10.0).round() as u64;
    let mut s = format!(
        "{:02}:{:04.1}  {:<30} {:<5} hand  -> {}",
        tenths / 600,
        (tenths % 600) as f64 / 10.0,
        e.gesture,
        e.hand.name(),
        e.command.as_deref().unwrap_or("(no command)")
    );
    if let (Some(az), Some(el)) = (e.azimuth_deg, e.elevation_deg) {
        s.push_str(&format!(" (azimuth {az:.0} deg, elevation {el:.0} deg)"));
    }
    s
}

/// Tracks, projects and recognises; `emit` gets every frame line and event in order.
fn interpret(
    input: &Input,
    vocabulary: Option<&std::path::Path>,
    default: String,
    mut emit: impl FnMut(&mut dyn Write, Item) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let vocab = match vocabulary {
        Some(p) => Vocabulary::load(p)?,
        None => Vocabulary::builtin()?,
    };
    let spec = input.source.clone().unwrap_or_else(|| default.clone());
    // Sizes are in metres: the 3-D needs a calibration. The synthetic
    // performer has its own.
    let own = if input.calib.is_none() {
        if !spec.starts_with("synth") {
            anyhow::bail!("{spec}: gestures are sized in metres, so a calibration is needed: pass --calib FILE (docs/calibration.md)");
        }
        let perf = SynthSource::open(&spec, None, None)?;
        let file = perf.performer().calibration_file();
        tracing::info!("{spec}: the synthetic performer's own calibration");
        Some(marionette_calib::Calibration::from_file(&file, &spec).context("the synthetic performer's calibration")?)
    } else {
        None
    };
    let opened = open(input, default, own)?;
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut recognizer: Option<Recognizer> = None;
    let done = drive(opened, input.frames, true, |line, pipeline| {
        let Some(projection) = pipeline.projection() else { return Ok(()) };
        emit(&mut out, Item::Frame(line))?;
        if recognizer.is_none()
            && let Some(geometry) = Geometry::from_projection(projection)
        {
            tracing::info!("gestures: camera at {:.2} m, gesture plane x = {:.2} m", geometry.camera, geometry.gesture_plane);
            recognizer = Some(Recognizer::new(geometry, vocab.clone()));
        }
        if let (Some(r), Some(world)) = (recognizer.as_mut(), line.world.as_ref()) {
            for e in r.push(GestureFrame::new(line.t, world)) {
                emit(&mut out, Item::Event(&e))?;
            }
        }
        Ok(())
    });
    if done.is_ok()
        && let Some(r) = recognizer.as_mut()
    {
        for e in r.finish() {
            emit(&mut out, Item::Event(&e))?;
        }
    }
    out.flush()?;
    done
}
