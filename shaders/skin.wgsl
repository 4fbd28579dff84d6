// Skin segmentation: RGB -> YCrCb box (+ optional HSV box) -> 3x3 open, then close.
//
// Colour follows OpenCV's 8-bit COLOR_RGB2YCrCb (fixed point, 14 fractional
// bits, round half up, Cr/Cb offset 128, saturated) and, optionally, its 8-bit
// RGB2HSV (H in 0..180, 12-bit fixed point). A pixel is skin when every
// channel lies in its inclusive box, as cv2.inRange.
//
// Morphology is OpenCV's morphologyEx with a 3x3 rect kernel: MORPH_OPEN
// (erode, dilate) then MORPH_CLOSE (dilate, erode), where pixels outside the
// image never win. dilate3 twice is dilate5, so the whole chain is
// erode3(dilate5(erode3(raw))); each is separable into a row and a column pass.
//
// Work happens on bit masks, 32 pixels a u32 word, rows padded to whole words
// (bit i of word w of row y is pixel x = 32 w + i; padding bits are 0):
//   skin_color   one invocation per word: 32 pixels of colour -> 1 word of raw bits
//                (skin_color_hsv: with the HSV box as well; `_quads`: whole texels).
//   skin_morph   one invocation per word column and strip of `strip_rows` rows:
//                streams rows top to bottom through erode/dilate/erode windows,
//                writing the final bits and, when the width is a multiple of 4
//                (mask words never straddle rows), the 0/255 byte mask as well.
//   skin_expand  one invocation per mask word (4 pixels): bits -> 0/255 bytes
//                (skin_expand_raw: from the raw bits),
//                for --raw and for widths that are not a multiple of 4.
//   skin_count_rows     one invocation per row: running popcounts of the row's
//                       words -> row_prefix ((words_per_row + 1) words a row);
//   skin_count_columns  one invocation per integral column x (0..=width): the
//                       skin integral, OpenCV's layout ((w + 1) x (h + 1)
//                       words, first row and column zero), of the final bits
//                       (skin_count_rows_raw: of the raw bits). The cascade's
//                       skin gate reads it (shaders/cascade.wgsl).
// The byte mask is packed like a GpuFrame: byte i (pixel i, row-major, no
// padding) is (mask[i / 4] >> (8 * (i % 4))) & 0xff.
//
// Mirrored line by line by marionette_engine::skin::cpu.

struct Params {
    width: u32,
    height: u32,
    words_per_row: u32,   // ceil(width / 32)
    strip_rows: u32,      // rows per skin_morph invocation
    // Y box, in plain 8-bit units: Y - y_lo <= y_span (as u32).
    y_lo: i32,
    y_span: u32,
    // Cr and Cb boxes on the differences R - Y and B - Y (Cr is
    // sat(((R - Y) * YCRI + CRCB_BIAS) >> 14), monotonic in R - Y; skin.rs
    // `diff_box` finds the interval): d - lo <= span (as u32).
    cr_lo: i32,
    cr_span: u32,
    cb_lo: i32,
    cb_span: u32,
    // Which entry points the host records (skin_color_hsv, skin_expand);
    // the shader never branches on them.
    use_hsv: u32,
    expand_final: u32,
    h_lo: i32,
    h_span: u32,
    s_lo: i32,
    s_span: u32,
    v_lo: i32,
    v_span: u32,
    // 1: skin_morph writes the byte mask itself (width % 4 == 0).
    direct_bytes: u32,
    // Words of the byte mask: ceil(width * height / 4).
    mask_words: u32,
    pad0: u32,
    pad1: u32,
};

// Must match skin.rs.
const WORKGROUP: u32 = 64u;
const SHIFT: u32 = 14u;
const R2Y: i32 = 4899;
const G2Y: i32 = 9617;
const B2Y: i32 = 1868;
const HSV_SHIFT: u32 = 12u;

// The frame (engine/src/frame.rs): word i of the packed RGB stream is
// component i % 4 of texel i / 4, 2^FRAME_ROW_LOG2 texels a texture row.
@group(0) @binding(0) var frame: texture_2d<u32>;
const FRAME_ROW_LOG2: u32 = 11u;

fn frame_quad(t: u32) -> vec4<u32> {
    return textureLoad(frame, vec2<u32>(t & ((1u << FRAME_ROW_LOG2) - 1u), t >> FRAME_ROW_LOG2), 0);
}

fn frame_word(i: u32) -> u32 {
    let q = frame_quad(i >> 2u);
    let c = i & 3u;
    return select(select(q.x, q.y, c == 1u), select(q.z, q.w, c == 3u), c >= 2u);
}
@group(0) @binding(1) var<storage, read_write> raw_bits: array<u32>;
@group(0) @binding(2) var<storage, read_write> final_bits: array<u32>;
@group(0) @binding(3) var<storage, read_write> mask: array<u32>;
@group(0) @binding(4) var<uniform> p: Params;

fn invocation_index(wg: vec3<u32>, nwg: vec3<u32>, lid: u32) -> u32 {
    return (wg.y * nwg.x + wg.x) * WORKGROUP + lid;
}

fn in_box(v: i32, lo: i32, span: u32) -> bool {
    return u32(v - lo) <= span;
}

// OpenCV 8-bit RGB2HSV (hrange 180) and the HSV box. The divisions are
// OpenCV's tables sdiv[v] = round((255 << 12) / v), hdiv[d] = round((180 << 12) / (6 d))
// (no ties occur, so floor((2a + d) / 2d) equals them exactly).
fn hsv_ok(r: i32, g: i32, b: i32) -> bool {
    let v = max(max(r, g), b);
    let vmin = min(min(r, g), b);
    let diff = v - vmin;
    let sdiv = select(0, (2088960 + v) / max(2 * v, 1), v != 0);
    let hdiv = select(0, (245760 + diff) / max(2 * diff, 1), diff != 0);
    let s = (diff * sdiv + (1 << (HSV_SHIFT - 1u))) >> HSV_SHIFT;
    var h = select(select(r - g + 4 * diff, b - r + 2 * diff, v == g), g - b, v == r);
    h = (h * hdiv + (1 << (HSV_SHIFT - 1u))) >> HSV_SHIFT;
    h = h + select(0, 180, h < 0);
    return in_box(h, p.h_lo, p.h_span) & in_box(s, p.s_lo, p.s_span) & in_box(v, p.v_lo, p.v_span);
}

fn skin_ok(r: i32, g: i32, b: i32) -> bool {
    let y = (r * R2Y + g * G2Y + b * B2Y + (1 << (SHIFT - 1u))) >> SHIFT;
    return in_box(y, p.y_lo, p.y_span) & in_box(r - y, p.cr_lo, p.cr_span) & in_box(b - y, p.cb_lo, p.cb_span);
}

// `hsv` is a literal at every call (one entry point each, see skin_color):
// llvmpipe runs both sides of a branch under a lane mask even when its
// condition is uniform, so a runtime switch would pay for HSV's divisions on
// every pixel; with a literal the compiler drops the untaken side.
fn pixel_bit(r: u32, g: u32, b: u32, i: u32, hsv: bool) -> u32 {
    let ri = i32(r);
    let gi = i32(g);
    let bi = i32(b);
    var ok = skin_ok(ri, gi, bi);
    if (hsv) {
        ok = ok & hsv_ok(ri, gi, bi);
    }
    return select(0u, 1u << i, ok);
}

// Bytes [4k + s/8, 4k + s/8 + 4) as one word.
fn funnel(a: u32, b: u32, s: u32) -> u32 {
    return select((a >> s) | (b << (32u - s)), a, s == 0u);
}

// Bits of word column w that are inside the image (x < width).
fn column_mask(w: u32) -> u32 {
    let n = min(p.width - min(p.width, 32u * w), 32u);
    return select((1u << n) - 1u, 0xffffffffu, n >= 32u);
}

// skin_color (YCrCb box) and skin_color_hsv (YCrCb and HSV boxes, for
// `use_hsv`): 32 pixels of colour -> 1 word of raw bits. The `_quads`
// variants, for widths that are a multiple of 16 (every segment then starts
// on a texel), fetch the segment's 96 bytes as six texels.
@compute @workgroup_size(64)
fn skin_color(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
              @builtin(local_invocation_index) lid: u32) {
    color_word(invocation_index(wg, nwg, lid), false, false);
}

@compute @workgroup_size(64)
fn skin_color_hsv(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                  @builtin(local_invocation_index) lid: u32) {
    color_word(invocation_index(wg, nwg, lid), true, false);
}

@compute @workgroup_size(64)
fn skin_color_quads(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                    @builtin(local_invocation_index) lid: u32) {
    color_word(invocation_index(wg, nwg, lid), false, true);
}

@compute @workgroup_size(64)
fn skin_color_hsv_quads(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                        @builtin(local_invocation_index) lid: u32) {
    color_word(invocation_index(wg, nwg, lid), true, true);
}

// Bits i..i+3 of the 4 pixels in words f0 f1 f2 (bytes r0 g0 b0 r1 | g1 b1 r2 g2 | b2 r3 g3 b3).
fn four_bits(f0: u32, f1: u32, f2: u32, i: u32, hsv: bool) -> u32 {
    return pixel_bit(f0 & 0xffu, (f0 >> 8u) & 0xffu, (f0 >> 16u) & 0xffu, i, hsv)
        | pixel_bit(f0 >> 24u, f1 & 0xffu, (f1 >> 8u) & 0xffu, i + 1u, hsv)
        | pixel_bit((f1 >> 16u) & 0xffu, f1 >> 24u, f2 & 0xffu, i + 2u, hsv)
        | pixel_bit((f2 >> 8u) & 0xffu, (f2 >> 16u) & 0xffu, f2 >> 24u, i + 3u, hsv);
}

// `hsv` and `quads` are literals at every call (see pixel_bit).
fn color_word(id: u32, hsv: bool, quads: bool) {
    if (id >= p.words_per_row * p.height) {
        return;
    }
    let y = id / p.words_per_row;
    let w = id - y * p.words_per_row;
    // First byte of the segment, as a word index and a bit shift.
    let byte0 = (y * p.width + 32u * w) * 3u;
    var bits = 0u;
    if (quads) {
        // byte0 is a multiple of 16: texels t..t+5, 16 pixels in three.
        let t = byte0 >> 4u;
        for (var h = 0u; h < 2u; h = h + 1u) {
            let q0 = frame_quad(t + 3u * h);
            let q1 = frame_quad(t + 3u * h + 1u);
            let q2 = frame_quad(t + 3u * h + 2u);
            let i = 16u * h;
            bits = bits | four_bits(q0.x, q0.y, q0.z, i, hsv) | four_bits(q0.w, q1.x, q1.y, i + 4u, hsv)
                | four_bits(q1.z, q1.w, q2.x, i + 8u, hsv) | four_bits(q2.y, q2.z, q2.w, i + 12u, hsv);
        }
    } else {
        let s = (byte0 & 3u) * 8u;
        var k = byte0 >> 2u;
        var a0 = frame_word(k);
        // 8 groups of 4 pixels = 12 bytes = 3 words each.
        for (var g = 0u; g < 8u; g = g + 1u) {
            let a1 = frame_word(k + 1u);
            let a2 = frame_word(k + 2u);
            let a3 = frame_word(k + 3u);
            bits = bits | four_bits(funnel(a0, a1, s), funnel(a1, a2, s), funnel(a2, a3, s), 4u * g, hsv);
            a0 = a3;
            k = k + 3u;
        }
    }
    raw_bits[id] = bits & column_mask(w);
}

// A row segment as a 64-bit ring of two words, a vec2: `.x` holds pixels
// x0..x0+31, `.y` holds x0+32..x0+47 in bits 0..15 and x0-16..x0-1 in bits
// 16..31, so .x's left neighbour is .y's bit 31 and its right neighbour .y's
// bit 0. Errors from the seam in the middle of .y travel 4 bits at most:
// never into the bits the chain needs (.y's bits 0..3 and 28..31).

// Each bit takes its left neighbour's value (pixel x - n).
fn from_left(v: vec2<u32>, n: u32) -> vec2<u32> {
    return (v << vec2<u32>(n)) | (v.yx >> vec2<u32>(32u - n));
}

// Each bit takes its right neighbour's value (pixel x + n).
fn from_right(v: vec2<u32>, n: u32) -> vec2<u32> {
    return (v >> vec2<u32>(n)) | (v.yx << vec2<u32>(32u - n));
}

fn erode_row(v: vec2<u32>) -> vec2<u32> {
    return v & from_left(v, 1u) & from_right(v, 1u);
}

fn dilate5_row(v: vec2<u32>) -> vec2<u32> {
    return v | from_left(v, 1u) | from_right(v, 1u) | from_left(v, 2u) | from_right(v, 2u);
}

// Four nibbles' worth of bits -> 0/255 bytes: bit j of `n` to byte j.
fn expand_nibble(n: u32) -> u32 {
    return ((n * 0x00204081u) & 0x01010101u) * 0xffu;
}

@compute @workgroup_size(64)
fn skin_morph(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
              @builtin(local_invocation_index) lid: u32) {
    let id = invocation_index(wg, nwg, lid);
    let strips = (p.height + p.strip_rows - 1u) / p.strip_rows;
    if (id >= p.words_per_row * strips) {
        return;
    }
    let strip = id / p.words_per_row;
    let w = id - strip * p.words_per_row;
    let y0 = strip * p.strip_rows;
    let wpr = p.words_per_row;
    let has_left = w > 0u;
    let has_right = w + 1u < wpr;
    // Inside-the-image bits of the ring.
    let in_a = column_mask(w);
    let in_b = (column_mask(w + 1u) & 0xffffu) | select(0u, 0xffff0000u, has_left);
    let inside = vec2<u32>(in_a, in_b);
    let outside = ~inside;
    let ones = vec2<u32>(0xffffffffu);
    let zeros = vec2<u32>(0u);

    // Windows: raw rows r-2, r-1; eroded rows r-5..r-2; dilated rows r-4, r-3 (for r = current row).
    var r0 = ones;
    var r1 = ones;
    var e0 = zeros;
    var e1 = zeros;
    var e2 = zeros;
    var e3 = zeros;
    var d0 = ones;
    var d1 = ones;
    let n_rows = min(p.strip_rows, p.height - y0) + 8u;
    for (var i = 0u; i < n_rows; i = i + 1u) {
        // Raw row r = y0 - 4 + i, erode-neutral (1) outside the image.
        let r = i32(y0 + i) - 4;
        var r2 = ones;
        if (r >= 0 && r < i32(p.height)) {
            let base = u32(r) * wpr + w;
            let mid = raw_bits[base];
            let left = select(0xffffffffu, raw_bits[base - select(0u, 1u, has_left)], has_left);
            let right = select(0xffffffffu, raw_bits[base + select(0u, 1u, has_right)], has_right);
            r2 = vec2<u32>(mid, (right & 0xffffu) | (left & 0xffff0000u)) | outside;
        }
        // Erode row r - 1 (column then row pass); dilate-neutral (0) outside.
        var e4 = erode_row(r0 & r1 & r2);
        let re = r - 1;
        e4 = select(zeros, e4 & inside, (re >= 0) & (re < i32(p.height)));
        // Dilate5 row r - 3; erode-neutral (1) outside.
        var d2 = dilate5_row(e0 | e1 | e2 | e3 | e4);
        let rd = r - 3;
        d2 = select(ones, d2 | outside, (rd >= 0) & (rd < i32(p.height)));
        // Erode row r - 4: the output.
        let f = d0 & d1 & d2;
        let out = f.x & ((f.x << 1u) | (f.y >> 31u)) & ((f.x >> 1u) | (f.y << 31u)) & in_a;
        if (i >= 8u) {
            let ro = u32(r - 4);
            final_bits[ro * wpr + w] = out;
            if (p.direct_bytes != 0u) {
                let n = min(p.width - 32u * w, 32u);
                let word0 = (ro * p.width + 32u * w) >> 2u;
                for (var j = 0u; j < 8u; j = j + 1u) {
                    if (4u * j < n) {
                        mask[word0 + j] = expand_nibble((out >> (4u * j)) & 0xfu);
                    }
                }
            }
        }
        r0 = r1;
        r1 = r2;
        e0 = e1;
        e1 = e2;
        e2 = e3;
        e3 = e4;
        d0 = d1;
        d1 = d2;
    }
}

// skin_expand reads the final (morphology) bits, skin_expand_raw the raw
// bits: one entry point each, for the reason given at pixel_bit.
@compute @workgroup_size(64)
fn skin_expand(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    expand_word(invocation_index(wg, nwg, lid), true);
}

@compute @workgroup_size(64)
fn skin_expand_raw(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                   @builtin(local_invocation_index) lid: u32) {
    expand_word(invocation_index(wg, nwg, lid), false);
}

fn expand_word(k: u32, from_final: bool) {
    if (k >= p.mask_words) {
        return;
    }
    let total = p.width * p.height;
    let p0 = 4u * k;
    var y = p0 / p.width;
    var x = p0 - y * p.width;
    var word = 0u;
    for (var j = 0u; j < 4u; j = j + 1u) {
        if (p0 + j < total) {
            let idx = y * p.words_per_row + (x >> 5u);
            var bits: u32;
            if (from_final) {
                bits = final_bits[idx];
            } else {
                bits = raw_bits[idx];
            }
            word = word | (((bits >> (x & 31u)) & 1u) * (0xffu << (8u * j)));
        }
        x = x + 1u;
        if (x == p.width) {
            x = 0u;
            y = y + 1u;
        }
    }
    mask[k] = word;
}

// ---------------------------------------------------------------- skin integral

@group(0) @binding(5) var<storage, read_write> row_prefix: array<u32>;
@group(0) @binding(6) var<storage, read_write> skin_ii: array<u32>;

@compute @workgroup_size(64)
fn skin_count_rows(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                   @builtin(local_invocation_index) lid: u32) {
    count_row(invocation_index(wg, nwg, lid), true);
}

@compute @workgroup_size(64)
fn skin_count_rows_raw(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                       @builtin(local_invocation_index) lid: u32) {
    count_row(invocation_index(wg, nwg, lid), false);
}

// row_prefix[y * (wpr + 1) + k] = skin pixels of row y in words 0..k.
fn count_row(y: u32, from_final: bool) {
    if (y >= p.height) {
        return;
    }
    let wpr = p.words_per_row;
    let out = y * (wpr + 1u);
    var acc = 0u;
    row_prefix[out] = 0u;
    for (var k = 0u; k < wpr; k = k + 1u) {
        var bits: u32;
        if (from_final) {
            bits = final_bits[y * wpr + k];
        } else {
            bits = raw_bits[y * wpr + k];
        }
        acc = acc + countOneBits(bits);
        row_prefix[out + k + 1u] = acc;
    }
}

// skin_ii[y * (w + 1) + x] = skin pixels in [0, x) x [0, y), of the same
// bits count_row read (skin_count_columns_raw: the raw bits).
@compute @workgroup_size(64)
fn skin_count_columns(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                      @builtin(local_invocation_index) lid: u32) {
    count_column(invocation_index(wg, nwg, lid), true);
}

@compute @workgroup_size(64)
fn skin_count_columns_raw(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                          @builtin(local_invocation_index) lid: u32) {
    count_column(invocation_index(wg, nwg, lid), false);
}

fn count_column(x: u32, from_final: bool) {
    let stride = p.width + 1u;
    if (x >= stride) {
        return;
    }
    let wpr = p.words_per_row;
    let k = x >> 5u;
    let low = (1u << (x & 31u)) - 1u;
    var acc = 0u;
    skin_ii[x] = 0u;
    for (var y = 0u; y < p.height; y = y + 1u) {
        // Pixels 0..x of row y: the words before k, then the low x % 32 bits
        // of word k (k == wpr only for x == width, a multiple of 32: low = 0).
        var n = row_prefix[y * (wpr + 1u) + k];
        if (low != 0u) {
            var bits: u32;
            if (from_final) {
                bits = final_bits[y * wpr + k];
            } else {
                bits = raw_bits[y * wpr + k];
            }
            n = n + countOneBits(bits & low);
        }
        acc = acc + n;
        skin_ii[(y + 1u) * stride + x] = acc;
    }
}
