//! The godfather database: one file holding the names, every enrolled
//! crop, and the learnt model, so that `identify` loads without learning.
//!
//! Layout (little-endian): the magic `MRNTGODF`, the format version
//! (u32), the header's length (u32) and the header as JSON (names,
//! sample sources, method, threshold, each channel's shape and spread),
//! then the crops (u8), then per channel its mean, basis (column-major)
//! and gallery points (f32), then an FNV-1a 64 checksum of all that came
//! before. docs/formats.md describes it. A file is written to a temporary
//! file beside it, synced and renamed over it: a crash leaves the old file
//! or the new one, never half of one.

use std::io::Write;
use std::path::Path;

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use super::FaceError;
use super::crop::CROP_LEN;
use super::features::Channel;
use super::model::{ChannelModel, Method, Model, Sample};
use super::subspace::Subspace;

const MAGIC: &[u8; 8] = b"MRNTGODF";
/// The format version this build writes and reads.
pub const VERSION: u32 = 1;
/// Headers beyond this are corrupt, not large.
const MAX_HEADER: usize = 64 << 20;

#[derive(Debug, Serialize, Deserialize)]
struct Header {
    method: Method,
    people: Vec<String>,
    /// The people who are never named.
    #[serde(default)]
    strangers: Vec<String>,
    samples: Vec<SampleHeader>,
    threshold: Option<f64>,
    impostors: Vec<f64>,
    gallery: Vec<usize>,
    channels: Vec<ChannelHeader>,
}

#[derive(Debug, Serialize, Deserialize)]
struct SampleHeader {
    person: usize,
    source: String,
}

#[derive(Debug, Serialize, Deserialize)]
struct ChannelHeader {
    channel: Channel,
    dim: usize,
    rank: usize,
    spread: (f64, f64),
}

/// What a database file holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Stored {
    pub people: Vec<String>,
    pub strangers: Vec<String>,
    pub samples: Vec<Sample>,
    /// `None` only for a database with nobody in it.
    pub model: Option<Model>,
}

/// 64-bit FNV-1a.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// The file's bytes.
pub fn encode(db: &Stored) -> Result<Vec<u8>, FaceError> {
    let model = db.model.as_ref();
    let header = Header {
        method: model.map_or(Method::default(), |m| m.method),
        people: db.people.clone(),
        strangers: db.strangers.clone(),
        samples: db.samples.iter().map(|s| SampleHeader { person: s.person, source: s.source.clone() }).collect(),
        threshold: model.and_then(|m| m.threshold),
        impostors: model.map_or_else(Vec::new, |m| m.impostors.clone()),
        gallery: model.map_or_else(Vec::new, |m| m.gallery.clone()),
        channels: model.map_or_else(Vec::new, |m| {
            m.channels
                .iter()
                .map(|c| ChannelHeader { channel: c.channel, dim: c.space.dim(), rank: c.space.rank(), spread: c.spread })
                .collect()
        }),
    };
    let json = serde_json::to_vec(&header).map_err(|e| FaceError::Database(format!("header: {e}")))?;
    let mut out = Vec::new();
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&u32::try_from(json.len()).map_err(|_| FaceError::Database("header too long".into()))?.to_le_bytes());
    out.extend_from_slice(&json);
    for s in &db.samples {
        out.extend_from_slice(&s.crop);
    }
    let floats = |out: &mut Vec<u8>, v: &mut dyn Iterator<Item = f32>| v.for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
    for c in model.map_or(&[][..], |m| &m.channels[..]) {
        floats(&mut out, &mut c.space.mean.iter().copied());
        floats(&mut out, &mut c.space.basis.iter().copied());
        floats(&mut out, &mut c.points.iter().flatten().copied());
    }
    let sum = fnv1a(&out);
    out.extend_from_slice(&sum.to_le_bytes());
    Ok(out)
}

/// Reads a file's bytes back; `what` names the file in errors.
pub fn decode(bytes: &[u8], what: &str) -> Result<Stored, FaceError> {
    let bad = |reason: String| FaceError::Database(format!("{what}: {reason}"));
    if bytes.len() < 24 || &bytes[..8] != MAGIC {
        return Err(bad("not a marionette godfather database (no MRNTGODF header)".into()));
    }
    let (body, sum) = bytes.split_at(bytes.len() - 8);
    if fnv1a(body).to_le_bytes() != sum {
        return Err(bad("checksum mismatch: the file is damaged or was cut short".into()));
    }
    let word = |at: usize| u32::from_le_bytes([body[at], body[at + 1], body[at + 2], body[at + 3]]);
    let version = word(8);
    if version != VERSION {
        return Err(bad(format!("format version {version}; this build reads version {VERSION}")));
    }
    let len = word(12) as usize;
    if len > MAX_HEADER || 16 + len > body.len() {
        return Err(bad(format!("header of {len} bytes does not fit the file")));
    }
    let header: Header = serde_json::from_slice(&body[16..16 + len]).map_err(|e| bad(format!("header: {e}")))?;
    let mut rest = Rest { bytes: &body[16 + len..], what };
    let people = header.people.len();
    let mut samples = Vec::with_capacity(header.samples.len().min(rest.bytes.len() / CROP_LEN));
    for s in &header.samples {
        if s.person >= people {
            return Err(bad(format!("a sample of person {} among {people}", s.person)));
        }
        samples.push(Sample { person: s.person, source: s.source.clone(), crop: rest.take(Some(CROP_LEN), "the crops")?.to_vec() });
    }
    let floats = |b: &[u8]| -> Vec<f32> { b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect() };
    let mut channels = Vec::new();
    let rows = header.gallery.len();
    for c in &header.channels {
        if c.dim != c.channel.dims() {
            return Err(bad(format!("channel {:?} of {} features; this build computes {}", c.channel, c.dim, c.channel.dims())));
        }
        let mean = floats(rest.take(c.dim.checked_mul(4), "a channel's mean")?);
        let basis = floats(rest.take(c.dim.checked_mul(c.rank).and_then(|n| n.checked_mul(4)), "a channel's basis")?);
        let points = floats(rest.take(rows.checked_mul(c.rank).and_then(|n| n.checked_mul(4)), "a channel's gallery")?);
        let points = if c.rank == 0 { vec![Vec::new(); rows] } else { points.chunks_exact(c.rank).map(<[f32]>::to_vec).collect() };
        let space = Subspace { mean, basis: DMatrix::from_vec(c.dim, c.rank, basis) };
        channels.push(ChannelModel { channel: c.channel, space, points, spread: c.spread });
    }
    let kinds: Vec<Channel> = channels.iter().map(|c| c.channel).collect();
    if !kinds.is_empty() && kinds != header.method.channels() {
        return Err(bad(format!("channels {kinds:?} are not those of method {:?}", header.method)));
    }
    if !rest.bytes.is_empty() {
        return Err(bad(format!("{} bytes after the model", rest.bytes.len())));
    }
    if header.gallery.iter().any(|&p| p >= people) || (people > 0 && channels.is_empty()) || header.strangers.iter().any(|s| !header.people.contains(s)) {
        return Err(bad("the model does not match the people".into()));
    }
    let model = (!channels.is_empty()).then_some(Model {
        method: header.method,
        channels,
        gallery: header.gallery,
        threshold: header.threshold,
        impostors: header.impostors,
    });
    Ok(Stored { people: header.people, strangers: header.strangers, samples, model })
}

/// The part of a file not read yet.
struct Rest<'a> {
    bytes: &'a [u8],
    what: &'a str,
}

impl<'a> Rest<'a> {
    /// The next `n` bytes (`None`: a size that overflowed).
    fn take(&mut self, n: Option<usize>, part: &str) -> Result<&'a [u8], FaceError> {
        match n {
            Some(n) if n <= self.bytes.len() => {
                let (a, b) = self.bytes.split_at(n);
                self.bytes = b;
                Ok(a)
            }
            _ => Err(FaceError::Database(format!("{}: {part} is cut short", self.what))),
        }
    }
}

/// Writes `bytes` to `path` so that a crash leaves the old file or the
/// new one: a temporary file in the same directory, synced, renamed. The
/// temporary files of writers that died before their rename are removed.
///
/// `MARIONETTE_FAULT_PAUSE_WRITE_MS` (a fault-injection hook for the
/// tests) pauses halfway through writing the temporary file, so that a
/// test can kill the process mid-write.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let pause = std::env::var("MARIONETTE_FAULT_PAUSE_WRITE_MS").ok().and_then(|v| v.parse().ok()).map(std::time::Duration::from_millis);
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        let (first, second) = bytes.split_at(bytes.len() / 2);
        f.write_all(first)?;
        if let Some(pause) = pause {
            f.flush()?;
            std::thread::sleep(pause);
        }
        f.write_all(second)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        // The rename itself is durable once the directory is synced.
        std::fs::File::open(dir)?.sync_all()
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    } else {
        remove_orphans(dir, &name);
    }
    written
}

/// Removes `.NAME.PID.tmp` files whose process is gone (Linux: no
/// /proc/PID), the remains of writers killed mid-write.
fn remove_orphans(dir: &Path, name: &str) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    let prefix = format!(".{name}.");
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = file.strip_prefix(&prefix).and_then(|r| r.strip_suffix(".tmp")).and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        if pid != std::process::id() && Path::new("/proc/self").exists() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_file(e.path());
        }
    }
}
