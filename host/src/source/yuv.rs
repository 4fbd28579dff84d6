//! YCbCr <-> RGB in integer fixed point, shared by the Y4M reader and
//! writer and the camera's YUYV path.
//!
//! # The conversion
//!
//! With the matrix's luma weights `Kr`, `Kb` (`Kg = 1 - Kr - Kb`; BT.601:
//! 0.299, 0.114; BT.709: 0.2126, 0.0722) and `y`, `cb`, `cr` the
//! normalised samples (`y` in 0..1, chroma in -0.5..0.5):
//!
//! ```text
//! R = y + 2(1-Kr) cr
//! G = y - 2Kb(1-Kb)/Kg cb - 2Kr(1-Kr)/Kg cr
//! B = y + 2(1-Kb) cb
//! ```
//!
//! Full range ("JPEG", `XCOLORRANGE=FULL`): `y = Y/255`, `cb = (Cb-128)/255`.
//! Limited range ("TV", the Y4M default): `y = (Y-16)/219`,
//! `cb = (Cb-128)/224`. Results are rounded and clamped to 0..=255.
//! Each term is linear in its 8-bit code, scaled by 2^16: the decoder
//! computes rows in blocks of SIMD arithmetic ([`YccToRgb::row`]), and keeps
//! the same terms in five tables of 256 `i32` for single pixels; nothing is
//! allocated per pixel or per frame.
//!
//! The encoder ([`RgbToYcc`]) is the inverse with the same weights:
//! `Y = Kr R + Kg G + Kb B`, `Cb = (B - Y) / (2(1-Kb))`,
//! `Cr = (R - Y) / (2(1-Kr))`, scaled to the range, in 2^16 fixed point.

/// Which codes black and white (and the chroma extremes) use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ColorRange {
    /// Y 16..=235, Cb/Cr 16..=240 (Y4M's default, "TV" or "MPEG" range).
    #[default]
    Limited,
    /// Y, Cb, Cr 0..=255 ("JPEG" or "PC" range; ffmpeg writes `XCOLORRANGE=FULL`).
    Full,
}

/// The YCbCr matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ColorMatrix {
    /// ITU-R BT.601 (SD video, JPEG): Kr 0.299, Kb 0.114.
    #[default]
    Bt601,
    /// ITU-R BT.709 (HD video): Kr 0.2126, Kb 0.0722.
    Bt709,
}

impl ColorMatrix {
    fn weights(self) -> (f64, f64) {
        match self {
            Self::Bt601 => (0.299, 0.114),
            Self::Bt709 => (0.2126, 0.0722),
        }
    }
}

const SHIFT: u32 = 16;
const ONE: f64 = (1u32 << SHIFT) as f64;
const HALF: i32 = 1 << (SHIFT - 1);

/// YCbCr -> RGB (see the module docs): each term is linear in its code,
/// `k * code + offset` in 2^16 fixed point; the tables hold the same terms
/// per code, so [`YccToRgb::pixel`] and [`YccToRgb::row`] agree exactly.
#[derive(Debug, Clone)]
pub struct YccToRgb {
    /// Luma term plus the rounding half, scaled by 2^16.
    y: [i32; 256],
    cr_r: [i32; 256],
    cb_g: [i32; 256],
    cr_g: [i32; 256],
    cb_b: [i32; 256],
    /// The terms' slopes and the luma term's offset: `y = ky * Y + y0`,
    /// `cr_r = kr * (Cr - 128)`, and so on.
    ky: i32,
    y0: i32,
    k_cr_r: i32,
    k_cb_g: i32,
    k_cr_g: i32,
    k_cb_b: i32,
}

/// Pixels per block in [`YccToRgb::row`]: its arithmetic runs in SIMD
/// lanes, then the block is interleaved into RGB.
const ROW_BLOCK: usize = 16;

impl YccToRgb {
    pub fn new(matrix: ColorMatrix, range: ColorRange) -> Self {
        let (kr, kb) = matrix.weights();
        let kg = 1.0 - kr - kb;
        let (y_off, y_scale, c_scale) = match range {
            ColorRange::Full => (0.0, 1.0, 1.0),
            ColorRange::Limited => (16.0, 255.0 / 219.0, 255.0 / 224.0),
        };
        let fx = |v: f64| (v * ONE).round() as i32;
        let ky = fx(y_scale);
        let y0 = HALF - fx(y_off * y_scale);
        let k_cr_r = fx(c_scale * 2.0 * (1.0 - kr));
        let k_cb_g = fx(-c_scale * 2.0 * kb * (1.0 - kb) / kg);
        let k_cr_g = fx(-c_scale * 2.0 * kr * (1.0 - kr) / kg);
        let k_cb_b = fx(c_scale * 2.0 * (1.0 - kb));
        let table = |k: i32, offset: i32| {
            let mut t = [0i32; 256];
            for (v, slot) in (0i32..).zip(t.iter_mut()) {
                *slot = k * (v - offset);
            }
            t
        };
        let mut y = table(ky, 0);
        for v in &mut y {
            *v += y0;
        }
        Self {
            y,
            cr_r: table(k_cr_r, 128),
            cb_g: table(k_cb_g, 128),
            cr_g: table(k_cr_g, 128),
            cb_b: table(k_cb_b, 128),
            ky,
            y0,
            k_cr_r,
            k_cb_g,
            k_cr_g,
            k_cb_b,
        }
    }

    /// One row of packed RGB from its planes' rows: pixel `i` takes chroma
    /// sample `i / SX` (`SX` = 1, 2 or 4, the horizontal subsampling);
    /// `out` holds `3 * y.len()` bytes, `cb` and `cr` `y.len().div_ceil(SX)`.
    /// The same values as [`YccToRgb::pixel`], computed in blocks whose
    /// arithmetic the compiler vectorises (the tables' look-ups do not).
    pub fn row<const SX: usize>(&self, y: &[u8], cb: &[u8], cr: &[u8], out: &mut [u8]) {
        let whole = y.len() / ROW_BLOCK * ROW_BLOCK;
        let (y_head, y_tail) = y.split_at(whole);
        let (out_head, out_tail) = out.split_at_mut((3 * whole).min(out.len()));
        let chroma = cb.chunks_exact(ROW_BLOCK / SX).zip(cr.chunks_exact(ROW_BLOCK / SX));
        for ((ys, o), (cbs, crs)) in y_head.chunks_exact(ROW_BLOCK).zip(out_head.chunks_exact_mut(3 * ROW_BLOCK)).zip(chroma) {
            // Chroma widened to one sample a pixel first: indexing by k / SX
            // in the arithmetic below would keep it from vectorising.
            let (mut cb_px, mut cr_px) = ([0u8; ROW_BLOCK], [0u8; ROW_BLOCK]);
            for (j, (&u, &v)) in cbs.iter().zip(crs).enumerate() {
                cb_px[j * SX..j * SX + SX].fill(u);
                cr_px[j * SX..j * SX + SX].fill(v);
            }
            let (mut r, mut g, mut b) = ([0u8; ROW_BLOCK], [0u8; ROW_BLOCK], [0u8; ROW_BLOCK]);
            for k in 0..ROW_BLOCK {
                let l = self.ky * i32::from(ys[k]) + self.y0;
                let u = i32::from(cb_px[k]) - 128;
                let v = i32::from(cr_px[k]) - 128;
                r[k] = clamp_shift(l + self.k_cr_r * v);
                g[k] = clamp_shift(l + self.k_cb_g * u + self.k_cr_g * v);
                b[k] = clamp_shift(l + self.k_cb_b * u);
            }
            // The interleave alone: byte moves, the clamps are done above.
            for (k, px) in o.chunks_exact_mut(3).enumerate() {
                px.copy_from_slice(&[r[k], g[k], b[k]]);
            }
        }
        for (i, (&luma, px)) in y_tail.iter().zip(out_tail.chunks_exact_mut(3)).enumerate() {
            let c = (whole + i) / SX;
            if let (Some(&u), Some(&v)) = (cb.get(c), cr.get(c)) {
                self.pixel(luma, self.chroma(u, v), px);
            }
        }
    }

    /// The chroma terms of one (Cb, Cr) pair: offsets to add to the luma term.
    #[inline]
    pub fn chroma(&self, cb: u8, cr: u8) -> [i32; 3] {
        let (cb, cr) = (usize::from(cb), usize::from(cr));
        [self.cr_r[cr], self.cb_g[cb] + self.cr_g[cr], self.cb_b[cb]]
    }

    /// One pixel from its luma and precomputed [`chroma`](Self::chroma) terms.
    #[inline]
    pub fn pixel(&self, y: u8, c: [i32; 3], out: &mut [u8]) {
        let l = self.y[usize::from(y)];
        out[0] = clamp_shift(l + c[0]);
        out[1] = clamp_shift(l + c[1]);
        out[2] = clamp_shift(l + c[2]);
    }

    /// A grey pixel value for luma alone (mono streams).
    #[inline]
    pub fn luma(&self, y: u8) -> u8 {
        clamp_shift(self.y[usize::from(y)])
    }
}

#[inline]
fn clamp_shift(v: i32) -> u8 {
    (v >> SHIFT).clamp(0, 255) as u8
}

/// RGB -> YCbCr in 2^16 fixed point (see the module docs).
#[derive(Debug, Clone, Copy)]
pub struct RgbToYcc {
    ky: [i32; 3],
    kcb: [i32; 3],
    kcr: [i32; 3],
    y_off: i32,
}

impl RgbToYcc {
    pub fn new(matrix: ColorMatrix, range: ColorRange) -> Self {
        let (kr, kb) = matrix.weights();
        let kg = 1.0 - kr - kb;
        let (y_scale, c_scale, y_off) = match range {
            ColorRange::Full => (1.0, 1.0, 0),
            ColorRange::Limited => (219.0 / 255.0, 224.0 / 255.0, 16),
        };
        let fx = |v: f64| (v * ONE).round() as i32;
        let cb = c_scale / (2.0 * (1.0 - kb));
        let cr = c_scale / (2.0 * (1.0 - kr));
        Self {
            ky: [fx(kr * y_scale), fx(kg * y_scale), fx(kb * y_scale)],
            // Cb = (B - Y) * cb: in R, G, B weights.
            kcb: [fx(-kr * cb), fx(-kg * cb), fx((1.0 - kb) * cb)],
            kcr: [fx((1.0 - kr) * cr), fx(-kg * cr), fx(-kb * cr)],
            y_off,
        }
    }

    /// Luma code of one pixel.
    #[inline]
    pub fn y(&self, p: &[u8]) -> u8 {
        let v = dot(self.ky, p);
        ((v + HALF) >> SHIFT)
            .saturating_add(self.y_off)
            .clamp(0, 255) as u8
    }

    /// Chroma of one pixel, unrounded (scaled by 2^16, centred on 0), so a
    /// subsampler can sum before it rounds.
    #[inline]
    pub fn chroma_fixed(&self, p: &[u8]) -> (i32, i32) {
        (dot(self.kcb, p), dot(self.kcr, p))
    }

    /// Chroma code from a sum of `n` [`chroma_fixed`](Self::chroma_fixed) values.
    #[inline]
    pub fn chroma_code(sum: i64, n: i64) -> u8 {
        let scaled = sum + (128i64 << SHIFT) * n;
        let den = n << SHIFT;
        // Round half up (the sum is non-negative after the offset for real colours).
        (((scaled + den / 2).div_euclid(den)).clamp(0, 255)) as u8
    }
}

#[inline]
fn dot(k: [i32; 3], p: &[u8]) -> i32 {
    k[0] * i32::from(p[0]) + k[1] * i32::from(p[1]) + k[2] * i32::from(p[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The float formula the tables are meant to follow.
    fn reference(y: u8, cb: u8, cr: u8, matrix: ColorMatrix, range: ColorRange) -> [u8; 3] {
        let (kr, kb) = matrix.weights();
        let kg = 1.0 - kr - kb;
        let (yy, cbb, crr) = match range {
            ColorRange::Full => (f64::from(y), f64::from(cb) - 128.0, f64::from(cr) - 128.0),
            ColorRange::Limited => (
                (f64::from(y) - 16.0) * 255.0 / 219.0,
                (f64::from(cb) - 128.0) * 255.0 / 224.0,
                (f64::from(cr) - 128.0) * 255.0 / 224.0,
            ),
        };
        let r = yy + 2.0 * (1.0 - kr) * crr;
        let g = yy - 2.0 * kb * (1.0 - kb) / kg * cbb - 2.0 * kr * (1.0 - kr) / kg * crr;
        let b = yy + 2.0 * (1.0 - kb) * cbb;
        [r, g, b].map(|v| v.round().clamp(0.0, 255.0) as u8)
    }

    #[test]
    fn tables_match_the_float_formula_within_one() {
        for matrix in [ColorMatrix::Bt601, ColorMatrix::Bt709] {
            for range in [ColorRange::Full, ColorRange::Limited] {
                let t = YccToRgb::new(matrix, range);
                for y in (0..=255u8).step_by(3) {
                    for cb in (0..=255u8).step_by(5) {
                        for cr in (0..=255u8).step_by(7) {
                            let mut out = [0u8; 3];
                            t.pixel(y, t.chroma(cb, cr), &mut out);
                            let want = reference(y, cb, cr, matrix, range);
                            for c in 0..3 {
                                assert!(
                                    out[c].abs_diff(want[c]) <= 1,
                                    "{matrix:?} {range:?} ycbcr ({y},{cb},{cr}): {out:?} vs {want:?}"
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    /// The blocked rows give the tables' pixels exactly, whole blocks and
    /// tails, for every subsampling.
    #[test]
    fn rows_match_the_tables() {
        let mut state = 0x9e37_79b9_u32;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            (state >> 24) as u8
        };
        for (matrix, range) in [(ColorMatrix::Bt601, ColorRange::Limited), (ColorMatrix::Bt709, ColorRange::Full)] {
            let t = YccToRgb::new(matrix, range);
            for width in [1usize, 15, 16, 17, 37, 64] {
                let y: Vec<u8> = (0..width).map(|_| next()).collect();
                let (cb, cr): (Vec<u8>, Vec<u8>) = (0..width).map(|_| (next(), next())).unzip();
                for sx in [1usize, 2, 4] {
                    let mut got = vec![0u8; 3 * width];
                    let (cbs, crs) = (&cb[..width.div_ceil(sx)], &cr[..width.div_ceil(sx)]);
                    match sx {
                        1 => t.row::<1>(&y, cbs, crs, &mut got),
                        2 => t.row::<2>(&y, cbs, crs, &mut got),
                        _ => t.row::<4>(&y, cbs, crs, &mut got),
                    }
                    let mut want = vec![0u8; 3 * width];
                    for (i, px) in want.chunks_exact_mut(3).enumerate() {
                        t.pixel(y[i], t.chroma(cbs[i / sx], crs[i / sx]), px);
                    }
                    assert_eq!(got, want, "{matrix:?} {range:?} width {width} sx {sx}");
                }
            }
        }
    }

    #[test]
    fn known_codes() {
        // Limited-range black, white and mid-grey; full-range pure red.
        let lim = YccToRgb::new(ColorMatrix::Bt601, ColorRange::Limited);
        let mut out = [0u8; 3];
        lim.pixel(16, lim.chroma(128, 128), &mut out);
        assert_eq!(out, [0, 0, 0]);
        lim.pixel(235, lim.chroma(128, 128), &mut out);
        assert_eq!(out, [255, 255, 255]);
        let full = YccToRgb::new(ColorMatrix::Bt601, ColorRange::Full);
        // JPEG red: Y 76.245, Cb 84.97, Cr 255.5 -> codes 76, 85, 255.
        full.pixel(76, full.chroma(85, 255), &mut out);
        assert!(out[0] >= 253 && out[1] <= 2 && out[2] <= 2, "{out:?}");
    }

    #[test]
    fn encode_then_decode_is_close() {
        for range in [ColorRange::Full, ColorRange::Limited] {
            let enc = RgbToYcc::new(ColorMatrix::Bt601, range);
            let dec = YccToRgb::new(ColorMatrix::Bt601, range);
            for r in (0..=255u8).step_by(15) {
                for g in (0..=255u8).step_by(17) {
                    for b in (0..=255u8).step_by(13) {
                        let p = [r, g, b];
                        let y = enc.y(&p);
                        let (cb, cr) = enc.chroma_fixed(&p);
                        let cb = RgbToYcc::chroma_code(i64::from(cb), 1);
                        let cr = RgbToYcc::chroma_code(i64::from(cr), 1);
                        let mut out = [0u8; 3];
                        dec.pixel(y, dec.chroma(cb, cr), &mut out);
                        // 8-bit quantisation of Y, Cb, Cr: full range within 2,
                        // limited range (coarser steps) within 3.
                        let tol = if range == ColorRange::Full { 2 } else { 3 };
                        for c in 0..3 {
                            assert!(out[c].abs_diff(p[c]) <= tol, "{range:?} {p:?} -> {out:?}");
                        }
                    }
                }
            }
        }
    }
}
