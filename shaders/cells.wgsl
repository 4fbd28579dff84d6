// Coarse occupancy grid of a byte image: for each cell of CELL x CELL
// pixels, how many pixels are >= threshold. The tracker reads back this
// small grid (80x60 words for 640x480 at CELL = 8) to find skin blobs for
// hand acquisition and re-acquisition, instead of the full frame.
//
// Input bytes are packed 4 per u32 word, byte i of the image in byte i % 4
// of word i / 4 (the layout of skin masks and back-projections).

struct Params {
    width: u32,
    height: u32,
    cell: u32,
    threshold: u32,
    cols: u32,
    rows: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> image: array<u32>;
@group(0) @binding(2) var<storage, read_write> cells: array<u32>;

fn byte_at(i: u32) -> u32 {
    return (image[i >> 2u] >> ((i & 3u) * 8u)) & 0xffu;
}

// Bytes of `v` that are >= t.
fn count_word(v: u32, t: u32) -> u32 {
    return select(0u, 1u, (v & 0xffu) >= t) + select(0u, 1u, ((v >> 8u) & 0xffu) >= t)
        + select(0u, 1u, ((v >> 16u) & 0xffu) >= t) + select(0u, 1u, (v >> 24u) >= t);
}

// Pixels of cell (cx, cy) at or above the threshold.
fn count_cell(cx: u32, cy: u32) -> u32 {
    let x0 = cx * params.cell;
    let y0 = cy * params.cell;
    let x1 = min(x0 + params.cell, params.width);
    let y1 = min(y0 + params.cell, params.height);
    var n = 0u;
    if (params.width & 3u) == 0u && (params.cell & 3u) == 0u {
        // Rows and cells start on word boundaries: whole words, 4 pixels a load
        // (x1 - x0 is a multiple of 4 too: the width and the cell are).
        let words = (x1 - x0) >> 2u;
        for (var y = y0; y < y1; y++) {
            let w0 = (y * params.width + x0) >> 2u;
            for (var k = 0u; k < words; k++) {
                n += count_word(image[w0 + k], params.threshold);
            }
        }
    } else {
        for (var y = y0; y < y1; y++) {
            let row = y * params.width;
            for (var x = x0; x < x1; x++) {
                n += select(0u, 1u, byte_at(row + x) >= params.threshold);
            }
        }
    }
    return n;
}

@compute @workgroup_size(8, 8, 1)
fn count_cells(@builtin(global_invocation_id) gid: vec3<u32>) {
    let cx = gid.x;
    let cy = gid.y;
    if cx >= params.cols || cy >= params.rows {
        return;
    }
    cells[cy * params.cols + cx] = count_cell(cx, cy);
}

// The same counts for an image that is zero wherever a bit mask is (the
// skin kernel's bits: rows of ceil(width / 32) words, bit i of word w =
// pixel 32 w + i), e.g. a back-projection under that mask. One invocation
// per grid row and mask word column (32 / cell cells, cell = 4, 8 or 16):
// it ORs the band's mask words and counts only the cells with a bit set;
// the host clears `cells` first. Most bands have no skin: `cell` reads.
@group(0) @binding(3) var<storage, read> mask_bits: array<u32>;

@compute @workgroup_size(8, 8, 1)
fn count_cells_bits(@builtin(global_invocation_id) gid: vec3<u32>) {
    let w = gid.x;
    let cy = gid.y;
    let wpr = (params.width + 31u) / 32u;
    if w >= wpr || cy >= params.rows {
        return;
    }
    let y0 = cy * params.cell;
    let y1 = min(y0 + params.cell, params.height);
    var any = 0u;
    for (var y = y0; y < y1; y++) {
        any |= mask_bits[y * wpr + w];
    }
    if any == 0u {
        return;
    }
    let per = 32u / params.cell;
    let cell_bits = (1u << params.cell) - 1u;
    for (var j = 0u; j < per; j++) {
        let cx = w * per + j;
        if cx < params.cols && ((any >> (j * params.cell)) & cell_bits) != 0u {
            cells[cy * params.cols + cx] = count_cell(cx, cy);
        }
    }
}

struct MaskParams {
    width: u32,
    height: u32,
    rects: u32,
    first_word: u32,
    words: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(4) var<uniform> mask_params: MaskParams;
@group(0) @binding(6) var<storage, read_write> dst: array<u32>;
// A uniform buffer (cells.rs MAX_RECTS): every invocation reads every rect,
// and on llvmpipe a uniform read is far cheaper than a storage one.
@group(0) @binding(7) var<uniform> rects: array<vec4<i32>, 8>;

@compute @workgroup_size(256, 1, 1)
fn clear_rects(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let k = gid.x + gid.y * nwg.x * 256u;
    if k >= mask_params.words {
        return;
    }
    let word = mask_params.first_word + k;
    let total = mask_params.width * mask_params.height;
    let i0 = word * 4u;
    // One division a word; the next bytes step along the row.
    var y = i32(i0 / mask_params.width);
    var x = i32(i0 - u32(y) * mask_params.width);
    var v = dst[word];
    // Nothing to clear in an empty word (most of them: the copy is masked by skin).
    if v == 0u {
        return;
    }
    for (var b = 0u; b < 4u; b++) {
        if i0 + b >= total {
            break;
        }
        for (var r = 0u; r < mask_params.rects; r++) {
            let q = rects[r];
            if x >= q.x && y >= q.y && x < q.x + q.z && y < q.y + q.w {
                v = v & ~(0xffu << (b * 8u));
                break;
            }
        }
        x += 1;
        if x == i32(mask_params.width) {
            x = 0;
            y += 1;
        }
    }
    dst[word] = v;
}
