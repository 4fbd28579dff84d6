//! OpenCV cascade classifiers (Haar and LBP) as flat arrays, OpenCV's
//! `detectMultiScale` scale loop and `groupRectangles`, a CPU twin of the
//! per-window evaluation ([`cpu`]) and the WGSL evaluation with stage-wise
//! compaction of surviving windows ([`gpu`]).
//!
//! The semantics follow OpenCV 4's `CascadeClassifier` (cascadedetect.cpp):
//! scales are `float`, each layer is the image resized to
//! `cvRound(size / scale)`, windows step by 2 below scale 2 and by 1 above,
//! the window right after one that fails stage 0 is skipped, the variance
//! normalisation uses the window shrunk by one pixel on every side, and a
//! window whose normalised deviation is tiny is rejected outright. Stage sums
//! are accumulated exactly in 64-bit fixed point (2^-40), where OpenCV uses a
//! `double`; the two differ only when a stage sum lies within ~1e-13 of its
//! threshold.

pub mod cpu;
pub mod gpu;
pub mod split;
pub mod tiles;
mod xml;

use std::path::{Path, PathBuf};

pub use xml::parse_cascade;

/// Fixed-point scale of stage sums and leaf values: 2^40.
pub const FIXED_SHIFT: i32 = 40;

/// What can go wrong loading or using a cascade.
#[derive(Debug, thiserror::Error)]
pub enum CascadeError {
    #[error("cascade {path}: cannot read: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("cascade {path}: not well-formed XML: {message}")]
    Xml { path: String, message: String },
    /// An element is missing or holds something that cannot be read.
    #[error("cascade {path}: element <{element}>: {reason}")]
    Element { path: String, element: String, reason: String },
    /// A well-formed file of a kind this loader does not evaluate.
    #[error("cascade {path}: unsupported: {what}")]
    Unsupported { path: String, what: String },
    #[error(
        "no cascade file found (tried {tried:?}); install Debian's opencv-data, pass --cascade PATH or set MARIONETTE_CASCADE"
    )]
    NotFound { tried: Vec<String> },
    #[error("invalid detection parameters: {0}")]
    Params(String),
    #[error("image {width}x{height}: {reason}")]
    Image { width: u32, height: u32, reason: String },
    #[error(transparent)]
    Gpu(#[from] crate::GpuError),
}

/// The feature family of a cascade.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum FeatureKind {
    Haar,
    Lbp,
}

/// One boosted stage: trees `first_tree..first_tree + ntrees`, passed when
/// the sum of their leaves is >= `threshold` (OpenCV's file value minus 1e-5f).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stage {
    pub first_tree: u32,
    pub ntrees: u32,
    pub threshold: f32,
}

/// One weak classifier: nodes `first_node..first_node + node_count`, leaves
/// from `first_leaf`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tree {
    pub first_node: u32,
    pub node_count: u32,
    pub first_leaf: u32,
}

/// A tree node. `left`/`right` > 0 name a node of the same tree (relative
/// to its first node); <= 0 name leaf `-v` of the tree. For LBP,
/// `subset` is the index of the node's 8-word category bit set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Node {
    pub feature: u32,
    pub threshold: f32,
    pub left: i32,
    pub right: i32,
    pub subset: u32,
}

/// A Haar-like feature: up to three weighted rects in window coordinates
/// (x, y, w, h); unused rects have weight 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HaarFeature {
    pub rects: [[i32; 4]; 3],
    pub weights: [f32; 3],
    pub tilted: bool,
}

/// A cascade flattened into arrays, ready for the CPU twin or the GPU.
#[derive(Debug, Clone)]
pub struct Cascade {
    /// Where it came from (for messages).
    pub source: String,
    pub kind: FeatureKind,
    /// The window the cascade was trained on (width, height).
    pub window: (u32, u32),
    pub stages: Vec<Stage>,
    pub trees: Vec<Tree>,
    pub nodes: Vec<Node>,
    pub leaves: Vec<f32>,
    /// LBP category bit sets, 8 words per node.
    pub subsets: Vec<i32>,
    pub haar: Vec<HaarFeature>,
    /// LBP features: the cell (x, y, w, h) of a 3x3 block.
    pub lbp: Vec<[i32; 4]>,
    pub has_tilted: bool,
    /// Windows whose normrect variance numerator is <= this are rejected
    /// ([`Cascade::min_variance_numerator`], computed on load).
    pub flat_limit: u64,
}

impl Cascade {
    /// Loads an OpenCV cascade XML file (current or old Haar format, LBP).
    pub fn from_file(path: &Path) -> Result<Self, CascadeError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| CascadeError::Io { path: name.clone(), source })?;
        parse_cascade(&text, &name)
    }

    /// True when every tree is a single node (a stump).
    pub fn is_stump_based(&self) -> bool {
        self.trees.iter().all(|t| t.node_count == 1)
    }

    /// The window-shrunk normalisation rect of Haar cascades (OpenCV's
    /// `normrect`): (1, 1, w - 2, h - 2).
    pub fn norm_rect(&self) -> [i32; 4] {
        [1, 1, self.window.0 as i32 - 2, self.window.1 as i32 - 2]
    }

    /// Leaf `i` in fixed point (2^-[`FIXED_SHIFT`]).
    pub fn leaf_fixed(&self, i: usize) -> i64 {
        to_fixed(self.leaves.get(i).copied().unwrap_or(0.0))
    }

    /// The smallest fixed-point stage sum that passes stage `s`.
    pub fn stage_threshold_fixed(&self, s: usize) -> i64 {
        let t = self.stages.get(s).map_or(0.0, |st| st.threshold);
        (f64::from(t) * f64::from(FIXED_SHIFT).exp2()).ceil() as i64
    }

    /// The largest `n = area * sqsum - sum^2` (the normrect's integer
    /// variance numerator) that OpenCV's `setWindow` rejects as too flat:
    /// it accepts iff `area * (float)(1 / sqrt(n)) < 0.1`. Windows with
    /// `n <= min_variance_numerator()` are rejected. LBP cascades: 0.
    pub fn min_variance_numerator(&self) -> u64 {
        if self.kind == FeatureKind::Lbp {
            return 0;
        }
        let r = self.norm_rect();
        let area = f64::from(r[2] * r[3]);
        let accepted = |n: u64| {
            let nf = (n as f64).sqrt();
            let f = (1.0 / nf) as f32;
            area * f64::from(f) < 0.1
        };
        // accepted() is monotone in n: binary search the boundary.
        let (mut lo, mut hi) = (1u64, 1u64 << 40);
        if accepted(lo) {
            return 0;
        }
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            if accepted(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        lo
    }
}

/// The fast mode's default variance floor (gray levels of standard
/// deviation; see [`Cascade::with_min_stddev`]), chosen on the shared photos
/// (engine/tests/cascade_fast.rs prints the sweep).
pub const FAST_MIN_STDDEV: f64 = 16.0;

impl Cascade {
    /// The fast mode's variance floor: a copy of the cascade that also
    /// rejects every window whose normalisation rect has a standard
    /// deviation below `stddev` gray levels (OpenCV rejects only nearly flat
    /// ones). Faces are textured, so few are lost while most background
    /// windows stop before stage 0; the CPU twin and the GPU apply the same
    /// integer test (`area * sqsum - sum^2 <= flat_limit`). Haar only.
    pub fn with_min_stddev(&self, stddev: f64) -> Result<Cascade, CascadeError> {
        if self.kind != FeatureKind::Haar {
            return Err(CascadeError::Params(format!("{}: a variance floor needs a Haar cascade", self.source)));
        }
        if !(0.0..=255.0).contains(&stddev) {
            return Err(CascadeError::Params(format!("minimum standard deviation {stddev} must be in 0..=255")));
        }
        let r = self.norm_rect();
        let area = f64::from(r[2] * r[3]);
        // n = area^2 * variance; reject n < area^2 * stddev^2.
        let floor = ((area * area * stddev * stddev).ceil() as u64).saturating_sub(1);
        let mut c = self.clone();
        c.flat_limit = c.flat_limit.max(floor);
        Ok(c)
    }
}

/// The fast mode's skin gate: a window is scanned only when at least
/// `min_fraction` of its pixels (its rect in the frame, as OpenCV reports
/// it) are skin under `skin` (the skin kernel's mask, morphology included).
/// Windows below it are rejected before stage 0, as flat windows are. The
/// GPU counts skin with the skin kernel's integral ([`crate::skin::Skin::
/// record_integral`]); the CPU twin with [`crate::skin::cpu::integral`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkinGate {
    pub min_fraction: f64,
    pub skin: crate::skin::SkinParams,
}

/// The fast mode's default skin fraction ([`SkinGate`]), chosen on the
/// shared photos (engine/tests/cascade_fast.rs prints the sweep).
pub const FAST_MIN_SKIN: f64 = 0.25;

impl SkinGate {
    pub fn new(min_fraction: f64) -> Result<Self, CascadeError> {
        if !(0.0..=1.0).contains(&min_fraction) {
            return Err(CascadeError::Params(format!("minimum skin fraction {min_fraction} must be in 0..=1")));
        }
        Ok(Self { min_fraction, skin: crate::skin::SkinParams::default() })
    }

    /// The threshold in 1/256ths as both sides test it: a window of `area`
    /// pixels passes when `256 * skin >= min_256 * area`.
    pub fn min_256(&self) -> u32 {
        (self.min_fraction * 256.0).ceil().clamp(0.0, 256.0) as u32
    }
}

/// The part of a `width` x `height` frame a region-of-interest search scans:
/// `roi` (x, y, w, h) grown by `margin` of its size on every side, clipped to
/// the frame, and snapped outward to multiples of 16 pixels (so that a
/// moving ROI keeps few distinct sizes and the GPU reuses its buffers).
/// `None` when nothing of it lies in the frame.
pub fn search_region(roi: Rect, margin: f64, width: u32, height: u32) -> Option<Rect> {
    let (w, h) = (f64::from(roi[2].max(0)), f64::from(roi[3].max(0)));
    let grow = |v: f64| (v * margin.max(0.0)).round() as i64;
    let x0 = (i64::from(roi[0]) - grow(w)).max(0) / 16 * 16;
    let y0 = (i64::from(roi[1]) - grow(h)).max(0) / 16 * 16;
    let x1 = ((i64::from(roi[0]) + roi[2] as i64 + grow(w) + 15) / 16 * 16).min(i64::from(width));
    let y1 = ((i64::from(roi[1]) + roi[3] as i64 + grow(h) + 15) / 16 * 16).min(i64::from(height));
    (x1 > x0 && y1 > y0).then(|| [x0 as i32, y0 as i32, (x1 - x0) as i32, (y1 - y0) as i32])
}

/// The `region` (x, y, w, h) of a packed image of `width` pixels a row and
/// `channels` bytes a pixel; an error if it does not lie inside the image.
pub fn crop(pixels: &[u8], width: u32, channels: usize, region: Rect) -> Result<Vec<u8>, CascadeError> {
    let [x, y, w, h] = region.map(|v| v.max(0) as usize);
    let stride = width as usize * channels;
    let mut out = Vec::with_capacity(w * h * channels);
    for row in y..y + h {
        let start = row * stride + x * channels;
        let line = pixels.get(start..start + w * channels).filter(|_| x + w <= width as usize).ok_or_else(|| {
            CascadeError::Image {
                width,
                height: (pixels.len() / stride.max(1)) as u32,
                reason: format!("region {region:?} is not inside the image"),
            }
        })?;
        out.extend_from_slice(line);
    }
    Ok(out)
}

/// Rects found in a crop, moved back to frame coordinates.
pub fn offset_rects(rects: &mut [Rect], region: Rect) {
    for r in rects {
        r[0] += region[0];
        r[1] += region[1];
    }
}

/// A leaf or threshold in fixed point (exact for every Debian cascade:
/// their smallest leaf is ~2.7e-5, whose last bit is above 2^-40).
pub fn to_fixed(v: f32) -> i64 {
    (f64::from(v) * f64::from(FIXED_SHIFT).exp2()).round() as i64
}

/// The cascade file a user meant: `explicit` (a path, or a bare file name
/// looked up in the system folders), else `$MARIONETTE_CASCADE`, else
/// `default_name` in Debian's opencv-data folders.
pub fn locate(explicit: Option<&Path>, default_name: &str) -> Result<PathBuf, CascadeError> {
    const DIRS: [&str; 4] = [
        "/usr/share/opencv4/haarcascades",
        "/usr/share/opencv/haarcascades",
        "/usr/share/opencv4/lbpcascades",
        "/usr/share/opencv/lbpcascades",
    ];
    let mut tried = Vec::new();
    let wanted: Option<PathBuf> =
        explicit.map(Path::to_path_buf).or_else(|| std::env::var_os("MARIONETTE_CASCADE").map(PathBuf::from));
    let name = match wanted {
        Some(p) => {
            if p.is_file() {
                return Ok(p);
            }
            tried.push(p.display().to_string());
            // A bare file name: look in the system folders.
            if p.components().count() != 1 {
                return Err(CascadeError::NotFound { tried });
            }
            p.display().to_string()
        }
        None => default_name.to_owned(),
    };
    for d in DIRS {
        let p = Path::new(d).join(&name);
        if p.is_file() {
            return Ok(p);
        }
        tried.push(p.display().to_string());
    }
    Err(CascadeError::NotFound { tried })
}

/// The default cascade of `marionette detect`.
pub const DEFAULT_CASCADE: &str = "haarcascade_frontalface_default.xml";

/// `detectMultiScale`'s parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectParams {
    pub scale_factor: f64,
    pub min_neighbors: u32,
    /// (width, height); OpenCV's `minSize`.
    pub min_size: (u32, u32),
    /// (width, height); `None` = the image size (OpenCV's empty `maxSize`).
    pub max_size: Option<(u32, u32)>,
}

impl Default for DetectParams {
    fn default() -> Self {
        Self { scale_factor: 1.1, min_neighbors: 3, min_size: (0, 0), max_size: None }
    }
}

/// One layer of the scale pyramid, as OpenCV's `ScaleData`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScaleLevel {
    pub scale: f32,
    /// The resized image: `cvRound(width / scale)` x `cvRound(height / scale)`.
    pub width: u32,
    pub height: u32,
    /// The window step: 2 below scale 2, else 1.
    pub ystep: u32,
    /// Window origins `x < scan_width` (step `ystep`).
    pub scan_width: u32,
    /// Window origins `y < scan_height` (step `ystep`; OpenCV's stripes can
    /// leave out the last row of an odd working height).
    pub scan_height: u32,
    /// The detected rect size at this scale: `cvRound(window * scale)`.
    pub win_width: u32,
    pub win_height: u32,
    /// The image the pyramid is of: OpenCV 4.14 clips candidates to it.
    pub image_width: u32,
    pub image_height: u32,
}

impl ScaleLevel {
    /// The level's grid of window origins: (columns, rows) at its step.
    pub fn grid(&self) -> (u32, u32) {
        let step = self.ystep.max(1);
        (self.scan_width.div_ceil(step), self.scan_height.div_ceil(step))
    }
}

/// `cvRound` of a float or double: round half to even.
fn round_i(v: f64) -> i64 {
    v.round_ties_even() as i64
}

fn round_f(v: f32) -> i64 {
    v.round_ties_even() as i64
}

/// OpenCV's scale loop for an image of `width` x `height`.
pub fn scale_levels(
    cascade: &Cascade,
    width: u32,
    height: u32,
    params: &DetectParams,
) -> Result<Vec<ScaleLevel>, CascadeError> {
    if params.scale_factor.is_nan() || params.scale_factor <= 1.0 || !params.scale_factor.is_finite() {
        return Err(CascadeError::Params(format!("scale factor {} must be > 1", params.scale_factor)));
    }
    let (ow, oh) = (i64::from(cascade.window.0), i64::from(cascade.window.1));
    let (iw, ih) = (i64::from(width), i64::from(height));
    if iw < ow || ih < oh {
        return Ok(Vec::new());
    }
    let (maxw, maxh) = match params.max_size {
        Some((w, h)) if w > 0 && h > 0 => (i64::from(w), i64::from(h)),
        _ => (iw, ih),
    };
    let (minw, minh) = (i64::from(params.min_size.0), i64::from(params.min_size.1));
    let mut all = Vec::new();
    let mut factor = 1.0f64;
    loop {
        let (ww, wh) = (round_i(ow as f64 * factor), round_i(oh as f64 * factor));
        if ww > iw || wh > ih {
            break;
        }
        all.push(factor as f32);
        factor *= params.scale_factor;
        if all.len() > 100_000 {
            return Err(CascadeError::Params(format!("scale factor {} gives too many scales", params.scale_factor)));
        }
    }
    let win = |s: f32| (round_f(ow as f32 * s), round_f(oh as f32 * s));
    let mut scales = Vec::new();
    for &s in &all {
        let (ww, wh) = win(s);
        if ww > maxw || wh > maxh {
            break;
        }
        if ww < minw || wh < minh {
            continue;
        }
        scales.push(s);
    }
    // minSize == maxSize between two scales: OpenCV takes the closest one.
    if scales.is_empty() && !all.is_empty() {
        let mut best = 0usize;
        let mut best_d = f64::INFINITY;
        for (i, &s) in all.iter().enumerate() {
            let (ww, wh) = win(s);
            let d = ((minw - ww) * (minw - ww) + (minh - wh) * (minh - wh)) as f64;
            if best_d > d {
                best_d = d;
                best = i;
            }
        }
        scales.push(all[best]);
    }
    let mut levels: Vec<ScaleLevel> = scales
        .iter()
        .map(|&s| {
            let w = round_f(width as f32 / s).max(0) as u32;
            let h = round_f(height as f32 / s).max(0) as u32;
            let (ww, wh) = win(s);
            ScaleLevel {
                scale: s,
                width: w,
                height: h,
                ystep: if s >= 2.0 { 1 } else { 2 },
                scan_width: (w + 1).saturating_sub(cascade.window.0),
                scan_height: (h + 1).saturating_sub(cascade.window.1),
                win_width: ww as u32,
                win_height: wh as u32,
                image_width: width,
                image_height: height,
            }
        })
        .collect();
    // OpenCV splits rows into stripes sized on the first layer's width; the
    // stripes cover nstripes * stripeSize rows, which can drop the last row.
    if let Some(first) = levels.first() {
        let nstripes = first.scan_width.div_ceil(32);
        for l in &mut levels {
            let stripe = ((l.scan_height / l.ystep + nstripes.saturating_sub(1)) / nstripes.max(1)).max(1) * l.ystep;
            l.scan_height = l.scan_height.min(nstripes * stripe);
        }
    }
    Ok(levels)
}

/// An integer rect (x, y, w, h) as OpenCV returns it.
pub type Rect = [i32; 4];

/// Intersection over union of two rects (0 when both are empty), the
/// measure detections are matched by.
pub fn iou(a: &Rect, b: &Rect) -> f64 {
    let x0 = a[0].max(b[0]);
    let y0 = a[1].max(b[1]);
    let x1 = (a[0] + a[2]).min(b[0] + b[2]);
    let y1 = (a[1] + a[3]).min(b[1] + b[3]);
    let inter = f64::from((x1 - x0).max(0)) * f64::from((y1 - y0).max(0));
    let union = f64::from(a[2] * a[3]) + f64::from(b[2] * b[3]) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

/// OpenCV's `SimilarRects` predicate.
pub fn similar(a: &Rect, b: &Rect, eps: f64) -> bool {
    let delta = eps * (f64::from(a[2].min(b[2])) + f64::from(a[3].min(b[3]))) * 0.5;
    f64::from((a[0] - b[0]).abs()) <= delta
        && f64::from((a[1] - b[1]).abs()) <= delta
        && f64::from((a[0] + a[2] - b[0] - b[2]).abs()) <= delta
        && f64::from((a[1] + a[3] - b[1] - b[3]).abs()) <= delta
}

/// OpenCV's `groupRectangles(rects, group_threshold, eps)`: cluster by the
/// similarity predicate, average each cluster, keep clusters with more than
/// `group_threshold` members, and drop a cluster lying inside a stronger one.
/// `group_threshold == 0` returns the rects untouched.
pub fn group_rectangles(rects: &[Rect], group_threshold: u32, eps: f64) -> Vec<Rect> {
    if group_threshold == 0 || rects.is_empty() {
        return rects.to_vec();
    }
    // Union-find over the similarity graph (OpenCV's partition()).
    let n = rects.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for i in 0..n {
        for j in (i + 1)..n {
            if similar(&rects[i], &rects[j], eps) {
                let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                if a != b {
                    parent[b] = a;
                }
            }
        }
    }
    let mut label = vec![usize::MAX; n];
    let mut nclasses = 0;
    let mut labels = Vec::with_capacity(n);
    for i in 0..n {
        let r = find(&mut parent, i);
        if label[r] == usize::MAX {
            label[r] = nclasses;
            nclasses += 1;
        }
        labels.push(label[r]);
    }
    let mut sums = vec![[0i64; 4]; nclasses];
    let mut counts = vec![0i32; nclasses];
    for (r, &c) in rects.iter().zip(&labels) {
        for k in 0..4 {
            sums[c][k] += i64::from(r[k]);
        }
        counts[c] += 1;
    }
    let avg: Vec<Rect> = sums
        .iter()
        .zip(&counts)
        .map(|(s, &c)| {
            let f = 1.0f32 / c as f32;
            let m = |v: i64| (v as i32 as f32 * f).round_ties_even() as i32;
            [m(s[0]), m(s[1]), m(s[2]), m(s[3])]
        })
        .collect();
    let thr = group_threshold as i32;
    let mut out = Vec::new();
    for i in 0..nclasses {
        let (r1, n1) = (avg[i], counts[i]);
        if n1 <= thr {
            continue;
        }
        let inside = (0..nclasses).any(|j| {
            let n2 = counts[j];
            if j == i || n2 <= thr {
                return false;
            }
            let r2 = avg[j];
            let dx = (f64::from(r2[2]) * eps).round_ties_even() as i32;
            let dy = (f64::from(r2[3]) * eps).round_ties_even() as i32;
            r1[0] >= r2[0] - dx
                && r1[1] >= r2[1] - dy
                && r1[0] + r1[2] <= r2[0] + r2[2] + dx
                && r1[1] + r1[3] <= r2[1] + r2[3] + dy
                && (n2 > n1.max(3) || n1 < 3)
        });
        if !inside {
            out.push(r1);
        }
    }
    out
}

/// OpenCV's grouping eps in `detectMultiScale`.
pub const GROUP_EPS: f64 = 0.2;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grouping_keeps_clusters_above_threshold_and_averages() {
        let rects = vec![[10, 10, 24, 24], [11, 10, 24, 24], [10, 12, 24, 24], [100, 100, 30, 30]];
        let g = group_rectangles(&rects, 2, GROUP_EPS);
        // (10+11+10)/3 = 10.33 -> 10, (10+10+12)/3 = 10.67 -> 11.
        assert_eq!(g, vec![[10, 11, 24, 24]]);
        assert_eq!(group_rectangles(&rects, 0, GROUP_EPS), rects);
        assert!(group_rectangles(&rects, 3, GROUP_EPS).is_empty());
    }

    #[test]
    fn grouping_drops_small_rect_inside_stronger_one() {
        let mut rects = vec![[50, 50, 100, 100]; 5];
        rects.extend(vec![[60, 60, 30, 30]; 2]);
        let g = group_rectangles(&rects, 1, GROUP_EPS);
        assert_eq!(g, vec![[50, 50, 100, 100]]);
    }
}
