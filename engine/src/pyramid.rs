//! The scale pyramid of `detectMultiScale` on the GPU: OpenCV's grayscale of
//! the RGB frame, the bit-exact linear resize (`INTER_LINEAR_EXACT`, what
//! OpenCV 4's cascade uses) to every level, and each level's integral images
//! (sum, squared sum, optionally tilted sum; `shaders/integral.wgsl`). The
//! resize is fused with the integral's rows pass (`resize_rows_*` in
//! `shaders/pyramid.wgsl`): each resized row is summed as it is made, and
//! the resized images are never stored. For the cascade's tiled path on
//! CPU adapters it can instead write each level's finished sums and squared
//! sums into the cascade's column strips ([`StripTarget`], `resize_strips_*`):
//! a workgroup a level scans each resized row across its lanes and keeps
//! the column sums in registers, so that no row prefix goes to memory.
//!
//! [`Pyramid::encode`] records all of it for one frame into the caller's
//! command encoder: one compute pass of at most six dispatches whatever the
//! number of levels, nothing uploaded but the frame and nothing read back.
//! The integral tables land in one packed `u32` buffer (the cascade's: see
//! [`crate::cascade::gpu`]), level `l` at the word offsets of
//! [`TableOffsets`], each `(w + 1) x (h + 1)` words of stride `w + 1`.
//!
//! [`cpu`] holds the twins (gray, resize, the level list);
//! `shaders/pyramid.wgsl` and `shaders/integral.wgsl` the kernels; the
//! integral twin is [`crate::integral::cpu::integral`].

pub mod cpu;

use wgpu::util::DeviceExt;

use crate::integral::cpu::integral_len;
use crate::{Gpu, GpuError, GpuFrame};
use cpu::{Level, axis_table};

/// One level as the shaders see it (`struct Level` in `shaders/pyramid.wgsl`
/// and `shaders/integral.wgsl`; 16 words).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct LevelGpu {
    pub width: u32,
    pub height: u32,
    /// Unused, 0 (the resized images are not stored).
    pub pad0: u32,
    pub pad1: u32,
    /// First word of the level's sum table in the integral buffer.
    pub sum_off: u32,
    /// First entry of the level's `width` x taps in the x tap table.
    pub tap_off: u32,
    /// First global row / column / diagonal of the level in the integral passes.
    pub row_start: u32,
    pub col_start: u32,
    pub diag_start: u32,
    /// `f32::to_bits` of the level's scale.
    pub scale_bits: u32,
    pub window_width: u32,
    pub window_height: u32,
    pub step: u32,
    /// First words of the level's squared and tilted tables.
    pub sq_off: u32,
    pub tilt_off: u32,
    /// First entry of the level's `height` y taps in the y tap table.
    pub ytap_off: u32,
}

/// Where one level's three tables start in the integral buffer (words).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TableOffsets {
    pub sum: u32,
    pub sqsum: u32,
    /// Unused (may equal `sum`) when the pyramid has no tilted tables.
    pub tilted: u32,
}

/// The packing the cascade uses: for each level its sum, its squared sum,
/// then (with `tilted`) its tilted sum, back to back. Returns the offsets
/// and the total number of words.
pub fn packed_offsets(sizes: impl IntoIterator<Item = (u32, u32)>, tilted: bool) -> (Vec<TableOffsets>, u64) {
    let mut at = 0u64;
    let mut out = Vec::new();
    for (w, h) in sizes {
        let n = integral_len(w, h) as u64;
        let sum = at as u32;
        let sqsum = (at + n) as u32;
        at += 2 * n;
        let t = if tilted {
            at += n;
            (at - n) as u32
        } else {
            sum
        };
        out.push(TableOffsets { sum, sqsum, tilted: t });
    }
    (out, at)
}

/// The integral buffer a pyramid writes into, and where each level goes.
#[derive(Debug, Clone)]
pub struct IntegralTarget {
    pub buffer: wgpu::Buffer,
    pub offsets: Vec<TableOffsets>,
    /// Whether the pyramid runs the integral's columns pass. Without it the
    /// sum and squared sum tables hold each row's prefix sums (what the
    /// tilted passes read), for the caller to finish: the cascade's tiled
    /// path does that and writes the sums into the strips its tiles view in
    /// the same pass (`tile_columns` in shaders/cascade.wgsl).
    pub columns: bool,
    /// Where the pyramid writes the cascade's tiled sums itself, in place of
    /// the tables' sums and squared sums (`resize_strips_*` in
    /// shaders/pyramid.wgsl); `None`: it writes the tables.
    pub strips: Option<StripTarget>,
}

/// The column strips of the cascade's tiled path (`strips` in
/// shaders/cascade.wgsl, engine/src/cascade/tiles.rs `strip_layout`): each
/// level's finished sums and squared sums, in strips [`STRIP_TILE`] words
/// wide and as many rows as the level's table has or more.
#[derive(Debug, Clone)]
pub struct StripTarget {
    pub sums: wgpu::Buffer,
    pub squares: wgpu::Buffer,
    /// Per level: its first strip's first word, the words of a strip (a
    /// multiple of `STRIP_TILE`), the strips' column pitch (a multiple of 4,
    /// from `STRIP_TILE / 2`, so that a column lies in one strip or two, to
    /// `STRIP_TILE`, so that the strips leave no column out) and how many
    /// strips it has (at least one).
    pub geometry: Vec<[u32; 4]>,
}

/// A strip's width in words (the cascade's `TILE`).
pub const STRIP_TILE: u32 = 128;

/// Lanes of a `resize_strips_*` workgroup (`STRIP_WG` in the shader).
pub const STRIP_WG: u32 = 8;

impl StripTarget {
    /// Checks the geometry against the levels and the buffers.
    fn check(&self, levels: &[Level]) -> Result<(), GpuError> {
        if self.geometry.len() != levels.len() {
            return Err(input(format!("strip geometry for {} levels, the pyramid has {}", self.geometry.len(), levels.len())));
        }
        let words = self.sums.size().min(self.squares.size()) / 4;
        for (k, (&[base, strip, pitch, n], l)) in self.geometry.iter().zip(levels).enumerate() {
            let bad = |why: &str| Err(input(format!("level {k} strips (first word {base}, {strip} words, pitch {pitch}, {n} strips): {why}")));
            if n == 0
                || !pitch.is_multiple_of(4)
                || !(STRIP_TILE / 2..=STRIP_TILE).contains(&pitch)
                || !strip.is_multiple_of(STRIP_TILE)
                || !base.is_multiple_of(4)
            {
                return bad("want a strip or more, a pitch that is a multiple of 4 from half a strip to a strip, whole rows");
            }
            if u64::from(strip) < (u64::from(l.height) + 1) * u64::from(STRIP_TILE) {
                return bad("fewer rows than the level's table");
            }
            if u64::from(base) + u64::from(n) * u64::from(strip) > words {
                return bad(&format!("past the end of the {words}-word strip buffers"));
            }
        }
        Ok(())
    }
}

/// `pyramid.wgsl` with its LANE SCAN block by subgroup operations, for
/// devices whose subgroups are exactly [`STRIP_WG`] lanes: a
/// `resize_strips_*` workgroup is then one subgroup.
pub fn subgroup_scan_source(src: &str) -> Result<String, GpuError> {
    let bad = || GpuError::Shader { label: "pyramid.wgsl".into(), message: "LANE SCAN markers missing".into() };
    let begin = src.find("// LANE SCAN BEGIN").ok_or_else(bad)?;
    let end = src.find("// LANE SCAN END").ok_or_else(bad)?;
    Ok(format!(
        "{}// The lane scan by subgroup shuffles (pyramid.rs subgroup_scan_source).\n\
         fn lane_of(li: u32) -> u32 {{\n    return subgroupExclusiveAdd(1u);\n}}\n\n\
         fn lane_scan(v: vec2<u32>, lane: u32) -> LaneScan {{\n    var s = v;\n\
         \x20   s += select(vec2<u32>(0u), subgroupShuffleUp(s, 1u), lane >= 1u);\n\
         \x20   s += select(vec2<u32>(0u), subgroupShuffleUp(s, 2u), lane >= 2u);\n\
         \x20   s += select(vec2<u32>(0u), subgroupShuffleUp(s, 4u), lane >= 4u);\n\
         \x20   return LaneScan(s, subgroupBroadcast(s, STRIP_WG - 1u));\n}}\n\n\
         fn lane_pick(v: vec2<u32>, lane: u32, src: u32) -> vec2<u32> {{\n    return subgroupShuffle(v, src);\n}}\n{}",
        &src[..begin],
        &src[end..],
    ))
}

/// Layout of all levels in the shared buffers, computed on the CPU.
#[derive(Debug, Clone)]
struct Layout {
    table: Vec<LevelGpu>,
    /// Resize taps: x taps of every level, then (another table) y taps.
    taps: Vec<u32>,
    ytaps: Vec<u32>,
    rows: u32,
    /// The table rows of the leading levels whose chunks of
    /// [`WIDE_CHUNK`] output pixels fit two gray texels ([`chunk_fits`]).
    wide_rows: u32,
    /// How many those leading levels are.
    wide_levels: u32,
    cols: u32,
    diags: u32,
}

fn input(reason: String) -> GpuError {
    GpuError::Input { kernel: "pyramid", reason }
}

/// Most levels a pyramid has (the shaders' uniform level table).
pub const MAX_LEVELS: usize = 255;

/// Resize taps a uniform buffer holds (64 KiB): the x taps of a 1280x720
/// frame's pyramid are about 14000, its y taps 8000.
pub const TAP_WORDS: usize = 16384;

/// `pyramid.wgsl` with its TAPS block reading uniform arrays.
pub fn uniform_taps_source(src: &str) -> Result<String, GpuError> {
    let bad = || GpuError::Shader { label: "pyramid.wgsl".into(), message: "TAPS markers missing".into() };
    let begin = src.find("// TAPS BEGIN").ok_or_else(bad)?;
    let end = src.find("// TAPS END").ok_or_else(bad)?;
    Ok(format!(
        "{}@group(0) @binding(4) var<uniform> taps: array<vec4<u32>, {n}>;\n@group(0) @binding(6) var<uniform> ytaps: array<vec4<u32>, {n}>;\n\n\
         fn xtap(i: u32) -> u32 {{\n    return taps[i >> 2u][i & 3u];\n}}\n\n\
         fn ytap(i: u32) -> u32 {{\n    return ytaps[i >> 2u][i & 3u];\n}}\n{}",
        &src[..begin],
        &src[end..],
        n = TAP_WORDS / 4
    ))
}

fn layout(width: u32, height: u32, levels: &[Level], offsets: &[TableOffsets]) -> Result<Layout, GpuError> {
    if levels.len() > MAX_LEVELS {
        return Err(input(format!("{} levels, at most {MAX_LEVELS}", levels.len())));
    }
    if offsets.len() != levels.len() {
        return Err(input(format!("{} table offsets for {} levels", offsets.len(), levels.len())));
    }
    let (mut rows, mut cols, mut diags) = (0u64, 0u64, 0u64);
    let mut wide_rows = None;
    let mut wide_levels = levels.len() as u32;
    let (mut taps, mut ytaps) = (Vec::new(), Vec::new());
    let mut table = Vec::with_capacity(levels.len());
    for (l, o) in levels.iter().zip(offsets) {
        if l.width == 0 || l.height == 0 || l.width > 0xffff || l.height > 0xffff {
            return Err(input(format!("level {}x{}: sides must be 1..=65535", l.width, l.height)));
        }
        let u = |v: u64| u32::try_from(v).map_err(|_| input(format!("frame {width}x{height}: pyramid too large")));
        table.push(LevelGpu {
            width: l.width,
            height: l.height,
            pad0: 0,
            pad1: 0,
            sum_off: o.sum,
            tap_off: u(taps.len() as u64)?,
            row_start: u(rows)?,
            col_start: u(cols)?,
            diag_start: u(diags)?,
            scale_bits: l.scale.to_bits(),
            window_width: l.window_width,
            window_height: l.window_height,
            step: l.step,
            sq_off: o.sqsum,
            tilt_off: o.tilted,
            ytap_off: u(ytaps.len() as u64)?,
        });
        let xt = axis_table(width, l.width);
        if wide_rows.is_none() && !chunk_fits(&xt) {
            wide_rows = Some(rows);
            wide_levels = table.len() as u32 - 1;
        }
        taps.extend(xt.into_iter().map(cpu::Tap::pack));
        ytaps.extend(axis_table(height, l.height).into_iter().map(cpu::Tap::pack));
        rows += u64::from(l.height) + 1;
        cols += u64::from(l.width) + 1;
        diags += u64::from(l.width) + u64::from(l.height) + 1;
    }
    let u = |v: u64| u32::try_from(v).map_err(|_| input(format!("frame {width}x{height}: pyramid too large")));
    let wide_rows = wide_rows.unwrap_or(rows);
    Ok(Layout { table, taps, ytaps, rows: u(rows)?, wide_rows: u(wide_rows)?, wide_levels, cols: u(cols)?, diags: u(diags)? })
}

/// Output pixels a chunk of `resize_rows_wide` makes from two gray texels.
pub const WIDE_CHUNK: usize = 4;

/// Whether every chunk of [`WIDE_CHUNK`] output pixels of a row resized
/// through `taps` reads source bytes that span at most 17 (its first sample
/// to its last one's neighbour, read even where weighted 0), so that the two
/// 16-byte texels from the first sample's on hold them all. Levels down to
/// about a fifth of the frame's size pass.
pub fn chunk_fits(taps: &[cpu::Tap]) -> bool {
    let off = |t: &cpu::Tap| match *t {
        cpu::Tap::First => 0,
        cpu::Tap::Lerp { offset, .. } | cpu::Tap::Last { offset } => offset,
    };
    taps.chunks(WIDE_CHUNK).all(|c| match (c.first(), c.last()) {
        (Some(a), Some(b)) => off(b) + 1 - off(a) <= 16,
        _ => true,
    })
}

/// `(x, y)` workgroup counts for `n` invocations of `wg` each, x at most 65535.
fn dispatch_dims(n: u32, wg: u32) -> (u32, u32) {
    let groups = n.div_ceil(wg).max(1);
    let x = groups.min(65_535);
    (x, groups.div_ceil(x))
}

#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct PyrParams {
    width: u32,
    height: u32,
    n_levels: u32,
    rows: u32,
    wide_rows: u32,
    wide_levels: u32,
    pad: [u32; 2],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct IntParams {
    n_levels: u32,
    rows: u32,
    cols: u32,
    diags: u32,
}

/// A kernel of the pyramid and the bind group it runs with.
#[derive(Debug)]
struct Bound {
    pipeline: wgpu::ComputePipeline,
    bind_group: wgpu::BindGroup,
}

/// The kernels after `to_gray`: only those a frame runs are compiled (on
/// llvmpipe each pipeline is a JIT compilation).
#[derive(Debug)]
enum Resize {
    /// `resize_rows_wide` and `_narrow` (row prefixes into the tables), the
    /// tilted tables' `tilted_anti` and `tilted_main` (cascades with tilted
    /// features) and the integral's `columns` pass (unless the target's
    /// owner finishes the tables itself).
    Rows { wide: Bound, narrow: Bound, tilted: Option<(Bound, Bound)>, columns: Option<Bound> },
    /// `resize_strips_wide` and `_narrow`: the finished sums into the
    /// cascade's strips ([`StripTarget`]).
    Strips { wide: Bound, narrow: Bound },
}

/// One dispatch of the pyramid.
struct Step<'a> {
    name: &'static str,
    pipeline: &'a wgpu::ComputePipeline,
    bind_group: &'a wgpu::BindGroup,
    dims: (u32, u32),
}

impl Step<'_> {
    fn record(&self, pass: &mut wgpu::ComputePass<'_>) {
        pass.set_pipeline(self.pipeline);
        pass.set_bind_group(0, self.bind_group, &[]);
        pass.dispatch_workgroups(self.dims.0, self.dims.1, 1);
    }
}

/// The GPU scale pyramid and integral images of frames of one size.
#[derive(Debug)]
pub struct Pyramid {
    width: u32,
    height: u32,
    levels: Vec<Level>,
    layout: Layout,
    tilted: bool,
    /// The gray frame (its own, or shared with other pyramids).
    gray: GrayFrame,
    target: IntegralTarget,
    /// `to_gray` (its bind group is made per frame).
    gray_pipeline: wgpu::ComputePipeline,
    resize: Resize,
    pyr_params: wgpu::Buffer,
}

/// Texels (of sixteen gray pixels) in a row of the gray texture, as a
/// power of two (`GRAY_ROW_LOG2` in shaders/pyramid.wgsl).
pub const GRAY_ROW_LOG2: u32 = 11;
/// Texels in a row of the gray texture.
pub const GRAY_TEXELS_PER_ROW: u32 = 1 << GRAY_ROW_LOG2;

/// The gray frame that a pyramid's kernels start from: an `Rgba32Uint`
/// texture of 16 pixels a texel, [`GRAY_TEXELS_PER_ROW`] texels a row,
/// that `to_gray` writes as a storage texture and `resize_*` sample (a
/// chunk reads the texel after its first sample's, so one texel past the
/// last pixel's is allocated). Pyramids of one frame size can share one
/// ([`Pyramid::with_target_and_gray`], a handle to the same texture), so
/// that a frame searched at several runs of levels is turned gray once
/// ([`Pyramid::encode_from_gray`]).
#[derive(Debug, Clone)]
pub struct GrayFrame {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    width: u32,
    height: u32,
}

impl GrayFrame {
    /// The gray frame of `width` x `height` frames. Errors: an empty frame,
    /// a side over 65535, or a texture past the adapter's largest 2-D one.
    pub fn new(gpu: &Gpu, width: u32, height: u32) -> Result<Self, GpuError> {
        check_frame(width, height)?;
        let texels = (u64::from(width) * u64::from(height)).div_ceil(16) + 1;
        let rows = texels.div_ceil(u64::from(GRAY_TEXELS_PER_ROW));
        let max = gpu.device().limits().max_texture_dimension_2d;
        if rows > u64::from(max) {
            return Err(input(format!(
                "a {width}x{height} gray frame needs a texture of {rows} rows of {GRAY_TEXELS_PER_ROW} texels; the adapter allows {max}"
            )));
        }
        let texture = gpu.device().create_texture(&wgpu::TextureDescriptor {
            label: Some("pyramid gray"),
            size: wgpu::Extent3d { width: GRAY_TEXELS_PER_ROW, height: rows as u32, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba32Uint,
            usage: wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        Ok(Self { texture, view, width, height })
    }

    /// The frame width it is made for.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// The frame height it is made for.
    pub fn height(&self) -> u32 {
        self.height
    }
}

/// A frame a pyramid can take: not empty, sides under 65536.
fn check_frame(width: u32, height: u32) -> Result<(), GpuError> {
    if width == 0 || height == 0 {
        return Err(input(format!("empty frame {width}x{height}")));
    }
    if width > 0xffff || height > 0xffff {
        return Err(input(format!("frame {width}x{height}: sides over 65535")));
    }
    Ok(())
}

fn storage(gpu: &Gpu, label: &str, words: u64) -> Result<wgpu::Buffer, GpuError> {
    let size = words.max(1) * 4;
    if size > gpu.device().limits().max_storage_buffer_binding_size {
        return Err(input(format!("{label}: {size} bytes exceed the adapter's storage buffer limit")));
    }
    Ok(gpu.device().create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    }))
}

/// A bind group of `pipeline`'s auto layout: whole buffers, then texture views.
fn bind(
    gpu: &Gpu,
    label: &str,
    pipeline: &wgpu::ComputePipeline,
    buffers: &[(u32, &wgpu::Buffer)],
    views: &[(u32, &wgpu::TextureView)],
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry<'_>> = buffers
        .iter()
        .map(|&(binding, b)| wgpu::BindGroupEntry { binding, resource: b.as_entire_binding() })
        .chain(views.iter().map(|&(binding, v)| wgpu::BindGroupEntry { binding, resource: wgpu::BindingResource::TextureView(v) }))
        .collect();
    gpu.device().create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &entries,
    })
}

impl Pyramid {
    /// A pyramid of `levels` (from [`cpu::levels`]) for `width` x `height`
    /// frames, with its own integral buffer packed by [`packed_offsets`].
    /// `tilted` adds the tilted tables (cascades with tilted features).
    pub fn new(gpu: &Gpu, width: u32, height: u32, levels: &[Level], tilted: bool) -> Result<Self, GpuError> {
        let (offsets, words) = packed_offsets(levels.iter().map(|l| (l.width, l.height)), tilted);
        let buffer = storage(gpu, "pyramid integrals", words)?;
        Self::with_target(gpu, width, height, levels, IntegralTarget { buffer, offsets, columns: true, strips: None }, tilted)
    }

    /// A pyramid writing its integral tables into `target` (e.g. the
    /// cascade's packed buffer, so that evaluation reads them in place).
    pub fn with_target(
        gpu: &Gpu,
        width: u32,
        height: u32,
        levels: &[Level],
        target: IntegralTarget,
        tilted: bool,
    ) -> Result<Self, GpuError> {
        Self::with_target_and_gray(gpu, levels, target, tilted, GrayFrame::new(gpu, width, height)?)
    }

    /// [`Pyramid::with_target`] for the frames of `gray` (its size), turned
    /// gray into `gray`, which other pyramids may share.
    pub fn with_target_and_gray(
        gpu: &Gpu,
        levels: &[Level],
        target: IntegralTarget,
        tilted: bool,
        gray: GrayFrame,
    ) -> Result<Self, GpuError> {
        // A GrayFrame is of a frame a pyramid can take (GrayFrame::new).
        let (width, height) = (gray.width, gray.height);
        let layout = layout(width, height, levels, &target.offsets)?;
        if let Some(st) = &target.strips {
            if tilted {
                return Err(input("the tilted tables need the row prefixes that a strip target leaves out".into()));
            }
            st.check(levels)?;
        }
        let end = target
            .offsets
            .iter()
            .zip(levels)
            .map(|(o, l)| {
                let n = integral_len(l.width, l.height) as u64;
                let t = if tilted { u64::from(o.tilted) } else { 0 };
                (u64::from(o.sum).max(u64::from(o.sqsum)).max(t)) + n
            })
            .max()
            .unwrap_or(0);
        if end * 4 > target.buffer.size() {
            return Err(input(format!("integral buffer of {} bytes, the levels need {}", target.buffer.size(), end * 4)));
        }
        // The taps in a uniform buffer where that is faster and they fit.
        let uniform_taps = gpu.report().is_software() && layout.taps.len().max(layout.ytaps.len()) <= TAP_WORDS;
        let src = crate::shaders::source("pyramid.wgsl")?;
        let src = if uniform_taps { uniform_taps_source(src)? } else { src.to_owned() };
        let src = if target.strips.is_some() && gpu.subgroup_size() == Some(STRIP_WG) { subgroup_scan_source(&src)? } else { src };
        let gray_pipeline = gpu.kernel("pyramid", &src, "to_gray")?;
        let dev = gpu.device();
        let init = |label: &str, contents: &[u8], usage: wgpu::BufferUsages| {
            dev.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
        };
        // The shaders' uniform `array<Level, MAX_LEVELS>`: padded to its size.
        let mut table_words = layout.table.clone();
        table_words.resize(MAX_LEVELS, bytemuck::Zeroable::zeroed());
        let table = init("pyramid levels table", bytemuck::cast_slice(&table_words), wgpu::BufferUsages::UNIFORM);
        let usage = if uniform_taps { wgpu::BufferUsages::UNIFORM } else { wgpu::BufferUsages::STORAGE };
        let tap_table = |label: &str, t: &[u32]| {
            let mut t = t.to_vec();
            if uniform_taps {
                t.resize(TAP_WORDS, 0);
            } else if t.is_empty() {
                t.push(0);
            }
            init(label, bytemuck::cast_slice(&t), usage)
        };
        let taps_buf = tap_table("pyramid x taps", &layout.taps);
        let ytaps_buf = tap_table("pyramid y taps", &layout.ytaps);
        let n_levels = layout.table.len() as u32;
        let pyr_params = init(
            "pyramid params",
            bytemuck::bytes_of(&PyrParams {
                width,
                height,
                n_levels,
                rows: layout.rows,
                wide_rows: layout.wide_rows,
                wide_levels: layout.wide_levels,
                pad: [0; 2],
            }),
            wgpu::BufferUsages::UNIFORM,
        );
        let ii = &target.buffer;
        let views = [(7, &gray.view)];
        // Kernel `entry` of `source` (shaders/`label`.wgsl, compiled once
        // per device) and its bind group of `buffers` (and the gray view,
        // for the resize kernels).
        let bound = |label: &str, source: &str, entry: &str, buffers: &[(u32, &wgpu::Buffer)], gray: bool| -> Result<Bound, GpuError> {
            let pipeline = gpu.kernel(label, source, entry)?;
            let bind_group = gpu.scoped(|| bind(gpu, &format!("{label} {entry}"), &pipeline, buffers, if gray { &views } else { &[] }))?;
            Ok(Bound { pipeline, bind_group })
        };
        let resize = match target.strips.as_ref() {
            Some(st) => {
                // resize_strips_*: each level's strip geometry, and a row
                // prefix per table row.
                let mut geo: Vec<u32> = st.geometry.iter().flatten().copied().collect();
                geo.resize(MAX_LEVELS * 4, 0);
                let geo = init("pyramid strip geometry", bytemuck::cast_slice(&geo), wgpu::BufferUsages::UNIFORM);
                let carries = dev.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("pyramid strip row carries"),
                    size: u64::from(layout.rows).max(1) * 8,
                    usage: wgpu::BufferUsages::STORAGE,
                    mapped_at_creation: false,
                });
                let b = [
                    (0, &pyr_params),
                    (3, &table),
                    (4, &taps_buf),
                    (6, &ytaps_buf),
                    (9, &st.sums),
                    (10, &st.squares),
                    (11, &geo),
                    (12, &carries),
                ];
                Resize::Strips { wide: bound("pyramid", &src, "resize_strips_wide", &b, true)?, narrow: bound("pyramid", &src, "resize_strips_narrow", &b, true)? }
            }
            None => {
                let buffers = [(0, &pyr_params), (3, &table), (4, &taps_buf), (6, &ytaps_buf), (8, ii)];
                let int_params = init(
                    "integral params",
                    bytemuck::bytes_of(&IntParams { n_levels, rows: layout.rows, cols: layout.cols, diags: layout.diags }),
                    wgpu::BufferUsages::UNIFORM,
                );
                let ints = [(0, &int_params), (1, &table), (3, ii)];
                let im = crate::shaders::source("integral.wgsl")?;
                let tilted_k = if tilted {
                    Some((bound("integral", im, "tilted_anti", &ints, false)?, bound("integral", im, "tilted_main", &ints, false)?))
                } else {
                    None
                };
                let columns = if target.columns { Some(bound("integral", im, "columns", &ints, false)?) } else { None };
                Resize::Rows {
                    wide: bound("pyramid", &src, "resize_rows_wide", &buffers, true)?,
                    narrow: bound("pyramid", &src, "resize_rows_narrow", &buffers, true)?,
                    tilted: tilted_k,
                    columns,
                }
            }
        };
        tracing::debug!(width, height, levels = levels.len(), "pyramid planned");
        Ok(Self {
            width,
            height,
            levels: levels.to_vec(),
            layout,
            tilted,
            gray,
            target,
            gray_pipeline,
            resize,
            pyr_params,
        })
    }

    /// Records gray, resize and integrals of every level for `frame` into
    /// `encoder` (one compute pass). Nothing is submitted or read back.
    pub fn encode(&self, gpu: &Gpu, encoder: &mut wgpu::CommandEncoder, frame: &GpuFrame) -> Result<(), GpuError> {
        let gray_bg = self.gray_bind_group(gpu, frame)?;
        self.record(encoder, Some(&gray_bg));
        Ok(())
    }

    /// [`Pyramid::encode`] without the gray step: resize and integrals from
    /// the gray frame as it is, for a pyramid sharing it with one that
    /// turned the frame gray before, in this submission or an earlier one
    /// ([`Pyramid::with_target_and_gray`]).
    pub fn encode_from_gray(&self, encoder: &mut wgpu::CommandEncoder) {
        self.record(encoder, None);
    }

    fn record(&self, encoder: &mut wgpu::CommandEncoder, gray_bg: Option<&wgpu::BindGroup>) {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("pyramid"), timestamp_writes: None });
        for step in self.steps(gray_bg) {
            step.record(&mut pass);
        }
    }

    /// Runs each kernel of [`Pyramid::encode`] in a submission of its own
    /// and waits for it: `(kernel, milliseconds of wall time)`, for profiling
    /// (on a software adapter the wall time is the kernel's time).
    pub fn profile(&self, gpu: &Gpu, frame: &GpuFrame) -> Result<Vec<(&'static str, f64)>, GpuError> {
        let gray_bg = self.gray_bind_group(gpu, frame)?;
        gpu.wait()?;
        let mut out = Vec::new();
        for step in self.steps(Some(&gray_bg)) {
            let t = std::time::Instant::now();
            let mut enc = gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(step.name) });
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(step.name), timestamp_writes: None });
                step.record(&mut pass);
            }
            gpu.scoped(|| gpu.queue().submit(Some(enc.finish())))?;
            gpu.wait()?;
            out.push((step.name, t.elapsed().as_secs_f64() * 1e3));
        }
        Ok(out)
    }

    fn gray_bind_group(&self, gpu: &Gpu, frame: &GpuFrame) -> Result<wgpu::BindGroup, GpuError> {
        if frame.width() != self.width || frame.height() != self.height {
            return Err(input(format!(
                "frame {}x{} for a pyramid planned for {}x{}",
                frame.width(),
                frame.height(),
                self.width,
                self.height
            )));
        }
        gpu.scoped(|| {
            let views = [(1, frame.view()), (2, &self.gray.view)];
            bind(gpu, "pyramid gray", &self.gray_pipeline, &[(0, &self.pyr_params)], &views)
        })
    }

    /// The dispatches of one frame, in order (the gray step where its bind
    /// group is given).
    fn steps<'a>(&'a self, gray_bg: Option<&'a wgpu::BindGroup>) -> Vec<Step<'a>> {
        let mut out: Vec<Step<'a>> = gray_bg
            .map(|bind_group| Step {
                name: "gray",
                pipeline: &self.gray_pipeline,
                bind_group,
                dims: dispatch_dims((self.width * self.height).div_ceil(16), 256),
            })
            .into_iter()
            .collect();
        if self.levels.is_empty() {
            return out;
        }
        let lay = &self.layout;
        let step = |name, k: &'a Bound, dims| Step { name, pipeline: &k.pipeline, bind_group: &k.bind_group, dims };
        match &self.resize {
            // The resize and the cascade's tiled sums: a workgroup a level.
            Resize::Strips { wide, narrow } => {
                let n = lay.table.len() as u32;
                if lay.wide_levels > 0 {
                    out.push(step("resize + strips (chunks of 4)", wide, (lay.wide_levels, 1)));
                }
                if n > lay.wide_levels {
                    out.push(step("resize + strips (pixel by pixel)", narrow, (n - lay.wide_levels, 1)));
                }
            }
            // The resize and the integral rows: one invocation per table
            // row; then the tilted tables and the columns.
            Resize::Rows { wide, narrow, tilted, columns } => {
                if lay.wide_rows > 0 {
                    out.push(step("resize + rows (chunks of 4)", wide, dispatch_dims(lay.wide_rows, 64)));
                }
                if lay.rows > lay.wide_rows {
                    out.push(step("resize + rows (pixel by pixel)", narrow, dispatch_dims(lay.rows - lay.wide_rows, 64)));
                }
                if let Some((anti, main)) = tilted {
                    out.push(step("tilted anti", anti, dispatch_dims(lay.diags, 64)));
                    out.push(step("tilted main", main, dispatch_dims(lay.diags, 64)));
                }
                if let Some(columns) = columns {
                    out.push(step("integral columns", columns, dispatch_dims(lay.cols, 64)));
                }
            }
        }
        out
    }

    /// Submits [`Pyramid::encode`] for `frame` on its own and waits: a
    /// convenience for tests and benchmarks.
    pub fn run(&self, gpu: &Gpu, frame: &GpuFrame) -> Result<(), GpuError> {
        let mut enc = gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("pyramid") });
        self.encode(gpu, &mut enc, frame)?;
        gpu.scoped(|| gpu.queue().submit(Some(enc.finish())))?;
        gpu.wait()
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// The levels, in the order of the table (smallest scale first).
    pub fn levels(&self) -> &[Level] {
        &self.levels
    }

    /// Whether the pyramid writes the cascade's tiled sums (a strip
    /// target) rather than the tables' sums and squared sums.
    pub fn writes_strips(&self) -> bool {
        matches!(self.resize, Resize::Strips { .. })
    }

    /// Whether the tilted tables are computed.
    pub fn has_tilted(&self) -> bool {
        self.tilted
    }

    /// The integral buffer and each level's offsets.
    pub fn target(&self) -> &IntegralTarget {
        &self.target
    }

    fn level(&self, l: usize) -> Result<&LevelGpu, GpuError> {
        self.layout.table.get(l).ok_or_else(|| input(format!("level {l} of {}", self.layout.table.len())))
    }

    /// The table rows that `resize_rows_wide` takes, and all of them
    /// (tests: both kernels must be covered).
    pub fn wide_rows(&self) -> (u32, u32) {
        (self.layout.wide_rows, self.layout.rows)
    }

    /// Reads the gray frame back (tests, debugging).
    pub fn read_gray(&self, gpu: &Gpu) -> Result<Vec<u8>, GpuError> {
        let n = (self.width * self.height) as usize;
        let size = self.gray.texture.size();
        let row_bytes = GRAY_TEXELS_PER_ROW * 16;
        let buffer = storage(gpu, "pyramid gray readback", u64::from(size.height) * u64::from(GRAY_TEXELS_PER_ROW) * 4)?;
        gpu.scoped(|| {
            let mut enc = gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("read gray") });
            enc.copy_texture_to_buffer(
                self.gray.texture.as_image_copy(),
                wgpu::TexelCopyBufferInfo {
                    buffer: &buffer,
                    layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row_bytes), rows_per_image: None },
                },
                size,
            );
            gpu.queue().submit(Some(enc.finish()));
        })?;
        let bytes = gpu.read_buffer(&buffer, 0, (n.div_ceil(4) * 4) as u64)?;
        Ok(bytes[..n].to_vec())
    }

    /// Reads level `l`'s tables back (tests, debugging).
    pub fn read_tables(&self, gpu: &Gpu, l: usize) -> Result<Tables, GpuError> {
        let lv = *self.level(l)?;
        let n = integral_len(lv.width, lv.height) as u64 * 4;
        let read = |off: u32| -> Result<Vec<u32>, GpuError> {
            Ok(bytemuck::pod_collect_to_vec(&gpu.read_buffer(&self.target.buffer, u64::from(off) * 4, n)?))
        };
        let tilted = if self.tilted { Some(read(lv.tilt_off)?) } else { None };
        Ok(Tables { sum: read(lv.sum_off)?, sqsum: read(lv.sq_off)?, tilted })
    }
}

/// One level's integral tables read back by [`Pyramid::read_tables`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Tables {
    pub sum: Vec<u32>,
    pub sqsum: Vec<u32>,
    /// `None` unless the pyramid computes tilted tables.
    pub tilted: Option<Vec<u32>>,
}
