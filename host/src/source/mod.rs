//! Frame sources: everything that yields [`Frame`]s.
//!
//! [`open_source`] picks a source from a spec string:
//!
//! | spec | source |
//! |---|---|
//! | `-` | a Y4M stream on stdin (recognised by its signature), else raw RGB24 frames; raw needs a size (`--size WxH`), fps default 30 |
//! | `/dev/videoN` | a V4L2 camera, MJPEG or YUYV (cargo feature `camera`) |
//! | `synth`, `synth:<script>` | the synthetic performer |
//! | a directory | numbered PNG/JPEG frames, in the order of the number in the name |
//! | `*.y4m` (or any file starting `YUV4MPEG2 `) | a Y4M stream |
//! | `*.rgb`, `*.raw` | raw RGB24 frames in a file; needs a size |
//! | `*.mp4`, `*.mkv`, `*.avi`, `*.mov`, `*.webm`, ... (or a file that starts like one) | a video decoded by ffmpeg (on PATH) to Y4M; frame times from the container's rate |
//! | any other file | a still PNG or JPEG image: one frame |
//!
//! Every error is a one-line [`HostError::Source`] naming the file (and the
//! frame, for a stream); no input makes a source panic.

pub mod ahead;
mod dir;
mod ffmpeg;
mod image;
mod raw;
pub mod y4m;
pub mod yuv;

#[cfg(feature = "camera")]
mod camera;

use std::io::{BufRead, Read};
use std::path::Path;

pub use ahead::ReadAhead;
pub use dir::DirSource;
pub use ffmpeg::FfmpegSource;
pub use image::ImageSource;
pub use raw::RawRgbSource;
pub use y4m::{Y4mChroma, Y4mColorspace, Y4mHeader, Y4mReader, Y4mWriter, Y4mWriterOptions};
pub use yuv::{ColorMatrix, ColorRange};

#[cfg(feature = "camera")]
pub use camera::CameraSource;

use crate::{Frame, HostError};

/// Frames per second of sources that carry none (directories, raw streams).
pub const DEFAULT_FPS: f64 = 30.0;

/// A stream of RGB frames.
///
/// `read_into` refills a caller's frame (its buffer is reused when the size
/// matches), `next_frame` allocates one; both return `None`/`false` at the
/// end. After an error the source is finished.
pub trait FrameSource: std::fmt::Debug {
    /// What the source reads (a path, `stdin`, a device), for messages.
    fn name(&self) -> &str;
    fn width(&self) -> u32;
    fn height(&self) -> u32;
    /// Frames per second, where the source knows it.
    fn fps(&self) -> Option<f64>;
    /// Number of frames, where known in advance.
    fn len_hint(&self) -> Option<u64> {
        None
    }
    /// Reads the next frame into `frame`; `false` at the end of the stream.
    fn read_into(&mut self, frame: &mut Frame) -> Result<bool, HostError>;
    /// The next frame, or `None` at the end of the stream.
    fn next_frame(&mut self) -> Result<Option<Frame>, HostError> {
        let mut frame = Frame {
            index: 0,
            timestamp: 0.0,
            width: 0,
            height: 0,
            rgb: Vec::new(),
        };
        Ok(self.read_into(&mut frame)?.then_some(frame))
    }
}

/// The frames of `source` as an iterator; it ends after the first error.
pub fn frames(source: &mut dyn FrameSource) -> impl Iterator<Item = Result<Frame, HostError>> + '_ {
    let mut failed = false;
    std::iter::from_fn(move || {
        if failed {
            return None;
        }
        let next = source.next_frame().transpose();
        failed = matches!(next, Some(Err(_)));
        next
    })
}

/// What a spec alone does not say.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SourceOptions {
    /// Frame size of raw streams (required there); the requested capture
    /// size of a camera.
    pub size: Option<(u32, u32)>,
    /// Frames per second of directories and raw streams (default 30), a
    /// camera's requested rate, and a Y4M header without `F`.
    pub fps: Option<f64>,
}

/// Parses `WxH` (`640x480`).
pub fn parse_size(s: &str) -> Result<(u32, u32), HostError> {
    let bad = || HostError::Invalid(format!("bad size {s:?}: expected WxH, for example 640x480"));
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h) = (
        w.trim().parse::<u32>().map_err(|_| bad())?,
        h.trim().parse::<u32>().map_err(|_| bad())?,
    );
    if w == 0 || h == 0 || w > y4m::MAX_DIM || h > y4m::MAX_DIM {
        return Err(bad());
    }
    Ok((w, h))
}

/// Opens the source `spec` names (see the module docs).
pub fn open_source(spec: &str, options: &SourceOptions) -> Result<Box<dyn FrameSource>, HostError> {
    if let Some(fps) = options.fps
        && !(fps.is_finite() && fps > 0.0)
    {
        return Err(HostError::Invalid(format!(
            "bad frame rate {fps}: expected a positive number"
        )));
    }
    match spec {
        s if s == "synth" || s.starts_with("synth:") => Ok(Box::new(
            crate::synth::SynthSource::open(s, options.size, options.fps)?,
        )),
        "-" => {
            use std::io::IsTerminal;
            let stdin = std::io::stdin();
            // Reading a terminal would wait for typing that never comes.
            if stdin.is_terminal() {
                return Err(source_err(
                    "stdin",
                    "stdin is a terminal: pipe in a Y4M stream, or raw RGB24 frames with --size WxH",
                ));
            }
            open_stream(stdin.lock(), "stdin", options)
        }
        s if s.starts_with("/dev/video") => open_camera(s, options),
        _ => open_path(Path::new(spec), options),
    }
}

/// A stream on a pipe: Y4M if it starts with the signature, else raw RGB24.
/// The bytes peeked at are put back in front of the stream.
fn open_stream<R: BufRead + std::fmt::Debug + 'static>(
    mut reader: R,
    name: &str,
    options: &SourceOptions,
) -> Result<Box<dyn FrameSource>, HostError> {
    let magic = y4m_magic();
    let mut head = Vec::with_capacity(magic.len());
    (&mut reader)
        .take(magic.len() as u64)
        .read_to_end(&mut head)
        .map_err(|e| source_err(name, io_reason(&e)))?;
    if head.is_empty() {
        return Err(source_err(
            name,
            "no input (expected a Y4M stream, or raw RGB24 frames with --size WxH)",
        ));
    }
    let is_y4m = head == magic;
    let stream = std::io::Cursor::new(head).chain(reader);
    if is_y4m {
        if options.size.is_some() {
            tracing::debug!("{name} is Y4M: its header gives the size, --size is ignored");
        }
        return Ok(Box::new(Y4mReader::new(stream, name, options.fps)?));
    }
    let Some((w, h)) = options.size else {
        return Err(source_err(
            name,
            "raw RGB24 needs the frame size (--size WxH); a Y4M stream would start with YUV4MPEG2",
        ));
    };
    let fps = options.fps.unwrap_or(DEFAULT_FPS);
    Ok(Box::new(RawRgbSource::new(stream, name, w, h, fps)?))
}

#[cfg(feature = "camera")]
fn open_camera(spec: &str, options: &SourceOptions) -> Result<Box<dyn FrameSource>, HostError> {
    Ok(Box::new(CameraSource::open(Path::new(spec), options)?))
}

#[cfg(not(feature = "camera"))]
fn open_camera(spec: &str, _options: &SourceOptions) -> Result<Box<dyn FrameSource>, HostError> {
    Err(source_err(
        spec,
        "camera support is not built in (rebuild with --features camera)",
    ))
}

fn open_path(path: &Path, options: &SourceOptions) -> Result<Box<dyn FrameSource>, HostError> {
    let name = path.display().to_string();
    let meta = std::fs::metadata(path).map_err(|e| source_err(&name, io_reason(&e)))?;
    if meta.is_dir() {
        return Ok(Box::new(DirSource::open(
            path,
            options.fps.unwrap_or(DEFAULT_FPS),
        )?));
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("y4m") => return Ok(Box::new(Y4mReader::open(path, options.fps)?)),
        Some("rgb" | "raw") => {
            let Some((w, h)) = options.size else {
                return Err(source_err(
                    &name,
                    "raw RGB24 needs the frame size (--size WxH)",
                ));
            };
            return Ok(Box::new(RawRgbSource::open(
                path,
                w,
                h,
                options.fps.unwrap_or(DEFAULT_FPS),
            )?));
        }
        _ => {}
    }
    // Enough for every signature `ffmpeg::sniff` knows (MPEG-TS repeats its
    // sync byte after 188 bytes).
    let head = read_head(path, 192).map_err(|e| source_err(&name, io_reason(&e)))?;
    if head.starts_with(y4m_magic()) {
        return Ok(Box::new(Y4mReader::open(path, options.fps)?));
    }
    let video_ext = ext.as_deref().is_some_and(|e| ffmpeg::EXTENSIONS.contains(&e));
    if video_ext || ffmpeg::sniff(&head) {
        return Ok(Box::new(FfmpegSource::open(path, options.fps)?));
    }
    Ok(Box::new(ImageSource::open(path)?))
}

fn y4m_magic() -> &'static [u8] {
    b"YUV4MPEG2 "
}

/// The first `n` bytes of a file (fewer if it is shorter).
fn read_head(path: &Path, n: u64) -> std::io::Result<Vec<u8>> {
    let mut head = Vec::new();
    std::fs::File::open(path)?.take(n).read_to_end(&mut head)?;
    Ok(head)
}

/// A [`HostError::Source`] on one line.
pub(crate) fn source_err(what: impl Into<String>, reason: impl std::fmt::Display) -> HostError {
    let one_line = |s: String| s.replace(['\n', '\r'], " ");
    HostError::Source {
        what: one_line(what.into()),
        reason: one_line(reason.to_string()),
    }
}

/// An I/O error in words, without the OS error code noise.
pub(crate) fn io_reason(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "no such file or directory".into(),
        std::io::ErrorKind::PermissionDenied => "permission denied".into(),
        std::io::ErrorKind::UnexpectedEof => "unexpected end of file".into(),
        _ => e.to_string(),
    }
}

#[cfg(test)]
mod tests;
