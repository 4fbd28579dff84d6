//! Window moments, meanShift and CAMshift on a [`BackProjection`], on the GPU.
//!
//! One dispatch runs any number of [`Job`]s, one workgroup each: the moments
//! of a window ([`Job::Moments`], e.g. "how much skin is in the head
//! window"), OpenCV's `cv::meanShift` ([`Job::MeanShift`]) or `cv::CamShift`
//! ([`Job::CamShift`]). The mean-shift iterations run entirely on the GPU
//! (the workgroup loops over its window until the criteria stop it); only
//! [`RESULT_WORDS`] u32 per job come back: the final window, the iteration
//! count and the six raw moments of the last window. CAMshift's size and
//! orientation step is then a few f64 operations on the CPU
//! ([`camshift_box`]), exactly OpenCV's formulas.
//!
//! Exactness: moments are exact 64-bit integers (tile sums in u32 with
//! tile-local coordinates, combined with the tile offsets in 64-bit lo/hi
//! arithmetic) and the mean-shift step `cvRound(m10/m00 - w/2)` is computed
//! exactly (integer division, round half to even) — the same value OpenCV's
//! double arithmetic gives, since m00 < 2^32 keeps every quotient far from a
//! rounding boundary unless it is exactly on one. So GPU, CPU twin ([`cpu`])
//! and OpenCV move the windows identically. Bound: frames up to
//! [`MAX_SIDE`] x [`MAX_SIDE`] pixels.

use crate::backproject::BackProjection;
use crate::{Gpu, GpuError};

/// The WGSL source (`shaders/camshift.wgsl`).
pub const SHADER: &str = include_str!("../../shaders/camshift.wgsl");
/// Words per job in the job buffer (the shader's `JOB_WORDS`).
pub const JOB_WORDS: usize = 12;
/// Words per job in the result buffer (the shader's `RESULT_WORDS`).
pub const RESULT_WORDS: usize = 24;
/// Largest frame side the exact 64-bit moments allow (tile offsets < 2^12).
pub const MAX_SIDE: u32 = 4096;
/// OpenCV's CamShift grows the converged window by this on each side before
/// measuring the size and orientation.
pub const CAMSHIFT_TOLERANCE: i32 = 10;
/// The most mean-shift iterations a job may ask for.
pub const MAX_ITERATIONS: u32 = 100;

/// An axis-aligned window in pixels, like `cv::Rect` (may lie partly or
/// wholly outside the image; kernels clip it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash, serde::Serialize, serde::Deserialize)]
pub struct Window {
    pub x: i32,
    pub y: i32,
    pub width: i32,
    pub height: i32,
}

impl Window {
    pub const fn new(x: i32, y: i32, width: i32, height: i32) -> Self {
        Self { x, y, width, height }
    }

    /// `self & Rect(0, 0, width, height)` as OpenCV computes it: the
    /// intersection, or all zeros when it is empty.
    pub fn clip(&self, width: u32, height: u32) -> Self {
        let (w, h) = (width.min(i32::MAX as u32) as i32, height.min(i32::MAX as u32) as i32);
        let x0 = self.x.max(0);
        let y0 = self.y.max(0);
        let x1 = self.x.saturating_add(self.width).min(w);
        let y1 = self.y.saturating_add(self.height).min(h);
        if x1 <= x0 || y1 <= y0 { Self::default() } else { Self::new(x0, y0, x1 - x0, y1 - y0) }
    }

    pub fn is_empty(&self) -> bool {
        self.width <= 0 || self.height <= 0
    }

    /// The centre `(x + w/2, y + h/2)` in pixels.
    pub fn center(&self) -> [f64; 2] {
        [f64::from(self.x) + f64::from(self.width) * 0.5, f64::from(self.y) + f64::from(self.height) * 0.5]
    }
}

/// Raw moments of a window in window coordinates (pixel (x, y) of the window
/// has coordinates (x - window.x, y - window.y)), like `cv::moments` of an
/// ROI of an 8-bit image. Exact integers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct Moments {
    pub m00: u64,
    pub m10: u64,
    pub m01: u64,
    pub m20: u64,
    pub m02: u64,
    pub m11: u64,
}

impl Moments {
    /// Centroid in window coordinates, `None` when the window is empty of mass.
    pub fn centroid(&self) -> Option<[f64; 2]> {
        (self.m00 > 0).then(|| {
            let inv = 1.0 / self.m00 as f64;
            [self.m10 as f64 * inv, self.m01 as f64 * inv]
        })
    }

    /// Central moments `(mu20, mu11, mu02)` as OpenCV's
    /// `completeMomentState` computes them in f64.
    pub fn central(&self) -> (f64, f64, f64) {
        let (m00, m10, m01) = (self.m00 as f64, self.m10 as f64, self.m01 as f64);
        let (cx, cy) = if m00.abs() > f64::EPSILON { (m10 * (1.0 / m00), m01 * (1.0 / m00)) } else { (0.0, 0.0) };
        (self.m20 as f64 - m10 * cx, self.m11 as f64 - m10 * cy, self.m02 as f64 - m01 * cy)
    }
}

/// Stop criteria of meanShift: at most `max_iter` iterations, and stop once
/// the window moves by less than `epsilon` pixels (OpenCV compares
/// `dx^2 + dy^2 < cvRound(epsilon^2)`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Criteria {
    pub max_iter: u32,
    pub epsilon: f64,
}

impl Default for Criteria {
    /// camshiftdemo's `TermCriteria(EPS | COUNT, 10, 1)`.
    fn default() -> Self {
        Self { max_iter: 10, epsilon: 1.0 }
    }
}

impl Criteria {
    /// OpenCV's integer threshold `cvRound(eps * eps)`.
    pub fn eps2(&self) -> u32 {
        let e = self.epsilon.max(0.0);
        (e * e).round_ties_even().min(f64::from(u32::MAX)) as u32
    }

    /// OpenCV's iteration count `max(maxCount, 1)`, capped at [`MAX_ITERATIONS`].
    pub fn iterations(&self) -> u32 {
        self.max_iter.clamp(1, MAX_ITERATIONS)
    }
}

/// One unit of work for the [`CamShift`] kernel.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Job {
    /// Moments of the window clipped to the image.
    Moments(Window),
    /// `cv::meanShift(prob, window, criteria)`.
    MeanShift(Window, Criteria),
    /// `cv::CamShift(prob, window, criteria)`.
    CamShift(Window, Criteria),
}

impl Job {
    /// The job's words, with `excluded` (clipped to the frame) read as zero.
    fn words(&self, excluded: Option<Window>, width: u32, height: u32) -> [u32; JOB_WORDS] {
        let (w, iters, eps2, tol) = match *self {
            Job::Moments(w) => (w, 0, 0, 0),
            Job::MeanShift(w, c) => (w, c.iterations(), c.eps2(), 0),
            Job::CamShift(w, c) => (w, c.iterations(), c.eps2(), CAMSHIFT_TOLERANCE as u32),
        };
        let e = excluded.map_or(Window::default(), |e| e.clip(width, height));
        [
            w.x as u32,
            w.y as u32,
            w.width as u32,
            w.height as u32,
            iters,
            eps2,
            tol,
            0,
            e.x as u32,
            e.y as u32,
            (e.x + e.width) as u32,
            (e.y + e.height) as u32,
        ]
    }

    fn window(&self) -> Window {
        match *self {
            Job::Moments(w) | Job::MeanShift(w, _) | Job::CamShift(w, _) => w,
        }
    }
}

/// CAMshift's answer: the rotated box (OpenCV's `RotatedRect`) and the
/// search window for the next frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct RotatedBox {
    /// Centre in pixels.
    pub center: [f32; 2],
    /// `width` (the minor axis) and `height` (the major axis): 4 standard
    /// deviations of the mass along each principal axis.
    pub width: f32,
    pub height: f32,
    /// Degrees in [0, 180), OpenCV's convention.
    pub angle: f32,
}

/// What one job produced.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct JobOutput {
    /// The window after meanShift (for [`Job::Moments`]: the clipped window).
    pub window: Window,
    /// meanShift's return value (the iterations it ran; 0 for moments).
    pub iterations: u32,
    /// The window the moments below belong to: `window`, or for CamShift
    /// `window` grown by [`CAMSHIFT_TOLERANCE`] and clipped.
    pub moments_window: Window,
    pub moments: Moments,
    /// For [`Job::CamShift`], the box; `None` when the window held no mass
    /// (OpenCV returns an empty `RotatedRect`).
    pub rotated: Option<RotatedBox>,
    /// For [`Job::CamShift`], the search window for the next frame (OpenCV's
    /// updated `window`).
    pub next_window: Window,
}

fn round_i32(v: f64) -> i32 {
    v.round_ties_even() as i32
}

/// OpenCV's CamShift size/orientation step from the moments of the grown
/// window: returns the box (None if m00 = 0) and the next search window.
pub fn camshift_box(moments_window: Window, m: &Moments, width: u32, height: u32) -> (Option<RotatedBox>, Window) {
    let (sw, sh) = (width as i32, height as i32);
    let m00 = m.m00 as f64;
    if m00.abs() < f64::EPSILON {
        return (None, moments_window);
    }
    let (mu20, mu11, mu02) = m.central();
    let inv_m00 = 1.0 / m00;
    let xc = round_i32(m.m10 as f64 * inv_m00 + f64::from(moments_window.x));
    let yc = round_i32(m.m01 as f64 * inv_m00 + f64::from(moments_window.y));
    let (a, b, c) = (mu20 * inv_m00, mu11 * inv_m00, mu02 * inv_m00);
    let square = (4.0 * b * b + (a - c) * (a - c)).sqrt();
    let mut theta = (2.0 * b).atan2(a - c + square);
    let (mut cs, mut sn) = (theta.cos(), theta.sin());
    let rotate_a = (cs * cs * mu20 + 2.0 * cs * sn * mu11 + sn * sn * mu02).max(0.0);
    let rotate_c = (sn * sn * mu20 - 2.0 * cs * sn * mu11 + cs * cs * mu02).max(0.0);
    let mut length = (rotate_a * inv_m00).sqrt() * 4.0;
    let mut breadth = (rotate_c * inv_m00).sqrt() * 4.0;
    if length < breadth {
        std::mem::swap(&mut length, &mut breadth);
        std::mem::swap(&mut cs, &mut sn);
        theta = std::f64::consts::FRAC_PI_2 - theta;
    }
    let t0 = round_i32((length * cs).abs()).max(round_i32((breadth * sn).abs())) + 2;
    let mut next = Window { width: t0.min((sw - xc) * 2), ..Window::default() };
    let t0 = round_i32((length * sn).abs()).max(round_i32((breadth * cs).abs())) + 2;
    next.height = t0.min((sh - yc) * 2);
    next.x = (xc - next.width / 2).max(0);
    next.y = (yc - next.height / 2).max(0);
    next.width = (sw - next.x).min(next.width);
    next.height = (sh - next.y).min(next.height);
    let mut angle = ((std::f64::consts::FRAC_PI_2 + theta) * 180.0 / std::f64::consts::PI) as f32;
    while angle < 0.0 {
        angle += 360.0;
    }
    while angle >= 360.0 {
        angle -= 360.0;
    }
    if angle >= 180.0 {
        angle -= 180.0;
    }
    let rotated = RotatedBox {
        center: [next.x as f32 + next.width as f32 * 0.5, next.y as f32 + next.height as f32 * 0.5],
        width: breadth as f32,
        height: length as f32,
        angle,
    };
    (Some(rotated), next)
}

/// Fills in the CamShift box of a CamShift job's raw output.
fn finish(job: &Job, mut out: JobOutput, width: u32, height: u32) -> JobOutput {
    if let Job::CamShift(..) = job {
        let (rotated, next) = camshift_box(out.moments_window, &out.moments, width, height);
        out.rotated = rotated;
        out.next_window = next;
    } else {
        out.next_window = out.window;
    }
    out
}

/// The CPU twin: exact integer moments and the same meanShift iteration.
pub mod cpu {
    use super::{Criteria, GpuError, Job, JobOutput, Moments, Window, CAMSHIFT_TOLERANCE};

    fn check(prob: &[u8], width: u32, height: u32) -> Result<(), GpuError> {
        if prob.len() != width as usize * height as usize {
            return Err(GpuError::Input {
                kernel: "camshift",
                reason: format!("{} bytes for a {width}x{height} back-projection", prob.len()),
            });
        }
        Ok(())
    }

    /// Moments of `window` clipped to the image, in window coordinates.
    pub fn moments(prob: &[u8], width: u32, height: u32, window: Window) -> Result<Moments, GpuError> {
        check(prob, width, height)?;
        let w = window.clip(width, height);
        let mut m = Moments::default();
        for y in 0..w.height.max(0) as u64 {
            let row = &prob[(w.y as usize + y as usize) * width as usize + w.x as usize..][..w.width as usize];
            let (mut r0, mut r1, mut r2) = (0u64, 0u64, 0u64);
            for (x, &p) in row.iter().enumerate() {
                let (p, x) = (u64::from(p), x as u64);
                r0 += p;
                r1 += p * x;
                r2 += p * x * x;
            }
            m.m00 += r0;
            m.m10 += r1;
            m.m20 += r2;
            m.m01 += r0 * y;
            m.m02 += r0 * y * y;
            m.m11 += r1 * y;
        }
        Ok(m)
    }

    /// `round_half_even(n / d)` for d > 0, exactly.
    fn round_div(n: i64, d: i64) -> i64 {
        let (q, r) = (n.div_euclid(d), n.rem_euclid(d));
        match (2 * r).cmp(&d) {
            std::cmp::Ordering::Greater => q + 1,
            std::cmp::Ordering::Equal => q + (q & 1),
            std::cmp::Ordering::Less => q,
        }
    }

    fn start(window: Window, width: u32, height: u32) -> Window {
        let mut c = window.clip(width, height);
        if c == Window::default() {
            c.x = width as i32 / 2;
            c.y = height as i32 / 2;
        }
        c.width = c.width.max(1);
        c.height = c.height.max(1);
        c
    }

    /// `cv::meanShift`: the final window and the iteration count it returns.
    pub fn mean_shift(
        prob: &[u8],
        width: u32,
        height: u32,
        window: Window,
        criteria: &Criteria,
    ) -> Result<(Window, u32), GpuError> {
        check(prob, width, height)?;
        let first = window.clip(width, height);
        let (niters, eps2) = (criteria.iterations(), i64::from(criteria.eps2()));
        let mut cur = start(window, width, height);
        let mut i = 0;
        while i < niters {
            let m = moments(prob, width, height, cur)?;
            if m.m00 == 0 {
                break;
            }
            let (m00, m10, m01) = (m.m00 as i64, m.m10 as i64, m.m01 as i64);
            let dx = round_div(2 * m10 - i64::from(first.width) * m00, 2 * m00);
            let dy = round_div(2 * m01 - i64::from(first.height) * m00, 2 * m00);
            let nx = (i64::from(cur.x) + dx).max(0).min(i64::from(width as i32 - cur.width)) as i32;
            let ny = (i64::from(cur.y) + dy).max(0).min(i64::from(height as i32 - cur.height)) as i32;
            let (dx, dy) = (i64::from(nx - cur.x), i64::from(ny - cur.y));
            cur.x = nx;
            cur.y = ny;
            if dx * dx + dy * dy < eps2 {
                break;
            }
            i += 1;
            if i < niters {
                cur = start(cur, width, height);
            }
        }
        Ok((cur, i))
    }

    /// One job, as the GPU kernel runs it.
    pub fn run_job(prob: &[u8], width: u32, height: u32, job: &Job) -> Result<JobOutput, GpuError> {
        let (window, iterations, tolerance) = match *job {
            Job::Moments(w) => (w.clip(width, height), 0, 0),
            Job::MeanShift(w, c) => {
                let (w, i) = mean_shift(prob, width, height, w, &c)?;
                (w, i, 0)
            }
            Job::CamShift(w, c) => {
                let (w, i) = mean_shift(prob, width, height, w, &c)?;
                (w, i, CAMSHIFT_TOLERANCE)
            }
        };
        let (sw, sh) = (width as i32, height as i32);
        let mut g = window;
        g.x = (g.x - tolerance).max(0);
        g.y = (g.y - tolerance).max(0);
        g.width += 2 * tolerance;
        if g.x + g.width > sw {
            g.width = sw - g.x;
        }
        g.height += 2 * tolerance;
        if g.y + g.height > sh {
            g.height = sh - g.y;
        }
        let moments = moments(prob, width, height, g)?;
        let out = JobOutput { window, iterations, moments_window: g, moments, ..JobOutput::default() };
        Ok(super::finish(job, out, width, height))
    }

    /// `cv::CamShift`: the job output (box, next window, moments).
    pub fn cam_shift(
        prob: &[u8],
        width: u32,
        height: u32,
        window: Window,
        criteria: &Criteria,
    ) -> Result<JobOutput, GpuError> {
        run_job(prob, width, height, &Job::CamShift(window, *criteria))
    }
}

#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    width: i32,
    height: i32,
    jobs: u32,
    _pad: u32,
}

/// Invocations a job runs on for `gpu`: 16 on CPU adapters (a job's
/// workgroup runs on one core, and fewer batches of 8 lanes mean fewer
/// switches at each barrier: the tracker's three parts 2.55 -> 2.35 ms a
/// frame on lavapipe against 64), 64 on GPUs (a large window's tiles spread
/// over more lanes).
pub fn lanes_for(gpu: &Gpu) -> u32 {
    if gpu.report().is_software() { 16 } else { 64 }
}

/// `shaders/camshift.wgsl` with `lanes` invocations a job (16, 32 or 64).
pub fn shader_source(lanes: u32) -> Result<String, GpuError> {
    const LINE: &str = "const WG: u32 = 64u;";
    if ![16, 32, 64].contains(&lanes) {
        return Err(GpuError::Input { kernel: "camshift", reason: format!("{lanes} lanes a job (want 16, 32 or 64)") });
    }
    if !SHADER.contains(LINE) {
        return Err(GpuError::Shader { label: "camshift.wgsl".into(), message: format!("no `{LINE}` line to set the lanes") });
    }
    Ok(SHADER.replacen(LINE, &format!("const WG: u32 = {lanes}u;"), 1))
}

/// The moments / meanShift / CamShift kernel with room for `capacity` jobs.
#[derive(Debug)]
pub struct CamShift {
    pipeline: wgpu::ComputePipeline,
    params: wgpu::Buffer,
    jobs: wgpu::Buffer,
    results: wgpu::Buffer,
    staging: wgpu::Buffer,
    capacity: usize,
}

impl CamShift {
    /// Compiles the kernel; `capacity` is the most jobs one dispatch takes.
    /// A job runs on [`lanes_for`] invocations.
    pub fn new(gpu: &Gpu, capacity: usize) -> Result<Self, GpuError> {
        Self::with_lanes(gpu, capacity, lanes_for(gpu))
    }

    /// [`CamShift::new`] with `lanes` invocations a job (16, 32 or 64): the
    /// same outputs with any of them.
    pub fn with_lanes(gpu: &Gpu, capacity: usize, lanes: u32) -> Result<Self, GpuError> {
        let capacity = capacity.max(1);
        let module = gpu.shader("camshift.wgsl", &shader_source(lanes)?)?;
        let pipeline = gpu.compute_pipeline("camshift", &module, "camshift")?;
        let dev = gpu.device();
        let buffer = |label, size: usize, usage| {
            dev.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size: size as u64, usage, mapped_at_creation: false })
        };
        use wgpu::BufferUsages as U;
        let params = buffer("camshift params", size_of::<Params>(), U::UNIFORM | U::COPY_DST);
        let jobs = buffer("camshift jobs", capacity * JOB_WORDS * 4, U::STORAGE | U::COPY_DST);
        let results = buffer("camshift results", capacity * RESULT_WORDS * 4, U::STORAGE | U::COPY_SRC);
        let staging = buffer("camshift readback", capacity * RESULT_WORDS * 4, U::MAP_READ | U::COPY_DST);
        Ok(Self { pipeline, params, jobs, results, staging, capacity })
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Records the jobs on `encoder` (and the copy of their results to the
    /// readback buffer); [`CamShift::read`] after the submission returns them.
    pub fn encode(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        prob: &BackProjection,
        jobs: &[Job],
    ) -> Result<(), GpuError> {
        self.encode_excluding(gpu, encoder, prob, jobs, &[])
    }

    /// [`CamShift::encode`] where job `i` reads `excluded[i]` (when given)
    /// as zero: the same outputs as the jobs on a copy of `prob` with that
    /// rectangle cleared (`cells::cpu::clear_rects`), without the copy; e.g.
    /// the hands' CAMshift with the face masked out. `excluded` holds one
    /// entry per job, or none.
    pub fn encode_excluding(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        prob: &BackProjection,
        jobs: &[Job],
        excluded: &[Option<Window>],
    ) -> Result<(), GpuError> {
        if !excluded.is_empty() && excluded.len() != jobs.len() {
            return Err(GpuError::Input {
                kernel: "camshift",
                reason: format!("{} excluded rectangles for {} jobs (want one per job, or none)", excluded.len(), jobs.len()),
            });
        }
        if jobs.is_empty() || jobs.len() > self.capacity {
            return Err(GpuError::Input {
                kernel: "camshift",
                reason: format!("{} jobs for a kernel made for 1..={}", jobs.len(), self.capacity),
            });
        }
        if prob.width() > MAX_SIDE || prob.height() > MAX_SIDE {
            return Err(GpuError::Input {
                kernel: "camshift",
                reason: format!("{}x{} frame exceeds {MAX_SIDE}x{MAX_SIDE}", prob.width(), prob.height()),
            });
        }
        for (i, j) in jobs.iter().enumerate() {
            let w = j.window();
            if w.width <= 0 || w.height <= 0 {
                return Err(GpuError::Input {
                    kernel: "camshift",
                    reason: format!("job {i}: window {w:?} has a non-positive size"),
                });
            }
        }
        let (w, h) = (prob.width(), prob.height());
        let words: Vec<u32> =
            jobs.iter().enumerate().flat_map(|(i, j)| j.words(excluded.get(i).copied().flatten(), w, h)).collect();
        let p = Params { width: prob.width() as i32, height: prob.height() as i32, jobs: jobs.len() as u32, _pad: 0 };
        gpu.queue().write_buffer(&self.params, 0, bytemuck::bytes_of(&p));
        gpu.queue().write_buffer(&self.jobs, 0, bytemuck::cast_slice(&words));
        let bind = gpu.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("camshift"),
            layout: &self.pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: self.params.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: prob.buffer().as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: self.jobs.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: self.results.as_entire_binding() },
            ],
        });
        {
            let mut pass =
                encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("camshift"), timestamp_writes: None });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            let n = jobs.len() as u32;
            pass.dispatch_workgroups(n.min(65535), n.div_ceil(65535), 1);
        }
        let bytes = (jobs.len() * RESULT_WORDS * 4) as u64;
        encoder.copy_buffer_to_buffer(&self.results, 0, &self.staging, 0, bytes);
        Ok(())
    }

    /// Waits for the submission holding [`CamShift::encode`] and returns one
    /// output per job (the CamShift box computed from the moments read back).
    pub fn read(&self, gpu: &Gpu, prob: &BackProjection, jobs: &[Job]) -> Result<Vec<JobOutput>, GpuError> {
        let bytes = crate::context::map_read(gpu, &self.staging, (jobs.len() * RESULT_WORDS * 4) as u64)?;
        let words: Vec<u32> = bytemuck::pod_collect_to_vec(&bytes);
        let win = |w: &[u32]| Window::new(w[0] as i32, w[1] as i32, w[2] as i32, w[3] as i32);
        let wide = |w: &[u32], k: usize| u64::from(w[12 + 2 * k]) | (u64::from(w[13 + 2 * k]) << 32);
        Ok(jobs
            .iter()
            .zip(words.chunks_exact(RESULT_WORDS))
            .map(|(job, w)| {
                let out = JobOutput {
                    window: win(&w[0..4]),
                    iterations: w[4],
                    moments_window: win(&w[8..12]),
                    moments: Moments {
                        m00: wide(w, 0),
                        m10: wide(w, 1),
                        m01: wide(w, 2),
                        m20: wide(w, 3),
                        m02: wide(w, 4),
                        m11: wide(w, 5),
                    },
                    ..JobOutput::default()
                };
                finish(job, out, prob.width(), prob.height())
            })
            .collect())
    }

    /// Runs `jobs` on `prob`: one dispatch, one small readback.
    pub fn run(&self, gpu: &Gpu, prob: &BackProjection, jobs: &[Job]) -> Result<Vec<JobOutput>, GpuError> {
        gpu.scoped(|| {
            let mut enc =
                gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("camshift") });
            let r = self.encode(gpu, &mut enc, prob, jobs);
            gpu.queue().submit(Some(enc.finish()));
            r
        })??;
        self.read(gpu, prob, jobs)
    }
}
