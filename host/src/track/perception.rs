//! The engine side of the tracker, twice: on the GPU (per frame, upload and
//! skin mask, then one submission for the back-projection with its grid and
//! CAMshift for all three parts, the hands reading the face as zero; the
//! grid and a few hundred bytes read back) and on the CPU twins (the same
//! kernels' CPU mirrors on a face-cleared copy: identical numbers).

use marionette_engine::backproject::{self, BackProjection, BackProjector, GridCount, HistParams, HsModel};
use marionette_engine::camshift::{self, CamShift, Criteria, Job, JobOutput};
use marionette_engine::cells::{self, Cells, GridShape, RectMask};
use marionette_engine::skin::{self, Skin, SkinMask, SkinParams};
use marionette_engine::{Gpu, GpuFrame};

use super::tracker::{Grid, Measurement, Perception, Rect, Request};
use crate::{Frame, HostError};

/// Grid cell size, px.
pub const CELL: u32 = 4;
/// Back-projection value a grid cell counts.
pub const GRID_THRESHOLD: u8 = 32;

/// Finds faces in a frame: the Haar cascade, or a fallback.
pub trait FaceFinder: std::fmt::Debug {
    fn find(&mut self, frame: &Frame, skin: &[u8], roi: Option<Rect>) -> Result<Vec<Rect>, HostError>;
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

    fn find(&mut self, frame: &Frame, skin: &[u8], roi: Option<Rect>) -> Result<Vec<Rect>, HostError> {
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
    skin_params: SkinParams,
    faces: Box<dyn FaceFinder>,
    frame: Option<Frame>,
    skin: Vec<u8>,
    model: Option<HsModel>,
}

impl CpuPerception {
    pub fn new(faces: Box<dyn FaceFinder>) -> Self {
        Self {
            params: HistParams::default(),
            skin_params: SkinParams::default(),
            faces,
            frame: None,
            skin: Vec::new(),
            model: None,
        }
    }

    fn frame(&self) -> Result<&Frame, HostError> {
        self.frame.as_ref().ok_or_else(|| HostError::Invalid("no frame loaded".into()))
    }
}

impl Perception for CpuPerception {
    fn load(&mut self, frame: &Frame) -> Result<(), HostError> {
        self.skin = skin::cpu::skin_mask(&frame.rgb, frame.width, frame.height, &self.skin_params);
        self.frame = Some(frame.clone());
        Ok(())
    }

    fn faces(&mut self, roi: Option<Rect>) -> Result<Vec<Rect>, HostError> {
        let frame = self.frame.as_ref().ok_or_else(|| HostError::Invalid("no frame loaded".into()))?;
        self.faces.find(frame, &self.skin, roi)
    }

    fn learn(&mut self, face: Rect) -> Result<(), HostError> {
        let f = self.frame()?;
        let counts = backproject::cpu::histogram(&f.rgb, f.width, f.height, face, Some(&self.skin), &self.params)?;
        self.model = Some(HsModel::from_counts(self.params, counts)?);
        Ok(())
    }

    fn measure(&mut self, request: &Request, criteria: &Criteria) -> Result<Measurement, HostError> {
        let f = self.frame()?;
        let model = self.model.as_ref().ok_or_else(|| HostError::Invalid("no colour model learnt yet".into()))?;
        let (w, h) = (f.width, f.height);
        let prob = backproject::cpu::back_project(&f.rgb, w, h, model, Some(&self.skin))?;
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

/// One frame on the GPU: the frame, its skin mask.
#[derive(Debug)]
struct Slot {
    frame_gpu: GpuFrame,
    skin_mask: SkinMask,
    skin_binding: skin::SkinBinding,
    /// The frame uploaded here (index and timestamp identify it).
    frame: Option<Frame>,
}

impl Slot {
    fn holds(&self, f: &Frame) -> bool {
        self.frame.as_ref().is_some_and(|g| g.index == f.index && g.timestamp.to_bits() == f.timestamp.to_bits())
    }
}

/// The GPU path. Buffers are made for one frame size; two frames can be in
/// flight (the one being measured and the next, see [`Perception::prefetch`]).
#[derive(Debug)]
pub struct GpuPerception {
    gpu: Gpu,
    width: u32,
    height: u32,
    skin: Skin,
    slots: [Slot; 2],
    /// The slot of the loaded frame.
    current: usize,
    /// The next frame, uploaded once this frame's results are read back.
    ahead: Option<Frame>,
    projector: BackProjector,
    prob: BackProjection,
    /// The face-cleared copy and its kernel, made only for widths that are
    /// not a multiple of 4, where the back-projection runs under the byte
    /// mask and the grid is counted from the copy by `Cells`; other widths
    /// take the bit mask, with the grid counted in the back-projection.
    face_cleared: Option<(BackProjection, RectMask)>,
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
        let slot = || -> Result<Slot, HostError> {
            let frame_gpu = GpuFrame::new(gpu, width, height)?;
            let skin_mask = SkinMask::new(gpu, width, height, &SkinParams::default())?;
            let skin_binding = skin.bind(gpu, &frame_gpu, &skin_mask)?;
            Ok(Slot { frame_gpu, skin_mask, skin_binding, frame: None })
        };
        let slots = [slot()?, slot()?];
        Ok(Self {
            gpu: gpu.clone(),
            width,
            height,
            skin,
            slots,
            current: 0,
            ahead: None,
            projector: BackProjector::new(gpu, HistParams::default())?,
            prob: BackProjection::new(gpu, width, height)?,
            face_cleared: if width.is_multiple_of(4) {
                None
            } else {
                Some((BackProjection::new(gpu, width, height)?, RectMask::new(gpu, width, height)?))
            },
            cells: Cells::new(gpu, GridShape::new(width, height, CELL)?, GRID_THRESHOLD)?,
            shift: CamShift::new(gpu, 3)?,
            faces,
            skin_cpu: None,
            last: None,
        })
    }

    /// Uploads `frame` into slot `i` (which keeps it) and submits its skin mask.
    fn upload(&mut self, i: usize, frame: Frame) -> Result<(), HostError> {
        if (frame.width, frame.height) != (self.width, self.height) {
            return Err(HostError::Invalid(format!(
                "frame {} is {}x{}, the tracker was set up for {}x{}",
                frame.index, frame.width, frame.height, self.width, self.height
            )));
        }
        let gpu = &self.gpu;
        let slot = &mut self.slots[i];
        slot.frame_gpu.upload(gpu, &frame.rgb)?;
        gpu.scoped(|| {
            let mut enc = gpu.device().create_command_encoder(&marionette_engine::wgpu::CommandEncoderDescriptor { label: Some("track load") });
            {
                let mut pass = enc.begin_compute_pass(&marionette_engine::wgpu::ComputePassDescriptor { label: Some("skin"), timestamp_writes: None });
                self.skin.record(&mut pass, &slot.skin_binding);
            }
            gpu.queue().submit(Some(enc.finish()));
        })?;
        slot.frame = Some(frame);
        Ok(())
    }

    fn slot(&self) -> &Slot {
        &self.slots[self.current]
    }

    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }

    /// Records the back-projection of the loaded frame and the grid: under
    /// the skin bits where the width allows (most of a frame has no skin
    /// and costs one read a 32-pixel segment), with the grid counted in the
    /// same pass; else under the byte mask, and the grid of a copy with the
    /// face cleared.
    fn record_projection(&self, enc: &mut marionette_engine::wgpu::CommandEncoder, request: &Request) -> Result<(), HostError> {
        let (gpu, slot) = (&self.gpu, &self.slots[self.current]);
        match &self.face_cleared {
            None => {
                let grid = GridCount { cells: &self.cells, excluded: request.face_mask };
                self.projector.encode_bits_grid(gpu, enc, &slot.frame_gpu, slot.skin_mask.mask_bits(), &self.prob, grid)?;
            }
            Some((masked, rect_mask)) => {
                let rects: Vec<cells::Rect> = request.face_mask.iter().map(|r| [r.x, r.y, r.width, r.height]).collect();
                self.projector.encode(gpu, enc, &slot.frame_gpu, Some(slot.skin_mask.buffer()), &self.prob)?;
                rect_mask.encode(gpu, enc, self.prob.buffer(), masked.buffer(), &rects)?;
                self.cells.encode(gpu, enc, masked.buffer())?;
            }
        }
        Ok(())
    }

    /// Records CAMshift of every part in one dispatch (a workgroup each) on
    /// the back-projection; the hands read the face as cleared, as the grid
    /// counts it.
    fn record_shift(&self, enc: &mut marionette_engine::wgpu::CommandEncoder, parts: &GpuJobs) -> Result<(), HostError> {
        if !parts.jobs.is_empty() {
            self.shift.encode_excluding(&self.gpu, enc, &self.prob, &parts.jobs, &parts.excluded)?;
        }
        Ok(())
    }

    /// Runs each part of the last measured frame's GPU work in a submission
    /// of its own, `repeats` times, and waits for each: `(part, median
    /// milliseconds of wall time)`, for profiling (on a software adapter the
    /// wall time is the kernels' time plus a submission). Empty before the
    /// first measurement.
    pub fn profile(&self, repeats: usize) -> Result<Vec<(&'static str, f64)>, HostError> {
        let Some((request, criteria)) = self.last else { return Ok(Vec::new()) };
        let jobs = GpuJobs::new(&request, &criteria);
        let gpu = &self.gpu;
        let slot = &self.slots[self.current];
        let Some(frame) = slot.frame.as_ref() else { return Ok(Vec::new()) };
        type Part<'a> = (&'static str, Box<dyn Fn(&mut marionette_engine::wgpu::CommandEncoder) -> Result<(), HostError> + 'a>);
        let parts: Vec<Part<'_>> = vec![
            ("upload", Box::new(|_| Ok(slot.frame_gpu.upload(gpu, &frame.rgb)?))),
            (
                "skin mask",
                Box::new(|enc| {
                    let mut pass = enc.begin_compute_pass(&marionette_engine::wgpu::ComputePassDescriptor { label: Some("skin"), timestamp_writes: None });
                    self.skin.record(&mut pass, &slot.skin_binding);
                    Ok(())
                }),
            ),
            ("back-projection + grid", Box::new(|enc| self.record_projection(enc, &request))),
            ("CAMshift, all parts", Box::new(|enc| self.record_shift(enc, &jobs))),
        ];
        let mut out = Vec::new();
        for (name, record) in &parts {
            let mut ms = Vec::with_capacity(repeats);
            for _ in 0..repeats.max(1) {
                gpu.wait()?;
                let t = std::time::Instant::now();
                gpu.scoped(|| -> Result<(), HostError> {
                    let mut enc = gpu.device().create_command_encoder(&marionette_engine::wgpu::CommandEncoderDescriptor { label: Some(name) });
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
        self.ahead = None;
        // Prefetched into the other slot while the last frame was measured?
        let other = 1 - self.current;
        if self.slots[other].holds(frame) {
            self.current = other;
            return Ok(());
        }
        self.upload(self.current, frame.clone())
    }

    fn prefetch(&mut self, next: &Frame) -> Result<(), HostError> {
        self.ahead = Some(next.clone());
        Ok(())
    }

    fn faces(&mut self, roi: Option<Rect>) -> Result<Vec<Rect>, HostError> {
        if self.skin_cpu.is_none() {
            self.skin_cpu = Some(self.slot().skin_mask.read_mask(&self.gpu)?);
        }
        let (Some(frame), Some(skin)) = (self.slots[self.current].frame.as_ref(), self.skin_cpu.as_ref()) else {
            return Err(HostError::Invalid("no frame loaded".into()));
        };
        self.faces.find(frame, skin, roi)
    }

    fn learn(&mut self, face: Rect) -> Result<(), HostError> {
        let slot = &self.slots[self.current];
        self.projector.learn(&self.gpu, &slot.frame_gpu, Some(slot.skin_mask.buffer()), face)?;
        Ok(())
    }

    fn measure(&mut self, request: &Request, criteria: &Criteria) -> Result<Measurement, HostError> {
        self.last = Some((*request, *criteria));
        let gpu = &self.gpu;
        let jobs = GpuJobs::new(request, criteria);
        gpu.scoped(|| -> Result<(), HostError> {
            let mut enc = gpu.device().create_command_encoder(&marionette_engine::wgpu::CommandEncoderDescriptor { label: Some("track measure") });
            self.record_projection(&mut enc, request)?;
            self.record_shift(&mut enc, &jobs)?;
            gpu.queue().submit(Some(enc.finish()));
            Ok(())
        })??;
        let counts = self.cells.read(gpu)?;
        let mut parts = if jobs.jobs.is_empty() { Vec::new() } else { self.shift.read(gpu, &self.prob, &jobs.jobs)? };
        let hands = parts.split_off(request.head.map_or(0, |_| 1));
        let head = parts;
        let shape = self.cells.shape();
        let grid = Grid { cell: CELL, cols: shape.cols, rows: shape.rows, counts };
        // The next frame goes up, and its skin mask runs, while the host
        // tracks this one and reads the frame after.
        if let Some(next) = self.ahead.take() {
            self.upload(1 - self.current, next)?;
        }
        Ok(spread(request, head, hands, grid))
    }
}
