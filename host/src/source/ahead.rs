//! [`ReadAhead`]: a frame source decoded on a thread of its own, a few
//! frames ahead of the caller, so that decoding (Y4M to RGB, ffmpeg's pipe,
//! a camera's MJPEG) overlaps the tracking instead of adding to it.
//!
//! The source is opened on that thread (so it need not be `Send`), and may
//! be pinned to a core other than the caller's: on a software adapter the
//! tracker and its driver share one core while decoding takes another (see
//! docs/performance.md). Frame buffers go back to the thread for reuse, so
//! the steady state allocates nothing.
//!
//! ```no_run
//! use marionette_host::source::{FrameSource, SourceOptions, ahead::ReadAhead};
//! let mut source = ReadAhead::spawn("clip.y4m", &SourceOptions::default(), None)?;
//! while let Some(frame) = source.next_frame()? {
//!     println!("frame {} at {:.3} s", frame.index, frame.timestamp);
//! }
//! # Ok::<(), marionette_host::HostError>(())
//! ```

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

use super::{FrameSource, SourceOptions, open_source, source_err};
use crate::{Frame, HostError};

/// Frames decoded ahead of the caller: two keep the decoder busy while the
/// caller works on one, without holding much memory (a 1920x1080 frame is
/// 6 MiB).
pub const DEPTH: usize = 2;

/// What the decoding thread learns when it opens the source.
struct Opened {
    name: String,
    width: u32,
    height: u32,
    fps: Option<f64>,
    len: Option<u64>,
}

/// A [`FrameSource`] read on a thread of its own (see the module docs).
#[derive(Debug)]
pub struct ReadAhead {
    name: String,
    width: u32,
    height: u32,
    fps: Option<f64>,
    len: Option<u64>,
    frames: Receiver<Result<Frame, HostError>>,
    /// Buffers handed back for the thread to decode into.
    spare: SyncSender<Vec<u8>>,
    done: bool,
}

impl ReadAhead {
    /// Opens `spec` (as [`open_source`]) on a new thread, pinned to `cpu`
    /// where one is given, and starts decoding. Errors opening the source
    /// come back from here.
    pub fn spawn(spec: &str, options: &SourceOptions, cpu: Option<usize>) -> Result<Self, HostError> {
        let (opened_tx, opened_rx) = sync_channel::<Result<Opened, HostError>>(1);
        let (frames_tx, frames) = sync_channel(DEPTH);
        let (spare, spare_rx) = sync_channel::<Vec<u8>>(DEPTH + 2);
        let (spec_owned, options) = (spec.to_owned(), options.clone());
        std::thread::Builder::new()
            .name("marionette-decode".into())
            .spawn(move || {
                if let Some(cpu) = cpu
                    && let Err(e) = marionette_engine::affinity::pin_current_thread(cpu)
                {
                    tracing::warn!("decoder thread not pinned: {e}");
                }
                let mut source = match open_source(&spec_owned, &options) {
                    Ok(s) => s,
                    Err(e) => {
                        let _ = opened_tx.send(Err(e));
                        return;
                    }
                };
                let opened = Opened {
                    name: source.name().to_owned(),
                    width: source.width(),
                    height: source.height(),
                    fps: source.fps(),
                    len: source.len_hint(),
                };
                if opened_tx.send(Ok(opened)).is_err() {
                    return;
                }
                decode(&mut *source, &frames_tx, &spare_rx);
            })
            .map_err(|e| source_err(spec, format!("cannot start the decoder thread: {e}")))?;
        let opened = opened_rx
            .recv()
            .map_err(|_| source_err(spec, "the decoder thread ended before opening the source"))??;
        Ok(Self {
            name: opened.name,
            width: opened.width,
            height: opened.height,
            fps: opened.fps,
            len: opened.len,
            frames,
            spare,
            done: false,
        })
    }
}

/// The thread's loop: until the stream ends, fails, or the reader is gone.
fn decode(source: &mut dyn FrameSource, out: &SyncSender<Result<Frame, HostError>>, spare: &Receiver<Vec<u8>>) {
    loop {
        // A buffer the reader handed back, else a new one.
        let rgb = spare.try_recv().unwrap_or_default();
        let mut frame = Frame { index: 0, timestamp: 0.0, width: 0, height: 0, rgb };
        match source.read_into(&mut frame) {
            Ok(true) => {
                if out.send(Ok(frame)).is_err() {
                    return;
                }
            }
            // The end of the stream: dropping the sender says so.
            Ok(false) => return,
            Err(e) => {
                let _ = out.send(Err(e));
                return;
            }
        }
    }
}

impl FrameSource for ReadAhead {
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
        self.fps
    }

    fn len_hint(&self) -> Option<u64> {
        self.len
    }

    fn read_into(&mut self, frame: &mut Frame) -> Result<bool, HostError> {
        if self.done {
            return Ok(false);
        }
        match self.frames.recv() {
            Ok(Ok(mut next)) => {
                std::mem::swap(frame, &mut next);
                // The caller's old buffer goes back for the next decode; if
                // the thread has enough already, it is dropped.
                let _ = self.spare.try_send(next.rgb);
                Ok(true)
            }
            Ok(Err(e)) => {
                self.done = true;
                Err(e)
            }
            // The sender is dropped when the stream ends.
            Err(_) => {
                self.done = true;
                Ok(false)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The same frames, in the same order, as the source read directly.
    #[test]
    fn yields_what_the_source_yields() -> Result<(), HostError> {
        let spec = "synth";
        let options = SourceOptions::default();
        let mut direct = open_source(spec, &options)?;
        let mut ahead = ReadAhead::spawn(spec, &options, None)?;
        assert_eq!((ahead.width(), ahead.height(), ahead.fps()), (direct.width(), direct.height(), direct.fps()));
        for _ in 0..12 {
            let (a, b) = (ahead.next_frame()?, direct.next_frame()?);
            let (Some(a), Some(b)) = (a, b) else { panic!("synth ended early") };
            assert_eq!((a.index, a.timestamp, a.width, a.height), (b.index, b.timestamp, b.width, b.height));
            assert!(a.rgb == b.rgb, "frame {} differs", a.index);
        }
        Ok(())
    }

    #[test]
    fn open_errors_come_back_from_spawn() {
        let err = ReadAhead::spawn("/nonexistent/clip.y4m", &SourceOptions::default(), None);
        let Err(e) = err else { panic!("opened a missing file") };
        assert!(e.to_string().contains("/nonexistent/clip.y4m"), "{e}");
    }

    #[test]
    fn the_end_of_a_stream_is_the_end() -> Result<(), HostError> {
        let dir = std::env::temp_dir().join(format!("marionette-ahead-{}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|e| source_err("test", e))?;
        let path = dir.join("one.png");
        ::image::RgbImage::from_pixel(8, 6, ::image::Rgb([10, 20, 30]))
            .save(&path)
            .map_err(|e| source_err("test", e))?;
        let mut ahead = ReadAhead::spawn(&path.to_string_lossy(), &SourceOptions::default(), None)?;
        assert!(ahead.next_frame()?.is_some());
        assert!(ahead.next_frame()?.is_none());
        assert!(ahead.next_frame()?.is_none());
        let _ = std::fs::remove_dir_all(&dir);
        Ok(())
    }
}
