//! YUV4MPEG2 (`.y4m`) files: a reader that yields RGB [`Frame`]s and a
//! writer.
//!
//! A stream is one header line, `YUV4MPEG2 W<w> H<h> F<num>:<den> [I..] [A..]
//! [C<space>] [X<ext>]...`, then per frame a `FRAME[ params]` line and the
//! planes Y, Cb, Cr (8 bits, no padding; chroma planes `ceil(w/sx) x
//! ceil(h/sy)`).
//!
//! Read: colour spaces `420jpeg` (also the default when `C` is absent),
//! `420mpeg2`, `420paldv`, `420`, `422`, `411`, `444` and `mono`; anything
//! else (`444alpha`, `420p10`, ...) is an error that names it. Range:
//! `XCOLORRANGE=FULL` (ffmpeg writes it for full-range input) or
//! `=LIMITED`; limited is the default. Matrix: BT.601; a non-standard
//! `XCOLORMATRIX=BT709` tag selects BT.709. Chroma is upsampled by
//! replication (each luma pixel takes the chroma sample of its block), as
//! ffmpeg's unscaled and OpenCV's YUV->RGB paths do; the three 4:2:0 sitings
//! differ only in the sub-pixel position of chroma, which replication does
//! not use. See [`super::yuv`] for the arithmetic.
//!
//! Write: [`Y4mWriter`] writes 4:4:4 (`C444`) or 4:2:0 (`C420jpeg`, each
//! chroma sample the mean of its 2x2 block, edge blocks of odd sizes
//! averaging the pixels they have), full range by default
//! (`XCOLORRANGE=FULL`, lossless up to 8-bit rounding) or limited.

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Read, Seek, Write};
use std::path::Path;

use super::yuv::{ColorMatrix, ColorRange, RgbToYcc, YccToRgb};
use super::{FrameSource, io_reason, source_err};
use crate::{Frame, HostError};

/// The largest width or height a Y4M header may give.
pub const MAX_DIM: u32 = 16384;
const MAX_HEADER: u64 = 4096;
const MAGIC: &[u8] = b"YUV4MPEG2 ";

/// A Y4M colour space (the header's `C` tag).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Y4mColorspace {
    /// 4:2:0, chroma centred between luma samples (`C420jpeg`, `C420`).
    C420jpeg,
    /// 4:2:0, chroma co-sited horizontally with luma (`C420mpeg2`).
    C420mpeg2,
    /// 4:2:0, PAL-DV siting (`C420paldv`).
    C420paldv,
    /// 4:2:2 (`C422`).
    C422,
    /// 4:1:1 (`C411`).
    C411,
    /// 4:4:4 (`C444`).
    C444,
    /// Luma only (`Cmono`).
    Mono,
}

impl Y4mColorspace {
    fn parse(tag: &str) -> Option<Self> {
        Some(match tag {
            "420jpeg" | "420" => Self::C420jpeg,
            "420mpeg2" => Self::C420mpeg2,
            "420paldv" => Self::C420paldv,
            "422" => Self::C422,
            "411" => Self::C411,
            "444" => Self::C444,
            "mono" => Self::Mono,
            _ => return None,
        })
    }

    pub fn tag(self) -> &'static str {
        match self {
            Self::C420jpeg => "420jpeg",
            Self::C420mpeg2 => "420mpeg2",
            Self::C420paldv => "420paldv",
            Self::C422 => "422",
            Self::C411 => "411",
            Self::C444 => "444",
            Self::Mono => "mono",
        }
    }

    /// Horizontal and vertical chroma subsampling; `None` for mono.
    fn subsampling(self) -> Option<(usize, usize)> {
        match self {
            Self::C420jpeg | Self::C420mpeg2 | Self::C420paldv => Some((2, 2)),
            Self::C422 => Some((2, 1)),
            Self::C411 => Some((4, 1)),
            Self::C444 => Some((1, 1)),
            Self::Mono => None,
        }
    }
}

/// The parsed stream header.
#[derive(Debug, Clone, PartialEq)]
pub struct Y4mHeader {
    pub width: u32,
    pub height: u32,
    /// Frame rate as a fraction (`F30000:1001`).
    pub fps_num: u32,
    pub fps_den: u32,
    pub colorspace: Y4mColorspace,
    pub range: ColorRange,
    pub matrix: ColorMatrix,
}

impl Y4mHeader {
    fn parse(line: &[u8], fallback_fps: Option<f64>) -> Result<Self, String> {
        let Some(rest) = line.strip_prefix(MAGIC) else {
            return Err("not a Y4M file (no YUV4MPEG2 signature)".into());
        };
        let text = std::str::from_utf8(rest).map_err(|_| "header is not ASCII text".to_string())?;
        let (mut width, mut height, mut fps) = (None, None, None);
        let mut colorspace = Y4mColorspace::C420jpeg;
        let mut range = ColorRange::Limited;
        let mut matrix = ColorMatrix::Bt601;
        for tok in text.split(' ').filter(|t| !t.is_empty()) {
            let (key, val) = tok.split_at(1);
            match key {
                "W" => width = Some(parse_dim(val, "width")?),
                "H" => height = Some(parse_dim(val, "height")?),
                "F" => fps = Some(parse_ratio(val).ok_or_else(|| format!("bad frame rate F{val}"))?),
                "C" => {
                    colorspace = Y4mColorspace::parse(val).ok_or_else(|| {
                        format!(
                            "unsupported colour space C{val} (supported: 420jpeg, 420mpeg2, 420paldv, 422, 411, 444, mono)"
                        )
                    })?
                }
                "I" if !matches!(val, "p" | "?") => {
                    tracing::debug!("y4m interlacing I{val}: frames are read as progressive");
                }
                "X" => match val.split_once('=') {
                    Some(("COLORRANGE", v)) => {
                        range = match v.to_ascii_uppercase().as_str() {
                            "FULL" => ColorRange::Full,
                            "LIMITED" => ColorRange::Limited,
                            _ => return Err(format!("unknown XCOLORRANGE={v}")),
                        }
                    }
                    Some(("COLORMATRIX", v)) => {
                        matrix = match v.to_ascii_uppercase().as_str() {
                            "BT601" | "BT470BG" | "SMPTE170M" => ColorMatrix::Bt601,
                            "BT709" => ColorMatrix::Bt709,
                            _ => return Err(format!("unsupported XCOLORMATRIX={v} (supported: BT601, BT709)")),
                        }
                    }
                    _ => {}
                },
                _ => {} // A (aspect) and unknown tags carry nothing we use.
            }
        }
        let width = width.ok_or("header has no width (W)")?;
        let height = height.ok_or("header has no height (H)")?;
        let (fps_num, fps_den) = match fps {
            Some(f) => f,
            None => match fallback_fps {
                Some(f) => ratio_of(f).ok_or_else(|| format!("bad frame rate {f}"))?,
                None => return Err("header has no frame rate (F) and none was given".into()),
            },
        };
        Ok(Self {
            width,
            height,
            fps_num,
            fps_den,
            colorspace,
            range,
            matrix,
        })
    }

    /// Bytes of one frame's planes.
    pub fn frame_bytes(&self) -> usize {
        let (w, h) = (self.width as usize, self.height as usize);
        match self.colorspace.subsampling() {
            None => w * h,
            Some((sx, sy)) => w * h + 2 * w.div_ceil(sx) * h.div_ceil(sy),
        }
    }

    pub fn fps(&self) -> f64 {
        f64::from(self.fps_num) / f64::from(self.fps_den)
    }
}

fn parse_dim(v: &str, what: &str) -> Result<u32, String> {
    match v.parse::<u32>() {
        Ok(d) if (1..=MAX_DIM).contains(&d) => Ok(d),
        _ => Err(format!("bad {what} {v:?} (1..={MAX_DIM})")),
    }
}

fn parse_ratio(v: &str) -> Option<(u32, u32)> {
    let (n, d) = v.split_once(':')?;
    let (n, d) = (n.parse::<u32>().ok()?, d.parse::<u32>().ok()?);
    (n > 0 && d > 0).then_some((n, d))
}

/// A frame rate as a fraction: integer rates over 1, NTSC rates over 1001,
/// others over 1000.
fn ratio_of(fps: f64) -> Option<(u32, u32)> {
    if !(fps.is_finite() && fps > 0.0 && fps < 1e6) {
        return None;
    }
    if fps.fract() == 0.0 {
        return Some((fps as u32, 1));
    }
    // 29.97 and 23.976 mean the NTSC rates k * 1000/1001.
    let k = (fps * 1.001).round();
    if (k * 1000.0 / 1001.0 - fps).abs() < 0.005 {
        return Some((k as u32 * 1000, 1001));
    }
    Some(((fps * 1000.0).round() as u32, 1000))
}

/// A frame's line without parameters, as this writer and ffmpeg write it.
const FRAME_LINE: &[u8] = b"FRAME\n";

/// Reads a Y4M stream frame by frame into RGB.
#[derive(Debug)]
pub struct Y4mReader<R> {
    name: String,
    reader: R,
    header: Y4mHeader,
    tables: YccToRgb,
    /// One frame's planes, reused.
    planes: Vec<u8>,
    line: Vec<u8>,
    index: u64,
    done: bool,
    /// Frames in a file whose every frame is a bare `FRAME` line and its
    /// planes (what ffmpeg and `Y4mWriter` write); `None` otherwise.
    len: Option<u64>,
}

impl Y4mReader<BufReader<File>> {
    /// Opens a file; errors name it.
    pub fn open(path: &Path, fallback_fps: Option<f64>) -> Result<Self, HostError> {
        let name = path.display().to_string();
        let file = File::open(path).map_err(|e| source_err(&name, io_reason(&e)))?;
        let size = file.metadata().map(|m| m.len()).ok();
        let mut reader = Self::new(BufReader::with_capacity(1 << 16, file), name, fallback_fps)?;
        // The header line is what the reader has consumed so far.
        let header = reader.reader.stream_position().ok();
        let frame = reader.header.frame_bytes() as u64 + FRAME_LINE.len() as u64;
        reader.len = match (size, header) {
            (Some(size), Some(header)) if size >= header && (size - header).is_multiple_of(frame) => Some((size - header) / frame),
            _ => None,
        };
        Ok(reader)
    }
}

impl<R: BufRead> Y4mReader<R> {
    /// Reads the header from `reader`; `name` labels errors. `fallback_fps`
    /// is used only when the header has no `F` tag.
    pub fn new(
        mut reader: R,
        name: impl Into<String>,
        fallback_fps: Option<f64>,
    ) -> Result<Self, HostError> {
        let name = name.into();
        let mut line = Vec::new();
        let got = read_line(&mut reader, &mut line, MAX_HEADER)
            .map_err(|e| source_err(&name, io_reason(&e)))?;
        if !got {
            return Err(source_err(&name, "empty file, not a Y4M stream"));
        }
        if !line.ends_with(b"\n") {
            let reason = if line.starts_with(MAGIC) {
                "truncated or overlong Y4M header"
            } else {
                "not a Y4M file (no YUV4MPEG2 signature)"
            };
            return Err(source_err(&name, reason));
        }
        line.pop();
        let header = Y4mHeader::parse(&line, fallback_fps).map_err(|r| source_err(&name, r))?;
        tracing::debug!(?header, file = %name, "y4m header");
        let tables = YccToRgb::new(header.matrix, header.range);
        Ok(Self {
            name,
            reader,
            header,
            tables,
            planes: Vec::new(),
            line,
            index: 0,
            done: false,
            len: None,
        })
    }

    pub fn header(&self) -> &Y4mHeader {
        &self.header
    }

    fn frame_err(&self, reason: impl std::fmt::Display) -> HostError {
        source_err(format!("{} frame {}", self.name, self.index), reason)
    }

    /// Reads the next frame's planes; `false` at a clean end of stream.
    fn read_planes(&mut self) -> Result<bool, HostError> {
        let got = read_line(&mut self.reader, &mut self.line, 1024)
            .map_err(|e| self.frame_err(io_reason(&e)))?;
        if !got {
            return Ok(false);
        }
        if !self.line.starts_with(b"FRAME") {
            let shown: String = String::from_utf8_lossy(&self.line[..self.line.len().min(16)])
                .chars()
                .map(|c| if c.is_control() { '?' } else { c })
                .collect();
            return Err(self.frame_err(format!("expected a FRAME marker, found {shown:?}")));
        }
        if !self.line.ends_with(b"\n") {
            return Err(self.frame_err("truncated FRAME header"));
        }
        let need = self.header.frame_bytes();
        self.planes.clear();
        // `take` + `read_to_end` grows the buffer only as data arrives, so a
        // lying header cannot make us allocate a frame the file lacks.
        let got = (&mut self.reader)
            .take(need as u64)
            .read_to_end(&mut self.planes)
            .map_err(|e| self.frame_err(io_reason(&e)))?;
        if got < need {
            return Err(self.frame_err(format!("truncated: {got} of {need} bytes")));
        }
        Ok(true)
    }

    fn convert(&mut self, rgb: &mut [u8]) {
        let (w, h) = (self.header.width as usize, self.header.height as usize);
        let (luma, chroma) = self.planes.split_at(w * h);
        let t = &self.tables;
        let Some((sx, sy)) = self.header.colorspace.subsampling() else {
            for (px, &y) in rgb.chunks_exact_mut(3).zip(luma) {
                let v = t.luma(y);
                px.copy_from_slice(&[v, v, v]);
            }
            return;
        };
        let cw = w.div_ceil(sx);
        let (cb_plane, cr_plane) = chroma.split_at(chroma.len() / 2);
        for (row, (y_row, out_row)) in luma.chunks_exact(w).zip(rgb.chunks_exact_mut(w * 3)).enumerate() {
            let c0 = (row / sy) * cw;
            let (cb, cr) = (&cb_plane[c0..c0 + cw], &cr_plane[c0..c0 + cw]);
            match sx {
                1 => t.row::<1>(y_row, cb, cr, out_row),
                2 => t.row::<2>(y_row, cb, cr, out_row),
                _ => t.row::<4>(y_row, cb, cr, out_row),
            }
        }
    }
}

impl<R: BufRead + std::fmt::Debug> FrameSource for Y4mReader<R> {
    fn name(&self) -> &str {
        &self.name
    }
    fn width(&self) -> u32 {
        self.header.width
    }
    fn height(&self) -> u32 {
        self.header.height
    }
    fn fps(&self) -> Option<f64> {
        Some(self.header.fps())
    }
    fn len_hint(&self) -> Option<u64> {
        self.len
    }

    fn read_into(&mut self, frame: &mut Frame) -> Result<bool, HostError> {
        if self.done {
            return Ok(false);
        }
        match self.read_planes() {
            Ok(true) => {}
            other => {
                self.done = true;
                return other;
            }
        }
        let (w, h) = (self.header.width, self.header.height);
        frame.rgb.resize(w as usize * h as usize * 3, 0);
        let mut rgb = std::mem::take(&mut frame.rgb);
        self.convert(&mut rgb);
        frame.rgb = rgb;
        frame.index = self.index;
        frame.timestamp =
            self.index as f64 * f64::from(self.header.fps_den) / f64::from(self.header.fps_num);
        frame.width = w;
        frame.height = h;
        self.index += 1;
        Ok(true)
    }
}

/// Reads one line (through `\n`, kept) of at most `max` bytes into `buf`;
/// `false` if the stream ended before any byte.
fn read_line<R: BufRead>(reader: &mut R, buf: &mut Vec<u8>, max: u64) -> std::io::Result<bool> {
    buf.clear();
    let n = reader.by_ref().take(max).read_until(b'\n', buf)?;
    Ok(n > 0)
}

/// The chroma layout [`Y4mWriter`] writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Y4mChroma {
    /// Full-resolution chroma (`C444`): exact up to 8-bit rounding.
    #[default]
    C444,
    /// 2x2-subsampled chroma, centred (`C420jpeg`).
    C420jpeg,
}

/// How [`Y4mWriter`] encodes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Y4mWriterOptions {
    pub chroma: Y4mChroma,
    /// Full range writes `XCOLORRANGE=FULL`; limited writes `XCOLORRANGE=LIMITED`.
    pub range: ColorRange,
    /// Frame rate as a fraction `num/den`.
    pub fps_num: u32,
    pub fps_den: u32,
}

impl Default for Y4mWriterOptions {
    fn default() -> Self {
        Self {
            chroma: Y4mChroma::C444,
            range: ColorRange::Full,
            fps_num: 30,
            fps_den: 1,
        }
    }
}

impl Y4mWriterOptions {
    /// Sets the frame rate from frames per second (29.97 becomes 30000:1001).
    pub fn with_fps(mut self, fps: f64) -> Result<Self, HostError> {
        let (n, d) =
            ratio_of(fps).ok_or_else(|| HostError::Invalid(format!("bad frame rate {fps}")))?;
        self.fps_num = n;
        self.fps_den = d;
        Ok(self)
    }
}

/// Writes RGB frames as a Y4M stream (BT.601).
#[derive(Debug)]
pub struct Y4mWriter<W: Write> {
    name: String,
    out: W,
    width: u32,
    height: u32,
    chroma: Y4mChroma,
    enc: RgbToYcc,
    planes: Vec<u8>,
    /// Chroma sums of one chroma row (Cb, Cr, count), reused.
    sums: Vec<(i64, i64, i64)>,
    frames: u64,
}

impl Y4mWriter<BufWriter<File>> {
    /// Creates (truncates) `path` and writes the header.
    pub fn create(
        path: &Path,
        width: u32,
        height: u32,
        options: Y4mWriterOptions,
    ) -> Result<Self, HostError> {
        let name = path.display().to_string();
        let file = File::create(path).map_err(|e| source_err(&name, io_reason(&e)))?;
        Self::new(
            BufWriter::with_capacity(1 << 16, file),
            name,
            width,
            height,
            options,
        )
    }
}

impl<W: Write> Y4mWriter<W> {
    /// Writes the header to `out`; `name` labels errors.
    pub fn new(
        mut out: W,
        name: impl Into<String>,
        width: u32,
        height: u32,
        options: Y4mWriterOptions,
    ) -> Result<Self, HostError> {
        let name = name.into();
        if !(1..=MAX_DIM).contains(&width) || !(1..=MAX_DIM).contains(&height) {
            return Err(source_err(
                &name,
                format!("bad frame size {width}x{height} (1..={MAX_DIM})"),
            ));
        }
        if options.fps_num == 0 || options.fps_den == 0 {
            return Err(source_err(
                &name,
                format!("bad frame rate {}:{}", options.fps_num, options.fps_den),
            ));
        }
        let c = match options.chroma {
            Y4mChroma::C444 => "444",
            Y4mChroma::C420jpeg => "420jpeg",
        };
        let range = match options.range {
            ColorRange::Full => "FULL",
            ColorRange::Limited => "LIMITED",
        };
        writeln!(
            out,
            "YUV4MPEG2 W{width} H{height} F{}:{} Ip A1:1 C{c} XCOLORRANGE={range}",
            options.fps_num, options.fps_den
        )
        .map_err(|e| source_err(&name, io_reason(&e)))?;
        Ok(Self {
            name,
            out,
            width,
            height,
            chroma: options.chroma,
            enc: RgbToYcc::new(ColorMatrix::Bt601, options.range),
            planes: Vec::new(),
            sums: Vec::new(),
            frames: 0,
        })
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Appends one frame; it must have the stream's size.
    pub fn write_frame(&mut self, frame: &Frame) -> Result<(), HostError> {
        let what = || format!("{} frame {}", self.name, self.frames);
        let (w, h) = (self.width as usize, self.height as usize);
        if frame.width != self.width || frame.height != self.height || frame.rgb.len() != w * h * 3
        {
            return Err(source_err(
                what(),
                format!(
                    "frame is {}x{} ({} bytes), the stream is {}x{}",
                    frame.width,
                    frame.height,
                    frame.rgb.len(),
                    self.width,
                    self.height
                ),
            ));
        }
        self.planes.clear();
        self.planes
            .extend(frame.rgb.chunks_exact(3).map(|p| self.enc.y(p)));
        match self.chroma {
            Y4mChroma::C444 => {
                let start = self.planes.len();
                self.planes.resize(start + 2 * w * h, 0);
                let (cb, cr) = self.planes[start..].split_at_mut(w * h);
                for ((p, cb), cr) in frame.rgb.chunks_exact(3).zip(cb).zip(cr) {
                    let (b, r) = self.enc.chroma_fixed(p);
                    *cb = RgbToYcc::chroma_code(i64::from(b), 1);
                    *cr = RgbToYcc::chroma_code(i64::from(r), 1);
                }
            }
            Y4mChroma::C420jpeg => {
                let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
                let start = self.planes.len();
                self.planes.resize(start + 2 * cw * ch, 0);
                let (cb_plane, cr_plane) = self.planes[start..].split_at_mut(cw * ch);
                for (crow, (cb_row, cr_row)) in cb_plane
                    .chunks_exact_mut(cw)
                    .zip(cr_plane.chunks_exact_mut(cw))
                    .enumerate()
                {
                    self.sums.clear();
                    self.sums.resize(cw, (0, 0, 0));
                    for row in frame.rgb.chunks_exact(w * 3).skip(2 * crow).take(2) {
                        for (x, p) in row.chunks_exact(3).enumerate() {
                            let (b, r) = self.enc.chroma_fixed(p);
                            let s = &mut self.sums[x / 2];
                            s.0 += i64::from(b);
                            s.1 += i64::from(r);
                            s.2 += 1;
                        }
                    }
                    for ((&(b, r, n), cb), cr) in self.sums.iter().zip(cb_row).zip(cr_row) {
                        *cb = RgbToYcc::chroma_code(b, n);
                        *cr = RgbToYcc::chroma_code(r, n);
                    }
                }
            }
        }
        self.out
            .write_all(FRAME_LINE)
            .and_then(|()| self.out.write_all(&self.planes))
            .map_err(|e| source_err(what(), io_reason(&e)))?;
        self.frames += 1;
        Ok(())
    }

    /// Flushes and returns the sink.
    pub fn finish(mut self) -> Result<W, HostError> {
        self.out
            .flush()
            .map_err(|e| source_err(&self.name, io_reason(&e)))?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests;
