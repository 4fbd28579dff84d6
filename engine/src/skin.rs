//! Skin segmentation on the GPU: OpenCV's 8-bit RGB -> YCrCb, an inclusive
//! box (optionally an HSV box too), then a 3x3 morphological open and close.
//!
//! Kernel: `shaders/skin.wgsl`. Colour matches `cv2.cvtColor(img,
//! COLOR_RGB2YCrCb)` + `cv2.inRange` bit for bit, and the morphology matches
//! `cv2.morphologyEx(MORPH_OPEN)` then `MORPH_CLOSE` with a 3x3 rect kernel
//! and OpenCV's default border (pixels outside the image never win).
//!
//! ```no_run
//! # fn main() -> Result<(), marionette_engine::GpuError> {
//! use marionette_engine::{Gpu, GpuFrame, skin::{Skin, SkinMask, SkinParams}};
//! let gpu = Gpu::new()?;
//! let skin = Skin::new(&gpu)?;
//! let frame = GpuFrame::new(&gpu, 640, 480)?;
//! frame.upload(&gpu, &vec![0u8; 640 * 480 * 3])?;
//! let mask = SkinMask::new(&gpu, 640, 480, &SkinParams::default())?;
//! skin.run(&gpu, &frame, &mask)?;        // stays on the GPU: mask.buffer()
//! let bytes = mask.read_mask(&gpu)?;     // 0/255 per pixel, only when asked
//! # Ok(()) }
//! ```
//!
//! The mask stays on the GPU ([`SkinMask::buffer`]): 0/255 bytes packed four
//! to a u32 word like a [`GpuFrame`] (byte `i` is pixel `i`, row-major, no
//! padding). The kernel works on bit masks (32 pixels a word, rows padded to
//! whole words), which are exposed too ([`SkinMask::bits`]).

use std::str::FromStr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::{Gpu, GpuError, GpuFrame};

/// `shaders/skin.wgsl`.
pub const SHADER: &str = include_str!("../../shaders/skin.wgsl");

/// Invocations per workgroup of every skin entry point (`WORKGROUP` in WGSL).
pub const WORKGROUP: u32 = 64;
/// Fractional bits of OpenCV's YCrCb fixed point (`yuv_shift`).
pub const SHIFT: u32 = 14;
/// OpenCV's fixed-point coefficients: 0.299, 0.587, 0.114 (Y) and 0.713, 0.564 (Cr, Cb), times 2^14.
pub const R2Y: i32 = 4899;
pub const G2Y: i32 = 9617;
pub const B2Y: i32 = 1868;
pub const YCRI: i32 = 11682;
pub const YCBI: i32 = 9241;
/// `(128 << 14) + (1 << 13)`: the Cr/Cb offset of 128 plus the rounding half.
pub const CRCB_BIAS: i32 = (128 << SHIFT) + (1 << (SHIFT - 1));
/// Fractional bits of OpenCV's 8-bit HSV (`hsv_shift`).
pub const HSV_SHIFT: u32 = 12;
/// Rows per `skin_morph` invocation (each also reads 8 rows of context).
pub const STRIP_ROWS: u32 = 16;

/// An inclusive range of 8-bit values, as one channel of `cv2.inRange`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Range {
    pub min: u8,
    pub max: u8,
}

impl Range {
    /// Every value, 0..=255.
    pub const FULL: Range = Range { min: 0, max: 255 };

    pub const fn new(min: u8, max: u8) -> Self {
        Self { min, max }
    }

    /// `min <= v <= max` (empty when `min > max`, like cv2.inRange).
    pub fn contains(&self, v: u8) -> bool {
        self.min <= v && v <= self.max
    }
}

impl std::fmt::Display for Range {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.min, self.max)
    }
}

/// A `MIN:MAX` string that is not two bytes.
#[derive(Debug, thiserror::Error)]
#[error("range {text:?} is not MIN:MAX with 0 <= MIN <= MAX <= 255")]
pub struct RangeParseError {
    pub text: String,
}

impl FromStr for Range {
    type Err = RangeParseError;

    /// Parses `MIN:MAX` (inclusive, 0..=255, MIN <= MAX).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = || RangeParseError { text: s.to_owned() };
        let (a, b) = s.split_once(':').ok_or_else(err)?;
        let min: u8 = a.trim().parse().map_err(|_| err())?;
        let max: u8 = b.trim().parse().map_err(|_| err())?;
        if min > max {
            return Err(err());
        }
        Ok(Self { min, max })
    }
}

/// A box in OpenCV's 8-bit HSV: H in 0..180 (degrees / 2), S and V in 0..=255.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct HsvBox {
    pub h: Range,
    pub s: Range,
    pub v: Range,
}

impl Default for HsvBox {
    fn default() -> Self {
        Self { h: Range::new(0, 179), s: Range::FULL, v: Range::FULL }
    }
}

/// What counts as skin and whether to clean the mask up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SkinParams {
    /// Luma box (default: all).
    pub y: Range,
    /// Cr box (default 133..=173).
    pub cr: Range,
    /// Cb box (default 77..=127).
    pub cb: Range,
    /// An HSV box that must hold as well (default: none).
    pub hsv: Option<HsvBox>,
    /// 3x3 open then close (default: on; off gives the raw box mask).
    pub morphology: bool,
}

impl Default for SkinParams {
    fn default() -> Self {
        Self { y: Range::FULL, cr: Range::new(133, 173), cb: Range::new(77, 127), hsv: None, morphology: true }
    }
}

impl SkinParams {
    /// The same box without morphology (`marionette skin --raw`).
    pub fn raw(self) -> Self {
        Self { morphology: false, ..self }
    }
}

/// The shader's `Params` uniform (24 words).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Uniform {
    pub width: u32,
    pub height: u32,
    pub words_per_row: u32,
    pub strip_rows: u32,
    pub y_lo: i32,
    pub y_span: u32,
    pub cr_lo: i32,
    pub cr_span: u32,
    pub cb_lo: i32,
    pub cb_span: u32,
    pub use_hsv: u32,
    pub expand_final: u32,
    pub h_lo: i32,
    pub h_span: u32,
    pub s_lo: i32,
    pub s_span: u32,
    pub v_lo: i32,
    pub v_span: u32,
    pub direct_bytes: u32,
    pub mask_words: u32,
    pub pad0: u32,
    pub pad1: u32,
}

/// Far outside any difference the kernel forms (|d| <= 255): an empty box.
const OPEN: i32 = 1 << 30;

/// A plain box `v - lo <= span` (as u32); empty when min > max.
fn plain_box(r: Range) -> (i32, u32) {
    if r.min > r.max {
        return (256, 0);
    }
    (i32::from(r.min), u32::from(r.max - r.min))
}

/// A box on the difference `d` (R - Y for Cr, B - Y for Cb, -255..=255)
/// whose channel `saturate((d * coef + CRCB_BIAS) >> 14)` lies in `r`: the
/// channel grows with `d`, so the differences that pass form an interval,
/// found here over all 511 of them; the kernel then tests `d` alone (no
/// multiply, no saturation). Empty: a box no difference reaches.
fn diff_box(r: Range, coef: i32) -> (i32, u32) {
    let channel = |d: i32| ((d * coef + CRCB_BIAS) >> SHIFT).clamp(0, 255);
    let mut passing = (-255..=255).filter(|&d| r.contains(channel(d) as u8));
    let Some(lo) = passing.next() else { return (OPEN, 0) };
    let hi = passing.next_back().unwrap_or(lo);
    (lo, (hi - lo) as u32)
}

/// Words per row of a bit mask `width` pixels wide.
pub fn words_per_row(width: u32) -> u32 {
    width.div_ceil(32)
}

impl Uniform {
    pub fn new(width: u32, height: u32, params: &SkinParams) -> Self {
        let (y_lo, y_span) = plain_box(params.y);
        let (cr_lo, cr_span) = diff_box(params.cr, YCRI);
        let (cb_lo, cb_span) = diff_box(params.cb, YCBI);
        let hsv = params.hsv.unwrap_or_default();
        let (h_lo, h_span) = plain_box(hsv.h);
        let (s_lo, s_span) = plain_box(hsv.s);
        let (v_lo, v_span) = plain_box(hsv.v);
        Self {
            width,
            height,
            words_per_row: words_per_row(width),
            strip_rows: STRIP_ROWS,
            y_lo,
            y_span,
            cr_lo,
            cr_span,
            cb_lo,
            cb_span,
            use_hsv: u32::from(params.hsv.is_some()),
            expand_final: u32::from(params.morphology),
            h_lo,
            h_span,
            s_lo,
            s_span,
            v_lo,
            v_span,
            direct_bytes: u32::from(width.is_multiple_of(4)),
            mask_words: mask_words(width, height),
            pad0: 0,
            pad1: 0,
        }
    }
}

/// u32 words of a 0/255 byte mask of `width * height` pixels.
pub fn mask_words(width: u32, height: u32) -> u32 {
    (width * height).div_ceil(4)
}

/// Workgroups for `invocations` one-per-item invocations, folded into 2-D
/// (at most 65535 a dimension); the shader unfolds `wg.y * nwg.x + wg.x`.
fn groups(invocations: u32) -> (u32, u32) {
    let n = invocations.div_ceil(WORKGROUP).max(1);
    let x = n.min(65535);
    (x, n.div_ceil(x))
}

/// The compiled skin kernels; build once per [`Gpu`].
#[derive(Debug)]
pub struct Skin {
    layout: wgpu::BindGroupLayout,
    color: wgpu::ComputePipeline,
    color_hsv: wgpu::ComputePipeline,
    /// The same, fetching whole texels (widths that are a multiple of 16).
    color_quads: wgpu::ComputePipeline,
    color_hsv_quads: wgpu::ComputePipeline,
    morph: wgpu::ComputePipeline,
    expand: wgpu::ComputePipeline,
    expand_raw: wgpu::ComputePipeline,
    count_rows: wgpu::ComputePipeline,
    count_rows_raw: wgpu::ComputePipeline,
    count_columns: wgpu::ComputePipeline,
    count_columns_raw: wgpu::ComputePipeline,
}

/// What [`Skin::record`] dispatches for a mask, shared by the mask and its
/// bindings so that [`SkinMask::set_params`] reaches recordings already bound.
/// Each switch picks an entry point rather than a branch in the shader:
/// llvmpipe pays for both sides of a branch even when it is uniform.
#[derive(Debug, Default)]
struct Switches {
    morphology: AtomicBool,
    hsv: AtomicBool,
}

/// A skin mask on the GPU and its parameters.
#[derive(Debug)]
pub struct SkinMask {
    width: u32,
    height: u32,
    raw_bits: wgpu::Buffer,
    final_bits: wgpu::Buffer,
    mask: wgpu::Buffer,
    uniform: wgpu::Buffer,
    /// Per row, the running popcount of its words (`words_per_row + 1` words).
    row_prefix: wgpu::Buffer,
    /// The skin integral ([`Skin::record_integral`]).
    integral: wgpu::Buffer,
    params: SkinParams,
    /// Shared with every [`SkinBinding`] of this mask: which dispatches to record.
    switches: Arc<Switches>,
}

/// A frame and a mask bound together for [`Skin::record`]. Make one per
/// (frame, mask) pair and keep it: binding costs a little every time.
#[derive(Debug)]
pub struct SkinBinding {
    bind_group: wgpu::BindGroup,
    width: u32,
    height: u32,
    switches: Arc<Switches>,
}

impl SkinMask {
    /// Allocates the mask buffers for a `width` x `height` frame and writes
    /// `params` (the write lands with the next submission).
    pub fn new(gpu: &Gpu, width: u32, height: u32, params: &SkinParams) -> Result<Self, GpuError> {
        if width == 0 || height == 0 {
            return Err(GpuError::Input { kernel: "skin", reason: format!("empty frame {width}x{height}") });
        }
        let storage = |label: &str, words: u32, extra: wgpu::BufferUsages| {
            gpu.device().create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: u64::from(words.max(1)) * 4,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | extra,
                mapped_at_creation: false,
            })
        };
        let bit_words = words_per_row(width) * height;
        let (raw_bits, final_bits, mask, row_prefix, integral, uniform) = gpu.scoped(|| {
            (
                storage("skin raw bits", bit_words, wgpu::BufferUsages::empty()),
                storage("skin bits", bit_words, wgpu::BufferUsages::empty()),
                storage("skin mask", mask_words(width, height), wgpu::BufferUsages::empty()),
                storage("skin row counts", (words_per_row(width) + 1) * height, wgpu::BufferUsages::empty()),
                storage("skin integral", (width + 1) * (height + 1), wgpu::BufferUsages::empty()),
                gpu.device().create_buffer(&wgpu::BufferDescriptor {
                    label: Some("skin params"),
                    size: size_of::<Uniform>() as u64,
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                }),
            )
        })?;
        let mut out = Self {
            width,
            height,
            raw_bits,
            final_bits,
            mask,
            uniform,
            row_prefix,
            integral,
            params: *params,
            switches: Arc::new(Switches::default()),
        };
        out.set_params(gpu, params);
        Ok(out)
    }

    /// Changes the box or the morphology switch. Takes effect with the next
    /// submission, for every recording of this mask in it.
    pub fn set_params(&mut self, gpu: &Gpu, params: &SkinParams) {
        self.params = *params;
        self.switches.morphology.store(params.morphology, Ordering::Relaxed);
        self.switches.hsv.store(params.hsv.is_some(), Ordering::Relaxed);
        let u = Uniform::new(self.width, self.height, params);
        gpu.queue().write_buffer(&self.uniform, 0, bytemuck::bytes_of(&u));
    }

    pub fn params(&self) -> &SkinParams {
        &self.params
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// The 0/255 byte mask, four pixels a u32 word (byte `i` = pixel `i`).
    pub fn buffer(&self) -> &wgpu::Buffer {
        &self.mask
    }

    /// The final bit mask: `words_per_row(width)` u32 words a row, bit `i` of
    /// word `w` is pixel `32 w + i`, padding bits 0. With morphology off it
    /// is not written: use [`SkinMask::raw_bits`].
    pub fn bits(&self) -> &wgpu::Buffer {
        &self.final_bits
    }

    /// The bits the byte mask was made of: [`SkinMask::bits`] with
    /// morphology on, else [`SkinMask::raw_bits`].
    pub fn mask_bits(&self) -> &wgpu::Buffer {
        if self.params.morphology { &self.final_bits } else { &self.raw_bits }
    }

    /// The box mask before morphology, in the layout of [`SkinMask::bits`].
    pub fn raw_bits(&self) -> &wgpu::Buffer {
        &self.raw_bits
    }

    /// The skin integral of the last [`Skin::record_integral`]:
    /// `(width + 1) * (height + 1)` u32 words, OpenCV's integral layout,
    /// counting the skin pixels (of the final bits, or the raw bits with
    /// morphology off).
    pub fn integral(&self) -> &wgpu::Buffer {
        &self.integral
    }

    /// Reads the skin integral back (tests).
    pub fn read_integral(&self, gpu: &Gpu) -> Result<Vec<u32>, GpuError> {
        let words = u64::from(self.width + 1) * u64::from(self.height + 1);
        let bytes = gpu.read_buffer(&self.integral, 0, words * 4)?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }

    /// Reads the byte mask back: `width * height` bytes, 0 or 255. Waits for
    /// the GPU; use it only when a caller asked for the mask.
    pub fn read_mask(&self, gpu: &Gpu) -> Result<Vec<u8>, GpuError> {
        let n = u64::from(self.width) * u64::from(self.height);
        let mut bytes = gpu.read_buffer(&self.mask, 0, u64::from(mask_words(self.width, self.height)) * 4)?;
        bytes.truncate(n as usize);
        Ok(bytes)
    }

    /// Reads a bit mask back (the final bits, or the raw bits with morphology off).
    pub fn read_bits(&self, gpu: &Gpu) -> Result<Vec<u32>, GpuError> {
        let buffer = if self.params.morphology { &self.final_bits } else { &self.raw_bits };
        let words = u64::from(words_per_row(self.width) * self.height);
        let bytes = gpu.read_buffer(buffer, 0, words * 4)?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }
}

impl Skin {
    /// Compiles `shaders/skin.wgsl` and its eleven entry points.
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        let module = gpu.shader("skin.wgsl", SHADER)?;
        let storage = |binding: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let (layout, pipeline_layout) = gpu.scoped(|| {
            let layout = gpu.device().create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("skin"),
                entries: &[
                    wgpu::BindGroupLayoutEntry {
                        binding: 0,
                        visibility: wgpu::ShaderStages::COMPUTE,
                        ty: wgpu::BindingType::Texture {
                            sample_type: wgpu::TextureSampleType::Uint,
                            view_dimension: wgpu::TextureViewDimension::D2,
                            multisampled: false,
                        },
                        count: None,
                    },
                    storage(1, false),
                    storage(2, false),
                    storage(3, false),
                    storage(5, false),
                    storage(6, false),
                    wgpu::BindGroupLayoutEntry {
                        binding: 4,
                        visibility: wgpu::ShaderStages::COMPUTE,
                        ty: wgpu::BindingType::Buffer {
                            ty: wgpu::BufferBindingType::Uniform,
                            has_dynamic_offset: false,
                            min_binding_size: None,
                        },
                        count: None,
                    },
                ],
            });
            let pipeline_layout = gpu.device().create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("skin"),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
            (layout, pipeline_layout)
        })?;
        let pipeline = |entry: &str| {
            gpu.scoped(|| {
                gpu.device().create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(entry),
                    layout: Some(&pipeline_layout),
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    cache: None,
                })
            })
            .map_err(|e| GpuError::Shader { label: format!("skin.wgsl::{entry}"), message: e.to_string() })
        };
        Ok(Self {
            color: pipeline("skin_color")?,
            color_hsv: pipeline("skin_color_hsv")?,
            color_quads: pipeline("skin_color_quads")?,
            color_hsv_quads: pipeline("skin_color_hsv_quads")?,
            morph: pipeline("skin_morph")?,
            expand: pipeline("skin_expand")?,
            expand_raw: pipeline("skin_expand_raw")?,
            count_rows: pipeline("skin_count_rows")?,
            count_rows_raw: pipeline("skin_count_rows_raw")?,
            count_columns: pipeline("skin_count_columns")?,
            count_columns_raw: pipeline("skin_count_columns_raw")?,
            layout,
        })
    }

    /// Binds `frame` as the input of `mask`; they must have the same size.
    pub fn bind(&self, gpu: &Gpu, frame: &GpuFrame, mask: &SkinMask) -> Result<SkinBinding, GpuError> {
        if (frame.width(), frame.height()) != (mask.width, mask.height) {
            return Err(GpuError::Input {
                kernel: "skin",
                reason: format!(
                    "frame is {}x{} but the mask is {}x{}",
                    frame.width(),
                    frame.height(),
                    mask.width,
                    mask.height
                ),
            });
        }
        let bind_group = gpu.scoped(|| {
            gpu.device().create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("skin"),
                layout: &self.layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(frame.view()) },
                    wgpu::BindGroupEntry { binding: 1, resource: mask.raw_bits.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 2, resource: mask.final_bits.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 3, resource: mask.mask.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 4, resource: mask.uniform.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 5, resource: mask.row_prefix.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 6, resource: mask.integral.as_entire_binding() },
                ],
            })
        })?;
        Ok(SkinBinding { bind_group, width: mask.width, height: mask.height, switches: Arc::clone(&mask.switches) })
    }

    /// Records the segmentation of a bound frame into `pass`: colour box,
    /// then (with morphology) the open/close, then the byte mask.
    pub fn record(&self, pass: &mut wgpu::ComputePass<'_>, binding: &SkinBinding) {
        let (w, h) = (binding.width, binding.height);
        let wpr = words_per_row(w);
        pass.set_bind_group(0, &binding.bind_group, &[]);
        let mut dispatch = |pipeline: &wgpu::ComputePipeline, invocations: u32| {
            let (x, y) = groups(invocations);
            pass.set_pipeline(pipeline);
            pass.dispatch_workgroups(x, y, 1);
        };
        let hsv = binding.switches.hsv.load(Ordering::Relaxed);
        let color = match (hsv, w.is_multiple_of(16)) {
            (false, false) => &self.color,
            (true, false) => &self.color_hsv,
            (false, true) => &self.color_quads,
            (true, true) => &self.color_hsv_quads,
        };
        dispatch(color, wpr * h);
        let morphology = binding.switches.morphology.load(Ordering::Relaxed);
        if morphology {
            dispatch(&self.morph, wpr * h.div_ceil(STRIP_ROWS));
        }
        if !morphology || !w.is_multiple_of(4) {
            dispatch(if morphology { &self.expand } else { &self.expand_raw }, mask_words(w, h));
        }
    }

    /// Records the skin integral of a segmentation recorded before it
    /// ([`SkinMask::integral`]): row counts, then column sums.
    pub fn record_integral(&self, pass: &mut wgpu::ComputePass<'_>, binding: &SkinBinding) {
        let morphology = binding.switches.morphology.load(Ordering::Relaxed);
        pass.set_bind_group(0, &binding.bind_group, &[]);
        let (x, y) = groups(binding.height);
        pass.set_pipeline(if morphology { &self.count_rows } else { &self.count_rows_raw });
        pass.dispatch_workgroups(x, y, 1);
        let (x, y) = groups(binding.width + 1);
        pass.set_pipeline(if morphology { &self.count_columns } else { &self.count_columns_raw });
        pass.dispatch_workgroups(x, y, 1);
    }

    /// Binds, records and submits one segmentation; does not wait.
    pub fn run(&self, gpu: &Gpu, frame: &GpuFrame, mask: &SkinMask) -> Result<(), GpuError> {
        self.submit(gpu, &self.bind(gpu, frame, mask)?)
    }

    /// Records and submits one segmentation of a bound frame; does not wait.
    pub fn submit(&self, gpu: &Gpu, binding: &SkinBinding) -> Result<(), GpuError> {
        gpu.scoped(|| {
            let mut enc = gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("skin") });
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("skin"), timestamp_writes: None });
                self.record(&mut pass, binding);
            }
            gpu.queue().submit(Some(enc.finish()));
        })
    }
}

/// The CPU twin: the same computation as `shaders/skin.wgsl`, step by step,
/// plus plain references (OpenCV's formulas, naive morphology) for tests.
pub mod cpu {
    use super::{
        B2Y, G2Y, HSV_SHIFT, R2Y, SHIFT, STRIP_ROWS, SkinParams, Uniform, YCBI, YCRI, words_per_row,
    };

    /// OpenCV's 8-bit RGB -> YCrCb: `[Y, Cr, Cb]`.
    pub fn ycrcb(r: u8, g: u8, b: u8) -> [u8; 3] {
        let (r, g, b) = (i32::from(r), i32::from(g), i32::from(b));
        let half = 1 << (SHIFT - 1);
        let y = (r * R2Y + g * G2Y + b * B2Y + half) >> SHIFT;
        let cr = ((r - y) * YCRI + (128 << SHIFT) + half) >> SHIFT;
        let cb = ((b - y) * YCBI + (128 << SHIFT) + half) >> SHIFT;
        [sat(y), sat(cr), sat(cb)]
    }

    /// OpenCV's 8-bit RGB -> HSV with H in 0..180: `[H, S, V]`.
    pub fn hsv(r: u8, g: u8, b: u8) -> [u8; 3] {
        let (r, g, b) = (i32::from(r), i32::from(g), i32::from(b));
        let v = r.max(g).max(b);
        let diff = v - r.min(g).min(b);
        // OpenCV's tables: round((255 << 12) / v) and round((180 << 12) / (6 diff)).
        let sdiv = if v == 0 { 0 } else { (f64::from(255 << HSV_SHIFT) / f64::from(v)).round() as i32 };
        let hdiv = if diff == 0 { 0 } else { (f64::from(180 << HSV_SHIFT) / (6.0 * f64::from(diff))).round() as i32 };
        let half = 1 << (HSV_SHIFT - 1);
        let s = (diff * sdiv + half) >> HSV_SHIFT;
        let h = if v == r {
            g - b
        } else if v == g {
            b - r + 2 * diff
        } else {
            r - g + 4 * diff
        };
        let mut h = (h * hdiv + half) >> HSV_SHIFT;
        if h < 0 {
            h += 180;
        }
        [sat(h), sat(s), sat(v)]
    }

    fn sat(v: i32) -> u8 {
        v.clamp(0, 255) as u8
    }

    /// The box test as plainly as cv2.inRange states it.
    pub fn in_box_reference(r: u8, g: u8, b: u8, params: &SkinParams) -> bool {
        let [y, cr, cb] = ycrcb(r, g, b);
        let hsv_ok = params.hsv.is_none_or(|bx| {
            let [h, s, v] = hsv(r, g, b);
            bx.h.contains(h) && bx.s.contains(s) && bx.v.contains(v)
        });
        params.y.contains(y) && params.cr.contains(cr) && params.cb.contains(cb) && hsv_ok
    }

    fn in_box(v: i32, lo: i32, span: u32) -> bool {
        (v.wrapping_sub(lo) as u32) <= span
    }

    fn hsv_ok(r: i32, g: i32, b: i32, p: &Uniform) -> bool {
        let v = r.max(g).max(b);
        let vmin = r.min(g).min(b);
        let diff = v - vmin;
        let sdiv = if v != 0 { (2_088_960 + v) / (2 * v).max(1) } else { 0 };
        let hdiv = if diff != 0 { (245_760 + diff) / (2 * diff).max(1) } else { 0 };
        let s = (diff * sdiv + (1 << (HSV_SHIFT - 1))) >> HSV_SHIFT;
        let mut h = if v == r {
            g - b
        } else if v == g {
            b - r + 2 * diff
        } else {
            r - g + 4 * diff
        };
        h = (h * hdiv + (1 << (HSV_SHIFT - 1))) >> HSV_SHIFT;
        h += if h < 0 { 180 } else { 0 };
        in_box(h, p.h_lo, p.h_span) && in_box(s, p.s_lo, p.s_span) && in_box(v, p.v_lo, p.v_span)
    }

    /// The shader's per-pixel test (`skin_ok` and `hsv_ok`).
    pub fn is_skin(r: u8, g: u8, b: u8, p: &Uniform) -> bool {
        let (r, g, b) = (i32::from(r), i32::from(g), i32::from(b));
        let y = (r * R2Y + g * G2Y + b * B2Y + (1 << (SHIFT - 1))) >> SHIFT;
        let ok = in_box(y, p.y_lo, p.y_span) && in_box(r - y, p.cr_lo, p.cr_span) && in_box(b - y, p.cb_lo, p.cb_span);
        ok && (p.use_hsv == 0 || hsv_ok(r, g, b, p))
    }

    fn column_mask(width: u32, w: u32) -> u32 {
        let n = (width - width.min(32 * w)).min(32);
        if n >= 32 { u32::MAX } else { (1u32 << n) - 1 }
    }

    /// `skin_color`: the raw box mask as bits (rows of `words_per_row(w)` words).
    pub fn color_bits(rgb: &[u8], width: u32, height: u32, params: &SkinParams) -> Vec<u32> {
        let u = Uniform::new(width, height, params);
        let wpr = words_per_row(width);
        let mut out = vec![0u32; (wpr * height) as usize];
        for y in 0..height {
            for w in 0..wpr {
                let mut bits = 0u32;
                for i in 0..32u32 {
                    let x = 32 * w + i;
                    if x >= width {
                        break;
                    }
                    let o = ((y * width + x) * 3) as usize;
                    if is_skin(rgb[o], rgb[o + 1], rgb[o + 2], &u) {
                        bits |= 1 << i;
                    }
                }
                out[(y * wpr + w) as usize] = bits & column_mask(width, w);
            }
        }
        out
    }

    /// A row segment as the shader's two-word ring (see skin.wgsl).
    #[derive(Clone, Copy)]
    struct Ring {
        a: u32,
        b: u32,
    }

    const ONES: Ring = Ring { a: u32::MAX, b: u32::MAX };
    const ZEROS: Ring = Ring { a: 0, b: 0 };

    fn from_left(x: Ring, n: u32) -> Ring {
        Ring { a: (x.a << n) | (x.b >> (32 - n)), b: (x.b << n) | (x.a >> (32 - n)) }
    }

    fn from_right(x: Ring, n: u32) -> Ring {
        Ring { a: (x.a >> n) | (x.b << (32 - n)), b: (x.b >> n) | (x.a << (32 - n)) }
    }

    fn and(x: Ring, y: Ring) -> Ring {
        Ring { a: x.a & y.a, b: x.b & y.b }
    }

    fn or(x: Ring, y: Ring) -> Ring {
        Ring { a: x.a | y.a, b: x.b | y.b }
    }

    fn erode_row(x: Ring) -> Ring {
        and(x, and(from_left(x, 1), from_right(x, 1)))
    }

    fn dilate5_row(x: Ring) -> Ring {
        let d1 = or(from_left(x, 1), from_right(x, 1));
        let d2 = or(from_left(x, 2), from_right(x, 2));
        or(x, or(d1, d2))
    }

    /// `skin_morph`: erode3(dilate5(erode3(raw))) on bits, streamed by strips
    /// of [`STRIP_ROWS`] rows per word column exactly as the shader does.
    pub fn morph_bits(raw: &[u32], width: u32, height: u32) -> Vec<u32> {
        let wpr = words_per_row(width);
        let mut out = vec![0u32; (wpr * height) as usize];
        let h = height as i32;
        for strip in 0..height.div_ceil(STRIP_ROWS) {
            let y0 = strip * STRIP_ROWS;
            for w in 0..wpr {
                let has_left = w > 0;
                let has_right = w + 1 < wpr;
                let in_a = column_mask(width, w);
                let in_b = (column_mask(width, w + 1) & 0xffff) | if has_left { 0xffff_0000 } else { 0 };
                let inside = Ring { a: in_a, b: in_b };
                let outside = Ring { a: !in_a, b: !in_b };
                let (mut r0, mut r1) = (ONES, ONES);
                let (mut e0, mut e1, mut e2, mut e3) = (ZEROS, ZEROS, ZEROS, ZEROS);
                let (mut d0, mut d1) = (ONES, ONES);
                let n_rows = STRIP_ROWS.min(height - y0) + 8;
                for i in 0..n_rows {
                    let r = (y0 + i) as i32 - 4;
                    let mut r2 = ONES;
                    if r >= 0 && r < h {
                        let base = (r as u32 * wpr + w) as usize;
                        let mid = raw[base];
                        let left = if has_left { raw[base - 1] } else { u32::MAX };
                        let right = if has_right { raw[base + 1] } else { u32::MAX };
                        r2 = or(Ring { a: mid, b: (right & 0xffff) | (left & 0xffff_0000) }, outside);
                    }
                    let mut e4 = erode_row(and(r0, and(r1, r2)));
                    let re = r - 1;
                    e4 = if re >= 0 && re < h { and(e4, inside) } else { ZEROS };
                    let mut d2 = dilate5_row(or(or(e0, e1), or(or(e2, e3), e4)));
                    let rd = r - 3;
                    d2 = if rd >= 0 && rd < h { or(d2, outside) } else { ONES };
                    let f = and(d0, and(d1, d2));
                    let o = f.a & ((f.a << 1) | (f.b >> 31)) & ((f.a >> 1) | (f.b << 31)) & in_a;
                    if i >= 8 {
                        out[((r - 4) as u32 * wpr + w) as usize] = o;
                    }
                    (r0, r1) = (r1, r2);
                    (e0, e1, e2, e3) = (e1, e2, e3, e4);
                    (d0, d1) = (d1, d2);
                }
            }
        }
        out
    }

    /// `skin_count_rows` then `skin_count_columns`: the skin integral of a
    /// bit mask, `(width + 1) * (height + 1)` words (first row and column 0).
    pub fn integral(bits: &[u32], width: u32, height: u32) -> Vec<u32> {
        let wpr = words_per_row(width) as usize;
        let (w, h) = (width as usize, height as usize);
        // count_row
        let mut prefix = vec![0u32; (wpr + 1) * h];
        for y in 0..h {
            let mut acc = 0u32;
            for k in 0..wpr {
                acc += bits[y * wpr + k].count_ones();
                prefix[y * (wpr + 1) + k + 1] = acc;
            }
        }
        // count_column
        let stride = w + 1;
        let mut out = vec![0u32; stride * (h + 1)];
        for x in 0..stride {
            let (k, low) = (x >> 5, (1u32 << (x & 31)) - 1);
            let mut acc = 0u32;
            for y in 0..h {
                let mut n = prefix[y * (wpr + 1) + k];
                if low != 0 {
                    n += (bits[y * wpr + k] & low).count_ones();
                }
                acc += n;
                out[(y + 1) * stride + x] = acc;
            }
        }
        out
    }

    /// The skin integral of a byte mask (nonzero = skin), in the layout of
    /// [`integral`]: equal to it for the byte mask of the same bits.
    pub fn byte_integral(mask: &[u8], width: u32, height: u32) -> Vec<u32> {
        let (w, h) = (width as usize, height as usize);
        let stride = w + 1;
        let mut out = vec![0u32; stride * (h + 1)];
        for (y, row) in mask.chunks_exact(w.max(1)).take(h).enumerate() {
            let mut acc = 0u32;
            for (x, &v) in row.iter().enumerate() {
                acc += u32::from(v != 0);
                out[(y + 1) * stride + x + 1] = out[y * stride + x + 1] + acc;
            }
        }
        out
    }

    /// `skin_expand`: bits -> one byte a pixel, 0 or 255.
    pub fn expand(bits: &[u32], width: u32, height: u32) -> Vec<u8> {
        let wpr = words_per_row(width);
        let mut out = Vec::with_capacity((width * height) as usize);
        for y in 0..height {
            for x in 0..width {
                let word = bits[(y * wpr + x / 32) as usize];
                out.push(if (word >> (x % 32)) & 1 != 0 { 255 } else { 0 });
            }
        }
        out
    }

    /// The whole kernel: `width * height` bytes, 0 or 255.
    pub fn skin_mask(rgb: &[u8], width: u32, height: u32, params: &SkinParams) -> Vec<u8> {
        let raw = color_bits(rgb, width, height, params);
        if params.morphology {
            expand(&morph_bits(&raw, width, height), width, height)
        } else {
            expand(&raw, width, height)
        }
    }

    /// Naive 3x3 erosion of a 0/255 byte mask with OpenCV's default border
    /// (outside pixels never win): the reference the bit kernel is tested on.
    pub fn erode3(mask: &[u8], width: u32, height: u32) -> Vec<u8> {
        window3(mask, width, height, u8::min, 255)
    }

    /// Naive 3x3 dilation, as [`erode3`].
    pub fn dilate3(mask: &[u8], width: u32, height: u32) -> Vec<u8> {
        window3(mask, width, height, u8::max, 0)
    }

    fn window3(mask: &[u8], width: u32, height: u32, pick: fn(u8, u8) -> u8, start: u8) -> Vec<u8> {
        let (w, h) = (width as i64, height as i64);
        let mut out = vec![0u8; mask.len()];
        for y in 0..h {
            for x in 0..w {
                let mut acc = start;
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let (xx, yy) = (x + dx, y + dy);
                        if xx >= 0 && xx < w && yy >= 0 && yy < h {
                            acc = pick(acc, mask[(yy * w + xx) as usize]);
                        }
                    }
                }
                out[(y * w + x) as usize] = acc;
            }
        }
        out
    }

    /// `morphologyEx(MORPH_OPEN)` then `MORPH_CLOSE`, 3x3 rect, naively.
    pub fn open_close_reference(mask: &[u8], width: u32, height: u32) -> Vec<u8> {
        let open = dilate3(&erode3(mask, width, height), width, height);
        erode3(&dilate3(&open, width, height), width, height)
    }
}
