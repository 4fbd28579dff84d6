// Haar / LBP cascade evaluation with stage-wise compaction of survivors.
// CPU twin: engine/src/cascade/cpu.rs (same arithmetic, same results).
//
// Buffers
//   ii       : every layer's integral images (sum, sqsum, tilted), u32 mod 2^32
//   layers   : per-layer meta (see Layer) after a small header
//   cascade  : this pass's stages of the cascade flattened to u32 words, in a
//              uniform buffer (engine/src/cascade/gpu.rs `stage_words`):
//              llvmpipe reads a storage word at a per-invocation address
//              lane by lane (~5 ns), a uniform one with a plain gather
//   flags    : one word per grid window after `first`: 0 = flat (rejected by
//              the variance test), 1 = failed stage 0, else the bits of the
//              variance normalisation factor (passed stage 0)
//   list_in / list_out : survivors, 2 words each: layer | x << 8 | y << 20,
//              and the bits of the window's normalisation factor
//   counts   : atomic survivor counters, one per list
//   args     : indirect dispatch arguments, 3 words per stage group
//   tile_*   : the tiled passes (IntegralSpace::Tiles, CPU adapters; see
//              the end of this file and engine/src/cascade/tiles.rs)
//
// Exactness: window sums are exact with wrapping u32 arithmetic; Haar feature
// sums are exact in f32 (integer weights, sums < 2^24); the normalisation
// factor is the correctly rounded float of 1/sqrt(n), found by an exact
// integer test; stage sums are exact 64-bit fixed point (2^-40).

struct Params {
    // First and one-past-last stage of this pass.
    stage_from: u32,
    stage_to: u32,
    // Which counter this pass reads (list_in) and appends to (list_out).
    count_in: u32,
    count_out: u32,
    // Capacity of every survivor list, in entries.
    capacity: u32,
    // Which indirect-argument slot `prepare` writes.
    args_slot: u32,
    // first_skin: a window passes the skin gate when 256 * skin >= skin_min * area.
    skin_min: u32,
    // tile_phase_*: append to the final list (else to the tile's list).
    out_global: u32,
    // The tiled passes (tile_*): this dispatch's tile of layer `layer`: the
    // integral origin (tx0, ty0) of its uniform tiles, its grid windows
    // (c0, r0) .. (c0 + gc, r0 + gr), its list region and capacity.
    layer: u32,
    tx0: u32,
    ty0: u32,
    c0: u32,
    r0: u32,
    gc: u32,
    gr: u32,
    list_base: u32,
    tile_cap: u32,
    // tile_pack: tiles in all, the first tile of this dispatch's buffer.
    n_tiles: u32,
    tile_base: u32,
    // tile_columns: where this band's first row of the sum and of the
    // squared sum lies in its uniform view of `ii` (words).
    band_sum: u32,
    band_sq: u32,
    _pad2: u32,
    _pad3: u32,
    _pad4: u32,
}

struct Layer {
    sum_ofs: u32,
    sq_ofs: u32,
    tilt_ofs: u32,
    stride: u32,
    cols: u32,      // grid columns: ceil(scan_width / ystep)
    rows: u32,      // grid rows: ceil(scan_height / ystep)
    ystep: u32,
    first_window: u32, // index of this layer's first grid window in `flags`
    first_row: u32,    // index of this layer's first grid row
    // For the skin gate, the window's rect in the frame as OpenCV reports
    // it (cpu::window_rect): the layer's scale (f32 bits), the rect size
    // (w | h << 16) and the frame size (w | h << 16).
    scale_bits: u32,
    win_wh: u32,
    image_wh: u32,
    // The tiled passes: this layer's first tile, tiles per tile row, the
    // grid windows a full tile holds (cols | rows << 16), integral rows.
    tile_first: u32,
    tiles_x: u32,
    tile_g: u32,
    ii_rows: u32,
}

struct Counts {
    n: array<atomic<u32>, 16>,
}

// layers[0..4] = (n_layers, total_windows, total_rows, total_cols: integral
// columns, stride each, which no pass reads now), then Layer structs
// (at most 255: gpu.rs refuses more). A uniform buffer, for the reason given
// at `cascade`.
struct Layers {
    n_layers: u32,
    total_windows: u32,
    total_rows: u32,
    total_cols: u32,
    layer: array<Layer, 255>,
}

// Cascade header word indices.
const H_KIND: u32 = 0u;        // 0 = Haar, 1 = LBP
const H_NSTAGES: u32 = 1u;
const H_FLAT_LO: u32 = 2u;
const H_FLAT_HI: u32 = 3u;
const H_NORM_X: u32 = 4u;      // normrect x, y, w, h
const H_STAGES: u32 = 8u;
const H_TREES: u32 = 9u;
const H_NODES: u32 = 10u;
const H_LEAVES: u32 = 11u;
const H_FEATS: u32 = 12u;
const H_SUBSETS: u32 = 13u;
const H_STAGE_BASE: u32 = 14u; // the first stage these words hold
const H_STUMPS: u32 = 15u;     // COMPACT: the stump records, COMPACT_WORDS a tree
const H_WEIGHTS: u32 = 9u;     // COMPACT: the rect weights a record indexes (4 words)
const COMPACT_WORDS: u32 = 6u; // gpu.rs COMPACT_WORDS

const WG: u32 = 64u;
// Lanes of a cooperative phase's workgroup, one window (tiles.rs COOP):
// llvmpipe's SIMD width at 256 bits.
const COOP: u32 = 8u;

// CASCADE SHAPE BEGIN
// What this shader evaluates: GpuCascade::new replaces these two lines
// (engine/src/cascade/gpu.rs `shape_consts`) so that the compiler drops the
// code of the other kind. llvmpipe runs both sides of a branch under a lane
// mask, even a uniform one; with constants the untaken side is gone.
const LBP: bool = false;     // an LBP cascade (else Haar)
const TILTED: bool = true;   // a Haar cascade with tilted features
const STUMPS: bool = false;  // every tree a single node
const COMPACT: bool = false; // Haar stumps as compact records (H_STUMPS)
// CASCADE SHAPE END

// INTEGRAL SPACE BEGIN
// Where the cascade reads the integral images (engine/src/cascade/gpu.rs
// `IntegralSpace`): this default reads `ii`, a storage buffer (passes
// first, scan, stages). GpuCascade replaces this block with readers of
// uniform tiles of TILE x TILE words (the sums: views of the strips that
// `tile_columns` writes; the tilted sums: copies `tile_pack` makes)
// (passes tile_*): llvmpipe reads a uniform word at a per-invocation
// address with a plain gather, ~10x cheaper than a storage word.

// Word p of the sum and of the squared sum: p is the layer's index
// (y * stride + x).
fn ii_sum(l: Layer, p: u32) -> u32 {
    return ii[l.sum_ofs + p];
}

fn ii_sq(l: Layer, p: u32) -> u32 {
    return ii[l.sq_ofs + p];
}

// The sum or the tilted table's word p.
fn ii_sum_or_tilt(l: Layer, tilted: bool, p: u32) -> u32 {
    return ii[select(l.sum_ofs, l.tilt_ofs, tilted) + p];
}
// INTEGRAL SPACE END

// Side of a uniform tile in words: 128 x 128 words = 64 KiB.
const TILE: u32 = 128u;
const TILE_WORDS: u32 = 16384u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> ii: array<u32>;
@group(0) @binding(2) var<uniform> layers: Layers;
@group(0) @binding(3) var<uniform> cascade: array<vec4<u32>, 4096>; // gpu.rs UNIFORM_WORDS / 4

fn cw(i: u32) -> u32 {
    return cascade[i >> 2u][i & 3u];
}

// ---------------------------------------------------------------- integers

// a * b as (lo, hi).
fn mul_wide(a: u32, b: u32) -> vec2<u32> {
    let a0 = a & 0xffffu;
    let a1 = a >> 16u;
    let b0 = b & 0xffffu;
    let b1 = b >> 16u;
    let p00 = a0 * b0;
    let p01 = a0 * b1;
    let p10 = a1 * b0;
    let p11 = a1 * b1;
    let mid = (p00 >> 16u) + (p01 & 0xffffu) + (p10 & 0xffffu);
    let lo = (p00 & 0xffffu) | (mid << 16u);
    let hi = p11 + (p01 >> 16u) + (p10 >> 16u) + (mid >> 16u);
    return vec2<u32>(lo, hi);
}

fn add64(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let lo = a.x + b.x;
    let carry = select(0u, 1u, lo < a.x);
    return vec2<u32>(lo, a.y + b.y + carry);
}

fn sub64(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let borrow = select(0u, 1u, a.x < b.x);
    return vec2<u32>(a.x - b.x, a.y - b.y - borrow);
}

// Signed 64-bit a >= b (two's complement in (lo, hi)).
fn ge64s(a: vec2<u32>, b: vec2<u32>) -> bool {
    let ah = bitcast<i32>(a.y);
    let bh = bitcast<i32>(b.y);
    return (ah > bh) | ((ah == bh) & (a.x >= b.x));
}

// Unsigned 64-bit a <= b.
fn le64u(a: vec2<u32>, b: vec2<u32>) -> bool {
    return (a.y < b.y) | ((a.y == b.y) & (a.x <= b.x));
}

// Bit length of the 128-bit product a * b (a, b < 2^64).
fn bitlen_mul(a: vec2<u32>, b: vec2<u32>) -> u32 {
    let p00 = mul_wide(a.x, b.x);
    let p01 = mul_wide(a.x, b.y);
    let p10 = mul_wide(a.y, b.x);
    let p11 = mul_wide(a.y, b.y);
    // limbs r0..r3 with carries
    let r0 = p00.x;
    var s1 = vec2<u32>(p00.y, 0u);
    s1 = add64(s1, vec2<u32>(p01.x, 0u));
    s1 = add64(s1, vec2<u32>(p10.x, 0u));
    let r1 = s1.x;
    var s2 = vec2<u32>(s1.y, 0u);
    s2 = add64(s2, vec2<u32>(p01.y, 0u));
    s2 = add64(s2, vec2<u32>(p10.y, 0u));
    s2 = add64(s2, vec2<u32>(p11.x, 0u));
    let r2 = s2.x;
    let r3 = s2.y + p11.y;
    if r3 != 0u { return 96u + firstLeadingBit(r3) + 1u; }
    if r2 != 0u { return 64u + firstLeadingBit(r2) + 1u; }
    if r1 != 0u { return 32u + firstLeadingBit(r1) + 1u; }
    if r0 != 0u { return firstLeadingBit(r0) + 1u; }
    return 0u;
}

// Is m^2 * n > 1 for the midpoint m = k * 2^f (k odd, k < 2^26)?
// k^2 * n is never a power of two, so this is bitlen(k^2 n) > -2f.
fn mid_sq_times_n_gt1(k: u32, f: i32, n: vec2<u32>) -> bool {
    let k2 = mul_wide(k, k);
    let bl = i32(bitlen_mul(k2, n));
    return bl > -2 * f;
}

// RSQRT BEGIN
// The correctly rounded f32 of 1 / sqrt(n), n > 0 (n < 2^62). On devices
// with f64 (CPU adapters), engine/src/cascade/gpu.rs `f64_rsqrt_source`
// puts OpenCV's own double formula here instead, which the CPU twin uses.
fn rsqrt_rn(n: vec2<u32>) -> f32 {
    let nf = f32(n.y) * 4294967296.0 + f32(n.x);
    return rsqrt_search(bitcast<u32>(inverseSqrt(nf)), n);
}

// The correctly rounded f32 of 1 / sqrt(n) from the bits `first` of a
// float at most 8 ulps from it, such as inverseSqrt's (Vulkan allows 2).
fn rsqrt_search(first: u32, n: vec2<u32>) -> f32 {
    var c = first;
    // Walk up while 1/sqrt(n) lies above c's upper midpoint.
    for (var i = 0; i < 8; i++) {
        let m = (c & 0x7fffffu) | 0x800000u;
        let e = i32((c >> 23u) & 0xffu) - 150;
        if mid_sq_times_n_gt1(2u * m + 1u, e - 1, n) { break; }
        c = c + 1u;
    }
    // Walk down while 1/sqrt(n) lies below c's lower midpoint.
    for (var i = 0; i < 8; i++) {
        let frac = c & 0x7fffffu;
        let m = frac | 0x800000u;
        let e = i32((c >> 23u) & 0xffu) - 150;
        var k = 2u * m - 1u;
        var f = e - 1;
        if frac == 0u {
            k = 4u * m - 1u;
            f = e - 2;
        }
        if !mid_sq_times_n_gt1(k, f, n) { break; }
        c = c - 1u;
    }
    return bitcast<f32>(c);
}
// RSQRT END

// ---------------------------------------------------------------- features

fn rect_sum(l: Layer, base: i32, stride: i32, x: i32, y: i32, w: i32, h: i32) -> u32 {
    let p0 = u32(base + y * stride + x);
    let p2 = p0 + u32(h * stride);
    return ii_sum(l, p0) - ii_sum(l, p0 + u32(w)) - ii_sum(l, p2) + ii_sum(l, p2 + u32(w));
}

// rect_sum of the squared sum.
fn rect_sq(l: Layer, base: i32, stride: i32, x: i32, y: i32, w: i32, h: i32) -> u32 {
    let p0 = u32(base + y * stride + x);
    let p2 = p0 + u32(h * stride);
    return ii_sq(l, p0) - ii_sq(l, p0 + u32(w)) - ii_sq(l, p2) + ii_sq(l, p2 + u32(w));
}

// Either kind of rect sum with one set of reads: the corners are selected.
fn any_sum(l: Layer, base: i32, stride: i32, x: i32, y: i32, w: i32, h: i32, tilted: bool) -> u32 {
    let p0 = u32(base + y * stride + x);
    let p1 = select(p0 + u32(w), u32(base + (y + h) * stride + (x - h)), tilted);
    let p2 = select(p0 + u32(h * stride), u32(base + (y + w) * stride + (x + w)), tilted);
    let p3 = select(p0 + u32(h * stride + w), u32(base + (y + w + h) * stride + (x + w - h)), tilted);
    return ii_sum_or_tilt(l, tilted, p0) - ii_sum_or_tilt(l, tilted, p1) - ii_sum_or_tilt(l, tilted, p2)
        + ii_sum_or_tilt(l, tilted, p3);
}

// The fixed-point value (2^-40, gpu.rs `to_fixed`) of a leaf given as its
// f32 bits: m * 2^(e - 150) is m * 2^(e - 110) in fixed point, a shift,
// exact because gpu.rs `compact_stumps` takes only cascades whose every
// leaf is exact in fixed point (so a right shift drops only zeros and the
// value stays under 2^63).
fn leaf_fixed(b: u32) -> vec2<u32> {
    let e = i32((b >> 23u) & 0xffu);
    let m = select((b & 0x7fffffu) | 0x800000u, 0u, e == 0);
    let k = e - 110;
    let down = u32(clamp(-k, 0, 31));
    let s = u32(clamp(k, 0, 63)) & 31u;
    let small = vec2<u32>(m >> down, 0u);
    let mid = vec2<u32>(m << s, select(m >> ((32u - s) & 31u), 0u, s == 0u));
    let big = vec2<u32>(0u, m << s);
    let v = select(select(mid, big, k >= 32), small, k < 0);
    return select(v, sub64(vec2<u32>(0u, 0u), v), (b >> 31u) != 0u);
}

fn lbp_cell(l: Layer, base: i32, stride: i32, x: i32, y: i32, w: i32, h: i32) -> i32 {
    return bitcast<i32>(rect_sum(l, base, stride, x, y, w, h));
}

// STAGE EVAL BEGIN
// Feature values and stage evaluation, reading the cascade's words with
// cw(). engine/src/cascade/gpu.rs copies this block once for each of a
// tiled phase's uniform buffers (cw -> cw_J, each function name -> name_J).
// A compact rect (x | y << 7 | w << 14 | h << 21 | tilted << 28 | weight
// << 29, the weight an index into the header's table) times its weight.
fn compact_rect(l: Layer, base: i32, stride: i32, packed: u32) -> f32 {
    let x = i32(packed & 0x7fu);
    let y = i32((packed >> 7u) & 0x7fu);
    let w = i32((packed >> 14u) & 0x7fu);
    let h = i32((packed >> 21u) & 0x7fu);
    var s: u32;
    if TILTED {
        s = any_sum(l, base, stride, x, y, w, h, ((packed >> 28u) & 1u) != 0u);
    } else {
        s = rect_sum(l, base, stride, x, y, w, h);
    }
    // Constant addresses: four loads, not a gather.
    let k = packed >> 29u;
    let wt = select(select(cw(H_WEIGHTS), cw(H_WEIGHTS + 1u), k == 1u), select(cw(H_WEIGHTS + 2u), cw(H_WEIGHTS + 3u), k == 3u), k >= 2u);
    return bitcast<f32>(wt) * f32(bitcast<i32>(s));
}

// The leaf of compact stump record r (gpu.rs `compact_stumps`: threshold,
// three rects, the left and right leaves as f32) for the window, in fixed
// point: one gathered read a word, and one for the leaf taken. `three`
// (a constant at every call) reads the third rect; without it a stump of
// two rects gives the same value, its empty third rect adding +0.0.
fn compact_leaf(l: Layer, base: i32, stride: i32, vnf: f32, r: u32, three: bool) -> vec2<u32> {
    var v = 0.0 + compact_rect(l, base, stride, cw(r + 1u));
    v = v + compact_rect(l, base, stride, cw(r + 2u));
    if three {
        v = v + compact_rect(l, base, stride, cw(r + 3u));
    }
    let go_left = v * vnf < bitcast<f32>(cw(r));
    return leaf_fixed(cw(r + select(5u, 4u, go_left)));
}

// Rect r of Haar feature record f: its weight times its sum.
fn haar_rect(l: Layer, base: i32, stride: i32, f: u32, r: u32) -> f32 {
    let wt = bitcast<f32>(cw(f + 12u + r));
    let q = f + 4u * r;
    let x = bitcast<i32>(cw(q));
    let y = bitcast<i32>(cw(q + 1u));
    let w = bitcast<i32>(cw(q + 2u));
    let h = bitcast<i32>(cw(q + 3u));
    var s: u32;
    if TILTED {
        s = any_sum(l, base, stride, x, y, w, h, cw(f + 15u) != 0u);
    } else {
        s = rect_sum(l, base, stride, x, y, w, h);
    }
    return wt * f32(bitcast<i32>(s));
}

// The three rects in order, straight-line: a third rect of weight 0 adds
// +0.0, which leaves the sum as the CPU twin's (it skips that rect).
fn haar_value(l: Layer, base: i32, stride: i32, fi: u32) -> f32 {
    let f = cw(H_FEATS) + fi * 16u;
    var v = 0.0 + haar_rect(l, base, stride, f, 0u);
    v = v + haar_rect(l, base, stride, f, 1u);
    return v + haar_rect(l, base, stride, f, 2u);
}

fn lbp_code(l: Layer, base: i32, stride: i32, fi: u32) -> u32 {
    let f = cw(H_FEATS) + fi * 4u;
    let x = bitcast<i32>(cw(f));
    let y = bitcast<i32>(cw(f + 1u));
    let w = bitcast<i32>(cw(f + 2u));
    let h = bitcast<i32>(cw(f + 3u));
    let c = lbp_cell(l, base, stride, x + w, y + h, w, h);
    var code = 0u;
    code |= select(0u, 128u, lbp_cell(l, base, stride, x, y, w, h) >= c);
    code |= select(0u, 64u, lbp_cell(l, base, stride, x + w, y, w, h) >= c);
    code |= select(0u, 32u, lbp_cell(l, base, stride, x + 2 * w, y, w, h) >= c);
    code |= select(0u, 16u, lbp_cell(l, base, stride, x + 2 * w, y + h, w, h) >= c);
    code |= select(0u, 8u, lbp_cell(l, base, stride, x + 2 * w, y + 2 * h, w, h) >= c);
    code |= select(0u, 4u, lbp_cell(l, base, stride, x + w, y + 2 * h, w, h) >= c);
    code |= select(0u, 2u, lbp_cell(l, base, stride, x, y + 2 * h, w, h) >= c);
    code |= select(0u, 1u, lbp_cell(l, base, stride, x, y + h, w, h) >= c);
    return code;
}

// The node record at word nd: the next node (> 0) or minus the leaf (<= 0).
fn node_step(l: Layer, base: i32, stride: i32, vnf: f32, nd: u32) -> i32 {
    let fi = cw(nd);
    var go_left: bool;
    if LBP {
        let code = lbp_code(l, base, stride, fi);
        let word = cw(cw(H_SUBSETS) + cw(nd + 1u) * 8u + (code >> 5u));
        go_left = (word & (1u << (code & 31u))) != 0u;
    } else {
        go_left = haar_value(l, base, stride, fi) * vnf < bitcast<f32>(cw(nd + 1u));
    }
    return select(bitcast<i32>(cw(nd + 3u)), bitcast<i32>(cw(nd + 2u)), go_left);
}

// The first failed stage in [from, to), or `to` if all pass.
fn eval_stages(l: Layer, base: i32, stride: i32, vnf: f32, first_stage: u32, to: u32) -> u32 {
    let st0 = cw(H_STAGES);
    let tr0 = cw(H_TREES);
    let nd0 = cw(H_NODES);
    let lv0 = cw(H_LEAVES);
    for (var si = first_stage; si < to; si++) {
        let st = st0 + (si - cw(H_STAGE_BASE)) * 4u;
        let first = cw(st);
        // Compact records: the count of three-rect stumps in the high half.
        let ntrees = cw(st + 1u) & 0xffffu;
        var sum = vec2<u32>(0u, 0u);
        if COMPACT {
            // One compact stump record a tree (compact_leaf).
            let sp0 = cw(H_STUMPS);
            for (var t = first; t < first + ntrees; t++) {
                sum = add64(sum, compact_leaf(l, base, stride, vnf, sp0 + t * COMPACT_WORDS, true));
            }
        }
        for (var t = first; t < first + select(ntrees, 0u, COMPACT); t++) {
            let first_node = cw(tr0 + t * 2u);
            let first_leaf = cw(tr0 + t * 2u + 1u);
            var idx = node_step(l, base, stride, vnf, nd0 + first_node * 4u);
            if !STUMPS {
                loop {
                    if idx <= 0 { break; }
                    idx = node_step(l, base, stride, vnf, nd0 + (first_node + u32(idx)) * 4u);
                }
            }
            let lf = lv0 + (first_leaf + u32(-idx)) * 2u;
            sum = add64(sum, vec2<u32>(cw(lf), cw(lf + 1u)));
        }
        if !ge64s(sum, vec2<u32>(cw(st + 2u), cw(st + 3u))) {
            return si;
        }
    }
    return to;
}

// One lane's share of compact stump stage si for one window: the leaves of
// stumps lane, lane + COOP, lane + 2 COOP, ... summed. A cooperative phase
// (engine/src/cascade/tiles.rs `tiled_source`) runs one window on COOP
// lanes and adds their sums, so that no lane waits on another window. The
// stage's stumps of two rects come first (gpu.rs `stage_words`): a loop of
// their own skips the third rect's four reads, and +0.0 for it would leave
// the sum as it is.
fn coop_stage(l: Layer, base: i32, stride: i32, vnf: f32, si: u32, lane: u32) -> vec2<u32> {
    let st = cw(H_STAGES) + (si - cw(H_STAGE_BASE)) * 4u;
    let first = cw(st);
    let n = cw(st + 1u);
    let end = first + (n & 0xffffu);
    let mid = end - (n >> 16u);
    let sp0 = cw(H_STUMPS);
    var sum = vec2<u32>(0u, 0u);
    var t = first + lane;
    for (; t < mid; t += COOP) {
        sum = add64(sum, compact_leaf(l, base, stride, vnf, sp0 + t * COMPACT_WORDS, false));
    }
    for (; t < end; t += COOP) {
        sum = add64(sum, compact_leaf(l, base, stride, vnf, sp0 + t * COMPACT_WORDS, true));
    }
    return sum;
}

// Stage si's threshold in fixed point.
fn stage_threshold(si: u32) -> vec2<u32> {
    let st = cw(H_STAGES) + (si - cw(H_STAGE_BASE)) * 4u;
    return vec2<u32>(cw(st + 2u), cw(st + 3u));
}

// STAGE EVAL END

// FIRST STAGE BEGIN
// Stage 0 of the first pass: the tiled source (engine/src/cascade/tiles.rs)
// puts the stage here as straight-line code when it can.
fn first_stage_passes(l: Layer, base: i32, stride: i32, vnf: f32) -> bool {
    return eval_stages(l, base, stride, vnf, 0u, 1u) != 0u;
}
// FIRST STAGE END

// 0 = flat (rejected), else the normalisation factor (1.0 for LBP).
fn variance_norm(l: Layer, base: i32, stride: i32) -> f32 {
    if LBP { return 1.0; }
    let nx = bitcast<i32>(cw(H_NORM_X));
    let ny = bitcast<i32>(cw(H_NORM_X + 1u));
    let nw = bitcast<i32>(cw(H_NORM_X + 2u));
    let nh = bitcast<i32>(cw(H_NORM_X + 3u));
    let s = bitcast<i32>(rect_sum(l, base, stride, nx, ny, nw, nh));
    let sq = rect_sq(l, base, stride, nx, ny, nw, nh);
    let a = mul_wide(u32(nw * nh), sq);
    let sa = u32(abs(s));
    let b = mul_wide(sa, sa);
    // Straight-line (llvmpipe runs both sides of a branch, and a return
    // splits the lane mask): a flat window gets 0, its rsqrt runs on 1.
    let n = sub64(a, b);
    let flat = le64u(a, b) | le64u(n, vec2<u32>(cw(H_FLAT_LO), cw(H_FLAT_HI)));
    return select(rsqrt_rn(select(n, vec2<u32>(1u, 0u), flat)), 0.0, flat);
}


// The last layer whose first window (by_row: first grid row) is <= i
// (binary search; layers are in order and both grow). `by_row` is a literal
// at each call.
fn find_layer(i: u32, by_row: bool) -> u32 {
    var lo = 0u;
    var hi = layers.n_layers;
    while hi - lo > 1u {
        let mid = (lo + hi) / 2u;
        let first = select(layers.layer[mid].first_window, layers.layer[mid].first_row, by_row);
        if first <= i { lo = mid; } else { hi = mid; }
    }
    return lo;
}

// ---------------------------------------------------------------- passes

@group(0) @binding(4) var<storage, read_write> flags: array<u32>;

// The frame's skin integral (the skin kernel's `skin_ii`), for first_skin.
@group(0) @binding(9) var<storage, read> skin_ii: array<u32>;

// The fast mode's skin gate for window (x, y) of layer l: enough skin in
// the window's rect in the frame (the CPU twin is cpu::SkinCounts::passes).
fn skin_ok(l: Layer, x: u32, y: u32) -> bool {
    let scale = bitcast<f32>(l.scale_bits);
    let x0 = i32(round(f32(x) * scale));
    let y0 = i32(round(f32(y) * scale));
    let iw = i32(l.image_wh & 0xffffu);
    let ih = i32(l.image_wh >> 16u);
    let w = max(min(x0 + i32(l.win_wh & 0xffffu), iw) - x0, 0);
    let h = max(min(y0 + i32(l.win_wh >> 16u), ih) - y0, 0);
    let stride = u32(iw + 1);
    let p0 = u32(y0) * stride + u32(x0);
    let p2 = p0 + u32(h) * stride;
    let n = skin_ii[p0] - skin_ii[p0 + u32(w)] - skin_ii[p2] + skin_ii[p2 + u32(w)];
    return (w > 0) & (h > 0) & le64u(mul_wide(params.skin_min, u32(w * h)), mul_wide(n, 256u));
}

// A grid window: its layer and its origin in the layer.
struct Window {
    l: Layer,
    x: u32,
    y: u32,
}

fn window_of(i: u32) -> Window {
    let k = find_layer(i, false);
    let l = layers.layer[k];
    let local = i - l.first_window;
    return Window(l, (local % l.cols) * l.ystep, (local / l.cols) * l.ystep);
}

// Pass 1: every grid window of every layer: variance test and stage 0
// (first_skin: after the skin gate, which rejects as the variance test does).
// Two entry points rather than a switch: llvmpipe runs both sides of a
// branch, so a runtime switch would cost the ungated pass the gate's reads.
@compute @workgroup_size(64)
fn first(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.y * nwg.x * WG + gid.x;
    if i >= layers.total_windows { return; }
    let w = window_of(i);
    judge_first(i, w.l, i32(w.y * w.l.stride + w.x), i32(w.l.stride));
}

@compute @workgroup_size(64)
fn first_skin(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.y * nwg.x * WG + gid.x;
    if i >= layers.total_windows { return; }
    let w = window_of(i);
    if !skin_ok(w.l, w.x, w.y) {
        flags[i] = 0u;
        return;
    }
    judge_first(i, w.l, i32(w.y * w.l.stride + w.x), i32(w.l.stride));
}

// Grid window i (at `base` in its integral tables): its flag.
fn judge_first(i: u32, l: Layer, base: i32, stride: i32) {
    let vnf = variance_norm(l, base, stride);
    // One store of the three outcomes. (llvmpipe runs stage 0 for flat
    // windows too, under a mask; a GPU skips it where a whole warp is flat,
    // as with the fast mode's variance floor.)
    var flag = 0u;
    if vnf != 0.0 {
        flag = select(1u, bitcast<u32>(vnf), first_stage_passes(l, base, stride, vnf));
    }
    flags[i] = flag;
}

struct Survivors {
    item: array<vec2<u32>>,
}

@group(0) @binding(5) var<storage, read> list_in: Survivors;
@group(0) @binding(6) var<storage, read_write> list_out: Survivors;
@group(0) @binding(7) var<storage, read_write> counts: Counts;
@group(0) @binding(8) var<storage, read_write> args: array<u32>;

fn append(k: u32, x: u32, y: u32, vnf_bits: u32) {
    let at = atomicAdd(&counts.n[params.count_out], 1u);
    if at < params.capacity {
        list_out.item[at] = vec2<u32>(k | (x << 8u) | (y << 20u), vnf_bits);
    }
}

// Grid row r of all layers: its layer, row in the layer, y and first window.
struct ScanRow {
    k: u32,
    l: Layer,
    row: u32,
    y: u32,
    start: u32,
}

fn scan_row(r: u32) -> ScanRow {
    let k = find_layer(r, true);
    let l = layers.layer[k];
    let row = r - l.first_row;
    return ScanRow(k, l, row, row * l.ystep, l.first_window + row * l.cols);
}

// Pass 2: one thread per grid row replays OpenCV's scan order: the window
// after one that failed stage 0 is skipped. Survivors of stage 0 that the
// scan visits are appended.
@compute @workgroup_size(64)
fn scan(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let r = gid.y * nwg.x * WG + gid.x;
    if r >= layers.total_rows { return; }
    let sr = scan_row(r);
    let l = sr.l;
    var visited = true;
    for (var c = 0u; c < l.cols; c++) {
        let f = flags[sr.start + c];
        if visited & (f >= 2u) {
            append(sr.k, c * l.ystep, sr.y, f);
        }
        visited = !(visited & (f == 1u));
    }
}

// Pass 3..: survivors of the previous group run stages [stage_from, stage_to).
@compute @workgroup_size(64)
fn stages(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.y * nwg.x * WG + gid.x;
    let n = min(atomicLoad(&counts.n[params.count_in]), params.capacity);
    if i >= n { return; }
    let e = list_in.item[i];
    let k = e.x & 0xffu;
    let x = (e.x >> 8u) & 0xfffu;
    let y = e.x >> 20u;
    let l = layers.layer[k];
    let base = i32(y * l.stride + x);
    if eval_stages(l, base, i32(l.stride), bitcast<f32>(e.y), params.stage_from, params.stage_to) == params.stage_to {
        append(k, x, y, e.y);
    }
}

// Indirect arguments for the next `stages` pass from the survivor count.
@compute @workgroup_size(1)
fn prepare() {
    let n = min(atomicLoad(&counts.n[params.count_in]), params.capacity);
    let groups = (n + WG - 1u) / WG;
    let x = max(min(groups, 65535u), 1u);
    let y = (groups + x - 1u) / x;
    let a = params.args_slot * 3u;
    args[a] = x;
    args[a + 1u] = y;
    args[a + 2u] = 1u;
}

// ---------------------------------------------------------------- tiled passes
//
// IntegralSpace::Tiles: the same evaluation, with the integral images read
// from uniform tiles. A tile holds TILE x TILE words of a layer's tables from integral
// origin (tx0, ty0): enough for the grid windows whose origins lie in its
// (gc x gr) block (engine/src/cascade/gpu.rs `tile_layout`). One dispatch
// per tile for each pass (a bind group binds the tile's ranges); survivors
// go to the tile's own region of the lists, so the next pass of a tile
// reads only its own survivors.

// A tile: its layer, integral origin, list region and capacity.
struct TileInfo {
    layer: u32,
    tx0: u32,
    ty0: u32,
    list_base: u32,
    cap: u32,
    _p0: u32,
    _p1: u32,
    _p2: u32,
}

struct TileCounts {
    n: array<atomic<u32>>,
}

@group(0) @binding(14) var<storage, read_write> tile_counts: TileCounts;
@group(0) @binding(15) var<storage, read> tile_table: array<TileInfo>;
@group(0) @binding(16) var<storage, read_write> tiles_out: array<vec4<u32>>;

// Copies every tile's tilted sums out of `ii` (tile_columns writes the
// sums into strips that the tiles view), four words an invocation:
// workgroup (x, y) = (quads, tile - params.tile_base). Words outside the
// layer are 0 (no window reads them).
@compute @workgroup_size(64)
fn tile_pack(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) li: u32) {
    let info = tile_table[params.tile_base + wid.y];
    let l = layers.layer[info.layer];
    let q = wid.x * 64u + li;
    let gx = info.tx0 + (q % (TILE / 4u)) * 4u;
    let gy = info.ty0 + q / (TILE / 4u);
    let row = l.tilt_ofs + min(gy, l.ii_rows - 1u) * l.stride;
    var v = vec4<u32>(0u);
    for (var k = 0u; k < 4u; k++) {
        let x = gx + k;
        v[k] = select(0u, ii[row + min(x, l.stride - 1u)], (x < l.stride) & (gy < l.ii_rows));
    }
    tiles_out[wid.y * (TILE_WORDS / 4u) + q] = v;
}

// The finished sums of every layer in column strips: strip j of layer k
// holds its table's columns j * px .. j * px + TILE (px = the tiles' origin
// pitch, the block's grid columns * ystep) at TILE words a row, from word
// strip_info[k].x + j * strip_info[k].y, enough rows that each tile of the
// strip is a TILE x TILE slice of it (tiles.rs `strip_layout`): a tile's
// uniform binding views its strip at its row, so nothing copies the sums
// into tiles. Every table column lies in one strip or two (tiles_fit:
// windows at most TILE / 2 wide, so px >= TILE / 2).
@group(0) @binding(18) var<storage, read_write> strips: array<u32>;
@group(0) @binding(19) var<uniform> strip_info: array<vec4<u32>, 255>;
// The squared sums in strips of the same layout (the variance test reads
// them through the tiles' uniform views).
@group(0) @binding(20) var<storage, read_write> sq_strips: array<u32>;
// A band of rows of one layer's row prefixes (the pyramid's rows pass
// leaves them in `ii`), the sum's and the squared sum's, each a uniform
// view of `ii`: llvmpipe reads a uniform word for about a tenth of a
// storage word.
@group(0) @binding(22) var<uniform> band_sum: array<vec4<u32>, 4096>;
@group(0) @binding(23) var<uniform> band_sq: array<vec4<u32>, 4096>;

// Where integral column x of layer k lies in its strips: in one (some) or
// two (two), at words hi (strip j_hi) and lo (strip j_lo) of their first
// rows; in none past the last tile's reach.
struct StripAt {
    some: bool,
    two: bool,
    hi: u32,
    lo: u32,
}

fn strip_at(l: Layer, k: u32, x: u32) -> StripAt {
    let si = strip_info[k];
    let px = (l.tile_g & 0xffffu) * l.ystep;
    let j_hi = min(x / px, l.tiles_x - 1u);
    let j_lo = select(0u, (x - TILE + px) / px, x >= TILE);
    return StripAt(j_lo <= j_hi, j_lo < j_hi, si.x + j_hi * si.y + x - j_hi * px, si.x + j_lo * si.y + x - j_lo * px);
}

// The columns pass of the integral images on the tiled path, in place of
// integral.wgsl's `columns` and of copying the sums into tiles, one
// dispatch a band of rows of a layer (params: layer, rows r0 .. r0 + gr,
// the band's views at band_sum and band_sq), the bands of a layer in order:
// one invocation per integral column adds the band's row prefixes to the
// column sums of the row above it (read back from the strips) and writes
// the sums and the squared sums into their strips.
@compute @workgroup_size(64)
fn tile_columns(@builtin(global_invocation_id) gid: vec3<u32>) {
    let l = layers.layer[params.layer];
    let x = gid.x;
    if x >= l.stride {
        return;
    }
    let at = strip_at(l, params.layer, x);
    if !at.some {
        return;
    }
    var acc_s = 0u;
    var acc_q = 0u;
    if params.r0 > 0u {
        acc_s = strips[at.hi + (params.r0 - 1u) * TILE];
        acc_q = sq_strips[at.hi + (params.r0 - 1u) * TILE];
    }
    for (var r = 0u; r < params.gr; r++) {
        let i = params.band_sum + r * l.stride + x;
        let j = params.band_sq + r * l.stride + x;
        acc_s += band_sum[i >> 2u][i & 3u];
        acc_q += band_sq[j >> 2u][j & 3u];
        let y = (params.r0 + r) * TILE;
        strips[at.hi + y] = acc_s;
        sq_strips[at.hi + y] = acc_q;
        if (at.two) {
            strips[at.lo + y] = acc_s;
            sq_strips[at.lo + y] = acc_q;
        }
    }
}

// tile_columns4's views of the strips, four columns a word.
@group(0) @binding(24) var<storage, read_write> strips4: array<vec4<u32>>;
@group(0) @binding(25) var<storage, read_write> sq_strips4: array<vec4<u32>>;

// Row r of a band's four table words from column x, of the sum and of the
// squared sum (uniform views), zero past the table's row (stride words).
struct Band4 {
    s: vec4<u32>,
    q: vec4<u32>,
}

fn band4(r: u32, x: u32, stride: u32) -> Band4 {
    let last = TILE_WORDS - 1u;
    var s = vec4<u32>(0u);
    var q = vec4<u32>(0u);
    for (var k = 0u; k < 4u; k++) {
        let i = min(params.band_sum + r * stride + x + k, last);
        let j = min(params.band_sq + r * stride + x + k, last);
        s[k] = band_sum[i >> 2u][i & 3u];
        q[k] = band_sq[j >> 2u][j & 3u];
    }
    let inside = vec4<u32>(x) + vec4<u32>(0u, 1u, 2u, 3u) < vec4<u32>(stride);
    return Band4(select(vec4<u32>(0u), s, inside), select(vec4<u32>(0u), q, inside));
}

// tile_columns four columns an invocation, for layers whose tiles' origin
// pitch px is a multiple of 4 (tiles.rs `ColumnBand::quad`): then a strip's
// first column, its last and every strip position of a column are too, so
// the four columns x .. x + 3 lie in the same strips, side by side, and go
// there as one vec4 store each (on llvmpipe a storage store is a per-lane
// loop, and a vec4 costs about twice a word: examples/load_costs.rs).
// Columns past the table get zeros.
@compute @workgroup_size(64)
fn tile_columns4(@builtin(global_invocation_id) gid: vec3<u32>) {
    let l = layers.layer[params.layer];
    let x = 4u * gid.x;
    if x >= l.stride {
        return;
    }
    let at = strip_at(l, params.layer, x);
    if !at.some {
        return;
    }
    let at_hi = at.hi / 4u;
    let at_lo = at.lo / 4u;
    let row = TILE / 4u;
    var acc_s = vec4<u32>(0u);
    var acc_q = vec4<u32>(0u);
    if params.r0 > 0u {
        acc_s = strips4[at_hi + (params.r0 - 1u) * row];
        acc_q = sq_strips4[at_hi + (params.r0 - 1u) * row];
    }
    for (var r = 0u; r < params.gr; r++) {
        let b = band4(r, x, l.stride);
        acc_s += b.s;
        acc_q += b.q;
        let y = (params.r0 + r) * row;
        strips4[at_hi + y] = acc_s;
        sq_strips4[at_hi + y] = acc_q;
        if (at.two) {
            strips4[at_lo + y] = acc_s;
            sq_strips4[at_lo + y] = acc_q;
        }
    }
}

// Window li of this dispatch's tile: its grid index, layer and tile base.
struct TileWindow {
    i: u32,
    l: Layer,
    x: u32,
    y: u32,
    base: i32,
}

fn tile_window(li: u32) -> TileWindow {
    let l = layers.layer[params.layer];
    let lc = li % params.gc;
    let lr = li / params.gc;
    let col = params.c0 + lc;
    let row = params.r0 + lr;
    return TileWindow(l.first_window + row * l.cols + col, l, col * l.ystep, row * l.ystep, i32((lr * TILE + lc) * l.ystep));
}

// Whether the first window of a grid row's next tile is skipped (the walk
// of the tile before stopped past its end), one word a grid row of all
// layers: tile_walk.
@group(0) @binding(13) var<storage, read_write> row_skip: array<u32>;

// Threads of a tile_walk workgroup: one SIMD row of llvmpipe (a workgroup
// runs on one thread, and a tile has at most TILE / ystep grid rows).
const WALK_WG: u32 = 8u;

// The first pass and the scan of one tile in one: OpenCV's walk along each
// of its grid rows, one invocation a row. A window that fails stage 0
// (not a flat one) makes the walk skip the next, unevaluated, as
// `detectMultiScale` does; a window that passes goes to the tile's list.
// A row goes on where the tile to its left stopped (row_skip): the tiles
// of a layer are dispatched in order, each a dispatch of its own, so the
// tile to the left has finished (tiles.rs `TiledPlan::run`). Each lane
// walks at its own pace, so every pass of the loop evaluates a window in
// every lane still walking: about 60 % of the windows instead of all.
@compute @workgroup_size(WALK_WG)
fn tile_walk(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= params.gr { return; }
    let l = layers.layer[params.layer];
    let lr = gid.x;
    let row = params.r0 + lr;
    let g = l.first_row + row;
    let y = row * l.ystep;
    var lc = select(0u, row_skip[g], params.c0 != 0u);
    loop {
        if lc >= params.gc { break; }
        let base = i32((lr * TILE + lc) * l.ystep);
        let vnf = variance_norm(l, base, i32(TILE));
        let ok = first_stage_passes(l, base, i32(TILE), vnf);
        let live = vnf != 0.0;
        if live & ok {
            tile_append(vec2<u32>(params.layer | (((params.c0 + lc) * l.ystep) << 8u) | (y << 20u), bitcast<u32>(vnf)));
        }
        lc += select(1u, 2u, live & !ok);
    }
    row_skip[g] = lc - params.gc;
}

// The skin gate of the tiled passes, per tile: a window that fails it is
// flagged 0 (as a flat one); the others go to the tile's gate list
// (counter count_out) as their index in the tile, so that
// tile_first_listed evaluates them only. (A gated window in a pass over all
// windows would cost as much as any other: llvmpipe masks a failed lane but still
// runs its uniform reads.)
@compute @workgroup_size(64)
fn tile_gate(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= params.gc * params.gr { return; }
    let w = tile_window(gid.x);
    if !skin_ok(w.l, w.x, w.y) {
        flags[w.i] = 0u;
        return;
    }
    let at = atomicAdd(&tile_counts.n[params.count_out], 1u);
    if at < params.tile_cap {
        list_out.item[params.list_base + at] = vec2<u32>(gid.x, 0u);
    }
}

// The first pass of one tile on the windows its gate list holds.
@compute @workgroup_size(64)
fn tile_first_listed(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = min(atomicLoad(&tile_counts.n[params.count_in]), params.tile_cap);
    if gid.x >= n { return; }
    let w = tile_window(list_in.item[params.list_base + gid.x].x);
    judge_first(w.i, w.l, w.base, i32(TILE));
}

// scan, appending each survivor to its tile's list (counter t).
@compute @workgroup_size(64)
fn tile_scan(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let r = gid.y * nwg.x * WG + gid.x;
    if r >= layers.total_rows { return; }
    let sr = scan_row(r);
    let l = sr.l;
    let gc = l.tile_g & 0xffffu;
    let trow = l.tile_first + (sr.row / (l.tile_g >> 16u)) * l.tiles_x;
    var visited = true;
    for (var c = 0u; c < l.cols; c++) {
        let f = flags[sr.start + c];
        if visited & (f >= 2u) {
            let t = trow + c / gc;
            let at = atomicAdd(&tile_counts.n[t], 1u);
            let info = tile_table[t];
            if at < info.cap {
                list_out.item[info.list_base + at] = vec2<u32>(sr.k | ((c * l.ystep) << 8u) | (sr.y << 20u), f);
            }
        }
        visited = !(visited & (f == 1u));
    }
}

// Survivor li of this tile's list, and whether there is one.
struct TileItem {
    ok: bool,
    l: Layer,
    base: i32,
    item: vec2<u32>,
}

fn tile_item(li: u32) -> TileItem {
    let n = min(atomicLoad(&tile_counts.n[params.count_in]), params.tile_cap);
    let e = list_in.item[params.list_base + min(li, max(n, 1u) - 1u)];
    let x = (e.x >> 8u) & 0xfffu;
    let y = e.x >> 20u;
    let base = i32((y - params.ty0) * TILE + (x - params.tx0));
    return TileItem(li < n, layers.layer[params.layer], base, e);
}

// A survivor of a tiled phase: to the tile's list, or to the final one.
fn tile_append(e: vec2<u32>) {
    if params.out_global != 0u {
        let at = atomicAdd(&counts.n[0], 1u);
        if at < params.capacity { list_out.item[at] = e; }
    } else {
        let at = atomicAdd(&tile_counts.n[params.count_out], 1u);
        if at < params.tile_cap { list_out.item[params.list_base + at] = e; }
    }
}

// TILE PHASES BEGIN
// The phases of the tiled passes, each through its own uniform buffers:
// engine/src/cascade/gpu.rs `tile_phases_wgsl` writes them here.
// TILE PHASES END
