// Integral images of every pyramid level: sum, squared sum and tilted sum
// in OpenCV's layout ((w + 1) x (h + 1) words, first row and column zero),
// u32 with wrapping arithmetic (exact modulo 2^32; see engine/src/integral.rs).
//
// CPU twin: engine/src/integral/cpu.rs, pass for pass:
//   rows         prefix sums of each row (I and I^2), one row down: on the
//                GPU fused with the resize (shaders/pyramid.wgsl resize_rows),
//                so that the resized images are never stored;
//   tilted_anti  A[Y][X] = sum_{y<Y} P_y[min(X + Y - 1 - y, w)] along anti-diagonals;
//   tilted_main  tilted = A - B, B[Y][X] = sum_{y<Y} P_y[max(X - Y + y, 0)];
//   columns      column prefix sums turn row prefixes into the integral.
// (P_y = the row prefixes of image row y, i.e. row y + 1 after `rows`.)
// All levels go through each pass in one dispatch; `table` maps a global
// row / column / diagonal index to its level.

struct Level {
    width: u32,
    height: u32,
    _pad0: u32,
    _pad1: u32,
    sum_off: u32,
    tap_off: u32,
    row_start: u32,
    col_start: u32,
    diag_start: u32,
    scale_bits: u32,
    window_width: u32,
    window_height: u32,
    step: u32,
    sq_off: u32,
    tilt_off: u32,
    ytap_off: u32,
}

struct Params {
    n_levels: u32,
    // Totals over all levels: rows (h + 1 each), columns (w + 1 each),
    // diagonals (w + h + 1 each).
    rows: u32,
    cols: u32,
    diags: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
// A uniform buffer, as in pyramid.wgsl (at most 255 levels).
@group(0) @binding(1) var<uniform> table: array<Level, 255>;
// Every level's sum, squared sum and tilted tables, at the level's
// sum_off / sq_off / tilt_off (the cascade's packed integral buffer).
@group(0) @binding(3) var<storage, read_write> ii: array<u32>;

fn level_of_col(c: u32) -> u32 {
    var l = 0u;
    while (l + 1u < params.n_levels && c >= table[l + 1u].col_start) {
        l++;
    }
    return l;
}

fn level_of_diag(d: u32) -> u32 {
    var l = 0u;
    while (l + 1u < params.n_levels && d >= table[l + 1u].diag_start) {
        l++;
    }
    return l;
}

fn flat_index(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * 64u;
}

// One invocation per anti-diagonal c = X + Y of a level (w + h + 1 of them),
// walking down the rows; writes A into `tilted` (row 0 zero).
@compute @workgroup_size(64)
fn tilted_anti(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let d = flat_index(gid, nwg);
    if (d >= params.diags) {
        return;
    }
    let lv = table[level_of_diag(d)];
    let w = lv.width;
    let stride = w + 1u;
    let c = d - lv.diag_start;
    if (c <= w) {
        ii[lv.tilt_off + c] = 0u;
    }
    var acc = 0u;
    let y1 = min(c, lv.height);
    for (var y = 1u; y <= y1; y++) {
        let x = c - y;
        acc += ii[lv.sum_off + y * stride + min(x, w)];
        if (x <= w) {
            ii[lv.tilt_off + y * stride + x] = acc;
        }
    }
}

// One invocation per main diagonal X - Y = j - h of a level (j in 0..=w+h),
// subtracting B from `tilted` in place.
@compute @workgroup_size(64)
fn tilted_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let d = flat_index(gid, nwg);
    if (d >= params.diags) {
        return;
    }
    let lv = table[level_of_diag(d)];
    let w = lv.width;
    let h = lv.height;
    let stride = w + 1u;
    // X = Y + j - h: the walk starts at Y = max(1, h - j) and stops at X = w.
    let j = d - lv.diag_start;
    let y0 = max(1u, h - min(j, h));
    let y1 = min(h, w + h - j);
    var acc = 0u;
    for (var y = y0; y <= y1; y++) {
        let x = y + j - h;
        acc += ii[lv.sum_off + y * stride + max(x, 1u) - 1u];
        let cell = lv.tilt_off + y * stride + x;
        ii[cell] = ii[cell] - acc;
    }
}

// One invocation per table column (w + 1 per level): column prefix sums.
@compute @workgroup_size(64)
fn columns(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let c = flat_index(gid, nwg);
    if (c >= params.cols) {
        return;
    }
    let lv = table[level_of_col(c)];
    let stride = lv.width + 1u;
    let x = c - lv.col_start;
    var acc_s = 0u;
    var acc_q = 0u;
    for (var y = 1u; y <= lv.height; y++) {
        let i = y * stride + x;
        acc_s += ii[lv.sum_off + i];
        acc_q += ii[lv.sq_off + i];
        ii[lv.sum_off + i] = acc_s;
        ii[lv.sq_off + i] = acc_q;
    }
}
