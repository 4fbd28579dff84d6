// The scale pyramid of detectMultiScale: OpenCV's 8-bit RGB -> gray, then
// OpenCV's bit-exact linear resize (INTER_LINEAR_EXACT) of the gray image to
// every level, all levels in one dispatch.
//
// CPU twin: engine/src/pyramid/cpu.rs (`gray_pixel`, `resize_linear_exact`).
// Images are bytes packed 4 to a u32 word, row-major without row padding;
// byte i of an image is (words[i / 4] >> (8 * (i % 4))) & 0xff. Each level's
// image starts on a word boundary of `levels`.

// One pyramid level; the same layout as `LevelGpu` in engine/src/pyramid.rs.
struct Level {
    width: u32,
    height: u32,
    // First word of the level's image in `levels`, and one past its last.
    img_word: u32,
    img_word_end: u32,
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
    // Words in `levels` (all levels' images).
    level_words: u32,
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

fn frame_word(i: u32) -> u32 {
    let q = frame_quad(i >> 2u);
    let c = i & 3u;
    return select(select(q.x, q.y, c == 1u), select(q.z, q.w, c == 3u), c >= 2u);
}
// The gray frame, word w (pixels 4w .. 4w + 3) at texel (w % 2^GRAY_ROW_LOG2,
// w / 2^GRAY_ROW_LOG2) of an R32Uint texture (engine/src/pyramid.rs
// GRAY_ROW_LOG2): written by to_gray as a storage texture, read by resize as
// a sampled one (on llvmpipe a texel fetch costs about a third of a storage
// load, and resize reads four gray bytes an output pixel).
@group(0) @binding(2) var gray_out: texture_storage_2d<r32uint, write>;
@group(0) @binding(7) var gray: texture_2d<u32>;
const GRAY_ROW_LOG2: u32 = 11u;

fn gray_texel(w: u32) -> vec2<u32> {
    return vec2<u32>(w & ((1u << GRAY_ROW_LOG2) - 1u), w >> GRAY_ROW_LOG2);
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
@group(0) @binding(5) var<storage, read_write> levels: array<u32>;

const WG: u32 = 256u;

fn flat_index(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * WG;
}

fn byte_of(w: u32, k: u32) -> u32 {
    return (w >> (8u * k)) & 0xffu;
}

fn gray_of(r: u32, g: u32, b: u32) -> u32 {
    return (r * GRAY_R + g * GRAY_G + b * GRAY_B + (1u << (GRAY_SHIFT - 1u))) >> GRAY_SHIFT;
}

// One invocation per gray word: pixels 4i .. 4i + 3, the 12 RGB bytes of
// frame words 3i .. 3i + 2 (the stream is padded to whole texels).
@compute @workgroup_size(256)
fn to_gray(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = flat_index(gid, nwg);
    let n = params.width * params.height;
    if (i * 4u >= n) {
        return;
    }
    // bytes: w0 = r0 g0 b0 r1, w1 = g1 b1 r2 g2, w2 = b2 r3 g3 b3
    let w0 = frame_word(3u * i);
    let w1 = frame_word(3u * i + 1u);
    let w2 = frame_word(3u * i + 2u);
    var word = gray_of(byte_of(w0, 0u), byte_of(w0, 1u), byte_of(w0, 2u))
        | (gray_of(byte_of(w0, 3u), byte_of(w1, 0u), byte_of(w1, 1u)) << 8u)
        | (gray_of(byte_of(w1, 2u), byte_of(w1, 3u), byte_of(w2, 0u)) << 16u)
        | (gray_of(byte_of(w2, 1u), byte_of(w2, 2u), byte_of(w2, 3u)) << 24u);
    // The last word of a frame whose pixel count is not a multiple of 4: zero past the end.
    let valid = min(n - 4u * i, 4u);
    word &= select(0xffffffffu, (1u << (8u * valid)) - 1u, valid < 4u);
    textureStore(gray_out, gray_texel(i), vec4<u32>(word, 0u, 0u, 0u));
}

fn gray_byte(i: u32) -> u32 {
    return (textureLoad(gray, gray_texel(i >> 2u), 0).x >> (8u * (i & 3u))) & 0xffu;
}

// Horizontal pass of source row `r` at tap `t`, in 8.8 fixed point.
fn h_sample(r: u32, t: u32) -> u32 {
    // Straight-line for every kind of tap (llvmpipe runs both sides of a
    // branch): First is offset 0 and Last its offset, both with c1 = 0, so
    // the second read is weighted 0 (and clamped into the row).
    let base = r * params.width;
    let kind = t >> 25u;
    let off = select(t & 0xffffu, 0u, kind == TAP_FIRST);
    let c1 = select(0u, (t >> 16u) & 0x1ffu, kind == TAP_LERP);
    let off1 = min(off + 1u, params.width - 1u);
    return (ONE - c1) * gray_byte(base + off) + c1 * gray_byte(base + off1);
}

fn resize_pixel(xt: u32, yt: u32) -> u32 {
    // The same for the vertical tap: a First or Last row alone has c1 = 0,
    // and (h * ONE + 2^15) >> 16 = (h + 2^7) >> 8 is its rounding.
    let kind = yt >> 25u;
    let lerp = kind == TAP_LERP;
    let r0 = select(select(0u, params.height - 1u, kind == TAP_LAST), yt & 0xffffu, lerp);
    let c1 = select(0u, (yt >> 16u) & 0x1ffu, lerp);
    let r1 = min(r0 + 1u, params.height - 1u);
    let acc = h_sample(r0, xt) * (ONE - c1) + h_sample(r1, xt) * c1;
    return min((acc + (1u << (2u * COEF_BITS - 1u))) >> (2u * COEF_BITS), 255u);
}

// One invocation per word of `levels`: 4 pixels of one level.
@compute @workgroup_size(256)
fn resize(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let g = flat_index(gid, nwg);
    if (g >= params.level_words) {
        return;
    }
    // The first level whose words end after g (binary search: the levels'
    // words are in order).
    var lo = 0u;
    var hi = params.n_levels - 1u;
    while lo < hi {
        let mid = (lo + hi) / 2u;
        let after = g >= table[mid].img_word_end;
        lo = select(lo, mid + 1u, after);
        hi = select(mid, hi, after);
    }
    let lv = table[lo];
    let n = lv.width * lv.height;
    var word = 0u;
    // Pixel p's column and row: one division a word, then steps (llvmpipe
    // splits a vector integer division into a division per lane).
    let p0 = (g - lv.img_word) * 4u;
    var y = p0 / lv.width;
    var x = p0 - y * lv.width;
    for (var k = 0u; k < 4u; k++) {
        if (p0 + k < n) {
            let xt = xtap(lv.tap_off + x);
            let yt = ytap(lv.ytap_off + y);
            word |= resize_pixel(xt, yt) << (8u * k);
        }
        let wrap = x + 1u == lv.width;
        x = select(x + 1u, 0u, wrap);
        y = select(y, y + 1u, wrap);
    }
    levels[g] = word;
}
