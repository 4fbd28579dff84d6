//! The cascade on the GPU (`shaders/cascade.wgsl`): one pass evaluates the
//! variance test and stage 0 on every grid window of every layer, one pass
//! per grid row replays OpenCV's scan order (the skip after a stage-0
//! failure) and appends the visited survivors to a list, then groups of
//! stages run on the survivors only, each through `dispatch_workgroups_
//! indirect` sized by the previous group's atomic count. All passes of a
//! frame go in one submission; only the final candidate list is read back.
//!
//! The shader is specialised per cascade (its kind as constants), and each pass reads its stages from a uniform
//! buffer of its own ([`stage_words`], [`uniform_stage_groups`]): every
//! invocation of a pass is at the same stage and tree (only the nodes of
//! multi-node trees and the leaf differ), which GPUs' constant caches
//! broadcast, and on llvmpipe a
//! uniform read is a gather where a storage read is a per-lane loop
//! (`cargo run --release -p marionette-engine --example load_costs`).

use wgpu::util::DeviceExt;

use super::cpu::LayerImages;
use super::{Cascade, CascadeError, DetectParams, FeatureKind, Rect, ScaleLevel, SkinGate, scale_levels, to_fixed};
use crate::pyramid::{GrayFrame, IntegralTarget, Pyramid, TableOffsets};
use super::tiles::{
    CoopReduce, IntegralSpace, TILE_BYTES, TileGate, TiledInputs, TiledPipes, TiledPlan, TiledSource, phase_budget, tile_layout, tile_phases, tiled_source, tiles_fit,
};
use crate::skin::{Skin, SkinMask};
use crate::{Gpu, GpuError, GpuFrame};

const WG: u32 = 64;
/// Plans of other sets of levels a [`GpuCascade`] keeps (see its `spare`).
pub const SPARE_PLANS: usize = 3;

/// Largest layer side the packed survivor entries hold (12 bits each).
const MAX_SIDE: u32 = 4095;

/// Word offsets of one layer's integral images in the packed buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LayerOffsets {
    pub sum: u32,
    pub sqsum: u32,
    pub tilted: u32,
    /// Integral row stride (layer width + 1).
    pub stride: u32,
}

/// Where each layer's integral images go in one packed `u32` buffer: for each
/// layer its sum, then its squared sum (LBP cascades do not read it, but the
/// GPU pyramid writes it), then (tilted features) its tilted sum, each
/// `(w + 1) * (h + 1)` words ([`crate::pyramid::packed_offsets`]). Returns the
/// offsets and the total word count.
pub fn pack_layout(cascade: &Cascade, levels: &[ScaleLevel]) -> (Vec<LayerOffsets>, u64) {
    let (tables, words) = crate::pyramid::packed_offsets(levels.iter().map(|l| (l.width, l.height)), cascade.has_tilted);
    let out = tables
        .iter()
        .zip(levels)
        .map(|(t, l)| LayerOffsets { sum: t.sum, sqsum: t.sqsum, tilted: t.tilted, stride: l.width + 1 })
        .collect();
    (out, words)
}

/// The pyramid level of a cascade layer (the same sizes and scale).
pub fn pyramid_level(l: &ScaleLevel) -> crate::pyramid::cpu::Level {
    crate::pyramid::cpu::Level {
        scale: l.scale,
        width: l.width,
        height: l.height,
        window_width: l.win_width,
        window_height: l.win_height,
        step: l.ystep,
    }
}

/// Words of one uniform buffer of cascade data: the shader's
/// `array<vec4<u32>, 4096>` (64 KiB, the uniform binding limit).
pub const UNIFORM_WORDS: usize = 16384;

/// Stages `from..to` of the cascade as the shader reads them (the header
/// constants in `cascade.wgsl`): the header (kind, variance limit, norm
/// rect, section offsets, `from`), then those stages' records, and only the
/// trees, nodes, leaves, features and LBP subsets they use, renumbered.
/// Each stage group of [`GpuCascade`] reads its own, from a uniform buffer.
pub fn stage_words(c: &Cascade, from: usize, to: usize) -> Vec<u32> {
    let mut w = vec![0u32; 16];
    w[0] = u32::from(c.kind == FeatureKind::Lbp);
    w[1] = c.stages.len() as u32;
    w[2] = c.flat_limit as u32;
    w[3] = (c.flat_limit >> 32) as u32;
    let nr = c.norm_rect();
    for k in 0..4 {
        w[4 + k] = nr[k] as u32;
    }
    w[14] = from as u32;
    let stages = c.stages.get(from..to).unwrap_or_default();
    // The trees of these stages, and their nodes and leaves, are contiguous.
    let (t0, t1) = match (stages.first(), stages.last()) {
        (Some(a), Some(b)) => (a.first_tree as usize, (b.first_tree + b.ntrees) as usize),
        _ => (0, 0),
    };
    let trees = c.trees.get(t0..t1).unwrap_or_default();
    let (n0, n1) = trees.iter().fold((usize::MAX, 0), |(lo, hi), t| {
        (lo.min(t.first_node as usize), hi.max((t.first_node + t.node_count) as usize))
    });
    let n0 = n0.min(n1);
    let (l0, l1) = trees.iter().fold((usize::MAX, 0), |(lo, hi), t| {
        (lo.min(t.first_leaf as usize), hi.max((t.first_leaf + t.node_count + 1) as usize))
    });
    let l0 = l0.min(l1);
    let nodes = c.nodes.get(n0..n1).unwrap_or_default();
    // Features and subsets are renumbered in order of first use.
    let mut feats: Vec<u32> = Vec::new();
    let mut feat_of = std::collections::HashMap::new();
    for n in nodes {
        feat_of.entry(n.feature).or_insert_with(|| {
            feats.push(n.feature);
            feats.len() as u32 - 1
        });
    }
    w[8] = w.len() as u32;
    let compact = compact_stumps(c);
    let trees_of = |s: &super::Stage| c.trees.get(s.first_tree as usize..(s.first_tree + s.ntrees) as usize).unwrap_or_default();
    // Whether tree t of a compact cascade is a stump of three rects.
    let three = |t: &super::Tree| {
        c.nodes.get(t.first_node as usize).and_then(|n| c.haar.get(n.feature as usize)).is_some_and(|f| f.weights[2] != 0.0)
    };
    for (si, s) in stages.iter().enumerate() {
        let t = c.stage_threshold_fixed(from + si);
        // Compact records: the stage's stumps of three rects counted in the
        // high half (they come last, see below).
        let n3 = if compact { trees_of(s).iter().filter(|t| three(t)).count() } else { 0 };
        w.extend([s.first_tree - t0 as u32, s.ntrees | (n3 as u32) << 16, t as u32, (t >> 32) as u32]);
    }
    if compact {
        // One record of COMPACT_WORDS a tree (see `compact_stumps`) in
        // place of the tree, node, leaf and feature sections, whose header
        // words 9..13 hold the weight table instead.
        let weights = compact_weights(c);
        for (k, wt) in weights.iter().enumerate() {
            w[9 + k] = wt.to_bits();
        }
        w[15] = w.len() as u32;
        // Each stage's stumps of two rects first, then those of three: a
        // cooperative phase (cascade.wgsl `coop_stage`) reads the third
        // rect of the latter only. The stage sum is exact, so its order
        // does not matter.
        let ordered = stages.iter().flat_map(|s| {
            let ts = trees_of(s);
            ts.iter().filter(|t| !three(t)).chain(ts.iter().filter(|t| three(t)))
        });
        for t in ordered {
            // A loaded cascade's indices are valid (the parser checks them).
            let Some(n) = c.nodes.get(t.first_node as usize) else { continue };
            let Some(f) = c.haar.get(n.feature as usize) else { continue };
            let leaf = |idx: i32| c.leaves.get((t.first_leaf as i32 - idx) as usize).copied().unwrap_or(0.0);
            w.push(n.threshold.to_bits());
            for (r, wt) in f.rects.iter().zip(f.weights) {
                let p = |v: i32| (v as u32) & 0x7f;
                // A rect of weight 0 is empty (`compact_stumps`): any weight
                // times its zero sum adds a zero.
                let k = weights.iter().position(|x| x.to_bits() == wt.to_bits()).unwrap_or(0) as u32;
                w.push(p(r[0]) | p(r[1]) << 7 | p(r[2]) << 14 | p(r[3]) << 21 | u32::from(f.tilted) << 28 | k << 29);
            }
            w.extend([leaf(n.left).to_bits(), leaf(n.right).to_bits()]);
        }
        return w;
    }
    w[9] = w.len() as u32;
    for t in trees {
        w.extend([t.first_node - n0 as u32, t.first_leaf - l0 as u32]);
    }
    w[10] = w.len() as u32;
    for (k, n) in nodes.iter().enumerate() {
        let second = if c.kind == FeatureKind::Lbp { k as u32 } else { n.threshold.to_bits() };
        w.extend([feat_of.get(&n.feature).copied().unwrap_or_default(), second, n.left as u32, n.right as u32]);
    }
    w[11] = w.len() as u32;
    for &l in c.leaves.get(l0..l1).unwrap_or_default() {
        let f = to_fixed(l);
        w.extend([f as u32, (f >> 32) as u32]);
    }
    w[12] = w.len() as u32;
    match c.kind {
        FeatureKind::Haar => {
            for &fi in &feats {
                let Some(f) = c.haar.get(fi as usize) else { continue };
                for r in &f.rects {
                    w.extend(r.iter().map(|&v| v as u32));
                }
                w.extend(f.weights.iter().map(|v| v.to_bits()));
                w.push(u32::from(f.tilted));
            }
        }
        FeatureKind::Lbp => {
            for &fi in &feats {
                let Some(r) = c.lbp.get(fi as usize) else { continue };
                w.extend(r.iter().map(|&v| v as u32));
            }
        }
    }
    w[13] = w.len() as u32;
    // LBP subsets (8 words a node): this group's nodes, in node order.
    if c.kind == FeatureKind::Lbp {
        for n in nodes {
            let s = n.subset as usize;
            w.extend(c.subsets.get(s..s + 8).unwrap_or_default().iter().map(|&v| v as u32));
        }
    }
    w
}

/// `cascade.wgsl` specialised for `cascade`: its shape constants
/// ([`shape_consts`]).
pub fn shader_source(cascade: &Cascade) -> Result<String, GpuError> {
    let src = crate::shaders::ALL
        .iter()
        .find(|(n, _)| *n == "cascade.wgsl")
        .map(|(_, s)| *s)
        .ok_or_else(|| GpuError::Shader { label: "cascade".into(), message: "cascade.wgsl not registered".into() })?;
    replace_block(src, "CASCADE SHAPE", &shape_consts(cascade))
}

/// Words of one stump record of a compact cascade ([`compact_stumps`]).
pub const COMPACT_WORDS: usize = 6;

/// True when the stages of `c` go to the shader as compact stump records:
/// a Haar cascade of stumps whose rect numbers all fit 7 bits, with at most
/// four distinct non-zero rect weights (every opencv-data cascade has
/// -1, 2, 3 and at most 9), rects of weight 0 empty, and every leaf exact in
/// fixed point ([`to_fixed`]) and under 2^23. A record is the threshold,
/// the three rects (x | y << 7 | w << 14 | h << 21 | tilted << 28 | weight
/// << 29, the weight an index into the header's table) and the left and
/// right leaves as f32, which the shader turns into fixed point with a
/// shift: 6 words where the general sections take 26, and llvmpipe reads
/// each word of the stage loop with an 8-lane gather.
pub fn compact_stumps(c: &Cascade) -> bool {
    let exact = |v: f32| v.abs() < 8_388_608.0 && to_fixed(v) as f64 == f64::from(v) * f64::from(super::FIXED_SHIFT).exp2();
    c.kind == FeatureKind::Haar
        && c.is_stump_based()
        && c.nodes.iter().all(|n| n.left <= 0 && n.right <= 0)
        && c.haar.iter().all(|f| f.rects.iter().flatten().all(|&v| (0..128).contains(&v)))
        && c.haar.iter().all(|f| f.rects.iter().zip(f.weights).all(|(r, wt)| wt != 0.0 || r[2] == 0 || r[3] == 0))
        && compact_weights(c).len() <= 4
        && c.leaves.iter().all(|&v| exact(v))
}

/// The distinct non-zero rect weights of `c`, in order of first use (a
/// compact record indexes them).
pub fn compact_weights(c: &Cascade) -> Vec<f32> {
    let mut out: Vec<f32> = Vec::new();
    for &wt in c.haar.iter().flat_map(|f| f.weights.iter()) {
        if wt != 0.0 && !out.iter().any(|&x| x.to_bits() == wt.to_bits()) {
            out.push(wt);
        }
    }
    out
}

/// The `CASCADE SHAPE` constants of `cascade.wgsl` for `cascade`.
pub fn shape_consts(c: &Cascade) -> String {
    format!(
        "const LBP: bool = {};\nconst TILTED: bool = {};\nconst STUMPS: bool = {};\nconst COMPACT: bool = {};\n",
        c.kind == FeatureKind::Lbp,
        c.kind == FeatureKind::Haar && c.has_tilted,
        c.is_stump_based(),
        compact_stumps(c)
    )
}

/// `src` with the text between `// {name} BEGIN` and `// {name} END` replaced.
pub(super) fn replace_block(src: &str, name: &str, with: &str) -> Result<String, GpuError> {
    let bad = || GpuError::Shader { label: "cascade".into(), message: format!("{name} markers missing") };
    let (b, e) = (format!("// {name} BEGIN"), format!("// {name} END"));
    let begin = src.find(&b).ok_or_else(bad)? + b.len();
    let end = src.find(&e).ok_or_else(bad)?;
    Ok(format!("{}\n{with}{}", &src[..begin], &src[end..]))
}

/// `src` with the variance factor as OpenCV computes it,
/// `(float)(1 / sqrt((double)n))` ([`super::cpu::rsqrt_f32`], what the CPU
/// twin computes), in f64, instead of the shader's exact integer search for
/// the correctly rounded float (the same float except where OpenCV's double
/// rounding differs, which no test has met). For CPU adapters with
/// `SHADER_F64`: on llvmpipe the search's two 96-bit midpoint tests were
/// about a quarter of the tiled first pass; on a GPU f64 is slow or absent.
pub fn f64_rsqrt_source(src: &str) -> Result<String, GpuError> {
    replace_block(
        src,
        "RSQRT",
        "fn rsqrt_rn(n: vec2<u32>) -> f32 {\n    let nd = f64(n.y) * 4294967296.0lf + f64(n.x);\n    return f32(1.0lf / sqrt(nd));\n}\n",
    )
}

/// [`stage_groups`], each group cut further where its data
/// ([`stage_words`]) would not fit one uniform buffer. Fails for a stage
/// that does not fit alone.
pub fn uniform_stage_groups(c: &Cascade) -> Result<Vec<(u32, u32)>, CascadeError> {
    let fits = |from: u32, to: u32| stage_words(c, from as usize, to as usize).len() <= UNIFORM_WORDS;
    let mut out = Vec::new();
    for (from, to) in std::iter::once((0, 1.min(c.stages.len() as u32))).chain(stage_groups(c.stages.len() as u32)) {
        let mut a = from;
        while a < to {
            let mut b = a + 1;
            if !fits(a, b) {
                return Err(GpuError::Input {
                    kernel: "cascade",
                    reason: format!(
                        "{}: stage {a} needs {} words of uniform data, more than one uniform buffer ({UNIFORM_WORDS}) holds",
                        c.source,
                        stage_words(c, a as usize, b as usize).len()
                    ),
                }
                .into());
            }
            while b < to && fits(a, b + 1) {
                b += 1;
            }
            out.push((a, b));
            a = b;
        }
    }
    Ok(out)
}

/// How stages are grouped between compactions: stage 0 runs on every
/// window, then groups that grow as the survivors thin out.
pub fn stage_groups(nstages: u32) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    let mut from = 1;
    let mut len = 1;
    while from < nstages {
        let to = (from + len).min(nstages);
        out.push((from, to));
        from = to;
        len *= 2;
    }
    out
}

/// The shader's `Params` (see `cascade.wgsl`).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct Params {
    pub stage_from: u32,
    pub stage_to: u32,
    pub count_in: u32,
    pub count_out: u32,
    pub capacity: u32,
    pub args_slot: u32,
    pub skin_min: u32,
    pub out_global: u32,
    pub layer: u32,
    pub tx0: u32,
    pub ty0: u32,
    pub c0: u32,
    pub r0: u32,
    pub gc: u32,
    pub gr: u32,
    pub list_base: u32,
    pub tile_cap: u32,
    pub n_tiles: u32,
    pub tile_base: u32,
    pub band_sum: u32,
    pub band_sq: u32,
    pub _pad: [u32; 3],
}

/// Buffers sized for one frame geometry.
#[derive(Debug)]
struct Plan {
    key: Vec<(u32, u32, u32)>,
    ii: wgpu::Buffer,
    offsets: Vec<LayerOffsets>,
    total_windows: u32,
    total_rows: u32,
    lists: [wgpu::Buffer; 2],
    counts: wgpu::Buffer,
    args: wgpu::Buffer,
    capacity: u32,
    /// The storage path's bindings ([`IntegralSpace::Storage`]).
    storage: Option<StoragePlan>,
    /// The tiled passes' bindings ([`IntegralSpace::Tiles`]).
    tiled: Option<TiledPlan>,
}

/// The storage path's pipelines.
#[derive(Debug)]
struct StoragePipes {
    first: wgpu::ComputePipeline,
    scan: wgpu::ComputePipeline,
    stages: wgpu::ComputePipeline,
    prepare: wgpu::ComputePipeline,
}

/// The storage path's bind groups for one plan.
#[derive(Debug)]
struct StoragePlan {
    first_bg: wgpu::BindGroup,
    /// `first_skin`'s bind group (with the gate's skin integral), when gated.
    first_skin_bg: Option<wgpu::BindGroup>,
    scan_bg: wgpu::BindGroup,
    /// (prepare, stages) bind groups of each stage group.
    group_bgs: Vec<(wgpu::BindGroup, wgpu::BindGroup)>,
}

/// What [`GpuCascade::profile_rgb`] measured.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Profile {
    /// `(step, wall milliseconds)` in execution order.
    pub steps: Vec<(String, f64)>,
    /// Windows alive after stage 0 (as the scan visits them), then after each
    /// stage group.
    pub survivors: Vec<u32>,
}

/// A cascade resident on the GPU with its pipelines.
#[derive(Debug)]
pub struct GpuCascade {
    cascade: Cascade,
    /// Each stage group's cascade data ([`stage_words`]) in a uniform
    /// buffer of its own: stage 0 (for `first`), then each of `groups`.
    words: Vec<wgpu::Buffer>,
    /// The specialised shader (kept for the skin gate's pipeline).
    module: wgpu::ShaderModule,
    /// The storage path's pipelines ([`IntegralSpace::Storage`]).
    storage: Option<StoragePipes>,
    groups: Vec<(u32, u32)>,
    /// Milliseconds spent compiling the (specialised) shader and pipelines.
    compile_ms: f64,
    plan: Option<Plan>,
    /// The GPU pyramid writing into the plan's integral buffer (rebuilt with
    /// the plan).
    pyramid: Option<Pyramid>,
    /// The plans (and pyramids) of the last other sets of levels, most
    /// recent first, at most `spare_plans` ([`SPARE_PLANS`] unless set): a
    /// split detection's workers search several runs of levels a frame,
    /// and a plan costs about 35 ms to make (640x480, lavapipe).
    spare: Vec<(Plan, Option<Pyramid>)>,
    spare_plans: usize,
    /// The RGB frame of [`GpuCascade::detect_raw_rgb`] (rebuilt on a size change).
    frame: Option<GpuFrame>,
    /// The gray frame that every pyramid of this cascade shares (remade,
    /// and the pyramids with it, on a change of frame size).
    gray: Option<GrayFrame>,
    /// The caller's number of the frame whose upload and gray frame are
    /// current, after a [`GpuCascade::detect_raw_rgb_levels_of_frame`];
    /// any other use of the pyramid clears it.
    frame_seq: Option<u64>,
    /// The fast mode's skin gate, when set ([`GpuCascade::set_skin_gate`]).
    gate: Option<Gate>,
    space: IntegralSpace,
    /// The tiled pipelines ([`IntegralSpace::Tiles`]).
    tiled: Option<TiledPipes>,
}

/// The skin gate's kernels and its mask (made for the frame size of the plan).
#[derive(Debug)]
struct Gate {
    params: SkinGate,
    skin: Skin,
    pipes: GatePipes,
    mask: Option<SkinMask>,
}

/// The gate's passes: `first_skin` on the storage path, the tiled gate.
#[derive(Debug)]
enum GatePipes {
    Storage(wgpu::ComputePipeline),
    Tiles(TileGate),
}

/// The scan pass: OpenCV's scan order over the first pass's flags.
fn record_scan(pass: &mut wgpu::ComputePass<'_>, pipes: &StoragePipes, sp: &StoragePlan, plan: &Plan) {
    let (x, y) = dims(plan.total_rows);
    pass.set_pipeline(&pipes.scan);
    pass.set_bind_group(0, &sp.scan_bg, &[]);
    pass.dispatch_workgroups(x, y, 1);
}

/// Stage group `g`: its indirect arguments from the survivor count, then
/// its stages on the survivors.
fn record_group(pass: &mut wgpu::ComputePass<'_>, pipes: &StoragePipes, sp: &StoragePlan, plan: &Plan, g: usize) {
    let Some((prep_bg, stage_bg)) = sp.group_bgs.get(g) else { return };
    pass.set_pipeline(&pipes.prepare);
    pass.set_bind_group(0, prep_bg, &[]);
    pass.dispatch_workgroups(1, 1, 1);
    pass.set_pipeline(&pipes.stages);
    pass.set_bind_group(0, stage_bg, &[]);
    pass.dispatch_workgroups_indirect(&plan.args, 12 * g as u64);
}

/// The first pass (`first` or `first_skin`) over every grid window.
fn record_first(pass: &mut wgpu::ComputePass<'_>, pipeline: &wgpu::ComputePipeline, bind: &wgpu::BindGroup, plan: &Plan) {
    let (x, y) = dims(plan.total_windows);
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, bind, &[]);
    pass.dispatch_workgroups(x, y, 1);
}

pub(super) fn dims(n: u32) -> (u32, u32) {
    let groups = n.div_ceil(WG).max(1);
    let x = groups.min(65535);
    (x, groups.div_ceil(x))
}

impl GpuCascade {
    /// The cascade on `gpu`, reading the integral images from where the
    /// adapter reads them fastest ([`IntegralSpace::for_adapter`]).
    pub fn new(gpu: &Gpu, cascade: &Cascade) -> Result<Self, CascadeError> {
        Self::with_space(gpu, cascade, IntegralSpace::for_adapter(gpu, cascade))
    }

    /// The cascade on `gpu` with its integral images read from `space`
    /// (both give the same candidates). Tiles need a cascade that
    /// [`tiles_fit`].
    pub fn with_space(gpu: &Gpu, cascade: &Cascade, space: IntegralSpace) -> Result<Self, CascadeError> {
        if space == IntegralSpace::Tiles && !tiles_fit(cascade) {
            return Err(GpuError::Input {
                kernel: "cascade",
                reason: format!("{}: its window or features do not fit a uniform tile", cascade.source),
            }
            .into());
        }
        // Stage 0 (for `first`), then the groups of the `stages` passes.
        let mut all_groups = uniform_stage_groups(cascade)?;
        if all_groups.is_empty() {
            return Err(CascadeError::Params(format!("{}: a cascade without stages", cascade.source)));
        }
        let groups = all_groups.split_off(1.min(all_groups.len()));
        let phases = tile_phases(groups.len(), phase_budget(gpu));
        let tiled = match space {
            IntegralSpace::Storage => TiledSource { src: shader_source(cascade)?, bound: Vec::new(), windows: Vec::new() },
            IntegralSpace::Tiles => {
                let reduce = CoopReduce::for_gpu(gpu);
                tracing::debug!(?reduce, "cascade: the cooperative phases' reduction");
                tiled_source(cascade, &shader_source(cascade)?, &groups, &phases, reduce)?
            }
        };
        // The context asks for SHADER_F64 on CPU adapters only.
        let tiled = if gpu.device().features().contains(wgpu::Features::SHADER_F64) {
            TiledSource { src: f64_rsqrt_source(&tiled.src)?, ..tiled }
        } else {
            tiled
        };
        let src = &tiled.src;
        let t = std::time::Instant::now();
        let module = gpu.shader("cascade", src)?;
        let (storage, tiled) = match space {
            IntegralSpace::Storage => (
                Some(StoragePipes {
                    first: gpu.compute_pipeline("cascade first", &module, "first")?,
                    scan: gpu.compute_pipeline("cascade scan", &module, "scan")?,
                    stages: gpu.compute_pipeline("cascade stages", &module, "stages")?,
                    prepare: gpu.compute_pipeline("cascade prepare", &module, "prepare")?,
                }),
                None,
            ),
            IntegralSpace::Tiles => (None, Some(TiledPipes::new(gpu, &module, phases, tiled.bound, &tiled.windows)?)),
        };
        let words = all_groups
            .iter()
            .chain(&groups)
            .map(|&(from, to)| {
                let mut w = stage_words(cascade, from as usize, to as usize);
                w.resize(UNIFORM_WORDS, 0);
                gpu.device().create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("cascade words"),
                    contents: bytemuck::cast_slice(&w),
                    usage: wgpu::BufferUsages::UNIFORM,
                })
            })
            .collect::<Vec<_>>();
        Ok(Self {
            cascade: cascade.clone(),
            words,
            storage,
            compile_ms: t.elapsed().as_secs_f64() * 1e3,
            module,
            groups,
            plan: None,
            spare: Vec::new(),
            spare_plans: SPARE_PLANS,
            pyramid: None,
            frame: None,
            gray: None,
            frame_seq: None,
            gate: None,
            space,
            tiled,
        })
    }

    /// Where the passes read the integral images from.
    pub fn space(&self) -> IntegralSpace {
        self.space
    }

    /// Turns the fast mode's skin gate on (or off with `None`): windows with
    /// less skin than `gate.min_fraction` are rejected before stage 0. The
    /// skin kernel runs on the frame first, in the same submission. Applies
    /// to [`GpuCascade::detect_raw_frame`] and [`GpuCascade::detect_raw_rgb`].
    pub fn set_skin_gate(&mut self, gpu: &Gpu, gate: Option<SkinGate>) -> Result<(), CascadeError> {
        self.plan = None;
        self.pyramid = None;
        self.spare.clear();
        self.gate = match (gate, self.gate.take()) {
            (None, _) => None,
            (Some(params), Some(g)) => Some(Gate { params, mask: None, ..g }),
            (Some(params), None) => {
                let pipes = match self.space {
                    IntegralSpace::Tiles => GatePipes::Tiles(TileGate::new(gpu, &self.module)?),
                    IntegralSpace::Storage => {
                        GatePipes::Storage(gpu.compute_pipeline("cascade first_skin", &self.module, "first_skin")?)
                    }
                };
                Some(Gate { params, skin: Skin::new(gpu)?, pipes, mask: None })
            }
        };
        Ok(())
    }

    /// The skin gate in use.
    pub fn skin_gate(&self) -> Option<&SkinGate> {
        self.gate.as_ref().map(|g| &g.params)
    }


    pub fn cascade(&self) -> &Cascade {
        &self.cascade
    }

    /// Milliseconds [`GpuCascade::new`] spent compiling the shader.
    pub fn compile_ms(&self) -> f64 {
        self.compile_ms
    }

    /// Keeps the plans (buffers and bind groups, and their pyramids) of up
    /// to `n` other runs of levels besides the one in use
    /// ([`SPARE_PLANS`] by default): a caller that searches `n + 1` runs in
    /// turn, as a split worker does, then makes none again.
    pub fn set_spare_plans(&mut self, n: usize) {
        self.spare_plans = n;
        self.spare.truncate(n);
    }

    fn plan(&mut self, gpu: &Gpu, levels: &[ScaleLevel]) -> Result<&Plan, CascadeError> {
        self.ensure_plan(gpu, levels)?;
        self.plan.as_ref().ok_or_else(|| GpuError::Input { kernel: "cascade", reason: "no plan".into() }.into())
    }

    fn ensure_plan(&mut self, gpu: &Gpu, levels: &[ScaleLevel]) -> Result<(), CascadeError> {
        let key: Vec<(u32, u32, u32)> = levels.iter().map(|l| (l.width, l.height, l.scan_height)).collect();
        if self.plan.as_ref().is_some_and(|p| p.key == key) {
            return Ok(());
        }
        // Park the plan in use; take the one of these levels if it is parked
        // and binds the skin gate's mask in use (parked plans are dropped
        // when the mask is replaced, below; this checks its size).
        if let Some(old) = self.plan.take() {
            self.spare.insert(0, (old, self.pyramid.take()));
        }
        let image = levels.first().map_or((0, 0), |l| (l.image_width, l.image_height));
        let mask_fits = self.gate.as_ref().is_none_or(|g| g.mask.as_ref().is_some_and(|m| (m.width(), m.height()) == image));
        if let Some(i) = self.spare.iter().position(|(p, _)| p.key == key && mask_fits) {
            let (plan, pyramid) = self.spare.remove(i);
            self.plan = Some(plan);
            self.pyramid = pyramid;
            return Ok(());
        }
        self.spare.truncate(self.spare_plans);
        self.pyramid = None;
        let dev = gpu.device();
        if levels.len() > 255 || levels.iter().any(|l| l.width > MAX_SIDE || l.height > MAX_SIDE) {
            return Err(GpuError::Input { kernel: "cascade", reason: format!("layers must be under {MAX_SIDE} px and 256 in number") }.into());
        }
        let (offsets, ii_words) = pack_layout(&self.cascade, levels);
        let limit = dev.limits().max_storage_buffer_binding_size;
        if ii_words * 4 > limit {
            return Err(GpuError::Input {
                kernel: "cascade",
                reason: format!(
                    "integral pyramid needs {} MiB, the adapter binds at most {} MiB (scale the frame down, raise minSize, or use the CPU twin)",
                    (ii_words * 4) >> 20,
                    limit >> 20
                ),
            }
            .into());
        }
        let mut meta: Vec<u32> = vec![levels.len() as u32, 0, 0, 0];
        let (mut windows, mut rows, mut cols_ii) = (0u32, 0u32, 0u32);
        let wh = |w: u32, h: u32| (w & 0xffff) | (h << 16);
        let (tiles, layer_tiles) = tile_layout(&self.cascade, levels);
        for ((l, o), lt) in levels.iter().zip(&offsets).zip(&layer_tiles) {
            let (cols, nrows) = l.grid();
            meta.extend([o.sum, o.sqsum, o.tilted, o.stride, cols, nrows, l.ystep, windows, rows]);
            meta.extend([l.scale.to_bits(), wh(l.win_width, l.win_height), wh(l.image_width, l.image_height)]);
            meta.extend([lt.first, lt.tiles_x, wh(lt.block.0, lt.block.1), l.height + 1]);
            windows += cols * nrows;
            rows += nrows;
            cols_ii += o.stride;
        }
        meta[1] = windows;
        meta[2] = rows;
        meta[3] = cols_ii;
        // The shader's uniform `Layers` holds 255 layers of 16 words.
        meta.resize(4 + 255 * 16, 0);
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC;
        let buf = |label: &str, size: u64, usage: wgpu::BufferUsages| {
            dev.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size: size.max(16), usage, mapped_at_creation: false })
        };
        // The tiled columns pass reads the row prefixes through 64 KiB
        // uniform views of `ii` (tiles.rs `column_bands`), the last of which
        // may reach past the tables.
        let ii = match self.tiled {
            Some(_) => buf("cascade integrals", ii_words * 4 + TILE_BYTES, storage | wgpu::BufferUsages::UNIFORM),
            None => buf("cascade integrals", ii_words * 4, storage),
        };
        let layers = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("cascade layers"),
            contents: bytemuck::cast_slice(&meta),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let capacity = windows.max(1);
        let flags = buf("cascade flags", u64::from(windows) * 4, storage);
        let lists = [buf("survivors a", u64::from(capacity) * 8, storage), buf("survivors b", u64::from(capacity) * 8, storage)];
        let counts = buf("survivor counts", 64, storage);
        let args = buf("cascade indirect", 12 * (self.groups.len() as u64 + 1), storage | wgpu::BufferUsages::INDIRECT);
        let uniform = |p: Params| {
            dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("cascade params"),
                contents: bytemuck::bytes_of(&p),
                usage: wgpu::BufferUsages::UNIFORM,
            })
        };
        let bg = |pipe: &wgpu::ComputePipeline, entries: &[(u32, &wgpu::Buffer)]| {
            let e: Vec<wgpu::BindGroupEntry<'_>> =
                entries.iter().map(|(b, buf)| wgpu::BindGroupEntry { binding: *b, resource: buf.as_entire_binding() }).collect();
            dev.create_bind_group(&wgpu::BindGroupDescriptor { label: Some("cascade"), layout: &pipe.get_bind_group_layout(0), entries: &e })
        };
        let skin_min = self.gate.as_ref().map_or(0, |g| g.params.min_256());
        let p0 = uniform(Params { stage_from: 0, stage_to: 1, capacity, skin_min, ..Params::default() });
        // The gate's mask, for the frame size of these levels.
        if let Some(g) = self.gate.as_mut()
            && g.mask.as_ref().is_none_or(|m| (m.width(), m.height()) != image)
        {
            g.mask = Some(SkinMask::new(gpu, image.0, image.1, &g.params.skin)?);
            // The parked plans bind the mask replaced.
            self.spare.clear();
        }
        let storage = match self.storage.as_ref() {
            Some(sp) => {
                let (first_bg, scan_bg) = gpu.scoped(|| {
                    (
                        bg(&sp.first, &[(1, &ii), (2, &layers), (3, &self.words[0]), (4, &flags)]),
                        bg(&sp.scan, &[(0, &p0), (2, &layers), (4, &flags), (6, &lists[0]), (7, &counts)]),
                    )
                })?;
                let first_skin_bg = match self.gate.as_ref() {
                    Some(Gate { pipes: GatePipes::Storage(first_skin), mask: Some(mask), .. }) => Some(gpu.scoped(|| {
                        bg(first_skin, &[(0, &p0), (1, &ii), (2, &layers), (3, &self.words[0]), (4, &flags), (9, mask.integral())])
                    })?),
                    _ => None,
                };
                let mut group_bgs = Vec::new();
                for (g, &(from, to)) in self.groups.iter().enumerate() {
                    let g32 = g as u32;
                    let p = uniform(Params {
                        stage_from: from,
                        stage_to: to,
                        count_in: g32,
                        count_out: g32 + 1,
                        capacity,
                        args_slot: g32,
                        skin_min,
                        ..Params::default()
                    });
                    let (src, dst) = (&lists[g % 2], &lists[(g + 1) % 2]);
                    let pair = gpu.scoped(|| {
                        (
                            bg(&sp.prepare, &[(0, &p), (7, &counts), (8, &args)]),
                            bg(&sp.stages, &[(0, &p), (1, &ii), (2, &layers), (3, &self.words[g + 1]), (5, src), (6, dst), (7, &counts)]),
                        )
                    })?;
                    group_bgs.push(pair);
                }
                Some(StoragePlan { first_bg, first_skin_bg, scan_bg, group_bgs })
            }
            None => None,
        };
        let tiled = match self.tiled.as_ref() {
            Some(pipes) => Some(TiledPlan::new(
                gpu,
                pipes,
                &TiledInputs {
                    cascade: &self.cascade,
                    tiles: &tiles,
                    ii: &ii,
                    layers: &layers,
                    words: &self.words,
                    flags: &flags,
                    lists: &lists,
                    counts: &counts,
                    capacity,
                    total_rows: rows,
                    offsets: &offsets,
                    ii_rows: levels.iter().map(|l| l.height + 1).collect(),
                    layer_tiles: &layer_tiles,
                    skin_min,
                    gate: match self.gate.as_ref() {
                        Some(Gate { pipes: GatePipes::Tiles(g), mask: Some(mask), .. }) => Some((g, mask.integral())),
                        _ => None,
                    },
                },
            )?),
            None => None,
        };
        self.plan = Some(Plan {
            key,
            ii,
            offsets,
            total_windows: windows,
            total_rows: rows,
            lists,
            counts,
            args,
            capacity,
            storage,
            tiled,
        });
        Ok(())
    }

    /// Raw candidates from layers whose integral images the CPU made
    /// (uploaded into the packed buffer), for parity tests and adapters
    /// where only the evaluation runs on the GPU.
    pub fn detect_raw_uploaded(
        &mut self,
        gpu: &Gpu,
        levels: &[ScaleLevel],
        layers: &[LayerImages],
    ) -> Result<Vec<Rect>, CascadeError> {
        if self.gate.is_some() {
            return Err(GpuError::Input { kernel: "cascade", reason: "the skin gate needs the frame: use detect_raw_frame".into() }.into());
        }
        self.ensure_plan(gpu, levels)?;
        let plan = self.plan.as_ref().ok_or_else(|| GpuError::Input { kernel: "cascade", reason: "no plan".into() })?;
        // The tiled passes take the sums as the pyramid leaves them, each
        // row's prefix sums (tile_columns adds them up the columns).
        for (imgs, o) in layers.iter().zip(&plan.offsets) {
            let stride = o.stride as usize;
            let upload = |at: u32, t: &[u32]| {
                let t = if plan.tiled.is_some() { row_prefixes(t, stride) } else { t.to_vec() };
                gpu.queue().write_buffer(&plan.ii, u64::from(at) * 4, bytemuck::cast_slice(&t));
            };
            upload(o.sum, &imgs.sum);
            if self.cascade.kind == FeatureKind::Haar {
                upload(o.sqsum, &imgs.sqsum);
            }
            if self.cascade.has_tilted {
                gpu.queue().write_buffer(&plan.ii, u64::from(o.tilted) * 4, bytemuck::cast_slice(&imgs.tilted));
            }
        }
        self.evaluate(gpu, levels, None)
    }

    /// Raw candidates (OpenCV's `detectMultiScale` with `minNeighbors` 0) of
    /// an RGB frame already on the GPU: gray, the scale pyramid and its
    /// integral images are computed there ([`Pyramid`], written straight into
    /// the cascade's integral buffer), then the cascade passes run; one
    /// submission, and only the candidate list is read back.
    pub fn detect_raw_frame(&mut self, gpu: &Gpu, frame: &GpuFrame, params: &DetectParams) -> Result<Vec<Rect>, CascadeError> {
        let levels = scale_levels(&self.cascade, frame.width(), frame.height(), params)?;
        if levels.is_empty() {
            return Ok(Vec::new());
        }
        let enc = self.encode_pyramid(gpu, frame, &levels, true)?;
        self.evaluate_pyramid(gpu, &levels, enc)
    }

    /// [`GpuCascade::detect_raw_frame`] of packed RGB8 host pixels (`w*h*3`
    /// bytes): one upload of the frame, nothing per scale.
    pub fn detect_raw_rgb(
        &mut self,
        gpu: &Gpu,
        rgb: &[u8],
        width: u32,
        height: u32,
        params: &DetectParams,
    ) -> Result<Vec<Rect>, CascadeError> {
        super::cpu::check_rgb(rgb, width, height)?;
        let levels = scale_levels(&self.cascade, width, height, params)?;
        self.detect_raw_rgb_levels(gpu, rgb, width, height, &levels)
    }

    /// [`GpuCascade::detect_raw_rgb`] at some of the frame's levels only:
    /// `levels` is a run of [`scale_levels`] of this frame (and these
    /// parameters), whose candidates are those the whole detection finds at
    /// those levels, in the same order. For splitting one detection between
    /// devices ([`super::split`]).
    pub fn detect_raw_rgb_levels(
        &mut self,
        gpu: &Gpu,
        rgb: &[u8],
        width: u32,
        height: u32,
        levels: &[ScaleLevel],
    ) -> Result<Vec<Rect>, CascadeError> {
        self.detect_levels(gpu, None, rgb, width, height, levels)
    }

    /// [`GpuCascade::detect_raw_rgb_levels`] of frame number `seq` of the
    /// caller: where this cascade's last call was one of these with the
    /// same `seq` (the same frame at other levels), it keeps that call's
    /// upload and gray frame, so that a frame searched in several runs of
    /// levels (the split's chunks) is uploaded and turned gray once. The
    /// caller promises that one `seq` means the same pixels.
    pub(super) fn detect_raw_rgb_levels_of_frame(
        &mut self,
        gpu: &Gpu,
        seq: u64,
        rgb: &[u8],
        width: u32,
        height: u32,
        levels: &[ScaleLevel],
    ) -> Result<Vec<Rect>, CascadeError> {
        self.detect_levels(gpu, Some(seq), rgb, width, height, levels)
    }

    fn detect_levels(
        &mut self,
        gpu: &Gpu,
        seq: Option<u64>,
        rgb: &[u8],
        width: u32,
        height: u32,
        levels: &[ScaleLevel],
    ) -> Result<Vec<Rect>, CascadeError> {
        super::cpu::check_rgb(rgb, width, height)?;
        if let Some(l) = levels.iter().find(|l| (l.image_width, l.image_height) != (width, height)) {
            return Err(CascadeError::Params(format!(
                "a level of a {}x{} image for a {width}x{height} frame",
                l.image_width, l.image_height
            )));
        }
        if levels.is_empty() {
            return Ok(Vec::new());
        }
        let sized = |w: u32, h: u32| (w, h) == (width, height);
        // The frame and the shared gray frame hold frame `seq` still.
        let reuse = seq.is_some()
            && self.frame_seq == seq
            && self.frame.as_ref().is_some_and(|f| sized(f.width(), f.height()))
            && self.gray.as_ref().is_some_and(|g| sized(g.width(), g.height()));
        // Until this call ends well, no frame is current.
        self.frame_seq = None;
        let frame = match self.frame.take() {
            Some(f) if sized(f.width(), f.height()) => f,
            _ => GpuFrame::new(gpu, width, height)?,
        };
        if !reuse {
            frame.upload(gpu, rgb)?;
        }
        let out = self.encode_pyramid(gpu, &frame, levels, !reuse).and_then(|enc| self.evaluate_pyramid(gpu, levels, enc));
        self.frame = Some(frame);
        if out.is_ok() {
            self.frame_seq = seq;
        }
        out
    }

    /// Builds (or reuses) the pyramid for `levels` and records it for `frame`
    /// into a fresh encoder; `gray`: with the gray step (else from the
    /// shared gray frame as it is, which must hold `frame`'s).
    fn encode_pyramid(
        &mut self,
        gpu: &Gpu,
        frame: &GpuFrame,
        levels: &[ScaleLevel],
        gray: bool,
    ) -> Result<wgpu::CommandEncoder, CascadeError> {
        self.ensure_pyramid(gpu, frame, levels)?;
        let pyr = self.pyramid.as_ref().ok_or_else(|| GpuError::Input { kernel: "cascade", reason: "no pyramid".into() })?;
        let mut enc = gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("detect") });
        if let Some(Gate { skin, mask: Some(mask), .. }) = self.gate.as_ref() {
            let binding = skin.bind(gpu, frame, mask)?;
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("skin gate"), timestamp_writes: None });
            skin.record(&mut pass, &binding);
            skin.record_integral(&mut pass, &binding);
        }
        if gray {
            pyr.encode(gpu, &mut enc, frame)?;
        } else {
            pyr.encode_from_gray(&mut enc);
        }
        Ok(enc)
    }

    /// The pyramid of `levels` for `frame`'s size, on the shared gray frame.
    /// Clears [`Self::frame_seq`]: whoever uses the pyramid next may turn
    /// another frame gray.
    fn ensure_pyramid(&mut self, gpu: &Gpu, frame: &GpuFrame, levels: &[ScaleLevel]) -> Result<(), CascadeError> {
        self.frame_seq = None;
        let (w, h) = (frame.width(), frame.height());
        if self.gray.as_ref().is_none_or(|g| (g.width(), g.height()) != (w, h)) {
            // Every pyramid shares the gray frame: those of the old size go.
            self.pyramid = None;
            for (_, p) in &mut self.spare {
                *p = None;
            }
            self.gray = Some(GrayFrame::new(gpu, w, h)?);
        }
        self.ensure_plan(gpu, levels)?;
        let plan = self.plan.as_ref().ok_or_else(|| GpuError::Input { kernel: "cascade", reason: "no plan".into() })?;
        let fits = |p: &Pyramid| p.width() == frame.width() && p.height() == frame.height();
        if !self.pyramid.as_ref().is_some_and(fits) {
            let target = IntegralTarget {
                buffer: plan.ii.clone(),
                offsets: plan.offsets.iter().map(|o| TableOffsets { sum: o.sum, sqsum: o.sqsum, tilted: o.tilted }).collect(),
                // The tiled passes finish the tables themselves (tile_columns),
                // or the pyramid writes their strips where it can.
                columns: plan.tiled.is_none(),
                strips: plan.tiled.as_ref().and_then(|tp| tp.strip_target()).cloned(),
            };
            let pl: Vec<_> = levels.iter().map(pyramid_level).collect();
            let gray = self.gray.clone().ok_or_else(|| GpuError::Input { kernel: "cascade", reason: "no gray frame".into() })?;
            self.pyramid = Some(Pyramid::with_target_and_gray(gpu, &pl, target, self.cascade.has_tilted, gray)?);
        }
        Ok(())
    }

    /// Where the time of [`GpuCascade::detect_raw_rgb`] goes: the frame
    /// upload, each pyramid kernel, and each cascade pass, each in a
    /// submission of its own followed by a wait, as `(what, milliseconds of
    /// wall time)`: the whole sequence runs `repeats` times (at least once)
    /// and each step gives its median. The survivor counts after each pass
    /// are the last run's. On a software adapter (lavapipe) wall time is the
    /// kernels' time; on a real GPU it includes a submission's latency.
    pub fn profile_rgb(
        &mut self,
        gpu: &Gpu,
        rgb: &[u8],
        width: u32,
        height: u32,
        params: &DetectParams,
        repeats: usize,
    ) -> Result<Profile, CascadeError> {
        let levels = scale_levels(&self.cascade, width, height, params)?;
        if levels.is_empty() {
            return Ok(Profile::default());
        }
        let frame = GpuFrame::new(gpu, width, height)?;
        let mut runs = Vec::with_capacity(repeats.max(1));
        for _ in 0..repeats.max(1) {
            runs.push(self.profile_once(gpu, &frame, rgb, &levels)?);
        }
        let Some(last) = runs.pop() else { return Ok(Profile::default()) };
        let steps = last
            .steps
            .iter()
            .enumerate()
            .map(|(i, (name, ms))| {
                let mut all: Vec<f64> = runs.iter().filter_map(|r| r.steps.get(i).map(|s| s.1)).chain([*ms]).collect();
                all.sort_by(f64::total_cmp);
                (name.clone(), all[all.len() / 2])
            })
            .collect();
        Ok(Profile { steps, survivors: last.survivors })
    }

    /// One run of [`GpuCascade::profile_rgb`]'s sequence.
    fn profile_once(&mut self, gpu: &Gpu, frame: &GpuFrame, rgb: &[u8], levels: &[ScaleLevel]) -> Result<Profile, CascadeError> {
        let mut out = Profile::default();
        gpu.wait()?;
        let t = std::time::Instant::now();
        frame.upload(gpu, rgb)?;
        gpu.queue().submit(None);
        gpu.wait()?;
        out.steps.push(("upload".to_owned(), t.elapsed().as_secs_f64() * 1e3));
        self.ensure_pyramid(gpu, frame, levels)?;
        let pyr = self.pyramid.as_ref().ok_or_else(|| GpuError::Input { kernel: "cascade", reason: "no pyramid".into() })?;
        for (name, ms) in pyr.profile(gpu, frame)? {
            out.steps.push((name.to_owned(), ms));
        }
        let plan = self.plan.as_ref().ok_or_else(|| GpuError::Input { kernel: "cascade", reason: "no plan".into() })?;
        let run = |name: String, f: &dyn Fn(&mut wgpu::ComputePass<'_>), out: &mut Profile| -> Result<(), CascadeError> {
            let t = std::time::Instant::now();
            let mut enc = gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("profile") });
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("profile"), timestamp_writes: None });
                f(&mut pass);
            }
            gpu.scoped(|| gpu.queue().submit(Some(enc.finish())))?;
            gpu.wait()?;
            out.steps.push((name, t.elapsed().as_secs_f64() * 1e3));
            Ok(())
        };
        let mut enc = gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("profile") });
        enc.clear_buffer(&plan.counts, 0, None);
        gpu.queue().submit(Some(enc.finish()));
        // The plain first pass: a skin gate's integral would be stale here.
        match (plan.storage.as_ref(), self.storage.as_ref(), plan.tiled.as_ref(), self.tiled.as_ref()) {
            (Some(sp), Some(pipes), _, _) => {
                run(
                    format!("cascade first: variance + stage 0 on {} windows", plan.total_windows),
                    &|pass| record_first(pass, &pipes.first, &sp.first_bg, plan),
                    &mut out,
                )?;
                run(format!("cascade scan: {} rows", plan.total_rows), &|pass| record_scan(pass, pipes, sp, plan), &mut out)?;
                for (g, &(from, to)) in self.groups.iter().enumerate() {
                    run(format!("cascade stages {from}..{to}"), &|pass| record_group(pass, pipes, sp, plan, g), &mut out)?;
                }
            }
            (_, _, Some(tp), Some(pipes)) => {
                let mut enc = gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("profile") });
                enc.clear_buffer(&tp.tile_counts, 0, None);
                gpu.queue().submit(Some(enc.finish()));
                if !pyr.writes_strips() {
                    run(format!("tile columns: sums into strips for {} tiles", tp.n_tiles), &|pass| tp.record_columns(pass, pipes), &mut out)?;
                }
                if self.cascade.has_tilted {
                    run(format!("tile pack (tilted): {} tiles", tp.n_tiles), &|pass| tp.record_pack(pass, pipes), &mut out)?;
                }
                run(
                    format!("tile walk: variance + stage 0 along {} rows of {} windows", plan.total_rows, plan.total_windows),
                    &|pass| tp.record_walk(pass, pipes),
                    &mut out,
                )?;
                for (p, phase) in pipes.phases.iter().enumerate() {
                    let groups = &phase.groups;
                    let from = groups.first().and_then(|&g| self.groups.get(g)).map_or(0, |g| g.0);
                    let to = groups.last().and_then(|&g| self.groups.get(g)).map_or(0, |g| g.1);
                    let new_encoder = gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("profile") });
                    let counts = tp.read_counts(gpu, new_encoder, p as u32 * tp.n_tiles)?;
                    run(format!("tile phase {p}: stages {from}..{to}"), &|pass| tp.record_phase(pass, pipes, p, &counts), &mut out)?;
                }
                let bytes = gpu.read_buffer(&tp.tile_counts, 0, u64::from(tp.n_tiles) * 4 * (pipes.phases.len() as u64 + 1))?;
                let per: &[u32] = bytemuck::cast_slice(&bytes);
                let n = tp.n_tiles.max(1) as usize;
                out.survivors = per.chunks(n).take(pipes.phases.len()).map(|c| c.iter().sum()).collect();
                let counts_bytes = gpu.read_buffer(&plan.counts, 0, 4)?;
                out.survivors.extend(bytemuck::cast_slice::<u8, u32>(&counts_bytes).first().copied());
                return Ok(out);
            }
            _ => {}
        }
        let counts_bytes = gpu.read_buffer(&plan.counts, 0, 64)?;
        let counts: &[u32] = bytemuck::cast_slice(&counts_bytes);
        out.survivors = counts.iter().take(self.groups.len() + 1).copied().collect();
        Ok(out)
    }

    /// The GPU pyramid of the last [`GpuCascade::detect_raw_frame`] (tests).
    pub fn pyramid(&self) -> Option<&Pyramid> {
        self.pyramid.as_ref()
    }

    /// The packed integral buffer and each layer's offsets, for kernels that
    /// write the pyramid's integral images straight into it.
    pub fn integral_target(&mut self, gpu: &Gpu, levels: &[ScaleLevel]) -> Result<(&wgpu::Buffer, Vec<LayerOffsets>), CascadeError> {
        let plan = self.plan(gpu, levels)?;
        Ok((&plan.ii, plan.offsets.clone()))
    }

    /// Records the cascade passes after `pre` (which may fill the integral
    /// buffer), submits once, and reads back the candidates.
    pub fn evaluate(
        &mut self,
        gpu: &Gpu,
        levels: &[ScaleLevel],
        pre: Option<wgpu::CommandEncoder>,
    ) -> Result<Vec<Rect>, CascadeError> {
        self.evaluate_after(gpu, levels, pre, false)
    }

    /// The candidates after this cascade's pyramid, recorded into `enc`
    /// ([`Self::encode_pyramid`]): the tiled passes skip making the strips
    /// where the pyramid wrote them.
    fn evaluate_pyramid(&mut self, gpu: &Gpu, levels: &[ScaleLevel], enc: wgpu::CommandEncoder) -> Result<Vec<Rect>, CascadeError> {
        let strips = self.pyramid.as_ref().is_some_and(Pyramid::writes_strips);
        self.evaluate_after(gpu, levels, Some(enc), strips)
    }

    /// [`Self::evaluate`]; `strips_made`: `pre` wrote the tiled path's
    /// strips, not the row prefixes.
    fn evaluate_after(
        &mut self,
        gpu: &Gpu,
        levels: &[ScaleLevel],
        pre: Option<wgpu::CommandEncoder>,
        strips_made: bool,
    ) -> Result<Vec<Rect>, CascadeError> {
        let groups = self.groups.len();
        self.ensure_plan(gpu, levels)?;
        let plan = self.plan.as_ref().ok_or_else(|| GpuError::Input { kernel: "cascade", reason: "no plan".into() })?;
        let mut enc = pre.unwrap_or_else(|| gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("cascade") }));
        enc.clear_buffer(&plan.counts, 0, None);
        if let Some(tp) = plan.tiled.as_ref() {
            enc.clear_buffer(&tp.tile_counts, 0, None);
        }
        let (storage_gate, tiles_gate) = match self.gate.as_ref().map(|g| &g.pipes) {
            Some(GatePipes::Storage(p)) => (Some(p), None),
            Some(GatePipes::Tiles(g)) => (None, Some(g)),
            None => (None, None),
        };
        let enc = match (plan.storage.as_ref(), self.storage.as_ref(), plan.tiled.as_ref(), self.tiled.as_ref()) {
            (Some(sp), Some(pipes), _, _) => {
                {
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("cascade"), timestamp_writes: None });
                    match (storage_gate, sp.first_skin_bg.as_ref()) {
                        (Some(g), Some(bg)) => record_first(&mut pass, g, bg, plan),
                        _ => record_first(&mut pass, &pipes.first, &sp.first_bg, plan),
                    }
                    record_scan(&mut pass, pipes, sp, plan);
                    for g in 0..sp.group_bgs.len() {
                        record_group(&mut pass, pipes, sp, plan, g);
                    }
                }
                enc
            }
            (_, _, Some(tp), Some(pipes)) => tp.run(gpu, pipes, tiles_gate, enc, !strips_made)?,
            _ => return Err(GpuError::Input { kernel: "cascade", reason: "no passes for this plan".into() }.into()),
        };
        gpu.scoped(|| gpu.queue().submit(Some(enc.finish())))?;
        let counts_bytes = gpu.read_buffer(&plan.counts, 0, 64)?;
        let counts: &[u32] = bytemuck::cast_slice(&counts_bytes);
        // The final count and list: the last stage group's, or (tiled) the
        // last phase's.
        let (last, list) = match plan.tiled.as_ref() {
            Some(tp) => (0, tp.final_list),
            None => (groups, groups % 2),
        };
        let n = counts[last];
        if counts.iter().take(last + 1).any(|&c| c > plan.capacity) {
            return Err(GpuError::Input { kernel: "cascade", reason: format!("survivor list overflow ({counts:?})") }.into());
        }
        if n == 0 {
            return Ok(Vec::new());
        }
        let bytes = gpu.read_buffer(&plan.lists[list], 0, u64::from(n) * 8)?;
        let items: &[u32] = bytemuck::cast_slice(&bytes);
        let mut out = Vec::with_capacity(n as usize);
        for e in items.chunks_exact(2) {
            let k = (e[0] & 0xff) as usize;
            let x = (e[0] >> 8) & 0xfff;
            let y = e[0] >> 20;
            let level = levels.get(k).ok_or_else(|| GpuError::Input { kernel: "cascade", reason: format!("bad layer {k}") })?;
            out.push(super::cpu::window_rect(level, x, y));
        }
        Ok(out)
    }
}

/// An integral table (rows of `stride` words) as the prefix sums of each
/// image row that the pyramid's rows pass leaves: row `y` less row `y - 1`
/// (wrapping, so exact modulo 2^32 as the tables are).
fn row_prefixes(table: &[u32], stride: usize) -> Vec<u32> {
    let mut out = table.to_vec();
    for (o, (a, b)) in out.iter_mut().skip(stride).zip(table.iter().skip(stride).zip(table)) {
        *o = a.wrapping_sub(*b);
    }
    out
}
