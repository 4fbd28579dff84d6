//! The cascade's passes with the integral images read from uniform tiles
//! ([`IntegralSpace::Tiles`], the `tile_*` entry points of
//! `shaders/cascade.wgsl`).
//!
//! On llvmpipe a storage read at a per-invocation address is a loop over the
//! lanes (~5 ns an invocation) where a uniform read is a plain gather (~0.4
//! ns), and in the storage path nine tenths of the cascade's time was
//! integral reads. A uniform binding holds 64 KiB, so each layer's sum (and
//! tilted sum) is cut into tiles of [`TILE`] x [`TILE`] words that overlap by
//! a window: every grid window whose origin lies in a tile's block reads only
//! that tile. The sums are written straight into column strips by the
//! integral's columns pass (`tile_columns`, [`strip_layout`]), in which
//! every tile is a contiguous slice that its binding views; that pass reads
//! the row prefixes the pyramid left in the packed integral buffer through
//! uniform views of it too, a band of rows a dispatch ([`column_bands`]:
//! 59-98 -> 33-47 ms at 640x480 on one core). Where every layer's strips
//! lie a multiple of 4 columns apart, there are no tilted sums and the
//! device has subgroups of 8 lanes, the pyramid writes the strips itself as
//! it resizes ([`TiledPlan::strip_target`], `resize_strips_*` in
//! `shaders/pyramid.wgsl`): no row prefixes in memory and no columns pass
//! (resize, rows and columns 42-53 -> 19-30 ms at 640x480 on one core).
//! `tile_pack` copies the tilted sums out of the packed integral buffer
//! into tiles of their own. Then every pass runs once per tile (its bind
//! group binds the tile's slices) and each tile keeps its survivors in its own region of the
//! lists, so that the next pass of a tile reads its own survivors only. The
//! first is OpenCV's walk along each grid row (`tile_walk`: the window after
//! a stage-0 failure is skipped, not evaluated; the skin gate's plan runs a
//! gate, the first pass on its list and the scan instead). The
//! stage groups after stage 0 run in a few phases ([`tile_phases`]), each
//! phase binding the uniform buffers of several groups at once, and the
//! leading stump stages are baked in as straight-line code
//! ([`baked_stage_fns`]). A phase of compact stumps none of whose stages is
//! baked runs cooperatively ([`coop_phase`]): a workgroup of [`COOP`] lanes
//! takes one survivor, deals each stage's stumps out to its lanes and adds
//! their sums, so that a lane no longer runs on for a window of its SIMD
//! row that is still alive (stages 8-24 of the default cascade at 640x480
//! on one core: 52 -> 30 ms). Where the workgroup is one subgroup
//! (llvmpipe), the sums are added by `subgroupAdd` instead of through
//! workgroup memory ([`CoopReduce`]; 55-61 -> 36-38 ms). The variance test
//! reads its four squared-sum words through a uniform view too: the columns
//! pass writes the squared sums into strips of the sums' layout (the walk
//! 50-61 -> 33-43 ms: on llvmpipe a storage word costs about 10x a uniform
//! one, `examples/load_costs.rs`). The arithmetic is the storage path's, so
//! the candidates are identical (tested against the CPU twin).
//!
//! The passes over survivor lists are direct dispatches sized by each
//! tile's count, read back before each pass ([`TiledPlan::run`]): on
//! llvmpipe a small indirect dispatch costs about twice a direct one, most
//! of it waiting (`examples/load_costs.rs`).
//!
//! The cost is one dispatch per tile and pass (tens of microseconds each on
//! llvmpipe), a submission and a read-back of one counter per tile before
//! each list pass, and the sums written once more for the columns that two
//! strips hold; on a real GPU the storage
//! path's cached reads are cheap, so [`IntegralSpace::for_adapter`] picks
//! tiles on CPU adapters only.

use std::num::NonZeroU64;

use wgpu::util::DeviceExt;

use super::gpu::{LayerOffsets, Params, replace_block};
use super::{Cascade, FeatureKind, ScaleLevel};
use crate::pyramid::StripTarget;
use crate::{Gpu, GpuError};

/// Side of a tile in words (`TILE` in the shader): 128 x 128 words = 64 KiB.
pub const TILE: u32 = 128;
pub const TILE_BYTES: u64 = (TILE * TILE * 4) as u64;
// The pyramid writes strips of its own width constant (StripTarget).
const _: () = assert!(crate::pyramid::STRIP_TILE == TILE, "the pyramid's strips are the tiles' width");
const WG: u32 = 64;
/// `WALK_WG` in the shader: a `tile_walk` workgroup's grid rows.
const WALK_WG: u32 = 8;
/// First binding of a phase's cascade uniform buffers (`cascade_J`).
const PHASE_BINDING: u32 = 20;

/// Where the cascade passes read the integral images from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IntegralSpace {
    /// The packed storage buffer, each pass over all windows at once: the
    /// path for GPUs.
    Storage,
    /// Uniform tiles viewing (sums) or copied out of it (tilted sums), each
    /// pass once per tile: the path for CPU adapters (see the module docs).
    Tiles,
}

impl IntegralSpace {
    /// Tiles on CPU adapters for cascades they fit ([`tiles_fit`]), else
    /// storage.
    pub fn for_adapter(gpu: &Gpu, cascade: &Cascade) -> Self {
        if gpu.report().is_software() && tiles_fit(cascade) { Self::Tiles } else { Self::Storage }
    }
}

/// True when a window of `c` and everything its features read fit one
/// tile: the window plus its last row and column at most [`TILE`] words a
/// side, every feature inside the window, and at least two stages (the
/// last tiled phase writes the final list); and the window at most
/// `TILE / 2` wide, so that the tiles' origins are at least that far apart
/// and every table column lies in one or two of the sums' strips
/// ([`strip_layout`]; every opencv-data cascade is, the widest being the
/// 64-pixel licence plates).
pub fn tiles_fit(c: &Cascade) -> bool {
    let (w, h) = (c.window.0 as i32, c.window.1 as i32);
    let inside = |x0: i32, y0: i32, x1: i32, y1: i32| x0 >= 0 && y0 >= 0 && x1 <= w && y1 <= h;
    let haar_ok = c.haar.iter().all(|f| {
        f.rects.iter().zip(f.weights).all(|(r, wt)| {
            let [x, y, rw, rh] = *r;
            if wt == 0.0 {
                true
            } else if f.tilted {
                inside(x - rh, y, x + rw, y + rw + rh)
            } else {
                inside(x, y, x + rw, y + rh)
            }
        })
    });
    let lbp_ok = c.lbp.iter().all(|&[x, y, cw, ch]| inside(x, y, x + 3 * cw, y + 3 * ch));
    let [nx, ny, nw, nh] = c.norm_rect();
    w >= 1
        && h >= 1
        && w <= TILE as i32 / 2
        && h < TILE as i32
        && c.stages.len() >= 2
        && inside(nx, ny, nx + nw, ny + nh)
        && match c.kind {
            FeatureKind::Haar => haar_ok,
            FeatureKind::Lbp => lbp_ok,
        }
}

/// Stage groups after stage 0 that run as phases of their own.
const SINGLE_PHASES: usize = 3;

/// Invocations a workgroup of tiled phase `p`: 64 for the first two
/// phases, then halving down to 16, as the survivors a tile thin out (the
/// default cascade at 640x480 keeps 870, 500, 160 and 21 a tile on average
/// for phases 0-3). llvmpipe runs a workgroup on one thread, so a tile's
/// list in one or two workgroups of 64 left a thread idle; smaller
/// workgroups cost about 0.6 us each where the lists are long. Measured
/// (medians of 7): the last phase 49-53 -> 43-44 ms with 16; phase 2 with
/// 32 came out 0-4 ms faster in five pairs of runs, within the noise; 16
/// for every phase made phases 0 and 1 20 -> 25 ms each.
pub fn phase_workgroup(p: usize) -> u32 {
    (WG >> p.saturating_sub(1).min(2)).max(16)
}

/// How the tiled passes run the stage groups after stage 0 (indices into
/// them): the first [`SINGLE_PHASES`] alone, then up to `budget` (the
/// uniform buffers a phase may bind) in each phase. Survivors are compacted
/// between phases only; within one, a lane that fails still runs with the
/// others of its SIMD row until all of them have failed, and each phase
/// costs a dispatch per tile. For the default cascade at 640x480 on
/// llvmpipe: phases 1 | 2 | 5 groups took 720 ms a frame, 1 | 1 | 1 | 5
/// took 665 ms, every group alone 682 ms.
pub fn tile_phases(n_groups: usize, budget: usize) -> Vec<Vec<usize>> {
    let budget = budget.max(1);
    let mut out = Vec::new();
    let mut g = 0;
    while g < n_groups {
        let len = if out.len() < SINGLE_PHASES { 1 } else { budget };
        let end = (g + len).min(n_groups);
        out.push((g..end).collect());
        g = end;
    }
    out
}

/// The uniform buffers a tiled phase may bind for its stage groups: the
/// adapter's per-stage limit less params, layers and two tile tables (the
/// sum and the tilted sum).
pub fn phase_budget(gpu: &Gpu) -> usize {
    (gpu.device().limits().max_uniform_buffers_per_shader_stage as usize).saturating_sub(4)
}

const TILED_READS: &str = "\
// IntegralSpace::Tiles (engine/src/cascade/tiles.rs): one tile's sum and
// tilted sum, word p = (y - ty0) * TILE + (x - tx0).
@group(0) @binding(10) var<uniform> tile_sum: array<vec4<u32>, 4096>;
@group(0) @binding(12) var<uniform> tile_tilt: array<vec4<u32>, 4096>;

fn ii_sum(l: Layer, p: u32) -> u32 {
    return tile_sum[p >> 2u][p & 3u];
}

// The squared sum, read by the variance test only (4 words a window, in
// the walk): a view of the squared sums' strips, laid out as the sums'.
@group(0) @binding(21) var<uniform> tile_sq: array<vec4<u32>, 4096>;

fn ii_sq(l: Layer, p: u32) -> u32 {
    return tile_sq[p >> 2u][p & 3u];
}

// The sum or the tilted table's word p.
fn ii_sum_or_tilt(l: Layer, tilted: bool, p: u32) -> u32 {
    return select(tile_sum[p >> 2u][p & 3u], tile_tilt[p >> 2u][p & 3u], tilted);
}
";

/// Stumps the tiled source bakes into straight-line code at most
/// ([`baked_stage_fns`]): stages 0-7 of the default cascade (323 stumps).
/// llvmpipe compiles the pipelines in about a second at this size; 900
/// stumps took 10 s, all 2913 of the default cascade 49 s, for 460 -> 380
/// and 356 ms a 640x480 frame (measured before the compact stump records,
/// which took the unbaked stages' share down).
pub const BAKED_STUMPS: usize = 330;

/// The leading stages of `c` whose trees are all Haar stumps, while their
/// stumps total at most `max_stumps`, as WGSL functions `baked_stage_S(l,
/// base, stride, vnf) -> bool` (the window passes stage S) with the
/// cascade's numbers as exact constants: the generic path's arithmetic in
/// its order. Returns the code and how many stages it holds.
///
/// Why: llvmpipe loads a uniform word at an address it cannot prove
/// uniform (any address read from memory or a loop counter, so every
/// cascade word of the generic loop) with an 8-lane gather; here only the
/// integral reads remain.
pub fn baked_stage_fns(c: &Cascade, max_stumps: usize) -> (String, usize) {
    use std::fmt::Write as _;
    let mut out = String::new();
    if c.kind != FeatureKind::Haar {
        return (out, 0);
    }
    let (mut stumps, mut baked) = (0usize, 0usize);
    let f32c = |v: f32| format!("bitcast<f32>({:#010x}u)", v.to_bits());
    let fixed = |v: i64| format!("vec2<u32>({:#010x}u, {:#010x}u)", v as u32, (v >> 32) as u32);
    for (si, st) in c.stages.iter().enumerate() {
        let Some(trees) = c.trees.get(st.first_tree as usize..(st.first_tree + st.ntrees) as usize) else { break };
        let stump = |t: &super::Tree| {
            t.node_count == 1 && c.nodes.get(t.first_node as usize).is_some_and(|n| n.left <= 0 && n.right <= 0)
        };
        if !trees.iter().all(stump) || stumps + trees.len() > max_stumps {
            break;
        }
        let mut body = String::new();
        for t in trees {
            // A loaded cascade's indices are valid (the parser checks them).
            let Some(n) = c.nodes.get(t.first_node as usize) else { return (String::new(), 0) };
            let Some(f) = c.haar.get(n.feature as usize) else { return (String::new(), 0) };
            let leaf = |idx: i32| c.leaf_fixed((t.first_leaf as i32 - idx) as usize);
            let _ = writeln!(body, "    {{\n        var v = 0.0;");
            for (r, w) in f.rects.iter().zip(f.weights) {
                if w == 0.0 && std::ptr::eq(r, &f.rects[2]) {
                    break;
                }
                let sum = if f.tilted {
                    format!("any_sum(l, base, stride, {}, {}, {}, {}, true)", r[0], r[1], r[2], r[3])
                } else {
                    format!("rect_sum(l, base, stride, {}, {}, {}, {})", r[0], r[1], r[2], r[3])
                };
                let _ = writeln!(body, "        v = v + {} * f32(bitcast<i32>({sum}));", f32c(w));
            }
            let _ = writeln!(
                body,
                "        sum = add64(sum, select({}, {}, v * vnf < {}));\n    }}",
                fixed(leaf(n.right)),
                fixed(leaf(n.left)),
                f32c(n.threshold)
            );
        }
        let _ = writeln!(
            out,
            "fn baked_stage_{si}(l: Layer, base: i32, stride: i32, vnf: f32) -> bool {{\n    var sum = vec2<u32>(0u, 0u);\n{body}    return ge64s(sum, {});\n}}\n",
            fixed(c.stage_threshold_fixed(si))
        );
        stumps += trees.len();
        baked += 1;
    }
    (out, baked)
}

/// `src` (the cascade shader with its shape constants) for
/// [`IntegralSpace::Tiles`]: tile readers in its INTEGRAL SPACE block, and
/// in its TILE PHASES block one copy of the STAGE EVAL block per uniform
/// buffer a phase binds (`cw_J`, `eval_stages_J`, ...), then each phase's
/// evaluation and entry point `tile_phase_P`, with the leading stump stages
/// baked ([`baked_stage_fns`]). `groups` are the stage groups after stage 0,
/// `phases` index them. Returns the source and, for each phase, the groups
/// whose uniform buffers it binds (`cascade_J` in order: the groups that are
/// not baked).
pub fn tiled_source(
    cascade: &Cascade,
    src: &str,
    groups: &[(u32, u32)],
    phases: &[Vec<usize>],
    reduce: CoopReduce,
) -> Result<TiledSource, GpuError> {
    use std::fmt::Write as _;
    let bad = |what: &str| GpuError::Shader { label: "cascade".into(), message: format!("{what} markers missing") };
    let (b, e) = ("// STAGE EVAL BEGIN", "// STAGE EVAL END");
    let block = src.find(b).zip(src.find(e)).map(|(i, j)| &src[i + b.len()..j]).ok_or_else(|| bad("STAGE EVAL"))?;
    // Each phase: baked stages as calls, other groups through the copy of
    // the STAGE EVAL block that reads the group's uniform buffer.
    let (mut out, baked) = baked_stage_fns(cascade, BAKED_STUMPS);
    let mut bound = vec![Vec::new(); phases.len()];
    let mut windows = vec![0; phases.len()];
    let mut coop_vars = false;
    for (p, phase) in phases.iter().enumerate() {
        if coop_phase(cascade, groups, phase, baked) {
            if !coop_vars {
                coop_vars = true;
                out.push_str(match reduce {
                    CoopReduce::Workgroup => COOP_VARS,
                    CoopReduce::Subgroup => COOP_SUBGROUP,
                });
            }
            let _ = writeln!(out, "fn eval_phase_{p}(l: Layer, base: i32, vnf: f32, lane: u32) -> bool {{");
            for &g in phase {
                let Some(&(from, to)) = groups.get(g) else { continue };
                let j = bound[p].len();
                bound[p].push(g);
                let stage = format!("coop_stage_{j}(l, base, i32(TILE), vnf, si, lane)");
                let threshold = format!("stage_threshold_{j}(si)");
                let fails = match reduce {
                    CoopReduce::Workgroup => {
                        format!("coop_part[lane] = {stage};\n        if !coop_passes(workgroupUniformLoad(&coop_part), {threshold})")
                    }
                    CoopReduce::Subgroup => format!("if !ge64s(coop_sum({stage}), {threshold})"),
                };
                let _ = writeln!(out, "    for (var si = {from}u; si < {to}u; si++) {{\n        {fails} {{ return false; }}\n    }}");
            }
            let guard = match reduce {
                CoopReduce::Workgroup => "if lane == 0u { coop_ok = u32(e.ok); }\n    if workgroupUniformLoad(&coop_ok) == 0u { return; }",
                // No barrier: the workgroup is one subgroup, and every lane
                // reads the same survivor (its index is the workgroup's).
                CoopReduce::Subgroup => "if !e.ok { return; }",
            };
            let _ = writeln!(
                out,
                "    return true;\n}}\n\n@compute @workgroup_size({COOP})\nfn tile_phase_{p}(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lane: u32) {{\n    let e = tile_item(wid.x);\n    {guard}\n    if eval_phase_{p}(e.l, e.base, bitcast<f32>(e.item.y), lane) & (lane == 0u) {{ tile_append(e.item); }}\n}}\n"
            );
            windows[p] = 1;
            continue;
        }
        windows[p] = phase_workgroup(p);
        let _ = writeln!(out, "fn eval_phase_{p}(l: Layer, base: i32, vnf: f32) -> bool {{\n    var alive = true;");
        for &g in phase {
            let (from, to) = groups.get(g).copied().ok_or_else(|| GpuError::Shader {
                label: "cascade".into(),
                message: format!("phase {p} names stage group {g} of {}", groups.len()),
            })?;
            if to as usize <= baked {
                // Straight-line: llvmpipe runs a baked stage for every lane
                // anyway, so a failed lane is masked by `alive`, not by a
                // return.
                for si in from..to {
                    let _ = writeln!(out, "    alive = alive & baked_stage_{si}(l, base, i32(TILE), vnf);");
                }
            } else {
                // A stage loop runs while any lane is in it: failed lanes
                // leave before it.
                let j = bound[p].len();
                bound[p].push(g);
                let _ = writeln!(out, "    if !alive {{ return false; }}");
                let _ = writeln!(out, "    alive = eval_stages_{j}(l, base, i32(TILE), vnf, {from}u, {to}u) == {to}u;");
            }
        }
        let _ = writeln!(
            out,
            "    return alive;\n}}\n\n@compute @workgroup_size({})\nfn tile_phase_{p}(@builtin(global_invocation_id) gid: vec3<u32>) {{\n    let e = tile_item(gid.x);\n    if !e.ok {{ return; }}\n    if eval_phase_{p}(e.l, e.base, bitcast<f32>(e.item.y)) {{ tile_append(e.item); }}\n}}\n",
            phase_workgroup(p)
        );
    }
    let mut copies = String::new();
    for j in 0..bound.iter().map(Vec::len).max().unwrap_or(0) {
        let _ = writeln!(
            copies,
            "@group(0) @binding({}) var<uniform> cascade_{j}: array<vec4<u32>, 4096>;\n\nfn cw_{j}(i: u32) -> u32 {{\n    return cascade_{j}[i >> 2u][i & 3u];\n}}",
            PHASE_BINDING + j as u32
        );
        let mut copy = block.replace("cw(", &format!("cw_{j}("));
        for f in ["compact_rect", "haar_rect", "haar_value", "lbp_code", "node_step", "eval_stages", "coop_stage", "stage_threshold", "compact_leaf"] {
            copy = copy.replace(&format!("{f}("), &format!("{f}_{j}("));
        }
        copies.push_str(&copy);
    }
    let src = replace_block(src, "INTEGRAL SPACE", TILED_READS)?;
    let src = if baked > 0 {
        let first = "fn first_stage_passes(l: Layer, base: i32, stride: i32, vnf: f32) -> bool {\n    return baked_stage_0(l, base, stride, vnf);\n}\n";
        replace_block(&src, "FIRST STAGE", first)?
    } else {
        src
    };
    Ok(TiledSource { src: replace_block(&src, "TILE PHASES", &format!("{copies}{out}"))?, bound, windows })
}

/// Lanes of a cooperative phase's workgroup (`COOP` in the shader): one
/// window, its stumps dealt out to the lanes.
pub const COOP: u32 = 8;

/// True when `phase` (indices into the stage `groups` after stage 0) runs
/// cooperatively: compact stump records ([`super::gpu::compact_stumps`]),
/// none of its stages baked.
pub fn coop_phase(c: &Cascade, groups: &[(u32, u32)], phase: &[usize], baked: usize) -> bool {
    super::gpu::compact_stumps(c) && phase.iter().all(|&g| groups.get(g).is_some_and(|&(from, _)| from as usize >= baked))
}

const COOP_VARS: &str = "\
// The cooperative phases: whether the workgroup's window exists, and each
// lane's share of a stage sum.
var<workgroup> coop_ok: u32;
var<workgroup> coop_part: array<vec2<u32>, COOP>;

// The window passes a stage: the lanes' shares added (in any order: the
// sum is exact) against the stage threshold.
fn coop_passes(parts: array<vec2<u32>, COOP>, threshold: vec2<u32>) -> bool {
    var sum = vec2<u32>(0u, 0u);
    for (var k = 0u; k < COOP; k++) {
        sum = add64(sum, parts[k]);
    }
    return ge64s(sum, threshold);
}
";

const COOP_SUBGROUP: &str = "\
// The cooperative phases with the workgroup one subgroup: the lanes'
// shares of a stage sum (64-bit two's complement) added by subgroupAdd
// in three pieces of 24, 24 and 16 bits, each sum of COOP pieces exact in
// 32 bits, then put together modulo 2^64: the same sum as any order of
// additions.
fn coop_sum(part: vec2<u32>) -> vec2<u32> {
    let c0 = subgroupAdd(part.x & 0xffffffu);
    let c1 = subgroupAdd((part.x >> 24u) | ((part.y & 0xffffu) << 8u));
    let c2 = subgroupAdd(part.y >> 16u);
    return add64(add64(vec2<u32>(c0, 0u), vec2<u32>(c1 << 24u, c1 >> 8u)), vec2<u32>(0u, c2 << 16u));
}
";

/// How a cooperative phase ([`coop_phase`]) adds its lanes' shares of a
/// stage sum.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CoopReduce {
    /// Through workgroup memory, `workgroupUniformLoad` making the verdict
    /// uniform: any adapter.
    Workgroup,
    /// By `subgroupAdd`, without memory or barrier: adapters with
    /// `Features::SUBGROUP` whose subgroups are exactly [`COOP`] lanes
    /// (llvmpipe at 256 bits), where the workgroup is one subgroup
    /// ([`CoopReduce::for_gpu`]).
    Subgroup,
}

impl CoopReduce {
    /// Subgroup where the device's subgroups are [`COOP`] lanes
    /// ([`Gpu::subgroup_size`]), else workgroup.
    pub fn for_gpu(gpu: &Gpu) -> Self {
        if gpu.subgroup_size() == Some(COOP) { Self::Subgroup } else { Self::Workgroup }
    }
}

/// What [`tiled_source`] gives.
#[derive(Debug, Clone)]
pub struct TiledSource {
    /// The shader.
    pub src: String,
    /// Per phase, the groups whose uniform buffers it binds (`cascade_J`
    /// in order: the groups that are not baked).
    pub bound: Vec<Vec<usize>>,
    /// Per phase, the survivors a workgroup takes: [`phase_workgroup`],
    /// or 1 for a cooperative phase ([`coop_phase`]).
    pub windows: Vec<u32>,
}

/// One tile of a layer: its integral origin, its block of grid windows
/// and its region of the survivor lists.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tile {
    pub layer: u32,
    /// Integral origin (`c0 * ystep`, `r0 * ystep`).
    pub tx0: u32,
    pub ty0: u32,
    /// Grid windows `c0..c0 + gc` x `r0..r0 + gr`.
    pub c0: u32,
    pub r0: u32,
    pub gc: u32,
    pub gr: u32,
    /// First entry of its list region (`gc * gr` entries).
    pub list_base: u32,
}

/// A layer's tiles: its first tile, tiles per row, the grid windows of a
/// full tile (columns, rows), and the integral columns between the origins
/// of two tiles side by side (`block.0 * ystep`, the strips' pitch).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LayerTiles {
    pub first: u32,
    pub tiles_x: u32,
    pub block: (u32, u32),
    pub pitch: u32,
}

impl LayerTiles {
    /// Whether the strips lie a multiple of 4 columns apart, so that four
    /// columns from a multiple of 4 lie side by side in every strip that
    /// holds them (`tile_columns4`'s and the pyramid's vec4 stores).
    pub fn quad(&self) -> bool {
        self.pitch.is_multiple_of(4)
    }
}

/// The tiles of every layer, row by row, and each layer's tile grid. A full
/// tile holds the windows whose origins are at most `TILE - 1 - window`
/// apart, so that a window and its last row and column stay in the tile.
pub fn tile_layout(c: &Cascade, levels: &[ScaleLevel]) -> (Vec<Tile>, Vec<LayerTiles>) {
    let mut tiles = Vec::new();
    let mut per_layer = Vec::with_capacity(levels.len());
    let mut list_base = 0;
    for (k, l) in levels.iter().enumerate() {
        let step = l.ystep.max(1);
        let block = |win: u32| ((TILE - 1).saturating_sub(win) / step + 1).max(1);
        let (bx, by) = (block(c.window.0), block(c.window.1));
        let (cols, rows) = l.grid();
        let lt = LayerTiles { first: tiles.len() as u32, tiles_x: cols.div_ceil(bx), block: (bx, by), pitch: bx * step };
        for r0 in (0..rows).step_by(by as usize) {
            for c0 in (0..cols).step_by(bx as usize) {
                let (gc, gr) = (bx.min(cols - c0), by.min(rows - r0));
                tiles.push(Tile { layer: k as u32, tx0: c0 * step, ty0: r0 * step, c0, r0, gc, gr, list_base });
                list_base += gc * gr;
            }
        }
        per_layer.push(lt);
    }
    (tiles, per_layer)
}

/// The tiled pipelines of a [`super::gpu::GpuCascade`].
#[derive(Debug)]
pub(super) struct TiledPipes {
    pub pack: wgpu::ComputePipeline,
    pub columns: wgpu::ComputePipeline,
    pub columns4: wgpu::ComputePipeline,
    pub walk: wgpu::ComputePipeline,
    pub scan: wgpu::ComputePipeline,
    pub phases: Vec<TilePhase>,
}

/// One phase of the tiled passes.
#[derive(Debug)]
pub(super) struct TilePhase {
    /// `tile_phase_P`.
    pub pipeline: wgpu::ComputePipeline,
    /// The survivors a workgroup takes ([`TiledSource::windows`]): its
    /// workgroup size, or 1 for a cooperative phase.
    pub per_group: u32,
    /// The stage groups it runs.
    pub groups: Vec<usize>,
    /// Those whose uniform buffers it binds (the others are baked).
    pub bound: Vec<usize>,
}

/// How a tiled entry point sees a binding.
#[derive(Debug, Clone, Copy)]
enum Slot {
    Uniform,
    Read,
    ReadWrite,
}

use Slot::{Read, ReadWrite, Uniform};

const PACK: &[(u32, Slot)] = &[(0, Uniform), (1, Read), (2, Uniform), (15, Read), (16, ReadWrite)];
const WALK: &[(u32, Slot)] = &[
    (0, Uniform),
    (2, Uniform),
    (3, Uniform),
    (6, ReadWrite),
    (7, ReadWrite),
    (10, Uniform),
    (12, Uniform),
    (13, ReadWrite),
    (14, ReadWrite),
    (21, Uniform),
];
const COLUMNS: &[(u32, Slot)] =
    &[(0, Uniform), (2, Uniform), (18, ReadWrite), (19, Uniform), (20, ReadWrite), (22, Uniform), (23, Uniform)];
const COLUMNS4: &[(u32, Slot)] =
    &[(0, Uniform), (2, Uniform), (19, Uniform), (22, Uniform), (23, Uniform), (24, ReadWrite), (25, ReadWrite)];
const FIRST: &[(u32, Slot)] = &[(0, Uniform), (2, Uniform), (3, Uniform), (4, ReadWrite), (10, Uniform), (12, Uniform), (21, Uniform)];
const GATE: &[(u32, Slot)] = &[(0, Uniform), (2, Uniform), (4, ReadWrite), (6, ReadWrite), (9, Read), (14, ReadWrite)];
const SCAN: &[(u32, Slot)] = &[(2, Uniform), (4, ReadWrite), (6, ReadWrite), (14, ReadWrite), (15, Read)];
const PHASE: &[(u32, Slot)] =
    &[(0, Uniform), (2, Uniform), (5, Read), (6, ReadWrite), (7, ReadWrite), (14, ReadWrite), (10, Uniform), (12, Uniform)];

/// A pipeline of `entry` with an explicit layout of `slots`: which of the
/// tile tables and cascade buffers an entry point reads depends on what is
/// baked, so the bind groups bind one fixed set and the layout says so.
fn pipeline(gpu: &Gpu, module: &wgpu::ShaderModule, entry: &str, slots: &[(u32, Slot)]) -> Result<wgpu::ComputePipeline, GpuError> {
    let dev = gpu.device();
    let entries: Vec<wgpu::BindGroupLayoutEntry> = slots
        .iter()
        .map(|&(binding, slot)| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: match slot {
                    Uniform => wgpu::BufferBindingType::Uniform,
                    Read => wgpu::BufferBindingType::Storage { read_only: true },
                    ReadWrite => wgpu::BufferBindingType::Storage { read_only: false },
                },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        })
        .collect();
    gpu.scoped(|| {
        let bgl = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(entry), entries: &entries });
        let layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(entry),
            bind_group_layouts: &[Some(&bgl)],
            immediate_size: 0,
        });
        dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: Some(&layout),
            module,
            entry_point: Some(entry),
            compilation_options: wgpu::PipelineCompilationOptions::default(),
            cache: None,
        })
    })
    .map_err(|e| GpuError::Shader { label: format!("cascade::{entry}"), message: e.to_string() })
}

impl TiledPipes {
    /// `phases` and, for each, the groups whose uniform buffers it binds
    /// ([`tiled_source`]).
    pub fn new(gpu: &Gpu, module: &wgpu::ShaderModule, phases: Vec<Vec<usize>>, bound: Vec<Vec<usize>>, windows: &[u32]) -> Result<Self, GpuError> {
        Ok(Self {
            pack: pipeline(gpu, module, "tile_pack", PACK)?,
            columns: pipeline(gpu, module, "tile_columns", COLUMNS)?,
            columns4: pipeline(gpu, module, "tile_columns4", COLUMNS4)?,
            walk: pipeline(gpu, module, "tile_walk", WALK)?,
            scan: pipeline(gpu, module, "tile_scan", SCAN)?,
            phases: phases
                .into_iter()
                .zip(bound)
                .enumerate()
                .map(|(p, (groups, bound))| {
                    let mut slots = PHASE.to_vec();
                    slots.extend((0..bound.len() as u32).map(|j| (PHASE_BINDING + j, Uniform)));
                    let pipeline = pipeline(gpu, module, &format!("tile_phase_{p}"), &slots)?;
                    let per_group = windows.get(p).copied().unwrap_or_else(|| phase_workgroup(p));
                    Ok(TilePhase { pipeline, per_group, groups, bound })
                })
                .collect::<Result<_, GpuError>>()?,
        })
    }

}

/// The skin gate of the tiled passes: `tile_gate` per tile, then
/// `tile_first_listed` per tile on the windows that passed.
#[derive(Debug)]
pub(super) struct TileGate {
    gate: wgpu::ComputePipeline,
    listed: wgpu::ComputePipeline,
}

impl TileGate {
    pub fn new(gpu: &Gpu, module: &wgpu::ShaderModule) -> Result<Self, GpuError> {
        let mut listed = FIRST.to_vec();
        listed.extend([(5, Read), (14, ReadWrite)]);
        Ok(Self { gate: pipeline(gpu, module, "tile_gate", GATE)?, listed: pipeline(gpu, module, "tile_first_listed", &listed)? })
    }
}

/// What the tiled passes of one frame geometry bind.
#[derive(Debug)]
pub(super) struct TiledPlan {
    pub n_tiles: u32,
    /// Survivor counters: (phases + 1) x tiles, then the gate's (tiles).
    pub tile_counts: wgpu::Buffer,
    /// Where one range of `n_tiles` counters is read back ([`Self::run`]).
    count_staging: wgpu::Buffer,
    /// Each tile's list capacity (its grid windows).
    caps: Vec<u32>,
    /// (bind group, tiles) of each tile buffer's pack dispatch.
    pack_bgs: Vec<(wgpu::BindGroup, u32)>,
    /// `tile_columns`' dispatches, one a band ([`column_bands`]): whether
    /// it runs `tile_columns4`, its bind group and workgroups.
    column_bgs: Vec<(bool, wgpu::BindGroup, u32)>,
    /// Workgroups of each tile's gate pass (a workgroup per `WG` windows).
    first_groups: Vec<u32>,
    /// Each tile's `tile_walk` bind group and workgroups.
    walk_bgs: Vec<(wgpu::BindGroup, u32)>,
    /// The skin gate's bind groups, when gated.
    gated: Option<GatedBinds>,
    scan_bg: wgpu::BindGroup,
    /// Per phase: each tile's bind group.
    phase_bgs: Vec<Vec<wgpu::BindGroup>>,
    total_rows: u32,
    /// The list the last phase writes the candidates to.
    pub final_list: usize,
    /// The strips as the pyramid can fill them itself ([`Self::strip_target`]).
    strip_target: Option<StripTarget>,
}

/// Each tile's gate pass and listed first pass.
#[derive(Debug)]
struct GatedBinds {
    gate: Vec<wgpu::BindGroup>,
    listed: Vec<wgpu::BindGroup>,
}

/// One dispatch of `tile_columns`: rows `r0 .. r0 + rows` of a layer's
/// row prefixes, read through two 64 KiB uniform views of `ii` that start
/// at words `sum_view` and `sq_view` (aligned as uniform offsets must be),
/// the band's first row `sum_skew` and `sq_skew` words into them. `quad`:
/// `tile_columns4` takes it, four columns an invocation, because the
/// layer's strip pitch is a multiple of 4.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ColumnBand {
    pub layer: u32,
    pub quad: bool,
    pub stride: u32,
    pub r0: u32,
    pub rows: u32,
    pub sum_view: u64,
    pub sum_skew: u32,
    pub sq_view: u64,
    pub sq_skew: u32,
}

/// The bands of rows that `tile_columns` takes a dispatch each, every
/// layer's in order from its first row: as many rows each as both views
/// hold. `align` is the adapter's uniform offset alignment in bytes. The
/// last view may reach up to 64 KiB past the tables (`ii` is that much
/// longer on the tiled path).
pub fn column_bands(
    offsets: &[LayerOffsets],
    ii_rows: &[u32],
    per_layer: &[LayerTiles],
    align: u64,
) -> Result<Vec<ColumnBand>, GpuError> {
    let words = u64::from(TILE * TILE);
    let align_words = (align / 4).max(1);
    let view = |at: u64| {
        let v = at / align_words * align_words;
        (v, (at - v) as u32)
    };
    let mut out = Vec::new();
    for (k, ((o, &rows), lt)) in offsets.iter().zip(ii_rows).zip(per_layer).enumerate() {
        let quad = lt.quad();
        let stride = u64::from(o.stride);
        let mut r0 = 0u32;
        while r0 < rows {
            let (sum_view, sum_skew) = view(u64::from(o.sum) + u64::from(r0) * stride);
            let (sq_view, sq_skew) = view(u64::from(o.sqsum) + u64::from(r0) * stride);
            let fit = (words - u64::from(sum_skew.max(sq_skew))) / stride.max(1);
            if fit == 0 {
                return Err(GpuError::Input {
                    kernel: "cascade",
                    reason: format!("layer {k}: a table row of {stride} words does not fit a 64 KiB uniform view"),
                });
            }
            let n = (fit as u32).min(rows - r0);
            out.push(ColumnBand { layer: k as u32, quad, stride: o.stride, r0, rows: n, sum_view, sum_skew, sq_view, sq_skew });
            r0 += n;
        }
    }
    Ok(out)
}

/// Where the sums of the tiled path lie ([`strip_layout`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StripLayout {
    /// Per layer: its first strip's first word and the words of a strip.
    pub layers: Vec<(u32, u32)>,
    /// Per tile: the first word of its `TILE` x `TILE` view.
    pub tiles: Vec<u64>,
    /// Words in all.
    pub words: u64,
}

/// The column strips that hold the finished sums (`strips` in
/// shaders/cascade.wgsl): a layer has a strip per column of tiles, `TILE`
/// words wide at `TILE` words a row, as many rows as its table has or as its
/// last tile row reaches down to, whichever is more; so that each tile is a
/// contiguous `TILE` x `TILE` slice of its strip, which a uniform binding
/// views directly. `ii_rows` is each layer's table rows (`height + 1`).
pub fn strip_layout(tiles: &[Tile], per_layer: &[LayerTiles], ii_rows: &[u32]) -> StripLayout {
    let mut layers = Vec::with_capacity(per_layer.len());
    let mut at = 0u64;
    for (k, lt) in per_layer.iter().enumerate() {
        let reach = tiles.iter().filter(|t| t.layer == k as u32).map(|t| t.ty0 + TILE).max().unwrap_or(0);
        let rows = reach.max(ii_rows.get(k).copied().unwrap_or(0));
        let strip = u64::from(rows) * u64::from(TILE);
        layers.push((at as u32, strip as u32));
        at += strip * u64::from(lt.tiles_x);
    }
    let tiles = tiles
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let lt = per_layer.get(t.layer as usize).copied().unwrap_or_default();
            let (base, strip) = layers.get(t.layer as usize).copied().unwrap_or((0, 0));
            let tc = (i as u32).saturating_sub(lt.first) % lt.tiles_x.max(1);
            u64::from(base) + u64::from(tc) * u64::from(strip) + u64::from(t.ty0) * u64::from(TILE)
        })
        .collect();
    StripLayout { layers, tiles, words: at }
}

/// What [`TiledPlan::new`] binds from the plan.
pub(super) struct TiledInputs<'a> {
    pub cascade: &'a Cascade,
    pub tiles: &'a [Tile],
    pub ii: &'a wgpu::Buffer,
    pub layers: &'a wgpu::Buffer,
    pub words: &'a [wgpu::Buffer],
    pub flags: &'a wgpu::Buffer,
    pub lists: &'a [wgpu::Buffer; 2],
    pub counts: &'a wgpu::Buffer,
    pub capacity: u32,
    pub total_rows: u32,
    /// Each layer's tables in `ii`.
    pub offsets: &'a [LayerOffsets],
    /// Each layer's table rows (`height + 1`).
    pub ii_rows: Vec<u32>,
    /// Each layer's tile grid ([`tile_layout`]).
    pub layer_tiles: &'a [LayerTiles],
    pub skin_min: u32,
    /// The gate's pipelines and skin integral, when gated.
    pub gate: Option<(&'a TileGate, &'a wgpu::Buffer)>,
}

/// One direct dispatch per tile over its list of `counts[t]` entries, in
/// workgroups that take `per_group` entries each (the pipeline already
/// set); tiles with an empty list are skipped.
fn dispatch_lists(pass: &mut wgpu::ComputePass<'_>, per_tile: &[wgpu::BindGroup], counts: &[u32], per_group: u32) {
    for (bg, &n) in per_tile.iter().zip(counts) {
        if n > 0 {
            pass.set_bind_group(0, bg, &[]);
            pass.dispatch_workgroups(n.div_ceil(per_group), 1, 1);
        }
    }
}

fn entry(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry { binding, resource: buffer.as_entire_binding() }
}

fn slice(binding: u32, buffer: &wgpu::Buffer, offset: u64, size: u64) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding { buffer, offset, size: NonZeroU64::new(size) }),
    }
}

impl TiledPlan {
    pub fn new(gpu: &Gpu, pipes: &TiledPipes, inp: &TiledInputs<'_>) -> Result<Self, GpuError> {
        let dev = gpu.device();
        let limits = dev.limits();
        let n_tiles = inp.tiles.len() as u32;
        let haar = inp.cascade.kind == FeatureKind::Haar;
        // The sums lie in column strips ([`strip_layout`]); tile buffers
        // hold the tilted sums (cascades with tilted features).
        let tilted = haar && inp.cascade.has_tilted;
        let strips_at = strip_layout(inp.tiles, inp.layer_tiles, &inp.ii_rows);
        let strip_bytes = (strips_at.words * 4).max(TILE_BYTES);
        let bind_max = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
        if strip_bytes > bind_max {
            return Err(GpuError::Input {
                kernel: "cascade",
                reason: format!("the tiled sums need {} MiB, the adapter binds at most {} MiB", strip_bytes >> 20, bind_max >> 20),
            });
        }
        let strip_buffer = |label: &str| {
            dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: strip_bytes,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            })
        };
        let strips = strip_buffer("cascade sum strips");
        // The squared sums in strips of the same layout, which the
        // variance test reads through uniform views as the sums.
        let sq_strips = strip_buffer("cascade squared-sum strips");
        // The pyramid's strips pass where its workgroup is one subgroup: its
        // workgroup-memory scan took 109-135 ms at 640x480 on one core on
        // llvmpipe against 16 ms by shuffles, and the rows and columns
        // passes 42-53.
        let quads = inp.layer_tiles.iter().all(LayerTiles::quad);
        let one_subgroup = gpu.subgroup_size() == Some(crate::pyramid::STRIP_WG);
        let strip_target = (!tilted && quads && one_subgroup).then(|| StripTarget {
            sums: strips.clone(),
            squares: sq_strips.clone(),
            geometry: strips_at.layers.iter().zip(inp.layer_tiles).map(|(&(base, strip), lt)| [base, strip, lt.pitch, lt.tiles_x]).collect(),
        });
        let mut info: Vec<u32> = strips_at.layers.iter().flat_map(|&(base, strip)| [base, strip, 0, 0]).collect();
        info.resize(255 * 4, 0);
        let strip_info = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("cascade strip info"),
            contents: bytemuck::cast_slice(&info),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        // Tilted tile buffers: as many tiles each as one storage binding holds.
        let per_buf = (bind_max / TILE_BYTES).max(1) as u32;
        let tile_bufs: Vec<wgpu::Buffer> = (0..if tilted { n_tiles.div_ceil(per_buf) } else { 0 })
            .map(|b| {
                let n = per_buf.min(n_tiles - b * per_buf);
                dev.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("cascade tiles"),
                    size: u64::from(n) * TILE_BYTES,
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::STORAGE,
                    mapped_at_creation: false,
                })
            })
            .collect();
        // Tile t's table b: its tilted tile (b = 2, cascades with tilted
        // features), else its view of the sums' strips (every tile entry
        // point binds both).
        let tile_slice = |binding: u32, t: u32, b: u32| match tile_bufs.get((t / per_buf) as usize) {
            Some(buf) if b == 2 && tilted => slice(binding, buf, u64::from(t % per_buf) * TILE_BYTES, TILE_BYTES),
            _ => slice(binding, &strips, strips_at.tiles.get(t as usize).copied().unwrap_or(0) * 4, TILE_BYTES),
        };
        let tile_sq = |t: u32| slice(21, &sq_strips, strips_at.tiles.get(t as usize).copied().unwrap_or(0) * 4, TILE_BYTES);
        let table: Vec<u32> = inp
            .tiles
            .iter()
            .flat_map(|t| [t.layer, t.tx0, t.ty0, t.list_base, t.gc * t.gr, 0, 0, 0])
            .collect();
        let tile_table = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("cascade tile table"),
            contents: bytemuck::cast_slice(&table),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let n_phases = pipes.phases.len() as u32;
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        let row_skip = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("cascade row skips"),
            size: u64::from(inp.total_rows).max(1) * 4,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let tile_counts = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("cascade tile counts"),
            size: u64::from((n_phases + 2) * n_tiles).max(4) * 4,
            usage: storage | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let count_staging = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("cascade tile counts read-back"),
            size: u64::from(n_tiles).max(1) * 4,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        // Every dispatch's Params in a slot of one uniform buffer.
        let align = u64::from(limits.min_uniform_buffer_offset_alignment).max(1);
        let slot = (size_of::<Params>() as u64).div_ceil(align) * align;
        let mut slots: Vec<Params> = Vec::new();
        let base = Params { capacity: inp.capacity, skin_min: inp.skin_min, n_tiles, ..Params::default() };
        let for_tile = |t: &Tile, p: Params| Params {
            layer: t.layer,
            tx0: t.tx0,
            ty0: t.ty0,
            c0: t.c0,
            r0: t.r0,
            gc: t.gc,
            gr: t.gr,
            list_base: t.list_base,
            tile_cap: t.gc * t.gr,
            ..p
        };
        // tile_columns' dispatches, one a band.
        let bands = column_bands(inp.offsets, &inp.ii_rows, inp.layer_tiles, align)?;
        let band_slot0 = slots.len();
        for b in &bands {
            slots.push(Params { layer: b.layer, r0: b.r0, gr: b.rows, band_sum: b.sum_skew, band_sq: b.sq_skew, ..base });
        }
        // tile_pack's dispatches, one a tilted tile buffer.
        let pack_slot0 = slots.len();
        for b in 0..tile_bufs.len() as u32 {
            slots.push(Params { tile_base: b * per_buf, ..base });
        }
        let first_slot0 = slots.len();
        // (count_out: the tile's list counter, for tile_walk.)
        for (i, t) in inp.tiles.iter().enumerate() {
            slots.push(for_tile(t, Params { count_out: i as u32, ..base }));
        }
        // The gate: each tile's pass, then each tile's listed pass.
        let gate_base = (n_phases + 1) * n_tiles;
        let gate_slot0 = slots.len();
        for (i, t) in inp.tiles.iter().enumerate() {
            slots.push(for_tile(t, Params { count_out: gate_base + i as u32, ..base }));
        }
        let listed_slot0 = slots.len();
        for (i, t) in inp.tiles.iter().enumerate() {
            slots.push(for_tile(t, Params { count_in: gate_base + i as u32, ..base }));
        }
        let phase_slot0 = slots.len();
        for p in 0..n_phases {
            for (i, t) in inp.tiles.iter().enumerate() {
                let i = i as u32;
                slots.push(for_tile(
                    t,
                    Params {
                        count_in: p * n_tiles + i,
                        count_out: (p + 1) * n_tiles + i,
                        out_global: u32::from(p + 1 == n_phases),
                        ..base
                    },
                ));
            }
        }
        let mut bytes = vec![0u8; slots.len() * slot as usize];
        for (i, p) in slots.iter().enumerate() {
            let at = i * slot as usize;
            bytes[at..at + size_of::<Params>()].copy_from_slice(bytemuck::bytes_of(p));
        }
        let params = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("cascade tile params"),
            contents: &bytes,
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let psize = size_of::<Params>() as u64;
        let pslot = |i: usize| slice(0, &params, i as u64 * slot, psize);
        let bg = |pipe: &wgpu::ComputePipeline, entries: &[wgpu::BindGroupEntry<'_>]| {
            dev.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("cascade tiles"),
                layout: &pipe.get_bind_group_layout(0),
                entries,
            })
        };
        let words0 = inp.words.first().ok_or_else(|| GpuError::Input { kernel: "cascade", reason: "no stage words".into() })?;
        gpu.scoped(|| -> Result<Self, GpuError> {
            let pack_bgs = tile_bufs
                .iter()
                .enumerate()
                .map(|(b, buf)| {
                    let n = per_buf.min(n_tiles - b as u32 * per_buf);
                    let e = [pslot(pack_slot0 + b), entry(1, inp.ii), entry(2, inp.layers), entry(15, &tile_table), entry(16, buf)];
                    (bg(&pipes.pack, &e), n)
                })
                .collect();
            let column_bgs = bands
                .iter()
                .enumerate()
                .map(|(i, b)| {
                    let (s, q) = if b.quad { (24, 25) } else { (18, 20) };
                    let e = [
                        pslot(band_slot0 + i),
                        entry(2, inp.layers),
                        entry(s, &strips),
                        entry(19, &strip_info),
                        entry(q, &sq_strips),
                        slice(22, inp.ii, b.sum_view * 4, TILE_BYTES),
                        slice(23, inp.ii, b.sq_view * 4, TILE_BYTES),
                    ];
                    let (pipe, cols) = if b.quad { (&pipes.columns4, b.stride.div_ceil(4)) } else { (&pipes.columns, b.stride) };
                    (b.quad, bg(pipe, &e), cols.div_ceil(WG))
                })
                .collect();
            // The gate's first pass of tile i, on its gate list (lists[1]:
            // the phases overwrite it later).
            let listed_for = |pipe: &wgpu::ComputePipeline, slot: usize, i: usize| {
                let t = i as u32;
                let e = [
                    pslot(slot),
                    entry(2, inp.layers),
                    entry(3, words0),
                    entry(4, inp.flags),
                    tile_slice(10, t, 0),
                    tile_slice(12, t, 2),
                    tile_sq(t),
                    entry(5, &inp.lists[1]),
                    entry(14, &tile_counts),
                ];
                bg(pipe, &e)
            };
            let walk_bgs = inp
                .tiles
                .iter()
                .enumerate()
                .map(|(i, tile)| {
                    let t = i as u32;
                    let e = [
                        pslot(first_slot0 + i),
                        entry(2, inp.layers),
                        entry(3, words0),
                        entry(6, &inp.lists[0]),
                        entry(7, inp.counts),
                        tile_slice(10, t, 0),
                        tile_slice(12, t, 2),
                        entry(13, &row_skip),
                        entry(14, &tile_counts),
                        tile_sq(t),
                    ];
                    (bg(&pipes.walk, &e), tile.gr.div_ceil(WALK_WG))
                })
                .collect();
            let gated = inp.gate.map(|(g, skin)| GatedBinds {
                gate: (0..inp.tiles.len())
                    .map(|i| {
                        let e = [
                            pslot(gate_slot0 + i),
                            entry(2, inp.layers),
                            entry(4, inp.flags),
                            entry(6, &inp.lists[1]),
                            entry(9, skin),
                            entry(14, &tile_counts),
                        ];
                        bg(&g.gate, &e)
                    })
                    .collect(),
                listed: (0..inp.tiles.len()).map(|i| listed_for(&g.listed, listed_slot0 + i, i)).collect(),
            });
            let scan_bg = bg(
                &pipes.scan,
                &[entry(2, inp.layers), entry(4, inp.flags), entry(6, &inp.lists[0]), entry(14, &tile_counts), entry(15, &tile_table)],
            );
            let mut phase_bgs = Vec::new();
            let mut s = phase_slot0;
            for (p, phase) in pipes.phases.iter().enumerate() {
                let (src, dst) = (&inp.lists[p % 2], &inp.lists[(p + 1) % 2]);
                let mut per_tile = Vec::with_capacity(inp.tiles.len());
                for t in 0..n_tiles {
                    let mut e = vec![
                        pslot(s),
                        entry(2, inp.layers),
                        entry(5, src),
                        entry(6, dst),
                        entry(7, inp.counts),
                        entry(14, &tile_counts),
                        tile_slice(10, t, 0),
                        tile_slice(12, t, 2),
                    ];
                    for (j, &g) in phase.bound.iter().enumerate() {
                        let w = inp.words.get(g + 1).ok_or_else(|| GpuError::Input {
                            kernel: "cascade",
                            reason: format!("phase {p} names stage group {g}"),
                        })?;
                        e.push(entry(PHASE_BINDING + j as u32, w));
                    }
                    per_tile.push(bg(&phase.pipeline, &e));
                    s += 1;
                }
                phase_bgs.push(per_tile);
            }
            Ok(Self {
                n_tiles,
                tile_counts,
                count_staging,
                caps: inp.tiles.iter().map(|t| t.gc * t.gr).collect(),
                pack_bgs,
                column_bgs,
                first_groups: inp.tiles.iter().map(|t| (t.gc * t.gr).div_ceil(WG)).collect(),
                walk_bgs,
                gated,
                scan_bg,
                phase_bgs,
                total_rows: inp.total_rows,
                final_list: pipes.phases.len() % 2,
                strip_target,
            })
        })?
    }

    /// Where the pyramid can write the finished sums itself (its
    /// `resize_strips_*`, in place of [`Self::record_columns`]): every
    /// layer's strips, where each layer's lie a multiple of 4 columns apart,
    /// the cascade has no tilted features and the device's subgroups are
    /// the strips workgroup's [`crate::pyramid::STRIP_WG`] lanes (llvmpipe).
    pub fn strip_target(&self) -> Option<&StripTarget> {
        self.strip_target.as_ref()
    }

    /// Finishes the integral images that the pyramid left as row prefix
    /// sums (`tile_columns`: the sums and the squared sums into the strips
    /// that the tiles view).
    pub fn record_columns(&self, pass: &mut wgpu::ComputePass<'_>, pipes: &TiledPipes) {
        let mut set = None;
        for (quad, bg, x) in &self.column_bgs {
            if set != Some(*quad) {
                pass.set_pipeline(if *quad { &pipes.columns4 } else { &pipes.columns });
                set = Some(*quad);
            }
            pass.set_bind_group(0, bg, &[]);
            pass.dispatch_workgroups(*x, 1, 1);
        }
    }

    /// Copies the tilted sums into the tiles (`tile_pack`, cascades with
    /// tilted features; [`Self::record_columns`] fills the sums).
    pub fn record_pack(&self, pass: &mut wgpu::ComputePass<'_>, pipes: &TiledPipes) {
        if !self.pack_bgs.is_empty() {
            pass.set_pipeline(&pipes.pack);
            for (bg, n) in &self.pack_bgs {
                pass.set_bind_group(0, bg, &[]);
                pass.dispatch_workgroups(TILE * TILE / 4 / WG, *n, 1);
            }
        }
    }

    /// The first pass and the scan of every tile in one (`tile_walk`), the
    /// tiles of a layer in order, as the walk needs.
    pub fn record_walk(&self, pass: &mut wgpu::ComputePass<'_>, pipes: &TiledPipes) {
        pass.set_pipeline(&pipes.walk);
        for (bg, groups) in &self.walk_bgs {
            pass.set_bind_group(0, bg, &[]);
            pass.dispatch_workgroups(*groups, 1, 1);
        }
    }

    /// The skin gate of every tile (a plan made for it): each tile's
    /// passing windows to its gate list.
    fn record_gate(&self, pass: &mut wgpu::ComputePass<'_>, gate: &TileGate, binds: &GatedBinds) {
        pass.set_pipeline(&gate.gate);
        for (bg, &groups) in binds.gate.iter().zip(&self.first_groups) {
            pass.set_bind_group(0, bg, &[]);
            pass.dispatch_workgroups(groups, 1, 1);
        }
    }

    /// The first pass of every tile on its gate list, `counts[t]` windows.
    fn record_listed(&self, pass: &mut wgpu::ComputePass<'_>, gate: &TileGate, binds: &GatedBinds, counts: &[u32]) {
        pass.set_pipeline(&gate.listed);
        dispatch_lists(pass, &binds.listed, counts, WG);
    }

    /// OpenCV's scan order, into each tile's list.
    pub fn record_scan(&self, pass: &mut wgpu::ComputePass<'_>, pipes: &TiledPipes) {
        let (x, y) = super::gpu::dims(self.total_rows);
        pass.set_pipeline(&pipes.scan);
        pass.set_bind_group(0, &self.scan_bg, &[]);
        pass.dispatch_workgroups(x, y, 1);
    }

    /// Phase `p` of every tile on its survivors, `counts[t]` of tile t (as
    /// [`Self::read_counts`] gives them); tiles without any are skipped.
    pub fn record_phase(&self, pass: &mut wgpu::ComputePass<'_>, pipes: &TiledPipes, p: usize, counts: &[u32]) {
        let (Some(per_tile), Some(phase)) = (self.phase_bgs.get(p), pipes.phases.get(p)) else { return };
        pass.set_pipeline(&phase.pipeline);
        dispatch_lists(pass, per_tile, counts, phase.per_group);
    }

    /// Copies counters `first .. first + n_tiles` (phase p's input counts
    /// start at `p * n_tiles`) into the read-back buffer at the end of
    /// `enc`, submits it and returns each tile's count, at most its
    /// capacity.
    pub fn read_counts(&self, gpu: &Gpu, mut enc: wgpu::CommandEncoder, first: u32) -> Result<Vec<u32>, GpuError> {
        let size = u64::from(self.n_tiles) * 4;
        if size == 0 {
            // Nothing to read (a mapped range may not be empty); the work in
            // `enc` still goes.
            gpu.scoped(|| gpu.queue().submit(Some(enc.finish())))?;
            return Ok(Vec::new());
        }
        enc.copy_buffer_to_buffer(&self.tile_counts, u64::from(first) * 4, &self.count_staging, 0, size);
        gpu.scoped(|| gpu.queue().submit(Some(enc.finish())))?;
        let bytes = crate::context::map_read(gpu, &self.count_staging, size)?;
        Ok(bytemuck::cast_slice::<u8, u32>(&bytes).iter().zip(&self.caps).map(|(&n, &cap)| n.min(cap)).collect())
    }

    /// The gate list counters' first index.
    fn gate_counters(&self) -> u32 {
        (self.phase_bgs.len() as u32 + 1) * self.n_tiles
    }

    /// Every tiled pass of a frame after the work in `enc` (its tile
    /// counters cleared), with the skin gate when `gate` is given and the
    /// plan was made for it. Each pass over survivor lists is dispatched
    /// directly, with each tile's count read back before it, and tiles
    /// without survivors are skipped. With one indirect dispatch per tile
    /// (arguments written by a pass on the GPU) the phases took as much CPU
    /// time as wall time on llvmpipe's two threads, and the frame took 300
    /// ms where it now takes 240 (640x480, default cascade). So this
    /// submits once per list pass and reads `n_tiles` words back each time.
    /// Returns the encoder with the last phase recorded, for the caller to
    /// submit. `columns`: the strips are still to be made from the row
    /// prefixes in `ii` ([`Self::record_columns`]); else the pyramid wrote
    /// them ([`Self::strip_target`]).
    pub fn run(
        &self,
        gpu: &Gpu,
        pipes: &TiledPipes,
        gate: Option<&TileGate>,
        mut enc: wgpu::CommandEncoder,
        columns: bool,
    ) -> Result<wgpu::CommandEncoder, GpuError> {
        let new_encoder = || gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("cascade tiles") });
        let gated = gate.zip(self.gated.as_ref());
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("cascade tiles"), timestamp_writes: None });
            if columns {
                self.record_columns(&mut pass, pipes);
            }
            self.record_pack(&mut pass, pipes);
            match gated {
                Some((g, b)) => self.record_gate(&mut pass, g, b),
                None => self.record_walk(&mut pass, pipes),
            }
        }
        if let Some((g, b)) = gated {
            let counts = self.read_counts(gpu, enc, self.gate_counters())?;
            enc = new_encoder();
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("cascade tiles"), timestamp_writes: None });
            self.record_listed(&mut pass, g, b, &counts);
            self.record_scan(&mut pass, pipes);
        }
        for p in 0..pipes.phases.len() {
            let counts = self.read_counts(gpu, enc, p as u32 * self.n_tiles)?;
            enc = new_encoder();
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("cascade tiles"), timestamp_writes: None });
            self.record_phase(&mut pass, pipes, p, &counts);
        }
        Ok(enc)
    }
}
