//! Video container files (mp4, mkv, avi, mov, ...) decoded by ffmpeg: it is
//! spawned as a decoder to Y4M, as OpenCV's VideoCapture decodes through
//! FFmpeg, and its stdout is read with [`Y4mReader`]. Frame times come from
//! the Y4M header's rate, which ffmpeg takes from the container; a variable
//! rate is made constant (`-fps_mode cfr`, ffmpeg 5.1 or later) by
//! repeating or dropping frames.
//!
//! The child is killed and reaped when the source is dropped, so a reader
//! that stops early neither hangs nor leaves a zombie. Its stderr is drained
//! on a thread (a full pipe would stall the decoder), and its last lines
//! become the error when decoding fails.

use std::collections::VecDeque;
use std::ffi::{OsStr, OsString};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, ChildStderr, ChildStdout, Command, Stdio};
use std::thread::JoinHandle;

use super::y4m::Y4mReader;
use super::{FrameSource, io_reason, source_err};
use crate::{Frame, HostError};

/// File extensions that open through ffmpeg (compared in lower case).
pub(crate) const EXTENSIONS: &[&str] = &[
    "mp4", "mkv", "avi", "mov", "webm", "m4v", "mpg", "mpeg", "ts", "wmv", "flv", "ogv",
];

/// What to tell a user whose PATH has no ffmpeg.
const INSTALL_HINT: &str = "install ffmpeg (Debian: apt-get install ffmpeg)";

/// How many of ffmpeg's last stderr lines an error quotes.
const KEPT_LINES: usize = 4;

/// True when `head`, a file's first bytes, starts like a video container
/// ffmpeg reads: ISO BMFF (mp4, mov), Matroska/WebM, AVI, Ogg, FLV, ASF
/// (wmv), MPEG program stream or elementary video, MPEG transport stream.
pub(crate) fn sniff(head: &[u8]) -> bool {
    let at = |offset: usize, magic: &[u8]| head.get(offset..offset + magic.len()) == Some(magic);
    at(4, b"ftyp")
        || at(4, b"moov")
        || at(4, b"mdat")
        || at(0, &[0x1a, 0x45, 0xdf, 0xa3])
        || (at(0, b"RIFF") && at(8, b"AVI "))
        || at(0, b"OggS")
        || at(0, b"FLV\x01")
        || at(0, &[0x30, 0x26, 0xb2, 0x75, 0x8e, 0x66, 0xcf, 0x11])
        || at(0, &[0, 0, 1, 0xba])
        || at(0, &[0, 0, 1, 0xb3])
        || (at(0, &[0x47]) && at(188, &[0x47]))
}

/// A video file's frames, decoded by an ffmpeg child process.
#[derive(Debug)]
pub struct FfmpegSource {
    name: String,
    width: u32,
    height: u32,
    fps: f64,
    /// ffmpeg's stdout as Y4M; `None` once the stream ended or failed, which
    /// closes the pipe so that the child cannot block writing to it.
    reader: Option<Y4mReader<BufReader<ChildStdout>>>,
    decoder: Decoder,
    index: u64,
}

impl FfmpegSource {
    /// Spawns `ffmpeg` on PATH to decode `path`. `fallback_fps` is used only
    /// if the stream has no rate (ffmpeg always writes one).
    pub fn open(path: &Path, fallback_fps: Option<f64>) -> Result<Self, HostError> {
        Self::open_with(OsStr::new("ffmpeg"), path, fallback_fps)
    }

    /// [`Self::open`] with another ffmpeg binary.
    pub(crate) fn open_with(
        program: &OsStr,
        path: &Path,
        fallback_fps: Option<f64>,
    ) -> Result<Self, HostError> {
        let name = path.display().to_string();
        // `file:` keeps ffmpeg from reading a name with a colon as a
        // protocol, or `-` as stdin.
        let mut input = OsString::from("file:");
        input.push(path.as_os_str());
        let mut child = Command::new(program)
            .args(["-v", "error", "-nostdin", "-i"])
            .arg(&input)
            .args(["-map", "0:v:0", "-f", "yuv4mpegpipe", "-pix_fmt", "yuv420p"])
            .args(["-fps_mode", "cfr", "-"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| match e.kind() {
                std::io::ErrorKind::NotFound => source_err(
                    &name,
                    format!("a video file needs ffmpeg, which is not on PATH: {INSTALL_HINT}"),
                ),
                _ => source_err(&name, format!("cannot run ffmpeg: {}", io_reason(&e))),
            })?;
        tracing::info!("decoding {name} through ffmpeg");
        let stdout = child.stdout.take();
        let stderr = child.stderr.take().map(|pipe| {
            let prefix = format!("{}: ", input.to_string_lossy());
            std::thread::spawn(move || last_lines(pipe, &prefix))
        });
        let mut decoder = Decoder {
            child: Some(child),
            stderr,
        };
        let Some(stdout) = stdout else {
            return Err(source_err(&name, "ffmpeg's output pipe is missing"));
        };
        let reader = match Y4mReader::new(
            BufReader::with_capacity(1 << 16, stdout),
            name.clone(),
            fallback_fps,
        ) {
            Ok(reader) => reader,
            // The failed reader has closed the pipe. ffmpeg's message says
            // more than the reader's "empty stream"; ffmpeg writes no
            // malformed headers, so without one the stream was empty.
            Err(_) => {
                return Err(match decoder.finish(&name) {
                    Some(msg) => decode_err(&name, &msg),
                    None => source_err(&name, "ffmpeg decoded no video frames from it"),
                });
            }
        };
        let header = reader.header();
        Ok(Self {
            width: header.width,
            height: header.height,
            fps: header.fps(),
            name,
            reader: Some(reader),
            decoder,
            index: 0,
        })
    }

    /// The ffmpeg child's process id, while it runs or is unreaped.
    #[cfg(test)]
    pub(crate) fn pid(&self) -> Option<u32> {
        self.decoder.child.as_ref().map(Child::id)
    }
}

impl FrameSource for FfmpegSource {
    fn name(&self) -> &str {
        &self.name
    }
    fn width(&self) -> u32 {
        self.width
    }
    fn height(&self) -> u32 {
        self.height
    }
    fn fps(&self) -> Option<f64> {
        Some(self.fps)
    }

    fn read_into(&mut self, frame: &mut Frame) -> Result<bool, HostError> {
        let Some(reader) = self.reader.as_mut() else {
            return Ok(false);
        };
        let read = reader.read_into(frame);
        if let Ok(true) = read {
            self.index += 1;
            return read;
        }
        // End of stream or a bad one: close the pipe first, then reap, so
        // that the wait cannot block on a child stuck writing.
        self.reader = None;
        let failure = self.decoder.finish(&self.name);
        match (read, failure) {
            (_, Some(msg)) => Err(decode_err(
                &format!("{} frame {}", self.name, self.index),
                &msg,
            )),
            (read, None) => read,
        }
    }
}

/// The child and the thread draining its stderr.
#[derive(Debug)]
struct Decoder {
    /// `None` once reaped.
    child: Option<Child>,
    stderr: Option<JoinHandle<VecDeque<String>>>,
}

impl Decoder {
    /// Waits for the child (its stdout must be closed or at its end) and
    /// returns ffmpeg's message if it failed. A successful run's warnings
    /// are logged.
    fn finish(&mut self, name: &str) -> Option<String> {
        let status = self.child.take()?.wait();
        let lines = self
            .stderr
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        // `-map 0:v:0` on a file without video: ffmpeg's hint about the
        // map option would only confuse.
        let said = if lines.iter().any(|l| l.contains("matches no streams")) {
            "the file has no video stream".to_owned()
        } else {
            Vec::from(lines).join("; ")
        };
        match status {
            Ok(s) if s.success() => {
                if !said.is_empty() {
                    tracing::warn!("{name}: ffmpeg: {said}");
                }
                None
            }
            Ok(s) if said.is_empty() => Some(format!("ffmpeg failed ({s}) and said nothing")),
            Ok(_) => Some(said),
            Err(e) => Some(format!("cannot wait for ffmpeg: {}", io_reason(&e))),
        }
    }
}

impl Drop for Decoder {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            // Killing a child that has already exited is harmless; the wait
            // reaps it either way.
            let _ = child.kill();
            let _ = child.wait();
        }
        if let Some(thread) = self.stderr.take() {
            let _ = thread.join();
        }
    }
}

fn decode_err(what: &str, msg: &str) -> HostError {
    source_err(what, format!("ffmpeg cannot decode it: {msg}"))
}

/// Reads `pipe` to its end and keeps the last [`KEPT_LINES`] distinct
/// non-empty lines, without ffmpeg's `[demuxer @ 0x...]` tags and the
/// input's name (`prefix`), which the error already gives.
fn last_lines(pipe: ChildStderr, prefix: &str) -> VecDeque<String> {
    let mut kept = VecDeque::with_capacity(KEPT_LINES + 1);
    let mut pipe = BufReader::new(pipe);
    let mut bytes = Vec::new();
    loop {
        bytes.clear();
        match pipe.read_until(b'\n', &mut bytes) {
            Ok(0) => break,
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(_) => break,
        }
        let text = String::from_utf8_lossy(&bytes);
        let mut line = text.trim();
        if line.starts_with('[')
            && let Some((tag, rest)) = line.split_once("] ")
            && tag.contains(" @ ")
        {
            line = rest.trim();
        }
        let line = line.strip_prefix(prefix).unwrap_or(line);
        tracing::debug!("ffmpeg: {line}");
        if line.is_empty() || kept.back().is_some_and(|l: &String| l == line) {
            continue;
        }
        if kept.len() == KEPT_LINES {
            kept.pop_front();
        }
        kept.push_back(line.to_owned());
    }
    kept
}

#[cfg(test)]
mod tests;
