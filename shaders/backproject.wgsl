// Hue-saturation histogram and its back-projection, on the packed RGB8 frame.
//
// RGB -> HSV is OpenCV's 8-bit COLOR_RGB2HSV (H in 0..180): integer
// arithmetic with the two division tables `sdiv` and `hdiv` (12-bit fixed
// point), exactly as cv::cvtColor. The Rust twin is
// `marionette_engine::backproject::cpu`.
//
// Frame: byte i of the RGB stream is (frame_word(i / 4) >> (8 * (i % 4))) & 0xff.
// Four pixels are 12 bytes = 3 words, always word-aligned, so one invocation
// of `back_project` converts 4 pixels and writes one output word (4 u8).

const WG: u32 = 256u;
// Output words (of 4 pixels) per invocation of back_project.
const WORDS_PER_INVOCATION: u32 = 4u;
// Layout of `tables` (u32 words): sdiv[256], hdiv[256], then the
// hue-saturation table packed 4 u8 per word: entry h * 256 + s.
const SDIV: u32 = 0u;
const HDIV: u32 = 256u;
const HS: u32 = 512u;
// Then the histogram's bin tables: hue bin offset (bin * sat_bins) [256] and
// saturation bin [256]; OUT marks a value outside the histogram's range.
const HB: u32 = 12032u;
const SB: u32 = 12288u;
const TABLE_WORDS: u32 = 12544u;
const OUT: u32 = 0xffffffffu;

struct Params {
    // Number of pixels (width * height).
    pixels: u32,
    // Frame width (for the histogram's region).
    width: u32,
    // Pixels kept: s >= smin and vmin <= v <= vmax.
    smin: u32,
    vmin: u32,
    vmax: u32,
    // 1: AND the output (or gate the histogram) with `mask`.
    use_mask: u32,
    // Histogram region (pixels), x0, y0, width, height.
    rx: u32,
    ry: u32,
    rw: u32,
    rh: u32,
    // Workgroups in x of the 2-D dispatch.
    groups_x: u32,
    // back_project_bits_grid: the occupancy grid's threshold and columns
    // (cells of 4x4 pixels), and the rectangle it does not count
    // (x0, y0, x1, y1; empty: none).
    threshold: u32,
    cols: u32,
    ex_x0: u32,
    ex_y0: u32,
    ex_x1: u32,
    ex_y1: u32,
    // back_project_skin_grid: the skin kernel's colour box (shaders/skin.wgsl
    // Params: Y - y_lo <= y_span, and the Cr and Cb boxes as intervals of
    // R - Y and B - Y, all compared as u32).
    y_lo: i32,
    y_span: u32,
    cr_lo: i32,
    cr_span: u32,
    cb_lo: i32,
    cb_span: u32,
    // Regions of interest (every back-projection entry point): pixels
    // outside all `region_count` rectangles (x0, y0, x1, y1) project to 0;
    // none: the whole frame.
    region_count: u32,
    regions: array<vec4<u32>, 3>,
    // back_project_skin_grid runs only on the segments that meet a region:
    // per region its segment columns, rows (first segment column, columns,
    // first row, rows) and where its invocations start (.w: all of them);
    // without regions one span, the whole frame.
    spans: array<vec4<u32>, 3>,
    span_start: vec4<u32>,
}

@group(0) @binding(0) var<uniform> params: Params;
// The frame (engine/src/frame.rs): word i of the packed RGB stream is
// component i % 4 of texel i / 4, 2^FRAME_ROW_LOG2 texels a texture row.
@group(0) @binding(1) var frame: texture_2d<u32>;
const FRAME_ROW_LOG2: u32 = 11u;

fn frame_quad(t: u32) -> vec4<u32> {
    return textureLoad(frame, vec2<u32>(t & ((1u << FRAME_ROW_LOG2) - 1u), t >> FRAME_ROW_LOG2), 0);
}

fn frame_word(i: u32) -> u32 {
    let q = frame_quad(i >> 2u);
    let c = i & 3u;
    return select(select(q.x, q.y, c == 1u), select(q.z, q.w, c == 3u), c >= 2u);
}
@group(0) @binding(2) var<storage, read> mask: array<u32>;
// TABLES BEGIN
// Where the tables live depends on the adapter (engine/src/backproject.rs
// `TableSpace`, which replaces this block): on CPU adapters a uniform buffer,
// because llvmpipe loads a storage word at a per-invocation address lane by
// lane (about 5 ns each) and a uniform one with a plain gather (under 1 ns);
// on GPUs a storage buffer, because their constant caches serialise the
// per-pixel addresses of a lookup. TABLE_WORDS * 4 bytes fits 64 KiB.
@group(0) @binding(3) var<uniform> tables: array<vec4<u32>, 3136>; // TABLE_WORDS / 4

fn table(i: u32) -> u32 {
    return tables[i >> 2u][i & 3u];
}
// TABLES END
@group(0) @binding(4) var<storage, read_write> prob: array<u32>;

// round(n / d) for d > 0 where n / d is never a tie: floor((2n + d) / (2d)),
// by an f32 estimate and an exact integer correction (2n + d < 2^24 here).
fn round_div(n: u32, d: u32) -> u32 {
    let num = 2u * n + d;
    let den = 2u * d;
    var q = u32(f32(num) / f32(den));
    q = select(q, q - 1u, q * den > num);
    q = select(q, q + 1u, (q + 1u) * den <= num);
    return q;
}

// HSV of one pixel, OpenCV's integer RGB2HSV_b with hrange = 180. Its
// division tables sdiv[v] = round((255 << 12) / v) and hdiv[d] =
// round((180 << 12) / (6 d)) = round(122880 / d) are computed in place
// (cheaper than two table gathers on CPU adapters); no entry is a tie, and
// entry 0 is never used (it is multiplied by diff = 0 or h = 0).
fn hsv(r: i32, g: i32, b: i32) -> vec3<i32> {
    let v = max(max(b, g), r);
    let vmin = min(min(b, g), r);
    let diff = v - vmin;
    let sdiv = i32(round_div(1044480u, u32(max(v, 1))));
    let hdiv = i32(round_div(122880u, u32(max(diff, 1))));
    let s = (diff * sdiv + 2048) >> 12u;
    var h: i32;
    if v == r {
        h = g - b;
    } else if v == g {
        h = b - r + 2 * diff;
    } else {
        h = r - g + 4 * diff;
    }
    h = (h * hdiv + 2048) >> 12u;
    if h < 0 {
        h += 180;
    }
    return vec3<i32>(h, s, v);
}

// The back-projected probability of one pixel (0 when gated out).
fn prob_of(r: u32, g: u32, b: u32) -> u32 {
    let c = hsv(i32(r), i32(g), i32(b));
    let keep = (u32(c.y) >= params.smin) & (u32(c.z) >= params.vmin) & (u32(c.z) <= params.vmax);
    let e = u32(c.x) * 256u + u32(c.y);
    let p = (table(HS + (e >> 2u)) >> (8u * (e & 3u))) & 0xffu;
    return select(0u, p, keep);
}

fn byte_of(w: u32, k: u32) -> u32 {
    return (w >> (8u * k)) & 0xffu;
}

// Pixels 4q..4q+3 (all inside the frame) as one word of probabilities.
fn project_four(q: u32) -> u32 {
    return project_words(frame_word(3u * q), frame_word(3u * q + 1u), frame_word(3u * q + 2u));
}

// The 4 pixels of words w0 w1 w2 as one word of probabilities.
fn project_words(w0: u32, w1: u32, w2: u32) -> u32 {
    // bytes: w0 = r0 g0 b0 r1, w1 = g1 b1 r2 g2, w2 = b2 r3 g3 b3
    return prob_of(byte_of(w0, 0u), byte_of(w0, 1u), byte_of(w0, 2u))
        | (prob_of(byte_of(w0, 3u), byte_of(w1, 0u), byte_of(w1, 1u)) << 8u)
        | (prob_of(byte_of(w1, 2u), byte_of(w1, 3u), byte_of(w2, 0u)) << 16u)
        | (prob_of(byte_of(w2, 1u), byte_of(w2, 2u), byte_of(w2, 3u)) << 24u);
}

// Bits lo..hi-1 (0 <= lo <= hi <= 32).
fn bit_span(lo: u32, hi: u32) -> u32 {
    let below_hi = select((1u << hi) - 1u, 0xffffffffu, hi >= 32u);
    let below_lo = select((1u << lo) - 1u, 0xffffffffu, lo >= 32u);
    return below_hi & ~below_lo;
}

// The pixels x0..x0+31 of row y inside a region, as bits (bit i: x0 + i);
// all of them when there are no regions.
fn region_bits(x0: u32, y: u32) -> u32 {
    var m = select(0u, 0xffffffffu, params.region_count == 0u);
    for (var r = 0u; r < params.region_count; r++) {
        let b = params.regions[r];
        let lo = min(max(b.x, x0), x0 + 32u) - x0;
        let hi = min(max(b.z, x0), x0 + 32u) - x0;
        m |= select(0u, bit_span(lo, hi), (y >= b.y) & (y < b.w));
    }
    return m;
}

// The bytes of pixels 4q..4q+3 inside a region (0xff each); all without regions.
fn region_bytes(q: u32) -> u32 {
    if params.region_count == 0u {
        return 0xffffffffu;
    }
    var m = 0u;
    for (var k = 0u; k < 4u; k++) {
        let p = 4u * q + k;
        let y = p / params.width;
        let x = p - y * params.width;
        m |= select(0u, 0xffu << (8u * k), (region_bits(x, y) & 1u) != 0u);
    }
    return m;
}

// Pixels 4q..4q+3 -> prob[q].
fn project_word(q: u32) {
    // Masked out (no skin in these 4 pixels, most of a frame) or outside
    // the regions: 0 without converting them.
    var m = region_bytes(q);
    if params.use_mask != 0u {
        m &= mask[q];
    }
    if m == 0u {
        prob[q] = 0u;
        return;
    }
    let first = q * 4u;
    var out = 0u;
    if first + 4u <= params.pixels {
        out = project_four(q);
    } else {
        // The last, partial group of a frame whose pixel count is not a multiple of 4.
        for (var k = 0u; first + k < params.pixels; k++) {
            let i = 3u * (first + k);
            let r = byte_of(frame_word(i / 4u), i % 4u);
            let g = byte_of(frame_word((i + 1u) / 4u), (i + 1u) % 4u);
            let b = byte_of(frame_word((i + 2u) / 4u), (i + 2u) % 4u);
            out |= prob_of(r, g, b) << (8u * k);
        }
    }
    prob[q] = out & m;
}

// One invocation: WORDS_PER_INVOCATION output words (4 pixels each), the
// workgroup's words interleaved so neighbouring invocations touch
// neighbouring words.
@compute @workgroup_size(256)
fn back_project(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let base = (wid.y * params.groups_x + wid.x) * WG * WORDS_PER_INVOCATION + lid;
    let words = (params.pixels + 3u) / 4u;
    for (var k = 0u; k < WORDS_PER_INVOCATION; k++) {
        let q = base + k * WG;
        if q < words {
            project_word(q);
        }
    }
}

// ---------------------------------------------------------------- with a bit mask

// The mask as bits (the skin kernel's SkinMask::mask_bits: rows of
// ceil(width / 32) words, bit i of word w = pixel 32 w + i), for frames whose
// width is a multiple of 4, so that a row's 32-pixel segment is 8 whole
// output words. The host clears `prob` first: one invocation per mask word,
// and a segment without skin (most of a frame) costs one read and no write.
@group(0) @binding(6) var<storage, read> bits: array<u32>;

// Bits 0..3 of `n` -> bytes 0..3 of 0 or 255.
fn expand_nibble(n: u32) -> u32 {
    return ((n * 0x00204081u) & 0x01010101u) * 0xffu;
}

// Mask word `id`'s segment: its mask word (0 past the frame), row, first
// pixel x and first output word.
fn segment(id: u32) -> vec4<u32> {
    let wpr = (params.width + 31u) / 32u;
    var m = 0u;
    if id < wpr * (params.pixels / params.width) {
        m = bits[id];
    }
    let y = id / wpr;
    let x0 = 32u * (id - y * wpr);
    // Only the 4-pixel groups inside the row (padding bits should be 0 anyway).
    let n = min(params.width - min(x0, params.width), 32u) / 4u;
    m &= select((1u << (4u * n)) - 1u, 0xffffffffu, n >= 8u);
    // Only the groups with a pixel in a region, those pixels alone.
    m &= region_bits(x0, y);
    return vec4<u32>(m, y, x0, (y * params.width + x0) / 4u);
}

// The lowest 4-pixel group of `rest` with skin: its index k and nibble, removed from `rest`.
fn next_group(rest: ptr<function, u32>) -> vec2<u32> {
    let k = firstTrailingBit(*rest) / 4u;
    let nib = (*rest >> (4u * k)) & 0xfu;
    *rest &= ~(0xfu << (4u * k));
    return vec2<u32>(k, nib);
}

// One trip per 4-pixel group with skin: a batch of lanes whose segments
// have no skin runs no trip at all.
@compute @workgroup_size(256)
fn back_project_bits(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let s = segment((wid.y * params.groups_x + wid.x) * WG + lid);
    var rest = s.x;
    while rest != 0u {
        let g = next_group(&rest);
        prob[s.w + g.x] = project_four(s.w + g.x) & expand_nibble(g.y);
    }
}

// back_project_bits, and the occupancy grid of the result (shaders/cells.wgsl
// count_cells with cells of 4x4 pixels) outside the excluded rectangle, as
// atomic adds onto `grid`, which the host clears first.
@group(0) @binding(7) var<storage, read_write> grid: array<atomic<u32>>;

@compute @workgroup_size(256)
fn back_project_bits_grid(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let s = segment((wid.y * params.groups_x + wid.x) * WG + lid);
    var rest = s.x;
    while rest != 0u {
        let g = next_group(&rest);
        let v = project_four(s.w + g.x) & expand_nibble(g.y);
        prob[s.w + g.x] = v;
        let x = s.z + 4u * g.x;
        let n = grid_count(v, x, s.y);
        if n != 0u {
            atomicAdd(&grid[(s.y / 4u) * params.cols + x / 4u], n);
        }
    }
}

// Bytes of `v` at or above the threshold whose pixels x..x+3 (row y) are
// outside the excluded rectangle.
fn grid_count(v: u32, x: u32, y: u32) -> u32 {
    let t = params.threshold;
    let row_out = (y < params.ex_y0) | (y >= params.ex_y1);
    var n = 0u;
    for (var b = 0u; b < 4u; b++) {
        let xb = x + b;
        let counted = row_out | (xb < params.ex_x0) | (xb >= params.ex_x1);
        n += select(0u, 1u, counted & (((v >> (8u * b)) & 0xffu) >= t));
    }
    return n;
}

// ---------------------------------------------------------------- with the skin test

// back_project_bits_grid with the skin mask's colour box tested in place of
// reading its bits: one invocation per 32-pixel row segment of a frame whose
// width is a multiple of 16 (each segment then starts on a texel: its 96
// bytes are six texels, the last segment of a row may be 16 pixels, three),
// the bits computed as shaders/skin.wgsl skin_color_quads does (no
// morphology), then the 4-pixel groups with skin projected and counted. The
// host clears `prob` and `grid` first.
const SKIN_R2Y: i32 = 4899;
const SKIN_G2Y: i32 = 9617;
const SKIN_B2Y: i32 = 1868;
const SKIN_SHIFT: u32 = 14u;

// skin.wgsl skin_ok: OpenCV's fixed-point Y, then the three boxes.
fn skin_bit(r: u32, g: u32, b: u32, i: u32) -> u32 {
    let ri = i32(r);
    let bi = i32(b);
    let y = (ri * SKIN_R2Y + i32(g) * SKIN_G2Y + bi * SKIN_B2Y + (1 << (SKIN_SHIFT - 1u))) >> SKIN_SHIFT;
    let ok = (u32(y - params.y_lo) <= params.y_span) & (u32(ri - y - params.cr_lo) <= params.cr_span)
        & (u32(bi - y - params.cb_lo) <= params.cb_span);
    return select(0u, 1u << i, ok);
}

// Skin bits i..i+3 of the 4 pixels in words f0 f1 f2.
fn skin_four(f0: u32, f1: u32, f2: u32, i: u32) -> u32 {
    return skin_bit(f0 & 0xffu, (f0 >> 8u) & 0xffu, (f0 >> 16u) & 0xffu, i)
        | skin_bit(f0 >> 24u, f1 & 0xffu, (f1 >> 8u) & 0xffu, i + 1u)
        | skin_bit((f1 >> 16u) & 0xffu, f1 >> 24u, f2 & 0xffu, i + 2u)
        | skin_bit((f2 >> 8u) & 0xffu, (f2 >> 16u) & 0xffu, f2 >> 24u, i + 3u);
}

// Skin bits of the 16 pixels in texels q0 q1 q2, from bit i.
fn skin_sixteen(q0: vec4<u32>, q1: vec4<u32>, q2: vec4<u32>, i: u32) -> u32 {
    return skin_four(q0.x, q0.y, q0.z, i) | skin_four(q0.w, q1.x, q1.y, i + 4u)
        | skin_four(q1.z, q1.w, q2.x, i + 8u) | skin_four(q2.y, q2.z, q2.w, i + 12u);
}

// Texel k (0..5) of a segment's six.
fn pick_texel(k: u32, t0: vec4<u32>, t1: vec4<u32>, t2: vec4<u32>, t3: vec4<u32>, t4: vec4<u32>, t5: vec4<u32>) -> vec4<u32> {
    let lo = select(select(t2, t1, k == 1u), t0, k == 0u);
    let hi = select(select(t5, t4, k == 4u), t3, k == 3u);
    return select(hi, lo, k < 3u);
}

// Invocation `id`'s segment (its row and first pixel) and whether it is the
// segment's owner: the first region whose span holds it (overlapping spans
// meet some segments twice; only the owner writes, so the grid counts once).
// llvmpipe runs every instruction of a kernel for every batch of lanes
// whatever their branches say, so segments away from the regions are not
// skipped in the kernel but left out of the dispatch.
fn span_segment(id: u32) -> vec3<u32> {
    let st = params.span_start;
    let r = select(select(2u, 1u, id < st.z), 0u, id < st.y);
    let sp = params.spans[r];
    let start = select(select(st.z, st.y, r == 1u), 0u, r == 0u);
    let local = id - start;
    let row = sp.z + local / max(sp.y, 1u);
    let col = sp.x + local % max(sp.y, 1u);
    var owner = id < st.w;
    for (var k = 0u; k < r; k++) {
        let o = params.spans[k];
        owner &= !((col >= o.x) & (col < o.x + o.y) & (row >= o.z) & (row < o.z + o.w));
    }
    return vec3<u32>(row, 32u * col, select(0u, 1u, owner));
}

@compute @workgroup_size(256)
fn back_project_skin_grid(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let seg = span_segment((wid.y * params.groups_x + wid.x) * WG + lid);
    if seg.z == 0u {
        return;
    }
    let y = seg.x;
    let x0 = seg.y;
    let keep = region_bits(x0, y);
    let first = y * params.width + x0;
    // The segment's six texels (its 96 bytes; the first at byte 3 * first, a
    // multiple of 16), fetched once for the skin test and the projection.
    // A 16-pixel segment fetches three it does not use (WGSL keeps a fetch
    // past the texture's end in bounds).
    let t = (3u * first) >> 4u;
    let t0 = frame_quad(t);
    let t1 = frame_quad(t + 1u);
    let t2 = frame_quad(t + 2u);
    let t3 = frame_quad(t + 3u);
    let t4 = frame_quad(t + 4u);
    let t5 = frame_quad(t + 5u);
    var rest = skin_sixteen(t0, t1, t2, 0u);
    if x0 + 32u <= params.width {
        rest |= skin_sixteen(t3, t4, t5, 16u);
    }
    rest &= keep;
    let q0 = first / 4u;
    while rest != 0u {
        let g = next_group(&rest);
        // Group g's 12 bytes are words 3g..3g+2 of the segment: from texel
        // (3g) / 4 at word (3g) % 4, running into the next texel.
        let j = 3u * g.x;
        let a = pick_texel(j >> 2u, t0, t1, t2, t3, t4, t5);
        let b = pick_texel(min((j >> 2u) + 1u, 5u), t0, t1, t2, t3, t4, t5);
        let o = j & 3u;
        let w0 = select(select(a.w, a.z, o == 2u), select(a.y, a.x, o == 0u), o < 2u);
        let w1 = select(select(b.x, a.w, o == 2u), select(a.z, a.y, o == 0u), o < 2u);
        let w2 = select(select(b.y, b.x, o == 2u), select(a.w, a.z, o == 0u), o < 2u);
        let v = project_words(w0, w1, w2) & expand_nibble(g.y);
        prob[q0 + g.x] = v;
        let x = x0 + 4u * g.x;
        let n = grid_count(v, x, y);
        if n != 0u {
            atomicAdd(&grid[(y / 4u) * params.cols + x / 4u], n);
        }
    }
}

// ---------------------------------------------------------------- histogram

@group(0) @binding(5) var<storage, read_write> counts: array<atomic<u32>>;

// One invocation per pixel of the region: counts[hbin * sat_bins + sbin] += 1
// for pixels that pass the mask and the saturation/value gate.
@compute @workgroup_size(256)
fn histogram(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let k = (wid.y * params.groups_x + wid.x) * WG + lid;
    if k >= params.rw * params.rh {
        return;
    }
    let x = params.rx + k % params.rw;
    let y = params.ry + k / params.rw;
    let p = y * params.width + x;
    if params.use_mask != 0u && byte_of(mask[p / 4u], p % 4u) == 0u {
        return;
    }
    let i = 3u * p;
    let r = byte_of(frame_word(i / 4u), i % 4u);
    let g = byte_of(frame_word((i + 1u) / 4u), (i + 1u) % 4u);
    let b = byte_of(frame_word((i + 2u) / 4u), (i + 2u) % 4u);
    let c = hsv(i32(r), i32(g), i32(b));
    if u32(c.y) < params.smin || u32(c.z) < params.vmin || u32(c.z) > params.vmax {
        return;
    }
    let hb = table(HB + u32(c.x));
    let sb = table(SB + u32(c.y));
    if hb == OUT || sb == OUT {
        return;
    }
    atomicAdd(&counts[hb + sb], 1u);
}
