// Window moments and OpenCV's meanShift on a back-projection, one workgroup
// per job (a tracked part), several jobs per dispatch.
//
// prob: u8 per pixel packed 4 per u32 (byte i = pixel i, row-major).
//
// Exactness: the raw moments m00, m10, m01, m20, m02, m11 of a window (in
// window coordinates, like cv::moments on an ROI) are computed exactly as
// 64-bit integers. Each invocation sums 8x8-pixel tiles in tile-local
// coordinates (all fits u32: t00 < 2^14, t20 < 2^19), shifts each tile to
// window coordinates with the tile offset (X0, Y0 < 4096) in 64-bit lo/hi
// arithmetic, and the workgroup adds the WG partial sums with carries.
// Bound: frames up to 4096 x 4096 (so m00 < 2^32 and every moment < 2^64).
// meanShift's step cvRound(m10 / m00 - w / 2) is done exactly too (64-by-32
// bit long division, round half to even), so GPU and CPU twin
// (`marionette_engine::camshift::cpu`) give identical windows.

// Invocations a job (16, 32 or 64; engine/src/camshift.rs `lanes_for`
// replaces this line: 16 on CPU adapters, where a job's workgroup runs on
// one core and fewer batches of lanes mean fewer barrier switches).
const WG: u32 = 64u;
const TILE: i32 = 8;
// Words per job in `jobs` and in `results`.
const JOB_WORDS: u32 = 12u;
const RESULT_WORDS: u32 = 24u;
// Words of one invocation's partial moments: 6 x (lo, hi).
const ACC: u32 = 12u;

struct Params {
    width: i32,
    height: i32,
    jobs: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> prob: array<u32>;
// Per job: x, y, w, h (the start window, may be outside the image), max_iter
// (0: moments of the clipped window only), eps2 (stop when dx^2 + dy^2 <
// eps2), tolerance (CamShift grows the final window by this on each side
// before the last moments; 0 for meanShift), unused, then a rectangle of
// `prob` the job reads as zero: x0, y0, x1, y1 (empty: none), e.g. the face
// for a hand, as if the caller had cleared it.
@group(0) @binding(2) var<storage, read> jobs: array<u32>;
// Per job: [0..4) meanShift window x, y, w, h; [4] iterations; [5..8) 0;
// [8..12) the window of the moments; [12..24) m00, m10, m01, m20, m02, m11
// as (lo, hi) u32 pairs.
@group(0) @binding(3) var<storage, read_write> results: array<u32>;

var<workgroup> red: array<u32, WG * ACC>;
var<workgroup> wg_win: vec4<i32>;
var<workgroup> wg_done: u32;
// The job's excluded rectangle (x0, y0, x1, y1), the same for the whole workgroup.
var<private> excluded: vec4<i32>;

fn add64(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let lo = a.x + b.x;
    return vec2<u32>(lo, a.y + b.y + select(0u, 1u, lo < a.x));
}

// The full 64-bit product of two u32.
fn mul64(a: u32, b: u32) -> vec2<u32> {
    let a0 = a & 0xffffu;
    let a1 = a >> 16u;
    let b0 = b & 0xffffu;
    let b1 = b >> 16u;
    let p00 = a0 * b0;
    let p01 = a0 * b1;
    let p10 = a1 * b0;
    let p11 = a1 * b1;
    let mid = p01 + p10;
    let mid_carry = select(0u, 0x10000u, mid < p01);
    let lo = p00 + (mid << 16u);
    let lo_carry = select(0u, 1u, lo < p00);
    return vec2<u32>(lo, p11 + (mid >> 16u) + mid_carry + lo_carry);
}

fn neg64(a: vec2<u32>) -> vec2<u32> {
    return add64(vec2<u32>(~a.x, ~a.y), vec2<u32>(1u, 0u));
}

// Bytes [k, k + 4) of the stream whose words are a, b, for a byte offset
// k < 4 given as the bit shift s = 8 k.
fn funnel(a: u32, b: u32, s: u32) -> u32 {
    return select((a >> s) | (b << (32u - s)), a, s == 0u);
}

// Bytes of `v` kept by the low 4 bits of `keep` (bit u: byte u).
fn keep_bytes(v: u32, keep: u32) -> u32 {
    return v & ((((keep & 0xfu) * 0x00204081u) & 0x01010101u) * 0xffu);
}

// OpenCV's Rect intersection with the image; empty -> all zero.
fn clip(r: vec4<i32>) -> vec4<i32> {
    let x0 = max(r.x, 0);
    let y0 = max(r.y, 0);
    let x1 = min(r.x + r.z, params.width);
    let y1 = min(r.y + r.w, params.height);
    if x1 <= x0 || y1 <= y0 {
        return vec4<i32>(0);
    }
    return vec4<i32>(x0, y0, x1 - x0, y1 - y0);
}

// This invocation's share of the moments of window `win` -> red[lid * ACC ..].
fn accumulate(win: vec4<i32>, lid: u32) {
    var m00 = vec2<u32>(0u);
    var m10 = vec2<u32>(0u);
    var m01 = vec2<u32>(0u);
    var m20 = vec2<u32>(0u);
    var m02 = vec2<u32>(0u);
    var m11 = vec2<u32>(0u);
    let ntx = (win.z + TILE - 1) / TILE;
    let nty = (win.w + TILE - 1) / TILE;
    let tiles = u32(max(ntx * nty, 0));
    for (var t = lid; t < tiles; t += WG) {
        let tx = i32(t) % ntx;
        let ty = i32(t) / ntx;
        let x0 = tx * TILE;
        let y0 = ty * TILE;
        let tw = min(TILE, win.z - x0);
        let th = min(TILE, win.w - y0);
        var t00 = 0u;
        var t10 = 0u;
        var t01 = 0u;
        var t20 = 0u;
        var t02 = 0u;
        var t11 = 0u;
        // The tile's pixels of a row: at most 8 bytes from 3 words, pixels
        // past the tile or inside the excluded rectangle zeroed.
        let gx = win.x + x0;
        let row_keep = (1u << u32(tw)) - 1u;
        var ex_keep = 0xffu;
        for (var u = 0; u < 8; u++) {
            let x = gx + u;
            if (x >= excluded.x) & (x < excluded.z) {
                ex_keep &= ~(1u << u32(u));
            }
        }
        for (var v = 0; v < th; v++) {
            let y = win.y + y0 + v;
            let base = u32(y * params.width + gx);
            let w0 = base >> 2u;
            let s = 8u * (base & 3u);
            let a = prob[w0];
            let b = prob[w0 + 1u];
            let c = prob[w0 + 2u];
            let keep = row_keep & select(0xffu, ex_keep, (y >= excluded.y) & (y < excluded.w));
            let lo = keep_bytes(funnel(a, b, s), keep);
            let hi = keep_bytes(funnel(b, c, s), keep >> 4u);
            // Pixel u of the row is byte u % 4 of lo (u < 4) or hi.
            let p0 = lo & 0xffu;
            let p1 = (lo >> 8u) & 0xffu;
            let p2 = (lo >> 16u) & 0xffu;
            let p3 = lo >> 24u;
            let p4 = hi & 0xffu;
            let p5 = (hi >> 8u) & 0xffu;
            let p6 = (hi >> 16u) & 0xffu;
            let p7 = hi >> 24u;
            let r0 = p0 + p1 + p2 + p3 + p4 + p5 + p6 + p7;
            let r1 = p1 + 2u * p2 + 3u * p3 + 4u * p4 + 5u * p5 + 6u * p6 + 7u * p7;
            let r2 = p1 + 4u * p2 + 9u * p3 + 16u * p4 + 25u * p5 + 36u * p6 + 49u * p7;
            let vv = u32(v);
            t00 += r0;
            t10 += r1;
            t20 += r2;
            t01 += r0 * vv;
            t02 += r0 * vv * vv;
            t11 += r1 * vv;
        }
        let X = u32(x0);
        let Y = u32(y0);
        m00 = add64(m00, vec2<u32>(t00, 0u));
        m10 = add64(m10, vec2<u32>(t10 + X * t00, 0u));
        m01 = add64(m01, vec2<u32>(t01 + Y * t00, 0u));
        m20 = add64(add64(m20, vec2<u32>(t20 + 2u * X * t10, 0u)), mul64(X * X, t00));
        m02 = add64(add64(m02, vec2<u32>(t02 + 2u * Y * t01, 0u)), mul64(Y * Y, t00));
        m11 = add64(add64(m11, vec2<u32>(t11 + X * t01 + Y * t10, 0u)), mul64(X * Y, t00));
    }
    let o = lid * ACC;
    red[o] = m00.x;
    red[o + 1u] = m00.y;
    red[o + 2u] = m10.x;
    red[o + 3u] = m10.y;
    red[o + 4u] = m01.x;
    red[o + 5u] = m01.y;
    red[o + 6u] = m20.x;
    red[o + 7u] = m20.y;
    red[o + 8u] = m02.x;
    red[o + 9u] = m02.y;
    red[o + 10u] = m11.x;
    red[o + 11u] = m11.y;
}

// Adds `n` rows of red, `stride` rows apart, starting at row `first`, into row `first`.
fn sum_rows(first: u32, n: u32, stride: u32) {
    for (var k = 0u; k < ACC; k += 2u) {
        var s = vec2<u32>(red[first * ACC + k], red[first * ACC + k + 1u]);
        for (var j = 1u; j < n; j++) {
            let r = (first + j * stride) * ACC + k;
            s = add64(s, vec2<u32>(red[r], red[r + 1u]));
        }
        red[first * ACC + k] = s.x;
        red[first * ACC + k + 1u] = s.y;
    }
}

// Moments of wg_win, summed into red[0..ACC). Call from uniform control flow.
fn moments(lid: u32) {
    accumulate(wg_win, lid);
    workgroupBarrier();
    if lid < WG / 8u {
        sum_rows(lid * 8u, 8u, 1u);
    }
    workgroupBarrier();
    if lid == 0u {
        sum_rows(0u, WG / 8u, 8u);
    }
    workgroupBarrier();
}

// round_half_even(n / (2 d)) for a signed 64-bit n and 0 < d < 2^32.
fn round_div2(n: vec2<u32>, d: u32) -> i32 {
    let neg = (n.y >> 31u) != 0u;
    let a = select(n, neg64(n), neg);
    // Long division a = q * d + r, one bit at a time (the remainder needs 33 bits).
    var q = vec2<u32>(0u);
    var r = 0u;
    for (var i = 63; i >= 0; i--) {
        let bit = select((a.x >> u32(i)) & 1u, (a.y >> u32(i - 32)) & 1u, i >= 32);
        let top = r >> 31u;
        r = (r << 1u) | bit;
        if top != 0u || r >= d {
            r = r - d;
            if i >= 32 {
                q.y |= 1u << u32(i - 32);
            } else {
                q.x |= 1u << u32(i);
            }
        }
    }
    // a / (2d) = floor(q / 2) + ((q & 1) * d + r) / (2d).
    let f = (q.x >> 1u) | (q.y << 31u);
    let odd = (q.x & 1u) != 0u;
    let up = odd && (r > 0u || (f & 1u) != 0u);
    let m = i32(f + select(0u, 1u, up));
    return select(m, -m, neg);
}

@compute @workgroup_size(WG)
fn camshift(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let job = wid.x + wid.y * 65535u;
    if job >= params.jobs {
        return;
    }
    let jb = job * JOB_WORDS;
    let start = vec4<i32>(i32(jobs[jb]), i32(jobs[jb + 1u]), i32(jobs[jb + 2u]), i32(jobs[jb + 3u]));
    let max_iter = jobs[jb + 4u];
    let eps2 = i32(jobs[jb + 5u]);
    let tolerance = i32(jobs[jb + 6u]);
    excluded = vec4<i32>(i32(jobs[jb + 8u]), i32(jobs[jb + 9u]), i32(jobs[jb + 10u]), i32(jobs[jb + 11u]));
    // OpenCV: window = window & image; the step uses this window's size.
    let first = clip(start);
    var iters = 0u;
    if lid == 0u {
        if max_iter == 0u {
            wg_win = first;
            wg_done = 1u;
        } else {
            var c = clip(start);
            if all(c == vec4<i32>(0)) {
                c = vec4<i32>(params.width / 2, params.height / 2, 0, 0);
            }
            c.z = max(c.z, 1);
            c.w = max(c.w, 1);
            wg_win = c;
            wg_done = 0u;
        }
    }
    loop {
        if workgroupUniformLoad(&wg_done) != 0u {
            break;
        }
        moments(lid);
        if lid == 0u {
            let c = wg_win;
            let m00 = red[0];
            if m00 == 0u {
                wg_done = 1u;
            } else {
                let m10 = vec2<u32>(red[2], red[3]);
                let m01 = vec2<u32>(red[4], red[5]);
                // 2 m10 - w m00 (two's complement 64-bit), same for y.
                let nx = add64(add64(m10, m10), neg64(mul64(u32(first.z), m00)));
                let ny = add64(add64(m01, m01), neg64(mul64(u32(first.w), m00)));
                let dx0 = round_div2(nx, m00);
                let dy0 = round_div2(ny, m00);
                let x = min(max(c.x + dx0, 0), params.width - c.z);
                let y = min(max(c.y + dy0, 0), params.height - c.w);
                let dx = x - c.x;
                let dy = y - c.y;
                var next = vec4<i32>(x, y, c.z, c.w);
                iters += 1u;
                if dx * dx + dy * dy < eps2 {
                    iters -= 1u;
                    wg_done = 1u;
                } else if iters >= max_iter {
                    wg_done = 1u;
                } else {
                    // OpenCV clips at the top of each iteration (a no-op once inside).
                    next = clip(next);
                    if all(next == vec4<i32>(0)) {
                        next = vec4<i32>(params.width / 2, params.height / 2, 0, 0);
                    }
                    next.z = max(next.z, 1);
                    next.w = max(next.w, 1);
                }
                wg_win = next;
            }
        }
    }
    if lid == 0u {
        let r = job * RESULT_WORDS;
        let w = wg_win;
        results[r] = u32(w.x);
        results[r + 1u] = u32(w.y);
        results[r + 2u] = u32(w.z);
        results[r + 3u] = u32(w.w);
        results[r + 4u] = iters;
        results[r + 5u] = 0u;
        results[r + 6u] = 0u;
        results[r + 7u] = 0u;
        // CamShift: grow by the tolerance, clipped to the image.
        var g = w;
        g.x = max(g.x - tolerance, 0);
        g.y = max(g.y - tolerance, 0);
        g.z += 2 * tolerance;
        if g.x + g.z > params.width {
            g.z = params.width - g.x;
        }
        g.w += 2 * tolerance;
        if g.y + g.w > params.height {
            g.w = params.height - g.y;
        }
        wg_win = g;
    }
    workgroupBarrier();
    moments(lid);
    if lid == 0u {
        let r = job * RESULT_WORDS;
        let g = wg_win;
        results[r + 8u] = u32(g.x);
        results[r + 9u] = u32(g.y);
        results[r + 10u] = u32(g.z);
        results[r + 11u] = u32(g.w);
        for (var k = 0u; k < ACC; k++) {
            results[r + 12u + k] = red[k];
        }
    }
}
