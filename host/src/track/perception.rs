//! The engine side of the tracker, twice: on the GPU (per frame, upload,
//! then one submission for the back-projection under the skin colour test
//! with its grid and CAMshift for all three parts, the hands reading the
//! face as zero; the grid and a few hundred bytes read back) and on the CPU
//! twins (the same kernels' CPU mirrors on a face-cleared copy: identical
//! numbers).
//!
//! Two skin masks: the back-projection is gated by the colour box alone
//! (`SkinParams::raw`, tested inside the back-projection pass where the
//! width allows), which tracks as well as the cleaned-up mask (the 100
//! synthetic scenes of docs/tracking.md) and needs no pass of its own; the face finder and the
//! colour model read the mask with OpenCV's open/close, made only for the
//! frames they run on.

use marionette_engine::backproject::{self, BackProjection, BackProjector, GridCount, HistParams, HsModel};
use marionette_engine::camshift::{self, CamShift, Criteria, Job, JobOutput};
use marionette_engine::cascade;
use marionette_engine::cells::{self, Cells, GridShape, RectMask};
use marionette_engine::skin::{self, Skin, SkinMask, SkinParams};
use marionette_engine::{wgpu, Gpu, GpuFrame};

use super::tracker::{Grid, Measurement, Perception, Rect, Request, Search};
use crate::{Frame, HostError};

/// Grid cell size, px.
pub const CELL: u32 = 4;
/// Back-projection value a grid cell counts.
pub const GRID_THRESHOLD: u8 = 32;

/// Finds faces in a frame: the Haar cascade, or a fallback.
pub trait FaceFinder: std::fmt::Debug {
    fn find(&mut self, frame: &Frame, skin: &[u8], search: Search) -> Result<Vec<Rect>, HostError>;
    /// The turn (degrees, as [`super::turn::turn`]) that makes a person
    /// standing upright in the world upright in the frame, where the
    /// camera's roll is known (an IMU); `None` where it is not. Finders that
    /// cannot turn ignore it.
    fn set_upright(&mut self, _turn: Option<f64>) {}
    /// A short name for reports ("haar", "skin-blob").
    fn name(&self) -> &'static str;
}

/// The fallback face finder: the highest skin blob of face-like shape
/// (used when no cascade is available; the Haar detector is the real one).
#[derive(Debug, Default, Clone, Copy)]
pub struct SkinBlobFaces;

impl FaceFinder for SkinBlobFaces {
    fn name(&self) -> &'static str {
        "skin-blob"
    }

    fn find(&mut self, frame: &Frame, skin: &[u8], search: Search) -> Result<Vec<Rect>, HostError> {
        let roi = search.roi;
        let shape = GridShape::new(frame.width, frame.height, CELL)?;
        let mut counts = vec![0; shape.len()];
        cells::cpu::count_cells(skin, shape, 1, &mut counts)?;
        let grid = Grid { cell: CELL, cols: shape.cols, rows: shape.rows, counts };
        let min_side = 16.0;
        let mut faces: Vec<Rect> = super::tracker::grid_blobs(&grid, CELL * CELL / 2)
            .into_iter()
            .filter(|(bbox, area)| {
                let (w, h) = (f64::from(bbox.width), f64::from(bbox.height));
                w >= min_side && h >= min_side && (0.6..=1.9).contains(&(h / w)) && *area > 0.5 * w * h
            })
            .map(|(bbox, _)| bbox)
            .filter(|b| roi.is_none_or(|r| r.clip(frame.width, frame.height) != Rect::default() && {
                let c = b.center();
                c[0] >= f64::from(r.x) && c[1] >= f64::from(r.y) && c[0] < f64::from(r.x + r.width) && c[1] < f64::from(r.y + r.height)
            }))
            .collect();
        // The highest first: a face is above the hands.
        faces.sort_by_key(|b| b.y);
        faces.truncate(1);
        Ok(faces)
    }
}

fn face_jobs(request: &Request, criteria: &Criteria) -> (Vec<Job>, Vec<Job>) {
    let head = request.head.map(|w| Job::CamShift(w, *criteria)).into_iter().collect();
    let hands = request.hands.iter().flatten().map(|w| Job::CamShift(*w, *criteria)).collect();
    (head, hands)
}

/// The CAMshift jobs of a request, head first, and the rectangle each reads
/// as zero (the face, for the hands).
struct GpuJobs {
    jobs: Vec<Job>,
    excluded: Vec<Option<Rect>>,
}

impl GpuJobs {
    fn new(request: &Request, criteria: &Criteria) -> Self {
        let (head, hands) = face_jobs(request, criteria);
        let excluded = head.iter().map(|_| None).chain(hands.iter().map(|_| request.face_mask)).collect();
        Self { jobs: head.into_iter().chain(hands).collect(), excluded }
    }
}

fn spread(request: &Request, head: Vec<JobOutput>, hands: Vec<JobOutput>, grid: Grid) -> Measurement {
    let mut it = hands.into_iter();
    let hands = request.hands.map(|w| w.and_then(|_| it.next()));
    Measurement { head: head.into_iter().next(), hands, grid }
}

/// The CPU twins of every kernel the tracker uses.
#[derive(Debug)]
pub struct CpuPerception {
    params: HistParams,
    /// The face finder's skin mask.
    skin_params: SkinParams,
    /// The tracking gate, fitted to the face ([`learn_face`]).
    track_params: SkinParams,
    faces: Box<dyn FaceFinder>,
    frame: Option<Frame>,
    /// The loaded frame's skin mask with morphology, made when first asked for.
    skin: Option<Vec<u8>>,
    model: Option<HsModel>,
}

impl CpuPerception {
    pub fn new(faces: Box<dyn FaceFinder>) -> Self {
        Self {
            params: HistParams::default(),
            skin_params: SkinParams::default(),
            track_params: SkinParams::default().raw(),
            faces,
            frame: None,
            skin: None,
            model: None,
        }
    }

    fn frame(&self) -> Result<&Frame, HostError> {
        self.frame.as_ref().ok_or_else(|| HostError::Invalid("no frame loaded".into()))
    }
}

impl Perception for CpuPerception {
    fn load(&mut self, frame: &Frame) -> Result<(), HostError> {
        self.skin = None;
        self.frame = Some(frame.clone());
        Ok(())
    }

    fn set_upright(&mut self, turn: Option<f64>) {
        self.faces.set_upright(turn);
    }

    fn faces(&mut self, _frame: &Frame, search: Search) -> Result<Vec<Rect>, HostError> {
        // The CPU twins keep the loaded frame (they need its pixels anyway).
        let (f, skin) = frame_and_skin(&self.frame, &mut self.skin, &self.skin_params)?;
        self.faces.find(f, skin, search)
    }

    fn learn(&mut self, _frame: &Frame, face: Rect) -> Result<(), HostError> {
        let (gate, model) = learn_face(self.frame()?, face, &self.params)?;
        self.track_params = gate;
        self.model = Some(model);
        Ok(())
    }

    fn measure(&mut self, request: &Request, criteria: &Criteria, _next: Option<&Frame>) -> Result<Measurement, HostError> {
        let f = self.frame()?;
        let model = self.model.as_ref().ok_or_else(|| HostError::Invalid("no colour model learnt yet".into()))?;
        let (w, h) = (f.width, f.height);
        let mut prob = backproject::cpu::back_project_skin(&f.rgb, w, h, model, &self.track_params)?;
        backproject::cpu::clear_outside(&mut prob, w, &request.region_list());
        let mut masked = prob.clone();
        if let Some(r) = request.face_mask {
            cells::cpu::clear_rects(&mut masked, w, &[[r.x, r.y, r.width, r.height]]);
        }
        let shape = GridShape::new(w, h, CELL)?;
        let mut counts = vec![0; shape.len()];
        cells::cpu::count_cells(&masked, shape, GRID_THRESHOLD, &mut counts)?;
        let (head_jobs, hand_jobs) = face_jobs(request, criteria);
        let head = head_jobs.iter().map(|j| camshift::cpu::run_job(&prob, w, h, j)).collect::<Result<Vec<_>, _>>()?;
        let hands = hand_jobs.iter().map(|j| camshift::cpu::run_job(&masked, w, h, j)).collect::<Result<Vec<_>, _>>()?;
        Ok(spread(request, head, hands, Grid { cell: CELL, cols: shape.cols, rows: shape.rows, counts }))
    }
}

/// The loaded frame and its skin mask with morphology, made on first use.
fn frame_and_skin<'a>(frame: &'a Option<Frame>, skin: &'a mut Option<Vec<u8>>, params: &SkinParams) -> Result<(&'a Frame, &'a [u8]), HostError> {
    let f = frame.as_ref().ok_or_else(|| HostError::Invalid("no frame loaded".into()))?;
    Ok((f, skin.get_or_insert_with(|| skin::cpu::skin_mask(&f.rgb, f.width, f.height, params))))
}

/// The widest the tracking gate grows to fit a face (YCrCb): beyond it
/// lie lips, wood and brick more than skin.
const GATE_CR: (u8, u8) = (125, 185);
const GATE_CB: (u8, u8) = (70, 135);

/// Fits the tracking to a detected face: the skin gate and the colour model.
///
/// A person's hands are not exactly the colour of the face, and a face
/// photographed in warm light can sit past the fixed skin box (Cr above
/// 173). So the gate is the skin box grown to hold the middle 80 % of the
/// face's chromatic pixels (their Cr and Cb, 3 levels more on each side,
/// within [`GATE_CR`] and [`GATE_CB`]). The hue-saturation model is learnt
/// from the face pixels inside that gate (with the open/close), unsmoothed:
/// spreading it by a bin lit up yellow and beige walls behind the hands.
pub fn learn_face(frame: &Frame, face: Rect, hist: &HistParams) -> Result<(SkinParams, HsModel), HostError> {
    let face = face.clip(frame.width, frame.height);
    if face.is_empty() {
        return Err(HostError::Invalid(format!("face box {face:?} lies outside the {}x{} frame", frame.width, frame.height)));
    }
    let (w, h) = (face.width, face.height);
    let px = |x: i32, y: i32| {
        let i = 3 * (y as usize * frame.width as usize + x as usize);
        frame.rgb.get(i..i + 3).map_or((0, 0, 0), |p| (p[0], p[1], p[2]))
    };
    // The face's middle: cheeks, nose and mouth, not the hair or background at its corners.
    let (mut cr, mut cb) = (Vec::new(), Vec::new());
    for y in face.y + h * 3 / 10..face.y + h * 17 / 20 {
        for x in face.x + w / 4..face.x + w * 3 / 4 {
            let (r, g, b) = px(x, y);
            let [_, s, v] = skin::cpu::hsv(r, g, b);
            if s >= hist.smin && v >= 40 {
                let [_, c_r, c_b] = skin::cpu::ycrcb(r, g, b);
                cr.push(c_r);
                cb.push(c_b);
            }
        }
    }
    let base = SkinParams::default().raw();
    let range = |v: &mut Vec<u8>, fixed: skin::Range, (lo, hi): (u8, u8)| {
        v.sort_unstable();
        if v.len() < 16 {
            return fixed;
        }
        let (p10, p90) = (v[v.len() / 10], v[v.len() * 9 / 10]);
        skin::Range::new(fixed.min.min(p10.saturating_sub(3)).max(lo), fixed.max.max(p90.saturating_add(3)).min(hi))
    };
    let gate = SkinParams { cr: range(&mut cr, base.cr, GATE_CR), cb: range(&mut cb, base.cb, GATE_CB), ..base };
    // The mask with morphology on the face and 4 px around it (what the
    // open/close reads), as on the whole frame.
    let grown = Rect::new(face.x - 4, face.y - 4, w + 8, h + 8).clip(frame.width, frame.height);
    let crop = cascade::crop(&frame.rgb, frame.width, 3, [grown.x, grown.y, grown.width, grown.height])?;
    let (cw, ch) = (grown.width as u32, grown.height as u32);
    let mask = skin::cpu::skin_mask(&crop, cw, ch, &SkinParams { morphology: true, ..gate });
    let inner = Rect::new(face.x - grown.x, face.y - grown.y, w, h);
    let counts = backproject::cpu::histogram(&crop, cw, ch, inner, Some(&mask), hist)?;
    let model = HsModel::from_counts(*hist, counts)?;
    Ok((gate, model))
}

/// A frame's skin mask on the GPU and its binding to the frame.
#[derive(Debug)]
struct SlotMask {
    mask: SkinMask,
    binding: skin::SkinBinding,
}

impl SlotMask {
    fn new(gpu: &Gpu, skin: &Skin, frame: &GpuFrame, params: &SkinParams) -> Result<Self, HostError> {
        let mask = SkinMask::new(gpu, frame.width(), frame.height(), params)?;
        let binding = skin.bind(gpu, frame, &mask)?;
        Ok(Self { mask, binding })
    }

    /// Records and submits the segmentation (does not wait).
    fn submit(&self, gpu: &Gpu, skin: &Skin) -> Result<(), HostError> {
        Ok(skin.submit(gpu, &self.binding)?)
    }
}

/// One frame on the GPU: the frame, its skin masks.
#[derive(Debug)]
struct Slot {
    frame_gpu: GpuFrame,
    /// With morphology, for the face finder and the colour model; made only
    /// when they ask (`fresh`).
    skin: SlotMask,
    fresh: bool,
    /// The colour box alone, made at upload for the back-projection, where
    /// the width is not a multiple of 16 (else the back-projection tests
    /// the colour itself).
    raw: Option<SlotMask>,
    /// The frame uploaded here: its index and timestamp (bits), which
    /// identify it. The pixels are not kept on the host.
    frame: Option<(u64, u64)>,
}

impl Slot {
    fn holds(&self, f: &Frame) -> bool {
        self.frame == Some((f.index, f.timestamp.to_bits()))
    }
}

/// How the back-projection gets its skin mask and its grid, by frame width.
#[derive(Debug)]
enum Projection {
    /// Multiples of 16: the colour box tested in the back-projection pass,
    /// which counts the grid (`BackProjector::encode_skin_grid`).
    InPlace,
    /// Other multiples of 4: the raw skin bits, then the back-projection
    /// with the grid (`encode_bits_grid`).
    Bits,
    /// Other widths: under the raw byte mask, then a copy with the face
    /// cleared and its grid (`Cells`).
    Bytes { face_cleared: BackProjection, rect_mask: RectMask },
}

/// The GPU path. Buffers are made for one frame size; two frames can be in
/// flight (the one being measured and the next, which [`Perception::measure`]
/// uploads while this one's kernels run).
#[derive(Debug)]
pub struct GpuPerception {
    gpu: Gpu,
    width: u32,
    height: u32,
    skin: Skin,
    /// The tracking gate, fitted to the face ([`learn_face`]).
    track_params: SkinParams,
    slots: [Slot; 2],
    /// The slot of the loaded frame.
    current: usize,
    projector: BackProjector,
    prob: BackProjection,
    projection: Projection,
    cells: Cells,
    /// CAMshift of the head and both hands, one dispatch.
    shift: CamShift,
    faces: Box<dyn FaceFinder>,
    /// The skin mask read back for the face finder (only when it runs).
    skin_cpu: Option<Vec<u8>>,
    /// The last measurement's request, for [`GpuPerception::profile`].
    last: Option<(Request, Criteria)>,
}

impl GpuPerception {
    pub fn new(gpu: &Gpu, width: u32, height: u32, faces: Box<dyn FaceFinder>) -> Result<Self, HostError> {
        let skin = Skin::new(gpu)?;
        let skin_params = SkinParams::default();
        let projection = if width.is_multiple_of(16) {
            Projection::InPlace
        } else if width.is_multiple_of(4) {
            Projection::Bits
        } else {
            Projection::Bytes { face_cleared: BackProjection::new(gpu, width, height)?, rect_mask: RectMask::new(gpu, width, height)? }
        };
        let slot = || -> Result<Slot, HostError> {
            let frame_gpu = GpuFrame::new(gpu, width, height)?;
            let masks = SlotMask::new(gpu, &skin, &frame_gpu, &skin_params)?;
            let raw = match projection {
                Projection::InPlace => None,
                _ => Some(SlotMask::new(gpu, &skin, &frame_gpu, &skin_params.raw())?),
            };
            Ok(Slot { frame_gpu, skin: masks, fresh: false, raw, frame: None })
        };
        let slots = [slot()?, slot()?];
        Ok(Self {
            gpu: gpu.clone(),
            width,
            height,
            skin,
            track_params: skin_params.raw(),
            slots,
            current: 0,
            projector: BackProjector::new(gpu, HistParams::default())?,
            prob: BackProjection::new(gpu, width, height)?,
            projection,
            cells: Cells::new(gpu, GridShape::new(width, height, CELL)?, GRID_THRESHOLD)?,
            shift: CamShift::new(gpu, 3)?,
            faces,
            skin_cpu: None,
            last: None,
        })
    }

    /// Uploads `frame` into slot `i` (which remembers which frame it holds)
    /// and submits its raw skin mask where the back-projection needs one.
    fn upload(&mut self, i: usize, frame: &Frame) -> Result<(), HostError> {
        if (frame.width, frame.height) != (self.width, self.height) {
            return Err(HostError::Invalid(format!(
                "frame {} is {}x{}, the tracker was set up for {}x{}",
                frame.index, frame.width, frame.height, self.width, self.height
            )));
        }
        let slot = &mut self.slots[i];
        slot.frame_gpu.upload(&self.gpu, &frame.rgb)?;
        if let Some(raw) = &slot.raw {
            raw.submit(&self.gpu, &self.skin)?;
        }
        slot.fresh = false;
        slot.frame = Some((frame.index, frame.timestamp.to_bits()));
        Ok(())
    }

    /// Submits the loaded frame's skin mask with morphology, if not yet;
    /// returns it.
    fn ensure_skin(&mut self) -> Result<&SkinMask, HostError> {
        let slot = &mut self.slots[self.current];
        if !slot.fresh {
            slot.skin.submit(&self.gpu, &self.skin)?;
            slot.fresh = true;
        }
        Ok(&slot.skin.mask)
    }

    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }

    /// Records the back-projection of the loaded frame and the grid (the
    /// face box not counted), by [`Projection`].
    fn record_projection(&self, enc: &mut wgpu::CommandEncoder, request: &Request) -> Result<(), HostError> {
        let (gpu, slot) = (&self.gpu, &self.slots[self.current]);
        let grid = GridCount { cells: &self.cells, excluded: request.face_mask };
        let raw = || slot.raw.as_ref().map(|r| &r.mask).ok_or_else(|| HostError::Invalid("no raw skin mask for this width".into()));
        match &self.projection {
            Projection::InPlace => {
                self.projector.encode_skin_grid(gpu, enc, &slot.frame_gpu, &self.track_params, &self.prob, grid)?;
            }
            Projection::Bits => {
                self.projector.encode_bits_grid(gpu, enc, &slot.frame_gpu, raw()?.mask_bits(), &self.prob, grid)?;
            }
            Projection::Bytes { face_cleared, rect_mask } => {
                let rects: Vec<cells::Rect> = request.face_mask.iter().map(|r| [r.x, r.y, r.width, r.height]).collect();
                self.projector.encode(gpu, enc, &slot.frame_gpu, Some(raw()?.buffer()), &self.prob)?;
                rect_mask.encode(gpu, enc, self.prob.buffer(), face_cleared.buffer(), &rects)?;
                self.cells.encode(gpu, enc, face_cleared.buffer())?;
            }
        }
        Ok(())
    }

    /// Records CAMshift of every part in one dispatch (a workgroup each) on
    /// the back-projection; the hands read the face as cleared, as the grid
    /// counts it.
    fn record_shift(&self, enc: &mut wgpu::CommandEncoder, parts: &GpuJobs) -> Result<(), HostError> {
        if !parts.jobs.is_empty() {
            self.shift.encode_excluding(&self.gpu, enc, &self.prob, &parts.jobs, &parts.excluded)?;
        }
        Ok(())
    }

    /// Runs each part of the last measured frame's GPU work in a submission
    /// of its own, `repeats` times, and waits for each: `(part, median
    /// milliseconds of wall time)`, for profiling (on a software adapter the
    /// wall time is the kernels' time plus a submission). The skin mask with
    /// morphology runs only on the frames the face finder or the colour
    /// model reads; the upload is of `frame` (one of the frame size), into
    /// the loaded frame's slot, so pass the loaded frame. Empty before the
    /// first measurement.
    pub fn profile(&self, frame: &Frame, repeats: usize) -> Result<Vec<(&'static str, f64)>, HostError> {
        let Some((request, criteria)) = self.last else { return Ok(Vec::new()) };
        if (frame.width, frame.height) != (self.width, self.height) {
            return Err(HostError::Invalid(format!(
                "profiling with a {}x{} frame, the tracker was set up for {}x{}",
                frame.width, frame.height, self.width, self.height
            )));
        }
        let jobs = GpuJobs::new(&request, &criteria);
        let gpu = &self.gpu;
        let slot = &self.slots[self.current];
        type Part<'a> = (&'static str, Box<dyn Fn(&mut wgpu::CommandEncoder) -> Result<(), HostError> + 'a>);
        let record_skin = |masks: &'_ SlotMask, enc: &mut wgpu::CommandEncoder| -> Result<(), HostError> {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("skin"), timestamp_writes: None });
            self.skin.record(&mut pass, &masks.binding);
            Ok(())
        };
        let mut parts: Vec<Part<'_>> = vec![("upload", Box::new(|_| Ok(slot.frame_gpu.upload(gpu, &frame.rgb)?)))];
        if let Some(raw) = &slot.raw {
            parts.push(("raw skin mask", Box::new(move |enc| record_skin(raw, enc))));
        }
        let projection = match self.projection {
            Projection::InPlace => "back-projection + skin test + grid",
            _ => "back-projection + grid",
        };
        parts.push((projection, Box::new(|enc| self.record_projection(enc, &request))));
        parts.push(("CAMshift, all parts", Box::new(|enc| self.record_shift(enc, &jobs))));
        parts.push(("skin mask with morphology (face search frames)", Box::new(|enc| record_skin(&slot.skin, enc))));
        let mut out = Vec::new();
        for (name, record) in &parts {
            let mut ms = Vec::with_capacity(repeats);
            for _ in 0..repeats.max(1) {
                gpu.wait()?;
                let t = std::time::Instant::now();
                gpu.scoped(|| -> Result<(), HostError> {
                    let mut enc = gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(name) });
                    record(&mut enc)?;
                    gpu.queue().submit(Some(enc.finish()));
                    Ok(())
                })??;
                gpu.wait()?;
                ms.push(t.elapsed().as_secs_f64() * 1e3);
            }
            ms.sort_by(f64::total_cmp);
            out.push((*name, ms[ms.len() / 2]));
        }
        Ok(out)
    }
}

impl Perception for GpuPerception {
    fn load(&mut self, frame: &Frame) -> Result<(), HostError> {
        self.skin_cpu = None;
        // Sent ahead into the other slot while the last frame was measured?
        let other = 1 - self.current;
        if self.slots[other].holds(frame) {
            self.current = other;
            return Ok(());
        }
        self.upload(self.current, frame)
    }

    fn set_upright(&mut self, turn: Option<f64>) {
        self.faces.set_upright(turn);
    }

    fn faces(&mut self, frame: &Frame, search: Search) -> Result<Vec<Rect>, HostError> {
        if !self.slots[self.current].holds(frame) {
            return Err(HostError::Invalid(format!("faces asked of frame {}, which is not the loaded one", frame.index)));
        }
        if self.skin_cpu.is_none() {
            let gpu = self.gpu.clone();
            self.skin_cpu = Some(self.ensure_skin()?.read_mask(&gpu)?);
        }
        let skin = self.skin_cpu.as_deref().ok_or_else(|| HostError::Invalid("no skin mask".into()))?;
        self.faces.find(frame, skin, search)
    }

    fn learn(&mut self, frame: &Frame, face: Rect) -> Result<(), HostError> {
        let (gate, model) = learn_face(frame, face, self.projector.params())?;
        self.projector.set_model(&self.gpu, model)?;
        for slot in &mut self.slots {
            if let Some(raw) = &mut slot.raw {
                raw.mask.set_params(&self.gpu, &gate);
            }
        }
        self.track_params = gate;
        Ok(())
    }

    fn measure(&mut self, request: &Request, criteria: &Criteria, next: Option<&Frame>) -> Result<Measurement, HostError> {
        self.last = Some((*request, *criteria));
        self.projector.set_regions(&request.region_list())?;
        let gpu = &self.gpu;
        let jobs = GpuJobs::new(request, criteria);
        gpu.scoped(|| -> Result<(), HostError> {
            let mut enc = gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("track measure") });
            self.record_projection(&mut enc, request)?;
            self.record_shift(&mut enc, &jobs)?;
            gpu.queue().submit(Some(enc.finish()));
            Ok(())
        })??;
        // The next frame goes up into the other slot: its copy into the
        // upload buffer overlaps this frame's kernels, and the GPU copies it
        // at the next submission. Where the width needs a raw skin mask,
        // whose submission the read-backs below would wait for, it goes up
        // after them, while the host tracks this frame.
        let (gpu, early) = (gpu.clone(), matches!(self.projection, Projection::InPlace));
        if early && let Some(next) = next {
            self.upload(1 - self.current, next)?;
        }
        let counts = self.cells.read(&gpu)?;
        let mut parts = if jobs.jobs.is_empty() { Vec::new() } else { self.shift.read(&gpu, &self.prob, &jobs.jobs)? };
        let hands = parts.split_off(request.head.map_or(0, |_| 1));
        let head = parts;
        let shape = self.cells.shape();
        let grid = Grid { cell: CELL, cols: shape.cols, rows: shape.rows, counts };
        if !early && let Some(next) = next {
            self.upload(1 - self.current, next)?;
        }
        Ok(spread(request, head, hands, grid))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A warm face past the fixed skin box (Cr about 181) widens the gate to
    /// hold it, within the cap; a hand of its hue and saturation, a little
    /// darker and also past the fixed box, back-projects; a grey wall does not.
    #[test]
    fn the_gate_and_model_fit_a_warm_face() {
        let (w, h) = (64u32, 64u32);
        let face_rgb = [244u8, 146, 100];
        let hand_rgb = [232u8, 139, 95];
        let mut rgb = vec![120u8; (w * h * 3) as usize];
        for y in 0..h {
            for x in 0..w {
                let c = if (16..48).contains(&x) && y < 40 { face_rgb } else if y >= 48 && x < 12 { hand_rgb } else { [120, 120, 124] };
                rgb[3 * (y * w + x) as usize..][..3].copy_from_slice(&c);
            }
        }
        let frame = Frame::new(0, 0.0, w, h, rgb).expect("frame");
        let (gate, model) = learn_face(&frame, Rect::new(16, 0, 32, 40), &HistParams::default()).expect("learnt");
        let [_, cr, _] = skin::cpu::ycrcb(face_rgb[0], face_rgb[1], face_rgb[2]);
        assert!(cr > 173 && gate.cr.max >= cr && gate.cr.max <= GATE_CR.1, "Cr {cr}, gate {:?}", gate.cr);
        let prob = backproject::cpu::back_project_skin(&frame.rgb, w, h, &model, &gate).expect("back-projection");
        let at = |x: u32, y: u32| prob[(y * w + x) as usize];
        assert_eq!(at(30, 20), 255, "the face");
        let [_, hand_cr, _] = skin::cpu::ycrcb(hand_rgb[0], hand_rgb[1], hand_rgb[2]);
        assert!(hand_cr > 173, "the hand is past the fixed box: Cr {hand_cr}");
        assert!(at(5, 56) >= GRID_THRESHOLD, "the hand: {}", at(5, 56));
        assert_eq!(at(56, 56), 0, "the wall");
    }
}
