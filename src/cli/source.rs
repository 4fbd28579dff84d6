//! The input every frame-reading subcommand takes: flatten [`SourceArgs`]
//! into its clap arguments and call [`SourceArgs::open`].

use marionette_host::source::{FrameSource, SourceOptions, open_source, parse_size};

/// `INPUT [--size WxH] [--fps N]`.
#[derive(Debug, Clone, clap::Args)]
pub struct SourceArgs {
    /// Frames to read: an image, a directory of numbered frames, a .y4m
    /// file, a video file (.mp4, .mkv, .avi, .mov, ...; decoded by ffmpeg,
    /// which must be on PATH), `-` (a Y4M stream on stdin, else raw RGB24
    /// with --size), /dev/videoN (a camera, with the `camera` feature) or
    /// `synth[:SCRIPT]`.
    pub input: String,
    /// Frame size WxH of raw RGB24 input (`-`, *.rgb); the capture size of a camera.
    #[arg(long, value_name = "WxH", value_parser = size_arg)]
    pub size: Option<(u32, u32)>,
    /// Frames per second of directories and raw input (default 30); a camera's rate.
    #[arg(long, value_name = "N")]
    pub fps: Option<f64>,
}

fn size_arg(s: &str) -> Result<(u32, u32), String> {
    parse_size(s).map_err(|e| e.to_string())
}

impl SourceArgs {
    pub fn options(&self) -> SourceOptions {
        SourceOptions { size: self.size, fps: self.fps }
    }

    /// Opens the source; the error is one line naming the input.
    pub fn open(&self) -> anyhow::Result<Box<dyn FrameSource>> {
        let source = open_source(&self.input, &self.options())?;
        tracing::info!(
            input = %self.input,
            "{}x{} at {} fps",
            source.width(),
            source.height(),
            source.fps().map_or_else(|| "unknown".to_owned(), |f| format!("{f:.3}"))
        );
        Ok(source)
    }
}

/// Reads up to `limit` frames of `source` into one reused buffer, calling
/// `each`; returns how many it read.
pub fn for_each_frame(
    source: &mut dyn FrameSource,
    limit: u64,
    mut each: impl FnMut(&marionette_host::Frame) -> anyhow::Result<()>,
) -> anyhow::Result<u64> {
    let mut frame = marionette_host::Frame { index: 0, timestamp: 0.0, width: 0, height: 0, rgb: Vec::new() };
    let mut n = 0;
    while n < limit && source.read_into(&mut frame)? {
        each(&frame)?;
        n += 1;
    }
    Ok(n)
}
