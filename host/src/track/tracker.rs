//! The Human Tracking Module (paper §3.4): the head and both hands by
//! CAMshift on the face's hue-saturation back-projection, Kalman prediction
//! through occlusions, identities kept through merges.
//!
//! Per frame:
//! 1. the Kalman filters predict each part to the frame's time;
//! 2. the engine ([`Perception`]) back-projects the frame and runs CAMshift
//!    for all three parts in one dispatch: the head on the back-projection,
//!    the hands on a copy with the face box cleared, so that a hand at the
//!    ear cannot melt into the head (the paper's "Speak louder" failure);
//!    it also returns a coarse occupancy grid of that copy for acquisition;
//!    while all three parts are tracked, it looks only in regions of
//!    interest around them (`TrackerConfig::roi_margin`);
//! 3. merges are decided here: a hand whose visible mass collapses next to
//!    the face is `occluded` and coasts (its velocity decays: a hand that
//!    stops at the ear stays there); two hands on one blob are `occluded`
//!    and placed on it from its spread, crossing or touching told apart by
//!    whether their separation dips (`Merge`), and so is a hand gone from
//!    sight next to the other (behind it); a hand gone from sight within a
//!    forearm of the other is behind the other arm and coasts where it
//!    went; a hand's measurement leaves out the skin-coloured background
//!    (what no part held at the last whole-frame look); while a hand
//!    touches the head, the face detector measures the head;
//! 4. hands not yet acquired (or lost) are taken from grid blobs left and
//!    right of the body, below the head; the person's right hand is the one
//!    on the image's left.

use glam::DVec2;
use marionette_engine::camshift::{self, Criteria, JobOutput, RotatedBox, Window};

use super::{Kalman, KalmanTuning, PartBox, PartState, TrackLine};
use crate::{Frame, HostError};

/// A rectangle in pixels.
pub type Rect = Window;

/// What the tracker asks of the engine for one frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Request {
    /// CAMshift start window of the head (on the back-projection).
    pub head: Option<Window>,
    /// CAMshift start windows of the right and left hand (on the
    /// back-projection with `face_mask` cleared).
    pub hands: [Option<Window>; 2],
    /// The face box to clear for the hands and the grid.
    pub face_mask: Option<Rect>,
    /// Regions of interest: when any is given, the back-projection (and so
    /// the grid and CAMshift) sees only the pixels inside them, the rest as
    /// 0; none: the whole frame.
    pub regions: [Option<Rect>; 3],
}

impl Request {
    /// The regions of interest that are set.
    pub fn region_list(&self) -> Vec<Rect> {
        self.regions.iter().flatten().copied().collect()
    }
}

/// A coarse occupancy grid: per cell, the count of pixels over a threshold.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Grid {
    pub cell: u32,
    pub cols: u32,
    pub rows: u32,
    pub counts: Vec<u32>,
}

/// Where faces are looked for, and at what size.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Search {
    /// Only inside this region; `None`: the whole frame.
    pub roi: Option<Rect>,
    /// Only faces of about this size (w, h): 0.8 to 1.25 times it. `None`:
    /// any size.
    pub size: Option<(u32, u32)>,
}

/// What the engine measured.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Measurement {
    pub head: Option<JobOutput>,
    pub hands: [Option<JobOutput>; 2],
    /// Grid of the face-masked back-projection.
    pub grid: Grid,
}

/// The engine side of tracking: GPU ([`super::perception::GpuPerception`])
/// or the CPU twins ([`super::perception::CpuPerception`]).
pub trait Perception {
    /// Loads a frame (on the GPU: its upload, unless `measure` sent it
    /// ahead).
    fn load(&mut self, frame: &Frame) -> Result<(), HostError>;
    /// Faces in the loaded frame, `frame` (passed again, so that a GPU
    /// perception need not keep a copy of its pixels), where and at what
    /// size `search` says.
    fn faces(&mut self, frame: &Frame, search: Search) -> Result<Vec<Rect>, HostError>;
    /// Passes the camera's known roll to the face finder
    /// ([`super::perception::FaceFinder::set_upright`]).
    fn set_upright(&mut self, _turn: Option<f64>) {}
    /// Fits the tracking's skin gate and hue-saturation model to the face
    /// region of the loaded frame, `frame` ([`super::perception::learn_face`]).
    fn learn(&mut self, frame: &Frame, face: Rect) -> Result<(), HostError>;
    /// Back-projects the loaded frame and runs the request. `next`, the
    /// frame that will be loaded next if known: a GPU perception uploads it
    /// while this frame's kernels run (two frames in flight).
    fn measure(&mut self, request: &Request, criteria: &Criteria, next: Option<&Frame>) -> Result<Measurement, HostError>;
}

/// Tuning of the tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    pub criteria: Criteria,
    pub head: KalmanTuning,
    pub hand: KalmanTuning,
    /// Re-run face detection around the head every this many frames (0: never).
    pub redetect_every: u32,
    /// Frames a part may go unmeasured (and not occluded) before it is `lost`.
    pub lost_after: u32,
    /// A hand blob must cover at least this fraction of the face box area.
    pub min_hand_area: f64,
    /// A hand measurement whose mass is below this fraction of the hand's
    /// usual mass counts as no measurement.
    pub min_mass_ratio: f64,
    /// Seconds between frames when the source gives no usable timestamps.
    pub default_dt: f64,
    /// While the head and both hands are `tracked`, the engine looks only
    /// around them: each part's search window grown on every side by this
    /// many face widths (heights, vertically); acquisition, merges,
    /// occlusions and losses get the whole frame. 0: always the whole frame.
    pub roi_margin: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            criteria: Criteria::default(),
            head: KalmanTuning::HEAD,
            hand: KalmanTuning::HAND,
            redetect_every: 30,
            lost_after: 20,
            min_hand_area: 0.12,
            min_mass_ratio: 0.3,
            default_dt: 1.0 / 30.0,
            roi_margin: 1.0,
        }
    }
}

/// Why a hand has no measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Hold {
    /// Measured this frame.
    None,
    /// Hidden by the face: coast to rest.
    Face,
    /// On the same blob as the other hand: placed on it (see [`Merge`]).
    Hand,
    /// Nothing found: constant velocity until lost.
    Missing,
    /// Gone from sight beside the other hand, which is in view: behind the
    /// other arm (arms crossed). Coasts where it went, and is not lost
    /// while it stays there.
    Arm,
}

#[derive(Debug, Clone, Copy)]
struct PartTrack {
    kf: Kalman,
    window: Window,
    w: f64,
    h: f64,
    angle: f64,
    state: PartState,
    hold: Hold,
    misses: u32,
    /// Running mean of the measured mass (m00 of the CAMshift window),
    /// and how many measurements it has learnt from.
    mass: f64,
    measured: u32,
    /// The box (w, h, angle), position and velocity last measured while
    /// apart from the other hand (what a merge starts from).
    apart_box: (f64, f64, f64),
    /// The covariance of its blob in the cell grid then, px^2: a merged
    /// blob is measured the same way.
    apart_blob: Option<[f64; 3]>,
    apart_fix: DVec2,
    apart_velocity: DVec2,
    /// The frame time of `apart_fix`, s.
    apart_t: f64,
}

impl PartTrack {
    fn new(centre: DVec2, window: Window, tuning: KalmanTuning) -> Self {
        Self {
            kf: Kalman::new(centre, tuning),
            window,
            w: f64::from(window.width),
            h: f64::from(window.height),
            angle: 0.0,
            state: PartState::Tracked,
            hold: Hold::None,
            misses: 0,
            mass: 0.0,
            measured: 0,
            apart_box: (f64::from(window.width), f64::from(window.height), 0.0),
            apart_blob: None,
            apart_fix: centre,
            apart_velocity: DVec2::ZERO,
            apart_t: f64::NEG_INFINITY,
        }
    }

    fn output(&self) -> PartBox {
        let p = self.kf.position();
        PartBox { x: p.x, y: p.y, w: self.w, h: self.h, angle: self.angle, state: self.state }
    }
}

/// The tracker: feed it frames in order.
#[derive(Debug)]
pub struct Tracker {
    config: TrackerConfig,
    width: u32,
    height: u32,
    /// The detected face box size (w, h), px: the head's scale.
    face: Option<(f64, f64)>,
    /// The head's centre less the detected face box's centre, px: the
    /// skin CAMshift measures spans forehead to chin, the box brows to
    /// mouth.
    face_offset: DVec2,
    head: Option<PartTrack>,
    hands: [Option<PartTrack>; 2],
    /// While both hands are on one blob.
    merge: Option<Merge>,
    /// For each hand gone from sight, the skin in view then: it was none
    /// of it, so it does not come back where only that skin is.
    unseen: [Option<Seen>; 2],
    /// The skin-coloured background: the skin of the last whole-frame grid
    /// that no part's window held. A hand's measurement leaves it out.
    background: Option<Seen>,
    last_t: Option<f64>,
    frames: u64,
    /// The face box detected at the head this frame, if a search ran and found one.
    face_now: Option<Rect>,
}

/// Two hands on one blob of skin.
///
/// Which hand is which when they part is the question. Along the line the
/// hands met on, a blob of two equal hands whose centres are `d` apart has
/// the variance `sigma_hand^2 + d^2 / 4`, so the grid's cell counts give
/// `d` every frame. Hands that cross pass each other: `d` dips to about
/// zero (under half a hand) and grows again. Hands held together
/// (touching, clapping) keep `d` near a hand's width, then part to the
/// sides they came from. A merge too short to show a dip (one or two
/// frames), or its bottom, counts as passed if, going on as they were, they
/// would be past each other by now.
#[derive(Debug, Clone, Copy)]
struct Merge {
    /// Unit vector along which the hands met, pointing from the left hand
    /// to the right hand as they were before the merge.
    u: DVec2,
    /// One hand's variance along `u` before the merge (px^2), and its width
    /// along `u` (a uniform hand: sqrt(12 var)), px.
    hand_var: f64,
    hand: f64,
    /// The hands' separation along `u` (px): the smallest so far and the
    /// last; and how many frames were seen.
    min_sep: f64,
    last_sep: f64,
    seen: u32,
    /// Whether the hands have passed each other (a dip was seen).
    passed: bool,
    /// The time of the last frame seen, s.
    last_t: f64,
    /// When they were last seen apart (s), how far apart along `u` (px)
    /// and how fast they were closing (px/s).
    apart_t: f64,
    gap: f64,
    closing: f64,
    /// Each hand's offset across `u` from their midpoint at the merge.
    across: [f64; 2],
    /// The merged blob's bounding box when last seen: parted hands come
    /// out of it.
    bbox: Option<Rect>,
}

impl Merge {
    fn start(right: &PartTrack, left: &PartTrack) -> Option<Self> {
        // Where and how they moved when last seen apart (as they touch,
        // CAMshift pulls each toward the other, and this frame's
        // predictions may have carried them past each other).
        let sep = right.apart_fix - left.apart_fix;
        // The line they met on: their relative motion, else the line between them.
        let v = right.apart_velocity - left.apart_velocity;
        let u = match v.try_normalize() {
            Some(dir) if v.length() > 15.0 => {
                if sep.dot(dir) >= 0.0 { dir } else { -dir }
            }
            _ => sep.try_normalize()?,
        };
        // From the hand's blob when apart; else from its CAMshift box, which
        // spans 4 standard deviations along its axes (`angle` turns the
        // major, h, axis from the image's vertical).
        let var = |t: &PartTrack| match t.apart_blob {
            Some(cov) => var_along(&cov, u),
            None => {
                let (w, h, angle) = t.apart_box;
                let th = (angle - 90.0).to_radians();
                let along = u.dot(DVec2::new(th.cos(), th.sin()));
                ((h * along).powi(2) + (w * w) * (1.0 - along * along)) / 16.0
            }
        };
        let hand_var = 0.5 * (var(right) + var(left));
        let mid = 0.5 * (right.apart_fix + left.apart_fix);
        let n = u.perp();
        Some(Self {
            u,
            hand_var,
            hand: (12.0 * hand_var).sqrt(),
            min_sep: f64::INFINITY,
            last_sep: f64::INFINITY,
            seen: 0,
            passed: false,
            last_t: f64::NEG_INFINITY,
            apart_t: right.apart_t.max(left.apart_t),
            gap: sep.dot(u),
            closing: -v.dot(u),
            across: [(right.apart_fix - mid).dot(n), (left.apart_fix - mid).dot(n)],
            bbox: None,
        })
    }

    /// The merged blob at time `t`; returns the hands' separation along `u`.
    fn observe(&mut self, blob: &Blob, t: f64) -> f64 {
        let d = 2.0 * (var_along(&blob.cov, self.u) - self.hand_var).max(0.0).sqrt();
        self.min_sep = self.min_sep.min(d);
        self.last_sep = d;
        self.seen += 1;
        self.last_t = t;
        self.bbox = Some(blob.bbox);
        // Down to under half a hand, then up again by a quarter of one.
        self.passed = self.passed || (self.min_sep < 0.5 * self.hand && d > self.min_sep + 0.25 * self.hand);
        tracing::trace!(sep = d, min = self.min_sep, hand = self.hand, passed = self.passed, "merged hands");
        d
    }

    /// Whether the hands are past each other now: a dip was seen; or,
    /// going on as they were, they would be past each other by now, and
    /// either the merge is too short to show a dip or they are at its
    /// bottom (under three quarters of a hand apart).
    fn past(&self) -> bool {
        let would = self.gap - self.closing * (self.last_t - self.apart_t) < 0.0;
        self.passed || (would && (self.seen <= 2 || self.last_sep < 0.75 * self.hand))
    }

    /// +1 while the right hand is on the `+u` side, else -1.
    fn side(&self) -> f64 {
        if self.past() { -1.0 } else { 1.0 }
    }

    /// The hands' positions on a blob at `centre` with the hands `sep` apart.
    fn place(&self, centre: DVec2, sep: f64) -> [DVec2; 2] {
        let d = 0.5 * sep.min(2.0 * self.hand) * self.side();
        let n = self.u.perp();
        [centre + self.u * d + n * self.across[0], centre - self.u * d + n * self.across[1]]
    }

    /// Whether two parted hands at `right` and `left` are the right way round.
    fn in_order(&self, right: DVec2, left: DVec2) -> bool {
        (right - left).dot(self.u) * self.side() >= 0.0
    }
}

/// Intersection over union of two windows.
fn iou(a: &Window, b: &Window) -> f64 {
    let x0 = a.x.max(b.x);
    let y0 = a.y.max(b.y);
    let x1 = (a.x + a.width).min(b.x + b.width);
    let y1 = (a.y + a.height).min(b.y + b.height);
    if x1 <= x0 || y1 <= y0 {
        return 0.0;
    }
    let i = f64::from(x1 - x0) * f64::from(y1 - y0);
    let u = f64::from(a.width) * f64::from(a.height) + f64::from(b.width) * f64::from(b.height) - i;
    if u > 0.0 { i / u } else { 0.0 }
}

fn centred(c: DVec2, w: f64, h: f64) -> Window {
    let (w, h) = (w.round().max(2.0), h.round().max(2.0));
    Window::new((c.x - w / 2.0).round() as i32, (c.y - h / 2.0).round() as i32, w as i32, h as i32)
}

/// `r` grown by `mx` on the left and right and `my` above and below.
fn grown(r: &Rect, mx: i32, my: i32) -> Rect {
    Window::new(r.x - mx, r.y - my, r.width + 2 * mx, r.height + 2 * my)
}

fn contains(r: &Rect, p: DVec2) -> bool {
    p.x >= f64::from(r.x) && p.y >= f64::from(r.y) && p.x < f64::from(r.x + r.width) && p.y < f64::from(r.y + r.height)
}

/// A connected group of grid cells.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Blob {
    /// Mass-weighted centre, px.
    centre: DVec2,
    /// Bounding box, px.
    bbox: Rect,
    /// Pixels over the threshold.
    area: f64,
    /// Covariance (xx, xy, yy) of its pixels, px^2, from the cell counts
    /// (each cell's pixels spread uniformly over it).
    cov: [f64; 3],
}

/// The grid cells that held skin on one frame.
#[derive(Debug, Clone)]
struct Seen {
    cols: u32,
    rows: u32,
    cell: u32,
    on: Vec<bool>,
}

impl Seen {
    fn new(grid: &Grid, min_count: u32) -> Self {
        Self { cols: grid.cols, rows: grid.rows, cell: grid.cell, on: grid.counts.iter().map(|&n| n >= min_count).collect() }
    }

    fn fits(&self, grid: &Grid) -> bool {
        (grid.cols, grid.rows, grid.cell) == (self.cols, self.rows, self.cell) && grid.cell > 0
    }

    /// Forgets the cells `r` touches.
    fn clear(&mut self, r: &Rect) {
        for i in cells_of(self.cols, self.rows, self.cell, r) {
            if let Some(on) = self.on.get_mut(i) {
                *on = false;
            }
        }
    }

    fn at(&self, i: usize) -> bool {
        self.on.get(i).copied().unwrap_or(false)
    }

    /// Whether nearly all (80 %) of the skin in `grid` within `r` was skin
    /// then too.
    fn holds(&self, grid: &Grid, min_count: u32, r: &Rect) -> bool {
        if !self.fits(grid) {
            return false;
        }
        let (mut now, mut then) = (0u32, 0u32);
        for i in cells_of(grid.cols, grid.rows, grid.cell, r) {
            if grid.counts.get(i).is_some_and(|&n| n >= min_count) {
                now += 1;
                then += u32::from(self.at(i));
            }
        }
        now > 0 && 5 * then >= 4 * now
    }

    /// Within `r`, the skin pixels of `grid` in cells that were not skin
    /// then, and those in cells that were: (count, centre) of the first,
    /// count of the second.
    fn split(&self, grid: &Grid, min_count: u32, r: &Rect) -> Option<(f64, DVec2, f64)> {
        if !self.fits(grid) {
            return None;
        }
        let (mut new, mut old, mut sum) = (0.0, 0.0, DVec2::ZERO);
        let cell = f64::from(grid.cell);
        for i in cells_of(grid.cols, grid.rows, grid.cell, r) {
            let Some(&n) = grid.counts.get(i).filter(|&&n| n >= min_count) else { continue };
            let n = f64::from(n);
            if self.at(i) {
                old += n;
            } else {
                let (c, row) = ((i % grid.cols as usize) as f64, (i / grid.cols as usize) as f64);
                new += n;
                sum += n * DVec2::new((c + 0.5) * cell - 0.5, (row + 0.5) * cell - 0.5);
            }
        }
        Some((new, if new > 0.0 { sum / new } else { DVec2::ZERO }, old))
    }
}

/// The indices of the cells of a `cols` x `rows` grid of `cell`-pixel
/// cells that the rectangle `r` touches.
fn cells_of(cols: u32, rows: u32, cell: u32, r: &Rect) -> impl Iterator<Item = usize> {
    let c = cell.max(1) as i32;
    let (c0, r0) = ((r.x.max(0) / c), (r.y.max(0) / c));
    let c1 = ((r.x + r.width + c - 1) / c).clamp(0, cols as i32);
    let r1 = ((r.y + r.height + c - 1) / c).clamp(0, rows as i32);
    (r0..r1).flat_map(move |row| (c0..c1).map(move |col| row as usize * cols as usize + col as usize))
}

/// Variance of a blob's pixels along the unit vector `u`.
fn var_along(cov: &[f64; 3], u: DVec2) -> f64 {
    u.x * u.x * cov[0] + 2.0 * u.x * u.y * cov[1] + u.y * u.y * cov[2]
}

/// 8-connected components of cells holding at least `min_count` pixels.
fn blobs(grid: &Grid, min_count: u32) -> Vec<Blob> {
    let (cols, rows) = (grid.cols as usize, grid.rows as usize);
    if grid.counts.len() != cols * rows {
        return Vec::new();
    }
    let mut label = vec![usize::MAX; cols * rows];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for start in 0..cols * rows {
        if label[start] != usize::MAX || grid.counts[start] < min_count {
            continue;
        }
        let id = out.len();
        label[start] = id;
        stack.push(start);
        let (mut sum, mut sx, mut sy) = (0.0, 0.0, 0.0);
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        let (mut c0, mut r0, mut c1, mut r1) = (usize::MAX, usize::MAX, 0, 0);
        while let Some(i) = stack.pop() {
            let (c, r) = (i % cols, i / cols);
            let n = f64::from(grid.counts[i]);
            let cell = f64::from(grid.cell);
            sum += n;
            let (px, py) = ((c as f64 + 0.5) * cell, (r as f64 + 0.5) * cell);
            sx += n * px;
            sy += n * py;
            sxx += n * px * px;
            sxy += n * px * py;
            syy += n * py * py;
            c0 = c0.min(c);
            r0 = r0.min(r);
            c1 = c1.max(c);
            r1 = r1.max(r);
            for dr in -1i64..=1 {
                for dc in -1i64..=1 {
                    let (nc, nr) = (c as i64 + dc, r as i64 + dr);
                    if nc < 0 || nr < 0 || nc >= cols as i64 || nr >= rows as i64 {
                        continue;
                    }
                    let j = nr as usize * cols + nc as usize;
                    if label[j] == usize::MAX && grid.counts[j] >= min_count {
                        label[j] = id;
                        stack.push(j);
                    }
                }
            }
        }
        let (mx, my) = (sx / sum, sy / sum);
        let within = f64::from(grid.cell).powi(2) / 12.0;
        let cov = [sxx / sum - mx * mx + within, sxy / sum - mx * my, syy / sum - my * my + within];
        let cell = grid.cell as i32;
        out.push(Blob {
            cov,
            centre: DVec2::new(mx, my) - DVec2::splat(0.5),
            bbox: Window::new(
                c0 as i32 * cell,
                r0 as i32 * cell,
                (c1 - c0 + 1) as i32 * cell,
                (r1 - r0 + 1) as i32 * cell,
            ),
            area: sum,
        });
    }
    out
}

/// Blobs of a grid as (bounding box, pixel count), for face finders.
pub fn grid_blobs(grid: &Grid, min_count: u32) -> Vec<(Rect, f64)> {
    blobs(grid, min_count).into_iter().map(|b| (b.bbox, b.area)).collect()
}

impl Tracker {
    pub fn new(width: u32, height: u32, config: TrackerConfig) -> Self {
        Self {
            config,
            width,
            height,
            face: None,
            face_offset: DVec2::ZERO,
            head: None,
            hands: [None, None],
            merge: None,
            unseen: [None, None],
            background: None,
            last_t: None,
            frames: 0,
            face_now: None,
        }
    }

    /// The face box around the head's current estimate.
    fn face_box(&self) -> Option<Rect> {
        let (head, (fw, fh)) = (self.head.as_ref()?, self.face?);
        Some(centred(head.kf.position(), fw, fh))
    }

    /// The face box grown a little: what is cleared for the hands.
    fn face_mask(&self) -> Option<Rect> {
        let (head, (fw, fh)) = (self.head.as_ref()?, self.face?);
        Some(centred(head.kf.position(), fw * 1.05, fh * 1.05))
    }

    fn start_head(&mut self, p: &mut dyn Perception, frame: &Frame, face: Rect) -> Result<(), HostError> {
        p.learn(frame, face)?;
        let c = DVec2::new(f64::from(face.x) + f64::from(face.width) / 2.0, f64::from(face.y) + f64::from(face.height) / 2.0);
        self.face = Some((f64::from(face.width), f64::from(face.height)));
        self.face_offset = DVec2::ZERO;
        self.head = Some(PartTrack::new(c, face, self.config.head));
        Ok(())
    }

    /// The face box the detector found at the head in the last step, when
    /// a search ran then (every `redetect_every` frames, and at the start).
    pub fn face_now(&self) -> Option<Rect> {
        self.face_now
    }

    /// Processes one frame and returns its track line.
    pub fn step(&mut self, p: &mut dyn Perception, frame: &Frame) -> Result<TrackLine, HostError> {
        self.step_ahead(p, frame, None)
    }

    /// [`Tracker::step`] knowing the frame after this one, which the
    /// perception may start on early (its upload, in [`Perception::measure`]); the track
    /// is the same.
    pub fn step_ahead(&mut self, p: &mut dyn Perception, frame: &Frame, next: Option<&Frame>) -> Result<TrackLine, HostError> {
        let dt = match self.last_t {
            Some(t0) if frame.timestamp > t0 && (frame.timestamp - t0) < 1.0 => frame.timestamp - t0,
            _ => self.config.default_dt,
        };
        self.last_t = Some(frame.timestamp);
        self.frames += 1;
        self.face_now = None;
        p.load(frame)?;

        // The head: detect when missing or lost; re-detect now and then.
        let head_lost = self.head.as_ref().is_none_or(|h| h.state == PartState::Lost);
        if head_lost {
            let faces = p.faces(frame, Search::default())?;
            if let Some(f) = faces.iter().max_by_key(|f| f.width * f.height) {
                self.face_now = Some(*f);
                self.start_head(p, frame, *f)?;
                self.hands = [None, None];
                self.unseen = [None, None];
                self.background = None;
            }
        } else if self.config.redetect_every > 0 && self.frames.is_multiple_of(u64::from(self.config.redetect_every)) {
            self.redetect(p, frame)?;
        }
        let Some(_) = self.head else {
            return Ok(TrackLine { frame: frame.index, t: frame.timestamp, head: None, right_hand: None, left_hand: None, world: None, mcs: None, person: None });
        };

        // 1. Predict.
        if let Some(h) = self.head.as_mut() {
            // A head held while a hand touches it stays where it was.
            if h.state == PartState::Predicted { h.kf.coast(dt) } else { h.kf.predict(dt) }
        }
        for hand in self.hands.iter_mut().flatten() {
            match hand.hold {
                Hold::Face => hand.kf.coast(dt),
                Hold::Hand | Hold::Arm => hand.kf.coast(dt),
                _ => hand.kf.predict(dt),
            }
        }

        // 2. Measure.
        let (fw, fh) = self.face.unwrap_or((40.0, 48.0));
        let mut request = Request {
            head: self.head.as_ref().map(|h| centred(h.kf.position(), fw, fh)),
            hands: [0, 1].map(|i| {
                self.hands[i].as_ref().map(|t| centred(t.kf.position(), t.w.clamp(0.4 * fw, 2.0 * fw), t.h.clamp(0.4 * fh, 2.0 * fh)))
            }),
            face_mask: self.face_mask(),
            regions: [None; 3],
        };
        let all_tracked = self.head.as_ref().is_some_and(|h| h.state == PartState::Tracked)
            && self.hands.iter().all(|t| t.as_ref().is_some_and(|t| t.state == PartState::Tracked && matches!(t.hold, Hold::None)));
        // The whole frame now and then all the same: the background is
        // looked at again.
        let refresh = self.config.redetect_every > 0 && self.frames.is_multiple_of(u64::from(self.config.redetect_every));
        if self.config.roi_margin > 0.0 && all_tracked && !refresh {
            let (mx, my) = ((self.config.roi_margin * fw).round() as i32, (self.config.roi_margin * fh).round() as i32);
            let grow = |w: Window| grown(&w, mx, my);
            request.regions = [request.head.map(grow), request.hands[0].map(grow), request.hands[1].map(grow)];
        }
        let m = p.measure(&request, &self.config.criteria, next)?;
        // The grid's skin blobs, once for the frame: merges, parting, acquisition.
        let min_count = (m.grid.cell * m.grid.cell / 4).max(1);
        let grid_blobs = blobs(&m.grid, min_count);

        // 3. Hands first: a hand touching the head decides how it is measured.
        self.update_hands(&m, &request, &grid_blobs, min_count);
        let whole_frame = request.regions.iter().all(Option::is_none);
        for (hand, unseen) in self.hands.iter().zip(self.unseen.iter_mut()) {
            match hand.map(|t| t.hold) {
                Some(Hold::None) => *unseen = None,
                Some(Hold::Missing | Hold::Face) if unseen.is_none() && whole_frame => *unseen = Some(Seen::new(&m.grid, min_count)),
                _ => {}
            }
        }
        let touching = self.face_box().is_some_and(|fb| {
            self.hands.iter().flatten().any(|h| {
                // CAMshift measures the head over its window grown by its
                // tolerance: a hand that close already pulls the head.
                let m = camshift::CAMSHIFT_TOLERANCE + 4;
                iou(&centred(h.kf.position(), h.w, h.h), &grown(&fb, m, m)) > 0.0 || h.hold == Hold::Face
            })
        });
        // A hand at the head pulls CAMshift off it; the face detector still
        // finds the face beside the hand.
        let face_seen = if touching { self.face_near_head(p, frame)?.map(|f| DVec2::from(f.center()) + self.face_offset) } else { None };
        self.update_head(&m, touching, face_seen);

        // 4. Part merged hands, acquire missing ones, from the grid.
        self.separate_hands(&grid_blobs);
        if !self.hands.iter().all(|h| h.as_ref().is_some_and(|t| t.hold == Hold::Hand)) {
            self.merge = None;
        }
        self.acquire_hands(&grid_blobs, &m.grid, min_count);
        if whole_frame {
            self.background = Some(self.unclaimed(&m.grid, min_count));
        }

        Ok(TrackLine {
            frame: frame.index,
            t: frame.timestamp,
            head: self.head.as_ref().map(PartTrack::output),
            right_hand: self.hands[0].as_ref().map(PartTrack::output),
            left_hand: self.hands[1].as_ref().map(PartTrack::output),
            world: None,
            mcs: None,
            person: None,
        })
    }

    /// The skin cells of `grid` that no part holds: outside the head's
    /// window grown by half, and farther from a hand than a hand's length
    /// (its box may have grown onto the background).
    fn unclaimed(&self, grid: &Grid, min_count: u32) -> Seen {
        let mut seen = Seen::new(grid, min_count);
        let Some((fw, fh)) = self.face else { return seen };
        if let Some(h) = self.head.as_ref() {
            seen.clear(&centred(h.kf.position(), 1.5 * h.w.max(fw), 1.5 * h.h.max(fh)));
        }
        let reach = 1.5 * fw.max(fh);
        for t in self.hands.iter().flatten().filter(|t| t.state != PartState::Lost) {
            seen.clear(&centred(t.kf.position(), reach, reach));
        }
        seen
    }

    /// The face found within a face box of the head that is nearest to
    /// it; `sized`: only faces about as large as the head's.
    fn nearest_face(&self, p: &mut dyn Perception, frame: &Frame, sized: bool) -> Result<Option<Rect>, HostError> {
        let (Some(fb), Some(head)) = (self.face_box(), self.head.as_ref()) else { return Ok(None) };
        let roi = grown(&fb, fb.width, fb.height).clip(self.width, self.height);
        if roi.is_empty() {
            return Ok(None);
        }
        let here = head.kf.position();
        let size = self.face.filter(|_| sized).map(|(w, h)| (w.round() as u32, h.round() as u32));
        let faces = p.faces(frame, Search { roi: Some(roi), size })?;
        let distance = |f: &Rect| (DVec2::from(f.center()) - here).length();
        Ok(faces.into_iter().min_by(|a, b| distance(a).total_cmp(&distance(b))))
    }

    /// The face found where the head is (within half a face), if any.
    fn face_near_head(&self, p: &mut dyn Perception, frame: &Frame) -> Result<Option<Rect>, HostError> {
        let (Some(head), Some((fw, fh))) = (self.head.as_ref(), self.face) else { return Ok(None) };
        let here = head.kf.position() - self.face_offset;
        Ok(self.nearest_face(p, frame, true)?.filter(|f| (DVec2::from(f.center()) - here).length() <= 0.5 * fw.max(fh)))
    }

    fn redetect(&mut self, p: &mut dyn Perception, frame: &Frame) -> Result<(), HostError> {
        let Some((fw, fh)) = self.face else { return Ok(()) };
        let Some(f) = self.nearest_face(p, frame, false)? else { return Ok(()) };
        let Some(head) = self.head.as_ref() else { return Ok(()) };
        let d = DVec2::from(f.center()) - head.kf.position();
        self.face_now = Some(f);
        if d.length() > 0.5 * fw.max(fh) {
            // The head went elsewhere: restart it there.
            tracing::debug!(?f, "face re-detected away from the head; restarting the head");
            self.start_head(p, frame, f)?;
        } else if head.state == PartState::Tracked {
            self.face_offset = if self.face_offset == DVec2::ZERO { -d } else { 0.8 * self.face_offset - 0.2 * d };
        }
        Ok(())
    }

    fn update_head(&mut self, m: &Measurement, touching: bool, face_seen: Option<DVec2>) {
        let (fw, fh) = self.face.unwrap_or((40.0, 48.0));
        let Some(head) = self.head.as_mut() else { return };
        if let Some(c) = face_seen {
            head.kf.update(c);
            head.state = PartState::Tracked;
            head.misses = 0;
            return;
        }
        let measured = m.head.as_ref().and_then(|o| o.rotated.map(|r| (r, o.moments.m00 as f64)));
        match measured {
            Some((r, mass)) if mass > 0.0 && !touching => {
                let c = DVec2::new(f64::from(r.center[0]), f64::from(r.center[1]));
                // A head box that grew far past the face means something
                // merged with it: keep the prediction.
                let grown = head.state == PartState::Tracked
                    && (f64::from(r.height) > 1.25 * head.h.max(1.0) || f64::from(r.width) > 1.25 * head.w.max(1.0));
                let grown = grown || f64::from(r.height) > 1.6 * fh.max(fw);
                if !grown {
                    head.kf.update(c);
                    head.w = f64::from(r.width);
                    head.h = f64::from(r.height);
                    head.angle = f64::from(r.angle);
                    head.state = PartState::Tracked;
                    head.misses = 0;
                    head.mass = if head.mass > 0.0 { 0.9 * head.mass + 0.1 * mass } else { mass };
                    return;
                }
                head.state = PartState::Predicted;
            }
            Some(_) if touching => head.state = PartState::Predicted,
            _ => {
                head.misses += 1;
                head.state =
                    if head.misses > self.config.lost_after { PartState::Lost } else { PartState::Predicted };
            }
        }
    }

    fn update_hands(&mut self, m: &Measurement, request: &Request, grid_blobs: &[Blob], min_count: u32) {
        let now = self.last_t.unwrap_or_default();
        let face_mask = request.face_mask;
        let min_pixels = self.face.map_or(0.0, |(fw, fh)| 0.5 * self.config.min_hand_area * fw * fh);
        // A forearm's length: about two face boxes.
        let arm_reach = self.face.map_or(0.0, |(fw, fh)| 2.0 * fw.max(fh));
        // Measured centres and masses.
        let mut meas: [Option<(DVec2, f64, JobOutput)>; 2] = [None, None];
        for (i, slot) in meas.iter_mut().enumerate() {
            let (Some(t), Some(o)) = (self.hands[i].as_ref(), m.hands[i].as_ref()) else { continue };
            let Some(r) = o.rotated else { continue };
            let mass = o.moments.m00 as f64;
            let ok = t.mass <= 0.0 || mass >= self.config.min_mass_ratio * t.mass;
            // A hand gone from sight does not come back on skin that was
            // in view when it went (see `unseen`).
            let on_seen = self.unseen[i].as_ref().is_some_and(|seen| seen.holds(&m.grid, min_count, &o.next_window));
            if !(ok && mass > 0.0 && !on_seen) {
                continue;
            }
            let (mut c, mut mass, mut o) = (DVec2::new(f64::from(r.center[0]), f64::from(r.center[1])), mass, *o);
            // CAMshift pulled onto skin-coloured background: the hand is the
            // skin in its windows that the background did not have, with
            // the box it had.
            if let (Some(bg), Some(asked)) = (self.background.as_ref(), request.hands[i]) {
                let w = o.next_window;
                let x0 = w.x.min(asked.x);
                let y0 = w.y.min(asked.y);
                let both = Window::new(x0, y0, (w.x + w.width).max(asked.x + asked.width) - x0, (w.y + w.height).max(asked.y + asked.height) - y0);
                if let Some((new, centre, old)) = bg.split(&m.grid, min_count, &both)
                    && old > 0.25 * (old + new)
                {
                    if new < min_pixels {
                        continue;
                    }
                    tracing::trace!(hand = i, ?c, ?centre, new, old, "hand measured off the background");
                    c = centre;
                    mass *= new / (new + old);
                    o.rotated = Some(RotatedBox { center: [c.x as f32, c.y as f32], width: t.w as f32, height: t.h as f32, angle: t.angle as f32 });
                    o.next_window = centred(c, t.window.width.into(), t.window.height.into());
                }
            }
            *slot = Some((c, mass, o));
        }
        // Two hands on one blob: neither measurement tells which is which.
        // That includes a hand gone from sight where the other one is: it
        // passed behind it (or under its arm), and comes out of that blob.
        let behind = |seen: &(DVec2, f64, JobOutput), hidden: &PartTrack| {
            let w = seen.2.next_window;
            let (mx, my) = (w.width / 2, w.height / 2);
            contains(&grown(&w, mx, my), hidden.kf.position())
        };
        let on_one = match (meas[0], meas[1], self.hands[0].as_ref(), self.hands[1].as_ref()) {
            (Some(a), Some(b), Some(ta), Some(tb)) => {
                let size = 0.5 * (ta.w.max(ta.h) + tb.w.max(tb.h));
                ((a.0 - b.0).length() < 0.5 * size || iou(&a.2.next_window, &b.2.next_window) > 0.4).then(|| 0.5 * (a.0 + b.0))
            }
            (Some(a), None, Some(_), Some(tb)) => behind(&a, tb).then_some(a.0),
            (None, Some(b), Some(ta), Some(_)) => behind(&b, ta).then_some(b.0),
            _ => None,
        };
        if let (Some(c), Some(ta), Some(tb)) = (on_one, self.hands[0].as_ref(), self.hands[1].as_ref()) {
            if self.merge.is_none() {
                self.merge = Merge::start(ta, tb);
                tracing::trace!(merge = ?self.merge, now = ?self.last_t, "hands merge");
            }
            for t in self.hands.iter_mut().flatten() {
                t.hold = Hold::Hand;
                t.state = PartState::Occluded;
            }
            // Put each hand where the blob says it is.
            let blob = grid_blobs.iter().filter(|bl| contains(&bl.bbox, c)).min_by(|x, y| {
                (x.centre - c).length().total_cmp(&(y.centre - c).length())
            });
            if let (Some(merge), Some(bl)) = (self.merge.as_mut(), blob) {
                let sep = merge.observe(bl, self.last_t.unwrap_or_default());
                let [pr, pl] = merge.place(bl.centre, sep);
                // Placed, not measured: no velocity comes of it.
                if let [Some(r), Some(l)] = &mut self.hands {
                    r.kf.reset(pr);
                    l.kf.reset(pl);
                }
            }
            return;
        }
        // They part: the right way round?
        if let (Some(a), Some(b), Some(merge)) = (meas[0], meas[1], self.merge)
            && !merge.in_order(a.0, b.0)
        {
            tracing::debug!(passed = merge.passed, "hands part: swapping the measurements");
            meas.swap(0, 1);
        }
        // Boxes measured while the hands' windows are apart are the hands' own.
        let apart = match (meas, &self.hands) {
            ([Some(a), Some(b)], [Some(ta), Some(tb)]) => {
                (a.0 - b.0).length() > 0.6 * (ta.apart_box.0.max(ta.apart_box.1) + tb.apart_box.0.max(tb.apart_box.1))
            }
            _ => true,
        };
        let centres = meas.map(|o| o.map(|(c, _, _)| c));
        for (i, measured) in meas.into_iter().enumerate() {
            let Some(t) = self.hands[i].as_mut() else { continue };
            match measured {
                Some((c, mass, o)) => {
                    let r = o.rotated.unwrap_or_default();
                    let inn = t.kf.update(c);
                    tracing::trace!(hand = i, innovation = inn.length(), t = now, mass, usual = t.mass, "hand measured");
                    t.w = f64::from(r.width).max(4.0);
                    t.h = f64::from(r.height).max(4.0);
                    t.angle = f64::from(r.angle);
                    if apart {
                        t.apart_box = (t.w, t.h, t.angle);
                        let at = t.kf.position();
                        // Its own blob, not one already joined to the other
                        // hand's in the grid (cells join before the CAMshift
                        // windows meet); else it keeps the last one it had.
                        let other = centres[1 - i];
                        if let Some(b) = grid_blobs
                            .iter()
                            .find(|b| contains(&b.bbox, at))
                            .filter(|b| other.is_none_or(|o| !contains(&b.bbox, o)))
                        {
                            t.apart_blob = Some(b.cov);
                        }
                        t.apart_fix = t.kf.position();
                        t.apart_velocity = t.kf.velocity();
                        t.apart_t = now;
                    }
                    t.window = o.next_window;
                    t.misses = 0;
                    t.hold = Hold::None;
                    t.state = PartState::Tracked;
                    // The usual mass, learnt away from the face only.
                    let near_face = face_mask.is_some_and(|f| iou(&o.next_window, &f) > 0.0);
                    // Not from a hand partly covered, or joined to something
                    // skin-coloured: its usual mass would follow them.
                    let usual = t.measured < 5 || (0.6..1.6).contains(&(mass / t.mass));
                    if !near_face && usual {
                        t.mass = if t.mass > 0.0 { 0.8 * t.mass + 0.2 * mass } else { mass };
                        t.measured += 1;
                    }
                }
                None => {
                    let p = t.kf.position();
                    let by_face = face_mask.is_some_and(|f| {
                        let grown = Window::new(f.x - f.width / 4, f.y - f.height / 4, f.width * 3 / 2, f.height * 3 / 2);
                        contains(&grown, p)
                    });
                    if by_face {
                        t.hold = Hold::Face;
                        t.state = PartState::Occluded;
                        t.misses = 0;
                    } else if t.hold == Hold::Hand {
                        t.state = PartState::Occluded;
                        t.misses += 1;
                    } else if matches!(t.hold, Hold::None | Hold::Arm) && centres[1 - i].is_some_and(|o| (o - p).length() < arm_reach) {
                        t.hold = Hold::Arm;
                        t.state = PartState::Occluded;
                        t.misses += 1;
                    } else {
                        t.hold = Hold::Missing;
                        t.misses += 1;
                        t.state = if t.misses > self.config.lost_after { PartState::Lost } else { PartState::Predicted };
                    }
                    if t.misses > 3 * self.config.lost_after {
                        self.hands[i] = None;
                    }
                }
            }
        }
    }

    /// Hands merged with each other part again when two blobs show near
    /// them: each takes its side (see [`Merge`]).
    fn separate_hands(&mut self, grid_blobs: &[Blob]) {
        let (Some(fb), Some((fw, fh))) = (self.face_box(), self.face) else { return };
        let (Some(a), Some(b)) = (self.hands[0].as_ref(), self.hands[1].as_ref()) else { return };
        if a.hold != Hold::Hand || b.hold != Hold::Hand {
            return;
        }
        let centre = 0.5 * (a.kf.position() + b.kf.position());
        let min_area = self.config.min_hand_area * fw * fh;
        // Parted hands come out of the merged blob: each within a hand of
        // where it was (a skin-coloured thing nearby in the background is
        // not a hand that parted).
        let from = self.merge.and_then(|m| {
            let g = m.hand.ceil() as i32;
            m.bbox.map(|b| grown(&b, g, g))
        });
        let mut near: Vec<Blob> = grid_blobs
            .iter()
            .copied()
            .filter(|bl| bl.area >= min_area && !contains(&fb, bl.centre) && (bl.centre - centre).length() < 3.0 * fw.max(fh))
            .filter(|bl| from.is_none_or(|r| contains(&r, bl.centre)))
            .collect();
        if near.len() < 2 {
            return;
        }
        near.sort_by(|x, y| y.area.total_cmp(&x.area));
        let (p, q) = (near[0], near[1]);
        let straight = match self.merge {
            Some(merge) => merge.in_order(p.centre, q.centre),
            None => (a.kf.position() - p.centre).length() + (b.kf.position() - q.centre).length()
                <= (a.kf.position() - q.centre).length() + (b.kf.position() - p.centre).length(),
        };
        let (pa, pb) = if straight { (p, q) } else { (q, p) };
        for (i, blob) in [(0, pa), (1, pb)] {
            let side = blob.area.sqrt() * 1.2;
            let mut t = PartTrack::new(blob.centre, centred(blob.centre, side, side), self.config.hand);
            t.w = f64::from(blob.bbox.width);
            t.h = f64::from(blob.bbox.height);
            self.hands[i] = Some(t);
        }
    }

    fn acquire_hands(&mut self, grid_blobs: &[Blob], grid: &Grid, min_count: u32) {
        let (Some(fb), Some((fw, fh))) = (self.face_box(), self.face) else { return };
        // A hand held at the face is looked for too: one that left the face
        // faster than its window followed is elsewhere now, in new skin.
        let at_face = [0, 1].map(|i| self.hands[i].as_ref().is_some_and(|t| t.hold == Hold::Face));
        let need: Vec<usize> =
            (0..2).filter(|&i| self.hands[i].as_ref().is_none_or(|t| t.state == PartState::Lost) || at_face[i]).collect();
        if need.is_empty() {
            return;
        }
        let min_area = self.config.min_hand_area * fw * fh;
        let head = DVec2::from(fb.center());
        let candidates: Vec<&Blob> = grid_blobs
            .iter()
            .filter(|b| b.area >= min_area && b.area <= 4.0 * fw * fh)
            // Below the top of the head, within arm's reach: hands hanging
            // at rest are about 0.75 m below the face, five to six face
            // boxes (the cascade's box spans brows to mouth, 0.13-0.15 m).
            .filter(|b| b.centre.y > f64::from(fb.y) && (b.centre - head).length() < 7.0 * fh)
            .collect();
        for i in need {
            // Right hand (i = 0) on the image's left.
            let side = if i == 0 { -1.0 } else { 1.0 };
            let last = self.hands[i].as_ref().map(|t| t.kf.position());
            let rest = head + DVec2::new(side * 1.6 * fw, 4.5 * fh);
            let target = last.unwrap_or(rest);
            let unseen = self.unseen[i].as_ref();
            // Away from the face, where its window would not have found it.
            let away = if at_face[i] { 2.0 * fh } else { 0.0 };
            let best = candidates
                .iter()
                .filter(|b| (b.centre.x - head.x) * side > 0.25 * fw && (b.centre - head).length() > away)
                .filter(|b| unseen.is_none_or(|seen| !seen.holds(grid, min_count, &b.bbox)))
                // Not a blob a live hand (kept, or acquired just above) sits on.
                .filter(|b| !self.hands.iter().flatten().any(|t| t.state != PartState::Lost && contains(&centred(t.kf.position(), t.w * 1.5, t.h * 1.5), b.centre)))
                .min_by(|a, b| (a.centre - target).length().total_cmp(&(b.centre - target).length()));
            if let Some(b) = best {
                let side_len = b.area.sqrt();
                let mut t = PartTrack::new(b.centre, centred(b.centre, side_len * 1.2, side_len * 1.2), self.config.hand);
                t.w = f64::from(b.bbox.width);
                t.h = f64::from(b.bbox.height);
                t.mass = 0.0;
                self.hands[i] = Some(t);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blobs_are_8_connected_components() {
        let mut g = Grid { cell: 4, cols: 6, rows: 4, counts: vec![0; 24] };
        for &(c, r) in &[(0, 0), (1, 1), (4, 2), (5, 2), (5, 3)] {
            g.counts[r * 6 + c] = 16;
        }
        let b = blobs(&g, 4);
        assert_eq!(b.len(), 2);
        assert_eq!(b[0].bbox, Window::new(0, 0, 8, 8));
        assert_eq!(b[0].area, 32.0);
        assert_eq!(b[1].bbox, Window::new(16, 8, 8, 8));
    }

    #[test]
    fn seen_skin_holds_only_where_nearly_all_skin_was_there_then() {
        let mut g = Grid { cell: 4, cols: 10, rows: 10, counts: vec![0; 100] };
        for r in 2..6 {
            for c in 2..6 {
                g.counts[r * 10 + c] = 16;
            }
        }
        let seen = Seen::new(&g, 4);
        let over = Window::new(8, 8, 16, 16);
        assert!(seen.holds(&g, 4, &over));
        // Nothing there now: nothing to hold.
        assert!(!seen.holds(&g, 4, &Window::new(28, 28, 8, 8)));
        // A hand comes into view beside it: a third of the skin is new.
        for r in 2..6 {
            for c in 6..8 {
                g.counts[r * 10 + c] = 16;
            }
        }
        assert!(!seen.holds(&g, 4, &Window::new(8, 8, 24, 16)));
        // Still held where only the old skin is; not on another grid.
        assert!(seen.holds(&g, 4, &over));
        let other = Grid { cell: 8, cols: 5, rows: 5, counts: vec![64; 25] };
        assert!(!seen.holds(&other, 4, &over));
    }

    /// Two hands on one blob, and a skin-coloured blob beside it: they have
    /// not parted until the merged blob itself splits.
    #[test]
    fn merged_hands_part_only_out_of_their_blob() {
        let mut t = Tracker::new(200, 200, TrackerConfig::default());
        t.face = Some((20.0, 20.0));
        t.head = Some(PartTrack::new(DVec2::new(100.0, 30.0), Window::new(90, 20, 20, 20), t.config.head));
        let hand = |x: f64| {
            let mut h = PartTrack::new(DVec2::new(x, 120.0), Window::new(x as i32 - 6, 114, 12, 12), t.config.hand);
            h.hold = Hold::Hand;
            h
        };
        t.hands = [Some(hand(98.0)), Some(hand(102.0))];
        let (r, l) = (t.hands[0].expect("right"), t.hands[1].expect("left"));
        let mut merge = Merge::start(&r, &l).expect("a merge");
        let blob = |x: f64, w: i32| Blob {
            centre: DVec2::new(x, 120.0),
            bbox: Window::new(x as i32 - w / 2, 112, w, 16),
            area: f64::from(w * 16),
            cov: [f64::from(w * w) / 12.0, 0.0, 21.0],
        };
        merge.observe(&blob(100.0, 20), 0.0);
        t.merge = Some(merge);
        // The distractor is within the old reach (3 faces) but not out of the blob.
        t.separate_hands(&[blob(100.0, 20), blob(150.0, 16)]);
        assert!(t.hands.iter().flatten().all(|h| h.hold == Hold::Hand), "parted onto the distractor");
        t.separate_hands(&[blob(90.0, 12), blob(112.0, 12), blob(150.0, 16)]);
        let [Some(r), Some(l)] = t.hands else { panic!("both hands") };
        assert!(r.hold == Hold::None && l.hold == Hold::None);
        let xs = [r.kf.position().x, l.kf.position().x];
        assert!(xs.contains(&90.0) && xs.contains(&112.0), "parted to {xs:?}");
    }

    #[test]
    fn iou_of_windows() {
        let a = Window::new(0, 0, 10, 10);
        assert!((iou(&a, &a) - 1.0).abs() < 1e-12);
        assert_eq!(iou(&a, &Window::new(10, 0, 5, 5)), 0.0);
        assert!((iou(&a, &Window::new(5, 0, 10, 10)) - 50.0 / 150.0).abs() < 1e-12);
    }
}
