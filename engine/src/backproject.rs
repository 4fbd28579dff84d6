//! Hue-saturation histogram model and its back-projection over the frame.
//!
//! This is OpenCV's classic CAMshift front end (`camshiftdemo`): convert to
//! HSV with `cvtColor(COLOR_RGB2HSV)` (8-bit, H in 0..180), take a 2-D
//! hue-saturation histogram of a region (the face) where a mask (skin) is set
//! and `S >= smin`, `vmin <= V <= vmax`, normalise it with
//! `normalize(NORM_MINMAX, 0, 255)`, then `calcBackProject` it over the frame
//! and AND the result with the same gate and mask (`backproj &= mask`).
//!
//! * [`BackProjector::histogram`] counts the region on the GPU (atomics) and
//!   reads back only the bins; [`HsModel::from_counts`] normalises them on
//!   the CPU; [`BackProjector::set_model`] uploads the model as one
//!   180 x 256 byte table indexed by (H, S).
//! * [`BackProjector::encode`] back-projects the whole [`GpuFrame`] into a
//!   [`BackProjection`]: one u8 per pixel, packed 4 per u32 word (byte `i` of
//!   the image is byte `i % 4` of word `i / 4`), kept on the GPU.
//!
//! Everything is integer arithmetic, so the CPU twin ([`cpu`]) gives the same
//! bytes; the HSV conversion reproduces OpenCV's tables and rounding exactly.

use wgpu::util::DeviceExt;

use crate::camshift::Window;
use crate::cells::Cells;
use crate::skin::SkinParams;
use crate::{Gpu, GpuError, GpuFrame};

/// The WGSL source (`shaders/backproject.wgsl`).
pub const SHADER: &str = include_str!("../../shaders/backproject.wgsl");

/// Workgroup size of both kernels (the shader's `WG`).
pub const WORKGROUP: u32 = 256;
/// Output words (4 pixels each) per invocation of `back_project` (the
/// shader's `WORDS_PER_INVOCATION`).
pub const WORDS_PER_INVOCATION: u32 = 4;
/// Word offsets into the table buffer (the shader's `SDIV`, `HDIV`, `HS`,
/// `HB`, `SB`) and its length (`TABLE_WORDS`). `SDIV`/`HDIV` hold OpenCV's
/// division tables for reference; the shader recomputes them in place
/// (exactly), which is faster than two gathers on lavapipe.
pub const TABLE_SDIV: u32 = 0;
pub const TABLE_HDIV: u32 = 256;
pub const TABLE_HS: u32 = 512;
pub const TABLE_HB: u32 = TABLE_HS + HUE_RANGE * 256 / 4;
pub const TABLE_SB: u32 = TABLE_HB + 256;
pub const TABLE_WORDS: u32 = TABLE_SB + 256;
// The shader declares the tables as a uniform `array<vec4<u32>, 3136>`.
const _: () = assert!(TABLE_WORDS == 4 * 3136);
/// Marks a value outside the histogram's range in the bin tables (`OUT`).
pub const OUT: u32 = u32::MAX;
/// OpenCV's 8-bit hue range: H is in 0..180.
pub const HUE_RANGE: u32 = 180;

/// Histogram shape and the pixel gate of OpenCV's camshiftdemo.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct HistParams {
    /// Hue bins over H in [0, 180).
    pub hue_bins: u32,
    /// Saturation bins over S in [0, 256).
    pub sat_bins: u32,
    /// Pixels with S < smin are ignored (too grey to have a hue).
    pub smin: u8,
    /// Pixels with V outside vmin..=vmax are ignored (too dark or too bright).
    pub vmin: u8,
    pub vmax: u8,
}

impl Default for HistParams {
    /// 30 x 32 bins, camshiftdemo's gate (smin 30, vmin 10, vmax 255).
    fn default() -> Self {
        Self { hue_bins: 30, sat_bins: 32, smin: 30, vmin: 10, vmax: 255 }
    }
}

impl HistParams {
    fn check(&self) -> Result<(), GpuError> {
        if !(1..=HUE_RANGE).contains(&self.hue_bins) || !(1..=256).contains(&self.sat_bins) {
            return Err(GpuError::Input {
                kernel: "backproject",
                reason: format!(
                    "histogram of {}x{} bins (hue bins must be 1..=180, saturation bins 1..=256)",
                    self.hue_bins, self.sat_bins
                ),
            });
        }
        Ok(())
    }

    pub fn bins(&self) -> usize {
        self.hue_bins as usize * self.sat_bins as usize
    }

    /// OpenCV's `calcHistLookupTables_8u` for a uniform range [lo, hi) of
    /// `bins` bins: `floor(v * bins / (hi - lo))`, clamped, `OUT` outside.
    fn bin_table(bins: u32, hi: u32, stride: u32) -> [u32; 256] {
        let a = f64::from(bins) / f64::from(hi);
        let mut t = [OUT; 256];
        for (v, slot) in t.iter_mut().enumerate() {
            if (v as u32) < hi {
                let idx = ((v as f64) * a).floor() as i64;
                *slot = idx.clamp(0, i64::from(bins) - 1) as u32 * stride;
            }
        }
        t
    }

    /// Hue value -> `hue_bin * sat_bins` (the row offset), or `OUT`.
    pub fn hue_table(&self) -> [u32; 256] {
        Self::bin_table(self.hue_bins, HUE_RANGE, self.sat_bins)
    }

    /// Saturation value -> saturation bin, or `OUT`.
    pub fn sat_table(&self) -> [u32; 256] {
        Self::bin_table(self.sat_bins, 256, 1)
    }

    fn keeps(&self, s: u8, v: u8) -> bool {
        s >= self.smin && v >= self.vmin && v <= self.vmax
    }
}

/// A normalised hue-saturation model, as camshiftdemo keeps it.
#[derive(Debug, Clone, PartialEq)]
pub struct HsModel {
    pub params: HistParams,
    /// Raw bin counts, row-major `[hue_bin][sat_bin]`.
    pub counts: Vec<u32>,
    /// `normalize(counts, 0, 255, NORM_MINMAX)` in f32, as OpenCV computes it.
    pub hist: Vec<f32>,
    /// What `calcBackProject` writes for a pixel in each bin:
    /// `saturate_cast<uchar>(hist)`.
    pub prob: Vec<u8>,
}

impl HsModel {
    /// Normalises bin counts like `cv::normalize(hist, hist, 0, 255,
    /// NORM_MINMAX)` on a CV_32F histogram: scale = 255 / (max - min),
    /// shift = -min * scale (in f64, applied in f32).
    pub fn from_counts(params: HistParams, counts: Vec<u32>) -> Result<Self, GpuError> {
        params.check()?;
        if counts.len() != params.bins() {
            return Err(GpuError::Input {
                kernel: "backproject",
                reason: format!("{} counts for a {}x{} histogram", counts.len(), params.hue_bins, params.sat_bins),
            });
        }
        let src: Vec<f32> = counts.iter().map(|&c| c as f32).collect();
        let (lo, hi) = src.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(f64::from(v)), hi.max(f64::from(v)))
        });
        let range = hi - lo;
        let scale = 255.0 * if range > f64::EPSILON { 1.0 / range } else { 0.0 };
        let shift = -lo * scale;
        let (scale, shift) = (scale as f32, shift as f32);
        let hist: Vec<f32> = src.iter().map(|&v| v * scale + shift).collect();
        let prob = hist.iter().map(|&v| saturate_u8(v)).collect();
        Ok(Self { params, counts, hist, prob })
    }

    /// The table the shader reads: entry `h * 256 + s` is the probability of
    /// a pixel with hue h (< 180) and saturation s (0 outside the histogram).
    pub fn hs_table(&self) -> Vec<u8> {
        let ht = self.params.hue_table();
        let st = self.params.sat_table();
        let mut t = vec![0u8; (HUE_RANGE * 256) as usize];
        for h in 0..HUE_RANGE as usize {
            for s in 0..256 {
                if ht[h] != OUT && st[s] != OUT {
                    t[h * 256 + s] = self.prob[(ht[h] + st[s]) as usize];
                }
            }
        }
        t
    }
}

/// OpenCV's `saturate_cast<uchar>(float)`: round half to even, clamp.
fn saturate_u8(v: f32) -> u8 {
    v.round_ties_even().clamp(0.0, 255.0) as u8
}

/// The CPU twin: OpenCV's integer HSV, histogram and back-projection.
pub mod cpu {
    use super::{GpuError, HistParams, HsModel, Window};

    const HSV_SHIFT: u32 = 12;

    /// OpenCV's `sdiv_table`: `round((255 << 12) / i)`, 0 for i = 0.
    pub fn sdiv_table() -> [u32; 256] {
        let mut t = [0u32; 256];
        for (i, slot) in t.iter_mut().enumerate().skip(1) {
            *slot = (f64::from(255u32 << HSV_SHIFT) / i as f64).round_ties_even() as u32;
        }
        t
    }

    /// OpenCV's `hdiv_table180`: `round((180 << 12) / (6 i))`, 0 for i = 0.
    pub fn hdiv_table() -> [u32; 256] {
        let mut t = [0u32; 256];
        for (i, slot) in t.iter_mut().enumerate().skip(1) {
            *slot = (f64::from(180u32 << HSV_SHIFT) / (6.0 * i as f64)).round_ties_even() as u32;
        }
        t
    }

    /// One pixel through OpenCV's `RGB2HSV_b` (hrange 180): `[h, s, v]`.
    pub fn rgb_to_hsv_with(sdiv: &[u32; 256], hdiv: &[u32; 256], r: u8, g: u8, b: u8) -> [u8; 3] {
        let (r, g, b) = (i32::from(r), i32::from(g), i32::from(b));
        let v = r.max(g).max(b);
        let diff = v - r.min(g).min(b);
        let s = (diff * sdiv[v as usize] as i32 + (1 << (HSV_SHIFT - 1))) >> HSV_SHIFT;
        let h = if v == r {
            g - b
        } else if v == g {
            b - r + 2 * diff
        } else {
            r - g + 4 * diff
        };
        let mut h = (h * hdiv[diff as usize] as i32 + (1 << (HSV_SHIFT - 1))) >> HSV_SHIFT;
        if h < 0 {
            h += super::HUE_RANGE as i32;
        }
        [h as u8, s as u8, v as u8]
    }

    /// One pixel through OpenCV's `RGB2HSV_b` (hrange 180): `[h, s, v]`.
    pub fn rgb_to_hsv(r: u8, g: u8, b: u8) -> [u8; 3] {
        rgb_to_hsv_with(&sdiv_table(), &hdiv_table(), r, g, b)
    }

    /// A whole RGB frame to HSV (3 bytes a pixel), like `cvtColor`.
    pub fn rgb_to_hsv_image(rgb: &[u8]) -> Vec<u8> {
        let (sdiv, hdiv) = (sdiv_table(), hdiv_table());
        rgb.chunks_exact(3).flat_map(|p| rgb_to_hsv_with(&sdiv, &hdiv, p[0], p[1], p[2])).collect()
    }

    fn check_frame(rgb: &[u8], width: u32, height: u32, mask: Option<&[u8]>) -> Result<usize, GpuError> {
        let n = width as usize * height as usize;
        if rgb.len() != 3 * n {
            return Err(GpuError::Input {
                kernel: "backproject",
                reason: format!("{} bytes for a {width}x{height} RGB frame", rgb.len()),
            });
        }
        if let Some(m) = mask
            && m.len() != n
        {
            return Err(GpuError::Input {
                kernel: "backproject",
                reason: format!("mask of {} bytes for a {width}x{height} frame", m.len()),
            });
        }
        Ok(n)
    }

    /// Bin counts of `region` (clipped to the frame) where `mask` is non-zero
    /// and the pixel passes the S/V gate, like `calcHist` with a mask.
    pub fn histogram(
        rgb: &[u8],
        width: u32,
        height: u32,
        region: Window,
        mask: Option<&[u8]>,
        params: &HistParams,
    ) -> Result<Vec<u32>, GpuError> {
        params.check()?;
        check_frame(rgb, width, height, mask)?;
        let (sdiv, hdiv) = (sdiv_table(), hdiv_table());
        let (ht, st) = (params.hue_table(), params.sat_table());
        let mut counts = vec![0u32; params.bins()];
        let r = region.clip(width, height);
        for y in r.y..r.y + r.height {
            for x in r.x..r.x + r.width {
                let p = y as usize * width as usize + x as usize;
                if mask.is_some_and(|m| m[p] == 0) {
                    continue;
                }
                let [h, s, v] = rgb_to_hsv_with(&sdiv, &hdiv, rgb[3 * p], rgb[3 * p + 1], rgb[3 * p + 2]);
                if !params.keeps(s, v) {
                    continue;
                }
                let (hb, sb) = (ht[h as usize], st[s as usize]);
                if hb != super::OUT && sb != super::OUT {
                    counts[(hb + sb) as usize] += 1;
                }
            }
        }
        Ok(counts)
    }

    /// `calcBackProject` of `model` over the frame, gated by S/V like
    /// camshiftdemo's `inRange` mask and ANDed with `mask` (`backproj &= mask`).
    pub fn back_project(
        rgb: &[u8],
        width: u32,
        height: u32,
        model: &HsModel,
        mask: Option<&[u8]>,
    ) -> Result<Vec<u8>, GpuError> {
        let n = check_frame(rgb, width, height, mask)?;
        let (sdiv, hdiv) = (sdiv_table(), hdiv_table());
        let table = model.hs_table();
        let mut out = vec![0u8; n];
        for (i, o) in out.iter_mut().enumerate() {
            let [h, s, v] = rgb_to_hsv_with(&sdiv, &hdiv, rgb[3 * i], rgb[3 * i + 1], rgb[3 * i + 2]);
            let p = if model.params.keeps(s, v) { table[h as usize * 256 + s as usize] } else { 0 };
            *o = p & mask.map_or(0xff, |m| m[i]);
        }
        Ok(out)
    }

    /// The twin of [`super::BackProjector::set_regions`]: zeroes the pixels
    /// of `prob` (`width` wide) outside every region (clipped to the
    /// frame); no regions: nothing.
    pub fn clear_outside(prob: &mut [u8], width: u32, regions: &[Window]) {
        if regions.is_empty() || width == 0 {
            return;
        }
        let height = (prob.len() / width as usize) as u32;
        let clipped: Vec<Window> = regions.iter().map(|r| r.clip(width, height)).collect();
        let mut keep = vec![false; width as usize];
        for (y, row) in prob.chunks_exact_mut(width as usize).enumerate() {
            let y = y as i32;
            keep.fill(false);
            for r in clipped.iter().filter(|r| y >= r.y && y < r.y + r.height) {
                keep[r.x as usize..(r.x + r.width) as usize].fill(true);
            }
            for (p, &k) in row.iter_mut().zip(&keep) {
                if !k {
                    *p = 0;
                }
            }
        }
    }

    /// The twin of `back_project_skin_grid`'s back-projection
    /// ([`super::BackProjector::encode_skin_grid`]): under the skin mask of
    /// `skin`'s colour box alone (no morphology), as the skin kernel's CPU
    /// twin computes it. The grid is `cells::cpu::count_cells` of the result.
    pub fn back_project_skin(
        rgb: &[u8],
        width: u32,
        height: u32,
        model: &HsModel,
        skin: &crate::skin::SkinParams,
    ) -> Result<Vec<u8>, GpuError> {
        check_frame(rgb, width, height, None)?;
        let mask = crate::skin::cpu::skin_mask(rgb, width, height, &skin.raw());
        back_project(rgb, width, height, model, Some(&mask))
    }
}

/// A back-projection on the GPU: one u8 probability per pixel, packed 4 per
/// u32 word (byte `i` of the image is byte `i % 4` of word `i / 4`).
#[derive(Debug)]
pub struct BackProjection {
    buffer: wgpu::Buffer,
    width: u32,
    height: u32,
}

impl BackProjection {
    pub fn new(gpu: &Gpu, width: u32, height: u32) -> Result<Self, GpuError> {
        if width == 0 || height == 0 {
            return Err(GpuError::Input { kernel: "backproject", reason: format!("empty frame {width}x{height}") });
        }
        let size = (u64::from(width) * u64::from(height)).div_ceil(4) * 4;
        let buffer = gpu.device().create_buffer(&wgpu::BufferDescriptor {
            label: Some("back-projection"),
            size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(Self { buffer, width, height })
    }

    pub fn buffer(&self) -> &wgpu::Buffer {
        &self.buffer
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// Reads the whole image back (for tests and debugging; the tracker never
    /// needs it).
    pub fn read(&self, gpu: &Gpu) -> Result<Vec<u8>, GpuError> {
        let mut bytes = gpu.read_buffer(&self.buffer, 0, self.buffer.size())?;
        bytes.truncate(self.width as usize * self.height as usize);
        Ok(bytes)
    }
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    pixels: u32,
    width: u32,
    smin: u32,
    vmin: u32,
    vmax: u32,
    use_mask: u32,
    rx: u32,
    ry: u32,
    rw: u32,
    rh: u32,
    groups_x: u32,
    /// The grid of `back_project_bits_grid`: threshold, columns, excluded
    /// rectangle (x0, y0, x1, y1).
    threshold: u32,
    cols: u32,
    excluded: [u32; 4],
    /// The skin box of `back_project_skin_grid` (`skin::Uniform`'s y, cr, cb).
    skin_box: [i32; 6],
    /// The regions of interest (x0, y0, x1, y1, clipped), `region_count` of them.
    region_count: u32,
    regions: [[u32; 4]; MAX_REGIONS],
    /// `back_project_skin_grid`'s dispatch: per region (first segment
    /// column, columns, first row, rows), and where each region's
    /// invocations start (`.3`: all of them).
    spans: [[u32; 4]; MAX_REGIONS],
    span_start: [u32; 4],
}

/// The most regions of interest a back-projection takes
/// ([`BackProjector::set_regions`]).
pub const MAX_REGIONS: usize = 3;

/// A 2-D dispatch of `invocations` in workgroups of [`WORKGROUP`].
fn dispatch_2d(invocations: u32) -> (u32, u32) {
    let groups = invocations.div_ceil(WORKGROUP).max(1);
    let x = groups.min(32768);
    (x, groups.div_ceil(x))
}

/// The occupancy grid [`BackProjector::encode_bits_grid`] counts: into
/// `cells` (cells of 4 pixels), the pixels of `excluded` not counted.
#[derive(Debug, Clone, Copy)]
pub struct GridCount<'a> {
    pub cells: &'a Cells,
    pub excluded: Option<Window>,
}

/// The histogram and back-projection kernels, with the current model.
#[derive(Debug)]
pub struct BackProjector {
    params: HistParams,
    model: Option<HsModel>,
    /// Regions of interest of every back-projection; empty: the whole frame.
    regions: Vec<Window>,
    project: wgpu::ComputePipeline,
    project_bits: wgpu::ComputePipeline,
    project_bits_grid: wgpu::ComputePipeline,
    project_skin_grid: wgpu::ComputePipeline,
    histogram: wgpu::ComputePipeline,
    tables: wgpu::Buffer,
    project_params: wgpu::Buffer,
    bits_params: wgpu::Buffer,
    skin_params: wgpu::Buffer,
    hist_params: wgpu::Buffer,
    counts: wgpu::Buffer,
    /// Bound as the mask when there is none (the shader does not read it).
    no_mask: wgpu::Buffer,
}

/// Where the shader reads its lookup tables from (see `backproject.wgsl`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TableSpace {
    /// A uniform buffer: for CPU adapters (lavapipe), where uniform reads at
    /// per-invocation addresses are a plain gather and storage reads are not.
    Uniform,
    /// A storage buffer: for GPUs, whose constant caches serialise divergent
    /// uniform reads.
    Storage,
}

impl TableSpace {
    pub fn for_adapter(gpu: &Gpu) -> Self {
        if gpu.report().is_software() { Self::Uniform } else { Self::Storage }
    }

    /// `backproject.wgsl` with its TABLES block for this space.
    pub fn shader(self) -> Result<String, GpuError> {
        let bad = || GpuError::Shader { label: "backproject.wgsl".into(), message: "TABLES markers missing".into() };
        let begin = SHADER.find("// TABLES BEGIN").ok_or_else(bad)?;
        let end = SHADER.find("// TABLES END").ok_or_else(bad)?;
        Ok(match self {
            Self::Uniform => SHADER.to_owned(),
            Self::Storage => format!(
                "{}@group(0) @binding(3) var<storage, read> tables: array<u32>;\n\nfn table(i: u32) -> u32 {{\n    return tables[i];\n}}\n{}",
                &SHADER[..begin],
                &SHADER[end..]
            ),
        })
    }
}

impl BackProjector {
    /// A projector reading its tables from the space that suits the adapter.
    pub fn new(gpu: &Gpu, params: HistParams) -> Result<Self, GpuError> {
        Self::with_space(gpu, params, TableSpace::for_adapter(gpu))
    }

    pub fn with_space(gpu: &Gpu, params: HistParams, space: TableSpace) -> Result<Self, GpuError> {
        params.check()?;
        let module = gpu.shader("backproject.wgsl", &space.shader()?)?;
        let project = gpu.compute_pipeline("backproject", &module, "back_project")?;
        let project_bits = gpu.compute_pipeline("backproject bits", &module, "back_project_bits")?;
        let project_bits_grid = gpu.compute_pipeline("backproject bits grid", &module, "back_project_bits_grid")?;
        let project_skin_grid = gpu.compute_pipeline("backproject skin grid", &module, "back_project_skin_grid")?;
        let histogram = gpu.compute_pipeline("backproject", &module, "histogram")?;
        let dev = gpu.device();
        let mut words = vec![0u32; TABLE_WORDS as usize];
        words[TABLE_SDIV as usize..TABLE_SDIV as usize + 256].copy_from_slice(&cpu::sdiv_table());
        words[TABLE_HDIV as usize..TABLE_HDIV as usize + 256].copy_from_slice(&cpu::hdiv_table());
        words[TABLE_HB as usize..TABLE_HB as usize + 256].copy_from_slice(&params.hue_table());
        words[TABLE_SB as usize..TABLE_SB as usize + 256].copy_from_slice(&params.sat_table());
        let tables = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("backproject tables"),
            contents: bytemuck::cast_slice(&words),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        });
        let uniform = |label| {
            dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size_of::<Params>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let counts = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("histogram counts"),
            size: (params.bins() * 4) as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let no_mask = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("no mask"),
            size: 16,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        Ok(Self {
            params,
            model: None,
            regions: Vec::new(),
            project,
            project_bits,
            project_bits_grid,
            project_skin_grid,
            histogram,
            tables,
            project_params: uniform("backproject params"),
            bits_params: uniform("backproject bits params"),
            skin_params: uniform("backproject skin params"),
            hist_params: uniform("histogram params"),
            counts,
            no_mask,
        })
    }

    pub fn params(&self) -> &HistParams {
        &self.params
    }

    /// Restricts every back-projection that follows to `regions` (at most
    /// [`MAX_REGIONS`]): pixels outside all of them project to 0 and are
    /// not counted in a grid; empty: the whole frame (the default). The CPU
    /// twin is [`cpu::clear_outside`]. The histogram is not affected.
    /// [`BackProjector::encode_skin_grid`] dispatches only the 32-pixel
    /// segments that meet a region, so its cost follows their area; the
    /// mask paths still visit every segment (on llvmpipe a branch saves
    /// nothing: each batch of lanes runs every instruction of the kernel).
    pub fn set_regions(&mut self, regions: &[Window]) -> Result<(), GpuError> {
        if regions.len() > MAX_REGIONS {
            return Err(GpuError::Input {
                kernel: "backproject",
                reason: format!("{} regions of interest (at most {MAX_REGIONS})", regions.len()),
            });
        }
        self.regions = regions.to_vec();
        Ok(())
    }

    /// The regions in `p`, clipped to a `w` x `h` frame, and the spans of
    /// 32-pixel segments that meet them (the whole frame without regions);
    /// returns the segments of all spans.
    fn put_regions(&self, p: &mut Params, w: u32, h: u32) -> u32 {
        p.region_count = self.regions.len() as u32;
        for (slot, r) in p.regions.iter_mut().zip(&self.regions) {
            let c = r.clip(w, h);
            *slot = [c.x as u32, c.y as u32, (c.x + c.width) as u32, (c.y + c.height) as u32];
        }
        let mut spans = [[0u32; 4]; MAX_REGIONS];
        if self.regions.is_empty() {
            spans[0] = [0, w.div_ceil(32), 0, h];
        } else {
            for (span, r) in spans.iter_mut().zip(&p.regions) {
                let (c0, c1) = (r[0] / 32, r[2].div_ceil(32));
                *span = [c0, c1 - c0, r[1], r[3] - r[1]];
            }
        }
        let sizes = spans.map(|s| s[1] * s[3]);
        p.spans = spans;
        p.span_start = [0, sizes[0], sizes[0] + sizes[1], sizes[0] + sizes[1] + sizes[2]];
        p.span_start[3]
    }

    /// The model in use, if one was set.
    pub fn model(&self) -> Option<&HsModel> {
        self.model.as_ref()
    }

    /// A model is set and `out` has the frame's size.
    fn check_projection(&self, frame: &GpuFrame, out: &BackProjection) -> Result<(), GpuError> {
        let fail = |reason: String| Err(GpuError::Input { kernel: "backproject", reason });
        if self.model.is_none() {
            return fail("no model set (call learn or set_model)".into());
        }
        if (out.width, out.height) != (frame.width(), frame.height()) {
            return fail(format!("output {}x{} for a {}x{} frame", out.width, out.height, frame.width(), frame.height()));
        }
        Ok(())
    }

    fn check_mask(&self, frame: &GpuFrame, mask: Option<&wgpu::Buffer>) -> Result<(), GpuError> {
        if let Some(m) = mask {
            let need = (u64::from(frame.width()) * u64::from(frame.height())).div_ceil(4) * 4;
            if m.size() < need {
                return Err(GpuError::Input {
                    kernel: "backproject",
                    reason: format!(
                        "mask buffer of {} bytes for a {}x{} frame (want {need})",
                        m.size(),
                        frame.width(),
                        frame.height()
                    ),
                });
            }
        }
        Ok(())
    }

    /// Counts the histogram of `region` (clipped to the frame) on the GPU,
    /// where `mask` (0/255 bytes packed 4 per u32, e.g. the skin mask) is set.
    /// Submits and reads back only the bins.
    pub fn histogram(
        &self,
        gpu: &Gpu,
        frame: &GpuFrame,
        mask: Option<&wgpu::Buffer>,
        region: Window,
    ) -> Result<Vec<u32>, GpuError> {
        self.check_mask(frame, mask)?;
        let r = region.clip(frame.width(), frame.height());
        let n = (r.width * r.height) as u32;
        if n == 0 {
            return Ok(vec![0; self.params.bins()]);
        }
        let (gx, gy) = dispatch_2d(n);
        let p = Params {
            pixels: frame.width() * frame.height(),
            width: frame.width(),
            smin: u32::from(self.params.smin),
            vmin: u32::from(self.params.vmin),
            vmax: u32::from(self.params.vmax),
            use_mask: u32::from(mask.is_some()),
            rx: r.x as u32,
            ry: r.y as u32,
            rw: r.width as u32,
            rh: r.height as u32,
            groups_x: gx,
            ..Params::default()
        };
        gpu.scoped(|| {
            gpu.queue().write_buffer(&self.hist_params, 0, bytemuck::bytes_of(&p));
            let bind = gpu.device().create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("histogram"),
                layout: &self.histogram.get_bind_group_layout(0),
                entries: &[
                    entry(0, &self.hist_params),
                    frame_entry(1, frame),
                    entry(2, mask.unwrap_or(&self.no_mask)),
                    entry(3, &self.tables),
                    entry(5, &self.counts),
                ],
            });
            let mut enc =
                gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("histogram") });
            enc.clear_buffer(&self.counts, 0, None);
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("histogram"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&self.histogram);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(gx, gy, 1);
            }
            gpu.queue().submit(Some(enc.finish()));
        })?;
        let bytes = gpu.read_buffer(&self.counts, 0, self.counts.size())?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }

    /// Uses `model` for the following back-projections (uploads its table).
    pub fn set_model(&mut self, gpu: &Gpu, model: HsModel) -> Result<(), GpuError> {
        if model.params != self.params {
            return Err(GpuError::Input {
                kernel: "backproject",
                reason: format!("model made for {:?}, projector set up for {:?}", model.params, self.params),
            });
        }
        let table = model.hs_table();
        gpu.queue().write_buffer(&self.tables, u64::from(TABLE_HS) * 4, &table);
        self.model = Some(model);
        Ok(())
    }

    /// Histogram of `region` under `mask`, normalised, and set as the model.
    pub fn learn(
        &mut self,
        gpu: &Gpu,
        frame: &GpuFrame,
        mask: Option<&wgpu::Buffer>,
        region: Window,
    ) -> Result<&HsModel, GpuError> {
        let counts = self.histogram(gpu, frame, mask, region)?;
        let model = HsModel::from_counts(self.params, counts)?;
        self.set_model(gpu, model)?;
        self.model.as_ref().ok_or_else(|| GpuError::Input { kernel: "backproject", reason: "no model".into() })
    }

    /// Records the back-projection of `frame` into `out` (ANDed with `mask`
    /// when given) on `encoder`. Nothing is submitted or read back.
    pub fn encode(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        frame: &GpuFrame,
        mask: Option<&wgpu::Buffer>,
        out: &BackProjection,
    ) -> Result<(), GpuError> {
        self.check_projection(frame, out)?;
        self.check_mask(frame, mask)?;
        let pixels = frame.width() * frame.height();
        let (gx, gy) = dispatch_2d(pixels.div_ceil(4).div_ceil(WORDS_PER_INVOCATION));
        let mut p = Params {
            pixels,
            width: frame.width(),
            smin: u32::from(self.params.smin),
            vmin: u32::from(self.params.vmin),
            vmax: u32::from(self.params.vmax),
            use_mask: u32::from(mask.is_some()),
            groups_x: gx,
            ..Params::default()
        };
        let _ = self.put_regions(&mut p, frame.width(), frame.height());
        gpu.queue().write_buffer(&self.project_params, 0, bytemuck::bytes_of(&p));
        let bind = gpu.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("backproject"),
            layout: &self.project.get_bind_group_layout(0),
            entries: &[
                entry(0, &self.project_params),
                frame_entry(1, frame),
                entry(2, mask.unwrap_or(&self.no_mask)),
                entry(3, &self.tables),
                entry(4, out.buffer()),
            ],
        });
        let mut pass =
            encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("backproject"), timestamp_writes: None });
        pass.set_pipeline(&self.project);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups(gx, gy, 1);
        Ok(())
    }

    /// Records the back-projection of `frame` into `out` under a bit mask
    /// (`bits`: the skin kernel's [`crate::skin::SkinMask::mask_bits`], rows of
    /// `ceil(width / 32)` words), as [`BackProjector::encode`] under the
    /// same mask as bytes gives; `out` is cleared first and only the 32-pixel
    /// segments with skin are converted. The frame width must be a multiple
    /// of 4 (use `encode` otherwise).
    pub fn encode_bits(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        frame: &GpuFrame,
        bits: &wgpu::Buffer,
        out: &BackProjection,
    ) -> Result<(), GpuError> {
        self.record_bits(gpu, encoder, frame, MaskSource::Bits(bits), out, None)
    }

    /// [`BackProjector::encode_bits`], and in the same pass the occupancy
    /// grid of `out` into `grid.cells` (cells of 4 pixels; read it back with
    /// [`Cells::read`]) with the pixels of `grid.excluded` not counted: the
    /// grid that [`Cells::encode`] gives of a copy of `out` with that
    /// rectangle cleared, without the copy and without reading the frame
    /// again.
    pub fn encode_bits_grid(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        frame: &GpuFrame,
        bits: &wgpu::Buffer,
        out: &BackProjection,
        grid: GridCount<'_>,
    ) -> Result<(), GpuError> {
        check_grid(frame, &grid)?;
        self.record_bits(gpu, encoder, frame, MaskSource::Bits(bits), out, Some(grid))?;
        grid.cells.encode_readback(encoder);
        Ok(())
    }

    /// [`BackProjector::encode_bits_grid`] under the skin kernel's colour
    /// box tested in place (`skin`: its Y, Cr and Cb boxes, no morphology,
    /// no HSV box) instead of a bit mask: the same `out` and grid as
    /// [`crate::skin::Skin::record`] with `skin.raw()` followed by
    /// `encode_bits_grid` on its bits, in one pass that reads the frame once
    /// and writes no mask. The frame width must be a multiple of 16.
    pub fn encode_skin_grid(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        frame: &GpuFrame,
        skin: &SkinParams,
        out: &BackProjection,
        grid: GridCount<'_>,
    ) -> Result<(), GpuError> {
        if skin.hsv.is_some() {
            return Err(GpuError::Input {
                kernel: "backproject",
                reason: "the in-place skin test has the YCrCb box only (run the skin kernel for an HSV box)".into(),
            });
        }
        check_grid(frame, &grid)?;
        self.record_bits(gpu, encoder, frame, MaskSource::Skin(skin), out, Some(grid))?;
        grid.cells.encode_readback(encoder);
        Ok(())
    }

    fn record_bits(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        frame: &GpuFrame,
        mask: MaskSource<'_>,
        out: &BackProjection,
        grid: Option<GridCount<'_>>,
    ) -> Result<(), GpuError> {
        let (w, h) = (frame.width(), frame.height());
        let fail = |reason: String| Err(GpuError::Input { kernel: "backproject", reason });
        self.check_projection(frame, out)?;
        let words = w.div_ceil(32) * h;
        match mask {
            MaskSource::Bits(bits) => {
                if !w.is_multiple_of(4) {
                    return fail(format!("a bit mask needs a width that is a multiple of 4, not {w}"));
                }
                if bits.size() < u64::from(words) * 4 {
                    return fail(format!("bit mask of {} bytes for a {w}x{h} frame (want {})", bits.size(), words * 4));
                }
            }
            MaskSource::Skin(_) if !w.is_multiple_of(16) => {
                return fail(format!("the in-place skin test needs a width that is a multiple of 16, not {w}"));
            }
            MaskSource::Skin(_) => {}
        }
        let mut p = Params {
            pixels: w * h,
            width: w,
            smin: u32::from(self.params.smin),
            vmin: u32::from(self.params.vmin),
            vmax: u32::from(self.params.vmax),
            use_mask: 1,
            ..Params::default()
        };
        if let Some(GridCount { cells, excluded }) = grid {
            p.threshold = u32::from(cells.threshold());
            p.cols = cells.shape().cols;
            let e = excluded.map_or(Window::default(), |e| e.clip(w, h));
            p.excluded = [e.x as u32, e.y as u32, (e.x + e.width) as u32, (e.y + e.height) as u32];
        }
        // The mask paths visit every segment; the skin test only the spans.
        let segments = self.put_regions(&mut p, w, h);
        let (gx, gy) = match mask {
            MaskSource::Bits(_) => dispatch_2d(words),
            MaskSource::Skin(skin) => {
                let u = crate::skin::Uniform::new(w, h, skin);
                p.skin_box = [u.y_lo, u.y_span as i32, u.cr_lo, u.cr_span as i32, u.cb_lo, u.cb_span as i32];
                dispatch_2d(segments)
            }
        };
        p.groups_x = gx;
        // Each path its own uniform (a write lands at the next submission,
        // so two paths in one encoder must not share one).
        let uniform = if matches!(mask, MaskSource::Skin(_)) { &self.skin_params } else { &self.bits_params };
        gpu.queue().write_buffer(uniform, 0, bytemuck::bytes_of(&p));
        let pipeline = match (mask, grid.is_some()) {
            (MaskSource::Skin(_), _) => &self.project_skin_grid,
            (MaskSource::Bits(_), true) => &self.project_bits_grid,
            (MaskSource::Bits(_), false) => &self.project_bits,
        };
        let mut entries = vec![entry(0, uniform), frame_entry(1, frame), entry(3, &self.tables), entry(4, out.buffer())];
        if let MaskSource::Bits(bits) = mask {
            entries.push(entry(6, bits));
        }
        if let Some(GridCount { cells, .. }) = grid {
            entries.push(entry(7, cells.buffer()));
            encoder.clear_buffer(cells.buffer(), 0, None);
        }
        // Auto layouts differ per pipeline: bind with the one that runs.
        let bind = gpu.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("backproject bits"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        encoder.clear_buffer(out.buffer(), 0, None);
        let mut pass =
            encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("backproject bits"), timestamp_writes: None });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups(gx, gy, 1);
        Ok(())
    }

    /// Back-projects `frame` into `out` and submits (does not wait).
    pub fn run(
        &self,
        gpu: &Gpu,
        frame: &GpuFrame,
        mask: Option<&wgpu::Buffer>,
        out: &BackProjection,
    ) -> Result<(), GpuError> {
        gpu.scoped(|| {
            let mut enc =
                gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("backproject") });
            let r = self.encode(gpu, &mut enc, frame, mask, out);
            gpu.queue().submit(Some(enc.finish()));
            r
        })?
    }
}

/// What gates a bit-mask back-projection: the skin kernel's bits, or its
/// colour box tested in the pass.
#[derive(Debug, Clone, Copy)]
enum MaskSource<'a> {
    Bits(&'a wgpu::Buffer),
    Skin(&'a SkinParams),
}

/// The grid has the frame's size and cells of 4 pixels.
fn check_grid(frame: &GpuFrame, grid: &GridCount<'_>) -> Result<(), GpuError> {
    let s = grid.cells.shape();
    if (s.width, s.height, s.cell) != (frame.width(), frame.height(), 4) {
        return Err(GpuError::Input {
            kernel: "backproject",
            reason: format!(
                "a grid of {}x{} with cells of {} for a {}x{} frame (want the frame's size and cells of 4)",
                s.width,
                s.height,
                s.cell,
                frame.width(),
                frame.height()
            ),
        });
    }
    Ok(())
}

fn entry(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry { binding, resource: buffer.as_entire_binding() }
}

fn frame_entry(binding: u32, frame: &GpuFrame) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry { binding, resource: wgpu::BindingResource::TextureView(frame.view()) }
}
