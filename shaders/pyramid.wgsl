// The scale pyramid of detectMultiScale: OpenCV's 8-bit RGB -> gray, then
// OpenCV's bit-exact linear resize (INTER_LINEAR_EXACT) of the gray image to
// every level fused with the rows pass of the level's integral images (the
// prefix sums of each resized row, squared too), all levels in one dispatch
// (two: see resize_rows_wide). The resized images are never stored.
//
// CPU twins: engine/src/pyramid/cpu.rs (`gray_pixel`, `resize_linear_exact`)
// and the rows pass of engine/src/integral/cpu.rs. The gray image is bytes
// packed 4 to a u32 word, 16 to an Rgba32Uint texel, row-major without row
// padding: byte i is (texel(i / 16)[(i / 4) % 4] >> (8 * (i % 4))) & 0xff.

// One pyramid level; the same layout as `LevelGpu` in engine/src/pyramid.rs.
struct Level {
    width: u32,
    height: u32,
    // Unused (the resized images are not stored).
    _pad0: u32,
    _pad1: u32,
    // First word of the level's (w + 1) x (h + 1) sum table in the integral
    // buffer (sq_off and tilt_off below: its squared and tilted tables).
    sum_off: u32,
    // First of the level's `width` x taps in `taps` (its `height` y taps:
    // ytap_off in `ytaps`).
    tap_off: u32,
    // First global row / column / diagonal of the level in the integral passes.
    row_start: u32,
    col_start: u32,
    diag_start: u32,
    // The level's scale (f32 bits), window and step, for the cascade.
    scale_bits: u32,
    window_width: u32,
    window_height: u32,
    step: u32,
    sq_off: u32,
    tilt_off: u32,
    ytap_off: u32,
}

struct Params {
    // Source frame size.
    width: u32,
    height: u32,
    n_levels: u32,
    // Integral table rows of all levels (h + 1 each), and of the leading
    // levels resize_rows_wide takes (the rest: resize_rows_narrow).
    rows: u32,
    wide_rows: u32,
    // The leading levels resize_strips_wide takes.
    wide_levels: u32,
    _pad1: u32,
    _pad2: u32,
}

// OpenCV 4's COLOR_RGB2GRAY weights for 8-bit (RY15, GY15, BY15).
const GRAY_R: u32 = 9798u;
const GRAY_G: u32 = 19235u;
const GRAY_B: u32 = 3735u;
const GRAY_SHIFT: u32 = 15u;

// Tap kinds (engine::pyramid::cpu::Tap::pack).
const TAP_FIRST: u32 = 0u;
const TAP_LERP: u32 = 1u;
const TAP_LAST: u32 = 2u;
const COEF_BITS: u32 = 8u;
const ONE: u32 = 256u;

@group(0) @binding(0) var<uniform> params: Params;
// The frame (engine/src/frame.rs): word i of the packed RGB stream is
// component i % 4 of texel i / 4, 2^FRAME_ROW_LOG2 texels a texture row.
@group(0) @binding(1) var frame: texture_2d<u32>;
const FRAME_ROW_LOG2: u32 = 11u;

fn frame_quad(t: u32) -> vec4<u32> {
    return textureLoad(frame, vec2<u32>(t & ((1u << FRAME_ROW_LOG2) - 1u), t >> FRAME_ROW_LOG2), 0);
}

// The gray frame, texel t (pixels 16t .. 16t + 15) at (t % 2^GRAY_ROW_LOG2,
// t / 2^GRAY_ROW_LOG2) of an Rgba32Uint texture (engine/src/pyramid.rs
// GRAY_ROW_LOG2), one texel past the last pixel allocated: written by to_gray
// as a storage texture, read by resize_rows as a sampled one (on llvmpipe a
// texel fetch costs less than a storage word, and a whole texel about as
// much as one word of it).
@group(0) @binding(2) var gray_out: texture_storage_2d<rgba32uint, write>;
@group(0) @binding(7) var gray: texture_2d<u32>;
const GRAY_ROW_LOG2: u32 = 11u;

fn gray_texel(t: u32) -> vec2<u32> {
    return vec2<u32>(t & ((1u << GRAY_ROW_LOG2) - 1u), t >> GRAY_ROW_LOG2);
}
// A uniform buffer (at most 255 levels, engine/src/pyramid.rs pads it): on
// llvmpipe a uniform read is a gather, a storage read a per-lane loop.
@group(0) @binding(3) var<uniform> table: array<Level, 255>;
// TAPS BEGIN
// The resize taps. engine/src/pyramid.rs replaces this block with uniform
// arrays on CPU adapters when the taps fit 64 KiB (TAP_WORDS): a storage read
// at a per-invocation address is a per-lane loop on llvmpipe, a uniform one
// a gather.
@group(0) @binding(4) var<storage, read> taps: array<u32>;
@group(0) @binding(6) var<storage, read> ytaps: array<u32>;

fn xtap(i: u32) -> u32 {
    return taps[i];
}

fn ytap(i: u32) -> u32 {
    return ytaps[i];
}
// TAPS END
// Every level's integral tables (the cascade's packed buffer): resize_rows
// writes the row prefixes of the sum and the squared sum at the level's
// sum_off / sq_off, integral.wgsl's later passes finish them.
@group(0) @binding(8) var<storage, read_write> ii: array<u32>;

// Workgroup sizes: to_gray's, and resize_rows_*'s (one invocation a row).
const WG: u32 = 256u;
const ROWS_WG: u32 = 64u;

// The invocation's index in a 2-D dispatch of workgroups of `wg`.
fn flat_index(gid: vec3<u32>, nwg: vec3<u32>, wg: u32) -> u32 {
    return gid.x + gid.y * nwg.x * wg;
}

fn byte_of(w: u32, k: u32) -> u32 {
    return (w >> (8u * k)) & 0xffu;
}

fn gray_of(r: u32, g: u32, b: u32) -> u32 {
    return (r * GRAY_R + g * GRAY_G + b * GRAY_B + (1u << (GRAY_SHIFT - 1u))) >> GRAY_SHIFT;
}

// Four gray pixels from three words of RGB bytes:
// w0 = r0 g0 b0 r1, w1 = g1 b1 r2 g2, w2 = b2 r3 g3 b3.
fn gray4(w0: u32, w1: u32, w2: u32) -> u32 {
    return gray_of(byte_of(w0, 0u), byte_of(w0, 1u), byte_of(w0, 2u))
        | (gray_of(byte_of(w0, 3u), byte_of(w1, 0u), byte_of(w1, 1u)) << 8u)
        | (gray_of(byte_of(w1, 2u), byte_of(w1, 3u), byte_of(w2, 0u)) << 16u)
        | (gray_of(byte_of(w2, 1u), byte_of(w2, 2u), byte_of(w2, 3u)) << 24u);
}

// The mask of the pixels of word k of gray texel i that lie in the frame
// (n pixels): zero past the end.
fn valid_mask(n: u32, i: u32, k: u32) -> u32 {
    let first = 16u * i + 4u * k;
    let valid = select(min(n - first, 4u), 0u, first >= n);
    return select(0xffffffffu, (1u << (8u * valid)) - 1u, valid < 4u);
}

// One invocation per gray texel: pixels 16i .. 16i + 15, the 48 RGB bytes of
// frame texels 3i .. 3i + 2 (the stream is padded to whole texels).
@compute @workgroup_size(WG)
fn to_gray(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = flat_index(gid, nwg, WG);
    let n = params.width * params.height;
    if (i * 16u >= n) {
        return;
    }
    let a = frame_quad(3u * i);
    let b = frame_quad(3u * i + 1u);
    let c = frame_quad(3u * i + 2u);
    let q = vec4<u32>(gray4(a.x, a.y, a.z), gray4(a.w, b.x, b.y), gray4(b.z, b.w, c.x), gray4(c.y, c.z, c.w));
    let m = vec4<u32>(valid_mask(n, i, 0u), valid_mask(n, i, 1u), valid_mask(n, i, 2u), valid_mask(n, i, 3u));
    textureStore(gray_out, gray_texel(i), q & m);
}

fn gray_quad(t: u32) -> vec4<u32> {
    return textureLoad(gray, gray_texel(t), 0);
}

// Byte i (0..31) of the 32 bytes of two consecutive gray texels lo, hi.
fn byte_at(lo: vec4<u32>, hi: vec4<u32>, i: u32) -> u32 {
    let q = select(lo, hi, i >= 16u);
    let k = (i >> 2u) & 3u;
    let w = select(select(q.x, q.y, k == 1u), select(q.z, q.w, k == 3u), k >= 2u);
    return (w >> (8u * (i & 3u))) & 0xffu;
}

// The level of integral table row r: the last level whose rows start at or
// before r (binary search; the levels' rows are in order).
fn level_of_row(r: u32) -> u32 {
    var lo = 0u;
    var hi = params.n_levels - 1u;
    while lo < hi {
        let mid = (lo + hi + 1u) / 2u;
        let at = r >= table[mid].row_start;
        lo = select(lo, mid, at);
        hi = select(mid - 1u, hi, at);
    }
    return lo;
}

// Resized row y's source rows, as the offsets b0 and b1 of their first
// pixels, and its vertical weight cy (resize_linear_exact's): a First or
// Last row alone has cy = 0, and (h * ONE + 2^15) >> 16 = (h + 2^7) >> 8 is
// its rounding.
struct SourceRows {
    b0: u32,
    b1: u32,
    cy: u32,
}

fn source_rows(lv: Level, y: u32) -> SourceRows {
    let yt = ytap(lv.ytap_off + y);
    let ykind = yt >> 25u;
    let ylerp = ykind == TAP_LERP;
    let r0 = select(select(0u, params.height - 1u, ykind == TAP_LAST), yt & 0xffffu, ylerp);
    let cy = select(0u, (yt >> 16u) & 0x1ffu, ylerp);
    let r1 = min(r0 + 1u, params.height - 1u);
    return SourceRows(r0 * params.width, r1 * params.width, cy);
}

// A packed x tap's first sample offset and weight c1: straight-line for
// every kind (llvmpipe runs both sides of a branch): First is offset 0 and
// Last its offset, both with c1 = 0.
fn x_tap(t: u32) -> vec2<u32> {
    let kind = t >> 25u;
    return vec2<u32>(select(t & 0xffffu, 0u, kind == TAP_FIRST), select(0u, (t >> 16u) & 0x1ffu, kind == TAP_LERP));
}

// One resized pixel from its samples at bytes i0 (upper source row, in the
// 32 bytes of texels a_lo, a_hi) and i1 (lower row, c_lo, c_hi), with the
// weights c1 (across) and cy (down).
fn lerp_pixel(a_lo: vec4<u32>, a_hi: vec4<u32>, c_lo: vec4<u32>, c_hi: vec4<u32>, i0: u32, i1: u32, c1: u32, cy: u32) -> u32 {
    let h0 = (ONE - c1) * byte_at(a_lo, a_hi, i0) + c1 * byte_at(a_lo, a_hi, i0 + 1u);
    let h1 = (ONE - c1) * byte_at(c_lo, c_hi, i1) + c1 * byte_at(c_lo, c_hi, i1 + 1u);
    return min((h0 * (ONE - cy) + h1 * cy + (1u << (2u * COEF_BITS - 1u))) >> (2u * COEF_BITS), 255u);
}

// Table row r of its level, `chunk` output pixels at a time: row 0 is zeros,
// row Y + 1 the prefix sums of resized row Y. For each chunk the two source
// rows' samples come from two texels each, fetched once: those from the
// chunk's first sample on (engine/src/pyramid.rs `chunk_fits` checks on the
// host that a chunk's samples span at most 17 bytes, so that they lie in
// the 32 bytes fetched; a tap without a second sample weights its dummy
// second byte 0).
fn resize_row(r: u32, chunk: u32) {
    let lv = table[level_of_row(r)];
    let w = lv.width;
    let y = r - lv.row_start;
    let so = lv.sum_off + y * (w + 1u);
    let qo = lv.sq_off + y * (w + 1u);
    ii[so] = 0u;
    ii[qo] = 0u;
    if (y == 0u) {
        for (var x = 1u; x <= w; x++) {
            ii[so + x] = 0u;
            ii[qo + x] = 0u;
        }
        return;
    }
    // Resized row y - 1.
    let src = source_rows(lv, y - 1u);
    let b0 = src.b0;
    let b1 = src.b1;
    var acc_s = 0u;
    var acc_q = 0u;
    for (var x = 0u; x < w; x += chunk) {
        let first = x_tap(xtap(lv.tap_off + x)).x;
        let q0 = (b0 + first) >> 4u;
        let q1 = (b1 + first) >> 4u;
        let a_lo = gray_quad(q0);
        let a_hi = gray_quad(q0 + 1u);
        let c_lo = gray_quad(q1);
        let c_hi = gray_quad(q1 + 1u);
        for (var j = 0u; j < chunk; j++) {
            let xj = x + j;
            if (xj < w) {
                let t = x_tap(xtap(lv.tap_off + xj));
                let v = lerp_pixel(a_lo, a_hi, c_lo, c_hi, b0 + t.x - (q0 << 4u), b1 + t.x - (q1 << 4u), t.y, src.cy);
                acc_s += v;
                acc_q += v * v;
                ii[so + xj + 1u] = acc_s;
                ii[qo + xj + 1u] = acc_q;
            }
        }
    }
}

// One invocation per table row of the leading levels, whose chunks of 4
// output pixels fit two texels (engine/src/pyramid.rs `chunk_fits`).
@compute @workgroup_size(ROWS_WG)
fn resize_rows_wide(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let r = flat_index(gid, nwg, ROWS_WG);
    if (r >= params.wide_rows) {
        return;
    }
    resize_row(r, 4u);
}

// One invocation per table row of the other levels, one output pixel a chunk.
@compute @workgroup_size(ROWS_WG)
fn resize_rows_narrow(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let r = params.wide_rows + flat_index(gid, nwg, ROWS_WG);
    if (r >= params.rows) {
        return;
    }
    resize_row(r, 1u);
}

// ------------------------------------------------ the cascade's tiled sums
// The cascade's tiled path on CPU adapters (engine/src/cascade/tiles.rs)
// reads each level's finished integral sums and squared sums from column
// strips (`strips` in shaders/cascade.wgsl). resize_strips_* make them
// straight from the gray frame in one pass, in place of resize_rows_* and
// the cascade's tile_columns: the row prefixes never go to memory. One
// workgroup of STRIP_WG lanes a level walks its strips, each from the top
// row down: per row the lanes resize their pixels, a scan across the lanes
// (lane_scan) gives the row's prefix sums, and each lane adds them to its
// columns' sums, which it keeps in registers and stores into the strip.
// The row prefix at a strip's first column carries from the strip before
// through `carries`. CPU twin: the rows and columns passes of
// engine/src/integral/cpu.rs over resize_linear_exact's image.

// The sums' and the squared sums' strips (the cascade's `strips` and
// `sq_strips`), four words an element: their strips lie a multiple of 4
// columns apart (pyramid.rs `StripTarget`), so that a strip's first column
// is a multiple of 4 too.
@group(0) @binding(9) var<storage, read_write> strips4: array<vec4<u32>>;
@group(0) @binding(10) var<storage, read_write> sq_strips4: array<vec4<u32>>;
// Per level: its first strip's first word, the words of a strip, the
// strips' column pitch px, and how many strips it has.
@group(0) @binding(11) var<uniform> strip_geo: array<vec4<u32>, 255>;
// Per table row of every level (its row_start + y): the sum's and the
// squared sum's row prefix at the first column of the next strip (lane 0
// writes it and reads it back for that strip).
@group(0) @binding(12) var<storage, read_write> carries: array<vec2<u32>>;

// The cascade's tile side (TILE in shaders/cascade.wgsl): a strip's width.
const STRIP_TILE: u32 = 128u;
const STRIP_WG: u32 = 8u;
const STRIP_CHUNK: u32 = 4u * STRIP_WG;

// A scan across a workgroup's lanes: each lane's inclusive prefix, and the
// last lane's (the whole workgroup's sum), which every lane gets.
struct LaneScan {
    incl: vec2<u32>,
    total: vec2<u32>,
}

// LANE SCAN BEGIN
// The scan across a workgroup's STRIP_WG lanes, through workgroup memory.
// engine/src/pyramid.rs `subgroup_scan_source` puts subgroup shuffles here
// where the workgroup is one subgroup (llvmpipe at 256 bits): on llvmpipe a
// workgroup-memory read is a per-lane loop, a shuffle a vector permute, and
// this form made the pass 6.5-8x slower (the cascade does not use it there).
var<workgroup> scan_wg: array<vec2<u32>, STRIP_WG>;

// The lane's index in the scan's order.
fn lane_of(li: u32) -> u32 {
    return li;
}

// The inclusive prefix sums of v over the lanes 0 ..= lane, and their sum.
fn lane_scan(v: vec2<u32>, lane: u32) -> LaneScan {
    var s = v;
    for (var d = 1u; d < STRIP_WG; d <<= 1u) {
        scan_wg[lane] = s;
        workgroupBarrier();
        let left = scan_wg[(lane + STRIP_WG - d) % STRIP_WG];
        workgroupBarrier();
        s += select(vec2<u32>(0u), left, lane >= d);
    }
    scan_wg[lane] = s;
    workgroupBarrier();
    let total = scan_wg[STRIP_WG - 1u];
    workgroupBarrier();
    return LaneScan(s, total);
}

// Lane `src`'s v, for every lane.
fn lane_pick(v: vec2<u32>, lane: u32, src: u32) -> vec2<u32> {
    scan_wg[lane] = v;
    workgroupBarrier();
    let picked = scan_wg[src];
    workgroupBarrier();
    return picked;
}
// LANE SCAN END

// A level's x taps of pixels x0 .. x0 + 3 decoded: each one's first
// sample's offset and its weight c1 (resize_row's arithmetic).
struct Taps4 {
    off: vec4<u32>,
    c1: vec4<u32>,
}

fn taps4(lv: Level, x0: u32) -> Taps4 {
    var off = vec4<u32>(0u);
    var c1 = vec4<u32>(0u);
    for (var k = 0u; k < 4u; k++) {
        let t = x_tap(xtap(lv.tap_off + min(x0 + k, lv.width - 1u)));
        off[k] = t.x;
        c1[k] = t.y;
    }
    return Taps4(off, c1);
}

// Pixels x0 .. x0 + 3 of resized row y (0 past the level's width), from
// source rows r0 and r1 weighted by cy. `wide` (a literal at each call):
// the four pixels' samples lie in the two texels from the first one's on
// (chunk_fits), else each pixel fetches its own two.
fn resized4(lv: Level, t: Taps4, x0: u32, y: u32, wide: bool) -> vec4<u32> {
    let src = source_rows(lv, y);
    let b0 = src.b0;
    let b1 = src.b1;
    var a_lo = gray_quad((b0 + t.off.x) >> 4u);
    var a_hi = gray_quad(((b0 + t.off.x) >> 4u) + 1u);
    var c_lo = gray_quad((b1 + t.off.x) >> 4u);
    var c_hi = gray_quad(((b1 + t.off.x) >> 4u) + 1u);
    var v = vec4<u32>(0u);
    for (var k = 0u; k < 4u; k++) {
        let q0 = select((b0 + t.off[k]) >> 4u, (b0 + t.off.x) >> 4u, wide);
        let q1 = select((b1 + t.off[k]) >> 4u, (b1 + t.off.x) >> 4u, wide);
        if (!wide) & (k > 0u) {
            a_lo = gray_quad(q0);
            a_hi = gray_quad(q0 + 1u);
            c_lo = gray_quad(q1);
            c_hi = gray_quad(q1 + 1u);
        }
        let p = lerp_pixel(a_lo, a_hi, c_lo, c_hi, b0 + t.off[k] - (q0 << 4u), b1 + t.off[k] - (q1 << 4u), t.c1[k], src.cy);
        v[k] = select(0u, p, x0 + k < lv.width);
    }
    return v;
}

// One quarter of a strip row: the lane's table columns x0 .. x0 + 3 of
// resized row y (t: their taps), whose row prefixes are the prefix up to
// pixel x0 - 1 (the lanes before it, and before them `carry`, which lane 0
// adds in) plus its pixels x0 .. x0 + 2. Adds them to the columns' sums
// (acc_s, acc_q) and stores those at vec4 `at` of the sums' and the squared
// sums' strips; returns the scan, whose total is the row prefix after the
// quarter's last pixel.
struct Quarter {
    scan: LaneScan,
    // The row prefix at the lane's first column.
    before: vec2<u32>,
}

fn strip_quarter(
    lv: Level,
    t: Taps4,
    x0: u32,
    y: u32,
    lane: u32,
    carry: vec2<u32>,
    acc_s: ptr<function, vec4<u32>>,
    acc_q: ptr<function, vec4<u32>>,
    at: u32,
    wide: bool,
) -> Quarter {
    let v = resized4(lv, t, x0, y, wide);
    let q = v * v;
    // In-lane inclusive prefixes of the four pixels.
    let ps = vec4<u32>(v.x, v.x + v.y, v.x + v.y + v.z, v.x + v.y + v.z + v.w);
    let pq = vec4<u32>(q.x, q.x + q.y, q.x + q.y + q.z, q.x + q.y + q.z + q.w);
    let total = vec2<u32>(ps.w, pq.w);
    let scan = lane_scan(total + select(vec2<u32>(0u), carry, lane == 0u), lane);
    let before = scan.incl - total;
    let rs = vec4<u32>(before.x) + vec4<u32>(0u, ps.x, ps.y, ps.z);
    let rq = vec4<u32>(before.y) + vec4<u32>(0u, pq.x, pq.y, pq.z);
    // Table columns past the table's last get zeros, as tile_columns4
    // gives them; a lane wholly past it stores nothing.
    let inside = vec4<u32>(x0) + vec4<u32>(0u, 1u, 2u, 3u) < vec4<u32>(lv.width + 1u);
    *acc_s += select(vec4<u32>(0u), rs, inside);
    *acc_q += select(vec4<u32>(0u), rq, inside);
    if x0 <= lv.width {
        strips4[at] = *acc_s;
        sq_strips4[at] = *acc_q;
    }
    return Quarter(scan, before);
}

// Level k's sums and squared sums into its strips (see above), strip by
// strip, each from its top row down, so that the stores go to memory in
// order (on llvmpipe vec4 stores 128 bytes of every 512 cost 1.4-1.6x those
// in order, examples/load_costs.rs; this kernel at 640x480 on one core,
// strip rows a quarter at a time: 29-44 ms, in order: 20-29). A strip row
// is four quarters of STRIP_CHUNK columns, lane `lane` taking columns
// 4 lane .. 4 lane + 3 of each; the columns that two strips share are made
// twice. The row prefix at a strip's first column, j px, lies in the strip
// before (at its column px, a multiple of 4: a lane's first) and carries to
// it through `carries`.
fn resize_strips(k: u32, lane: u32, wide: bool) {
    let lv = table[k];
    let geo = strip_geo[k];
    let px = geo.z;
    // The quarter and the lane of a strip whose first column is the next
    // strip's first (quarter 4: the column just past the strip).
    let next_q = px / STRIP_CHUNK;
    let next_lane = (px % STRIP_CHUNK) / 4u;
    const ROW: u32 = STRIP_TILE / 4u;
    const Q: u32 = STRIP_CHUNK / 4u;
    for (var j = 0u; j < geo.w; j++) {
        let s0 = j * px + 4u * lane;
        let at0 = (geo.x + j * geo.y) / 4u + lane;
        let t0 = taps4(lv, s0);
        let t1 = taps4(lv, s0 + STRIP_CHUNK);
        let t2 = taps4(lv, s0 + 2u * STRIP_CHUNK);
        let t3 = taps4(lv, s0 + 3u * STRIP_CHUNK);
        var a0 = vec4<u32>(0u);
        var a1 = vec4<u32>(0u);
        var a2 = vec4<u32>(0u);
        var a3 = vec4<u32>(0u);
        var b0 = vec4<u32>(0u);
        var b1 = vec4<u32>(0u);
        var b2 = vec4<u32>(0u);
        var b3 = vec4<u32>(0u);
        // Row 0 of the table is zeros.
        for (var m = 0u; m < 4u; m++) {
            if s0 + m * STRIP_CHUNK <= lv.width {
                strips4[at0 + m * Q] = vec4<u32>(0u);
                sq_strips4[at0 + m * Q] = vec4<u32>(0u);
            }
        }
        for (var y = 0u; y < lv.height; y++) {
            let row = lv.row_start + y;
            var carry = vec2<u32>(0u);
            if (lane == 0u) & (j > 0u) {
                carry = carries[row];
            }
            let at = at0 + (y + 1u) * ROW;
            let e0 = strip_quarter(lv, t0, s0, y, lane, carry, &a0, &b0, at, wide);
            let e1 = strip_quarter(lv, t1, s0 + STRIP_CHUNK, y, lane, e0.scan.total, &a1, &b1, at + Q, wide);
            let e2 = strip_quarter(lv, t2, s0 + 2u * STRIP_CHUNK, y, lane, e1.scan.total, &a2, &b2, at + 2u * Q, wide);
            let e3 = strip_quarter(lv, t3, s0 + 3u * STRIP_CHUNK, y, lane, e2.scan.total, &a3, &b3, at + 3u * Q, wide);
            let b = select(select(e0.before, e1.before, next_q == 1u), select(e2.before, e3.before, next_q == 3u), next_q >= 2u);
            let next = select(lane_pick(b, lane, next_lane), e3.scan.total, next_q == 4u);
            if lane == 0u {
                carries[row] = next;
            }
        }
    }
}

// One workgroup a level of the leading levels (params.wide_levels of them),
// whose chunks of 4 pixels fit two texels.
@compute @workgroup_size(STRIP_WG)
fn resize_strips_wide(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) li: u32) {
    resize_strips(wid.x, lane_of(li), true);
}

// One workgroup a level of the others, one pixel a fetch.
@compute @workgroup_size(STRIP_WG)
fn resize_strips_narrow(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) li: u32) {
    resize_strips(params.wide_levels + wid.x, lane_of(li), false);
}
