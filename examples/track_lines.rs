//! Embedding marionette: open a source, build the pipeline, print one JSON
//! line per frame (what `marionette track --json` prints).
//!
//! ```text
//! cargo run --release --example track_lines -- [SOURCE] [FRAMES] [CALIB.toml]
//! ```
//!
//! SOURCE is any source `marionette track` takes (default `synth`, the
//! synthetic performer); FRAMES stops early; a calibration adds the world
//! points and the marionette control space vector to every line.

use std::io::Write;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let spec = args.next().unwrap_or_else(|| "synth".into());
    let max_frames: usize = args.next().map_or(Ok(usize::MAX), |n| n.parse())?;
    let calib = args.next();

    let mut source = marionette::open_source(&spec, &marionette::SourceOptions::default())?;
    let gpu = marionette::Gpu::new()?;
    let mut builder = marionette::Pipeline::builder();
    if let Some(path) = calib {
        builder = builder.calibration_file(path);
    }
    let mut pipeline = builder.build(&gpu, source.width(), source.height())?;

    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    for frame in marionette::frames(&mut *source).take(max_frames) {
        let line = pipeline.process(&frame?)?;
        serde_json::to_writer(&mut out, &line)?;
        writeln!(out)?;
    }
    out.flush()?;
    Ok(())
}
