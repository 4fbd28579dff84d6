//! The CPU twin of `shaders/cascade.wgsl`: per-window cascade evaluation on
//! one layer's integral images, and OpenCV's window scan over all layers.
//!
//! Integral images are `u32` kept modulo 2^32 (as the GPU keeps them):
//! every window sum is exact with wrapping arithmetic even when the absolute
//! sums overflow, because the window's true sums are far below 2^32.

use super::{Cascade, CascadeError, DetectParams, FeatureKind, Rect, ScaleLevel, group_rectangles, scale_levels};

/// One pyramid layer's integral images, `(width + 1) x (height + 1)` each,
/// row stride `width + 1`.
#[derive(Debug, Clone, Copy)]
pub struct Layer<'a> {
    /// Integral width = layer width + 1.
    pub stride: usize,
    pub sum: &'a [u32],
    /// Squared integral (Haar only; may be empty for LBP).
    pub sqsum: &'a [u32],
    /// OpenCV's tilted (45 degree) integral; empty when the cascade has no
    /// tilted features.
    pub tilted: &'a [u32],
}

/// What one window gives, as OpenCV's `runAt`: `1` passed every stage,
/// `-k` failed stage `k` (`0` = stage 0, which makes the scan skip the next
/// window), [`REJECTED_FLAT`] refused by the variance test.
pub type WindowResult = i32;

/// `setWindow` refused the window (too flat or zero variance); OpenCV
/// returns -1 here too, which only matters in that it is not 0.
pub const REJECTED_FLAT: WindowResult = -1;

#[inline]
fn at(img: &[u32], i: isize) -> u32 {
    img.get(i as usize).copied().unwrap_or(0)
}

/// Sum of the upright rect (x, y, w, h) relative to the window origin `base`.
#[inline]
fn rect_sum(img: &[u32], base: isize, stride: isize, r: &[i32; 4]) -> u32 {
    let (x, y, w, h) = (r[0] as isize, r[1] as isize, r[2] as isize, r[3] as isize);
    let p0 = base + y * stride + x;
    let p1 = p0 + w;
    let p2 = p0 + h * stride;
    let p3 = p2 + w;
    at(img, p0).wrapping_sub(at(img, p1)).wrapping_sub(at(img, p2)).wrapping_add(at(img, p3))
}

/// Sum of the 45-degree rect (OpenCV's `CV_TILTED_OFS` corners).
#[inline]
fn tilted_sum(img: &[u32], base: isize, stride: isize, r: &[i32; 4]) -> u32 {
    let (x, y, w, h) = (r[0] as isize, r[1] as isize, r[2] as isize, r[3] as isize);
    let p0 = base + y * stride + x;
    let p1 = base + (y + h) * stride + (x - h);
    let p2 = base + (y + w) * stride + (x + w);
    let p3 = base + (y + w + h) * stride + (x + w - h);
    at(img, p0).wrapping_sub(at(img, p1)).wrapping_sub(at(img, p2)).wrapping_add(at(img, p3))
}

/// The variance normalisation factor of the window at `base`, or `None`
/// when OpenCV's `setWindow` rejects it.
pub fn variance_norm(c: &Cascade, layer: &Layer<'_>, base: isize) -> Option<f32> {
    let stride = layer.stride as isize;
    let nr = c.norm_rect();
    let s = rect_sum(layer.sum, base, stride, &nr) as i32;
    let sq = rect_sum(layer.sqsum, base, stride, &nr);
    let area = i64::from(nr[2] * nr[3]);
    let n = area * i64::from(sq) - i64::from(s) * i64::from(s);
    if n <= 0 || (n as u64) <= c.flat_limit {
        return None;
    }
    Some(rsqrt_f32(n as u64))
}

/// `(float)(1 / sqrt(n))` as OpenCV computes it in double. The shader gets
/// the same float by an exact integer search (see `cascade.wgsl`).
pub fn rsqrt_f32(n: u64) -> f32 {
    (1.0 / (n as f64).sqrt()) as f32
}

/// The value of Haar feature `fi` (before variance normalisation), in float
/// as OpenCV's `OptFeature::calc`.
#[inline]
fn haar_value(c: &Cascade, layer: &Layer<'_>, base: isize, fi: usize) -> f32 {
    let f = &c.haar[fi];
    let stride = layer.stride as isize;
    let sum = |r: &[i32; 4]| -> f32 {
        let v = if f.tilted { tilted_sum(layer.tilted, base, stride, r) } else { rect_sum(layer.sum, base, stride, r) };
        v as i32 as f32
    };
    let mut v = f.weights[0] * sum(&f.rects[0]) + f.weights[1] * sum(&f.rects[1]);
    if f.weights[2] != 0.0 {
        v += f.weights[2] * sum(&f.rects[2]);
    }
    v
}

/// The 8-bit LBP code of feature `fi` (OpenCV's `LBPEvaluator::OptFeature::calc`).
#[inline]
fn lbp_code(c: &Cascade, layer: &Layer<'_>, base: isize, fi: usize) -> u32 {
    let [x, y, w, h] = c.lbp[fi];
    let stride = layer.stride as isize;
    let cell = |i: i32, j: i32| -> i32 { rect_sum(layer.sum, base, stride, &[x + i * w, y + j * h, w, h]) as i32 };
    let center = cell(1, 1);
    let bit = |i: i32, j: i32, b: u32| if cell(i, j) >= center { b } else { 0 };
    bit(0, 0, 128) | bit(1, 0, 64) | bit(2, 0, 32) | bit(2, 1, 16) | bit(2, 2, 8) | bit(1, 2, 4) | bit(0, 2, 2) | bit(0, 1, 1)
}

/// Evaluates stages `from..to` on the window at `base` (which passed the
/// variance test with factor `vnf`). Returns the first failed stage.
pub fn eval_stages(c: &Cascade, layer: &Layer<'_>, base: isize, vnf: f32, from: usize, to: usize) -> Option<usize> {
    for si in from..to.min(c.stages.len()) {
        let st = &c.stages[si];
        let mut sum = 0i64;
        for t in &c.trees[st.first_tree as usize..(st.first_tree + st.ntrees) as usize] {
            let mut idx = 0i32;
            loop {
                let n = &c.nodes[(t.first_node as i32 + idx) as usize];
                let go_left = match c.kind {
                    FeatureKind::Haar => haar_value(c, layer, base, n.feature as usize) * vnf < n.threshold,
                    FeatureKind::Lbp => {
                        let code = lbp_code(c, layer, base, n.feature as usize);
                        let word = c.subsets[(n.subset + (code >> 5)) as usize];
                        word & (1i32 << (code & 31)) != 0
                    }
                };
                idx = if go_left { n.left } else { n.right };
                if idx <= 0 {
                    break;
                }
            }
            sum += c.leaf_fixed((t.first_leaf as i32 - idx) as usize);
        }
        if sum < c.stage_threshold_fixed(si) {
            return Some(si);
        }
    }
    None
}

/// OpenCV's `runAt` for the window with origin (x, y) in `layer`.
pub fn eval_window(c: &Cascade, layer: &Layer<'_>, x: u32, y: u32) -> WindowResult {
    let base = y as isize * layer.stride as isize + x as isize;
    let vnf = match c.kind {
        FeatureKind::Haar => match variance_norm(c, layer, base) {
            Some(v) => v,
            None => return REJECTED_FLAT,
        },
        FeatureKind::Lbp => 1.0,
    };
    match eval_stages(c, layer, base, vnf, 0, c.stages.len()) {
        Some(s) => -(s as i32),
        None => 1,
    }
}

/// The rect OpenCV reports for window (x, y) of `level`: the window's
/// origin mapped by `cvRound(x * scale)`, its size `cvRound(window * scale)`,
/// intersected with the image (OpenCV 4.14 clips candidates that stick out
/// past the right or bottom edge).
pub fn window_rect(level: &ScaleLevel, x: u32, y: u32) -> Rect {
    let x0 = (x as f32 * level.scale).round_ties_even() as i32;
    let y0 = (y as f32 * level.scale).round_ties_even() as i32;
    let x1 = (x0 + level.win_width as i32).min(level.image_width as i32);
    let y1 = (y0 + level.win_height as i32).min(level.image_height as i32);
    [x0, y0, (x1 - x0).max(0), (y1 - y0).max(0)]
}

/// The skin gate's input on the CPU: the frame's skin integral
/// ([`crate::skin::cpu::integral`], stride `width + 1`) and the threshold
/// ([`super::SkinGate::min_256`]).
#[derive(Debug, Clone, Copy)]
pub struct SkinCounts<'a> {
    pub integral: &'a [u32],
    pub width: u32,
    pub min_256: u32,
}

impl SkinCounts<'_> {
    /// `first_skin`'s test (cascade.wgsl `skin_ok`): does the rect OpenCV
    /// reports for window (x, y) of `level` hold enough skin?
    pub fn passes(&self, level: &ScaleLevel, x: u32, y: u32) -> bool {
        let [x0, y0, w, h] = window_rect(level, x, y);
        if w <= 0 || h <= 0 {
            return false;
        }
        let stride = self.width as usize + 1;
        let p0 = y0 as usize * stride + x0 as usize;
        let (w, h) = (w as usize, h as usize);
        let at = |i: usize| self.integral.get(i).copied().unwrap_or(0);
        let n = at(p0).wrapping_sub(at(p0 + w)).wrapping_sub(at(p0 + h * stride)).wrapping_add(at(p0 + h * stride + w));
        256 * u64::from(n) >= u64::from(self.min_256) * (w * h) as u64
    }
}

/// Scans one layer as OpenCV's `CascadeClassifierInvoker`: rows and columns
/// step by `ystep`, and a window that fails stage 0 makes the scan skip
/// the next one. Appends each accepted window's origin.
pub fn scan_layer(c: &Cascade, level: &ScaleLevel, layer: &Layer<'_>, out: &mut Vec<(u32, u32)>) {
    scan_layer_gated(c, level, layer, None, out);
}

/// [`scan_layer`] with the fast mode's skin gate: a window with too little
/// skin counts as flat (rejected, no skip).
pub fn scan_layer_gated(c: &Cascade, level: &ScaleLevel, layer: &Layer<'_>, gate: Option<&SkinCounts<'_>>, out: &mut Vec<(u32, u32)>) {
    let step = level.ystep;
    let mut y = 0;
    while y < level.scan_height {
        let mut x = 0;
        while x < level.scan_width {
            let r = match gate {
                Some(g) if !g.passes(level, x, y) => REJECTED_FLAT,
                _ => eval_window(c, layer, x, y),
            };
            if r > 0 {
                out.push((x, y));
            }
            if r == 0 {
                x += step;
            }
            x += step;
        }
        y += step;
    }
}

/// Integral images of one layer, owned.
#[derive(Debug, Clone, Default)]
pub struct LayerImages {
    pub stride: usize,
    pub sum: Vec<u32>,
    pub sqsum: Vec<u32>,
    pub tilted: Vec<u32>,
}

impl LayerImages {
    pub fn view(&self) -> Layer<'_> {
        Layer { stride: self.stride, sum: &self.sum, sqsum: &self.sqsum, tilted: &self.tilted }
    }
}

/// Raw candidates (OpenCV's `detectMultiScaleNoGrouping`) with the layers
/// supplied by `make_layer` (resize + integral images of the gray image).
pub fn detect_raw_with<F>(
    c: &Cascade,
    width: u32,
    height: u32,
    params: &DetectParams,
    make_layer: F,
) -> Result<Vec<Rect>, CascadeError>
where
    F: FnMut(&ScaleLevel) -> Result<LayerImages, CascadeError>,
{
    detect_raw_gated_with(c, width, height, params, None, make_layer)
}

/// [`detect_raw_with`] with the fast mode's skin gate.
pub fn detect_raw_gated_with<F>(
    c: &Cascade,
    width: u32,
    height: u32,
    params: &DetectParams,
    gate: Option<&SkinCounts<'_>>,
    mut make_layer: F,
) -> Result<Vec<Rect>, CascadeError>
where
    F: FnMut(&ScaleLevel) -> Result<LayerImages, CascadeError>,
{
    let mut out = Vec::new();
    let mut origins = Vec::new();
    for level in scale_levels(c, width, height, params)? {
        let imgs = make_layer(&level)?;
        origins.clear();
        scan_layer_gated(c, &level, &imgs.view(), gate, &mut origins);
        out.extend(origins.iter().map(|&(x, y)| window_rect(&level, x, y)));
    }
    Ok(out)
}

/// `detectMultiScale` on the CPU: raw candidates grouped by
/// [`group_rectangles`] with `min_neighbors` (0 returns them raw).
pub fn detect_with<F>(
    c: &Cascade,
    width: u32,
    height: u32,
    params: &DetectParams,
    make_layer: F,
) -> Result<Vec<Rect>, CascadeError>
where
    F: FnMut(&ScaleLevel) -> Result<LayerImages, CascadeError>,
{
    let raw = detect_raw_with(c, width, height, params, make_layer)?;
    Ok(group_rectangles(&raw, params.min_neighbors, super::GROUP_EPS))
}

/// One layer of the pyramid on the CPU: the gray image resized as OpenCV's
/// cascade does (`INTER_LINEAR_EXACT`, [`crate::pyramid::cpu`]) and its
/// integral images ([`crate::integral::cpu`]).
pub fn make_layer(c: &Cascade, gray: &[u8], width: u32, height: u32, level: &ScaleLevel) -> Result<LayerImages, CascadeError> {
    let (w, h) = (level.width, level.height);
    let mut resized = vec![0u8; w as usize * h as usize];
    crate::pyramid::cpu::resize_linear_exact(gray, width, height, &mut resized, w, h)?;
    let n = crate::integral::cpu::integral_len(w, h);
    let mut imgs = LayerImages { stride: w as usize + 1, sum: vec![0; n], sqsum: Vec::new(), tilted: Vec::new() };
    if c.kind == FeatureKind::Haar {
        imgs.sqsum = vec![0; n];
    }
    if c.has_tilted {
        imgs.tilted = vec![0; n];
    }
    let sq = (!imgs.sqsum.is_empty()).then_some(imgs.sqsum.as_mut_slice());
    let ti = (!imgs.tilted.is_empty()).then_some(imgs.tilted.as_mut_slice());
    crate::integral::cpu::integral(&resized, w, h, &mut imgs.sum, sq, ti)?;
    Ok(imgs)
}

fn check_gray(gray: &[u8], width: u32, height: u32) -> Result<(), CascadeError> {
    if gray.len() != width as usize * height as usize {
        return Err(CascadeError::Image {
            width,
            height,
            reason: format!("{} gray bytes (want {})", gray.len(), width as usize * height as usize),
        });
    }
    Ok(())
}

/// A packed RGB8 frame of `width` x `height`, not empty.
pub(crate) fn check_rgb(rgb: &[u8], width: u32, height: u32) -> Result<(), CascadeError> {
    if width == 0 || height == 0 {
        return Err(CascadeError::Image { width, height, reason: "empty image".into() });
    }
    if rgb.len() != width as usize * height as usize * 3 {
        return Err(CascadeError::Image {
            width,
            height,
            reason: format!("{} RGB bytes (want {})", rgb.len(), width as usize * height as usize * 3),
        });
    }
    Ok(())
}

/// OpenCV's raw candidates (`minNeighbors` 0) of a gray image on the CPU.
pub fn detect_raw(c: &Cascade, gray: &[u8], width: u32, height: u32, params: &DetectParams) -> Result<Vec<Rect>, CascadeError> {
    check_gray(gray, width, height)?;
    detect_raw_with(c, width, height, params, |l| make_layer(c, gray, width, height, l))
}

/// Raw candidates of a packed RGB8 frame with the fast mode's skin gate,
/// all on the CPU: gray ([`crate::pyramid::cpu::rgb_to_gray`]), the skin
/// mask and its integral (the skin kernel's CPU twin), then the gated scan.
pub fn detect_raw_rgb_gated(
    c: &Cascade,
    rgb: &[u8],
    width: u32,
    height: u32,
    params: &DetectParams,
    gate: &super::SkinGate,
) -> Result<Vec<Rect>, CascadeError> {
    check_rgb(rgb, width, height)?;
    let mut gray = vec![0u8; width as usize * height as usize];
    crate::pyramid::cpu::rgb_to_gray(rgb, width, height, &mut gray)?;
    let raw = crate::skin::cpu::color_bits(rgb, width, height, &gate.skin);
    let bits = if gate.skin.morphology { crate::skin::cpu::morph_bits(&raw, width, height) } else { raw };
    let integral = crate::skin::cpu::integral(&bits, width, height);
    let counts = SkinCounts { integral: &integral, width, min_256: gate.min_256() };
    detect_raw_gated_with(c, width, height, params, Some(&counts), |l| make_layer(c, &gray, width, height, l))
}

/// `detectMultiScale` of a gray image with the fast mode's skin gate, the
/// skin counted by `counts` (the frame's skin integral, e.g. from the skin
/// mask a tracker already has: [`crate::skin::cpu::byte_integral`]).
pub fn detect_gated(
    c: &Cascade,
    gray: &[u8],
    width: u32,
    height: u32,
    params: &DetectParams,
    counts: &SkinCounts<'_>,
) -> Result<Vec<Rect>, CascadeError> {
    check_gray(gray, width, height)?;
    if counts.width != width || counts.integral.len() != (width as usize + 1) * (height as usize + 1) {
        return Err(CascadeError::Image { width, height, reason: format!("a skin integral of {} words", counts.integral.len()) });
    }
    let raw = detect_raw_gated_with(c, width, height, params, Some(counts), |l| make_layer(c, gray, width, height, l))?;
    Ok(group_rectangles(&raw, params.min_neighbors, super::GROUP_EPS))
}

/// `CascadeClassifier::detectMultiScale` of a gray image on the CPU.
pub fn detect(c: &Cascade, gray: &[u8], width: u32, height: u32, params: &DetectParams) -> Result<Vec<Rect>, CascadeError> {
    let raw = detect_raw(c, gray, width, height, params)?;
    Ok(group_rectangles(&raw, params.min_neighbors, super::GROUP_EPS))
}

/// The shader's way to the normalisation factor, in exact integers: the
/// float nearest to 1/sqrt(n), found by testing the midpoints around an
/// approximation (`cascade.wgsl`'s `rsqrt_rn`). Equal to [`rsqrt_f32`]
/// except where OpenCV's double rounding would differ (never seen).
pub fn rsqrt_rn(n: u64) -> f32 {
    rsqrt_search((1.0 / (n as f32).sqrt()).to_bits(), n)
}

/// `rsqrt_rn` from a first guess (the bits of a float at most 8 ulps from
/// 1/sqrt(n), n > 0), as the shader's `rsqrt_search` walks from its
/// `inverseSqrt`.
pub fn rsqrt_search(first: u32, n: u64) -> f32 {
    // m^2 * n > 1 for the midpoint m = k * 2^f (k odd).
    let gt1 = |k: u64, f: i32| -> bool {
        let p = u128::from(k * k) * u128::from(n);
        let bl = 128 - p.leading_zeros() as i32;
        bl > -2 * f
    };
    let mut c = first;
    for _ in 0..8 {
        let m = u64::from((c & 0x7f_ffff) | 0x80_0000);
        let e = ((c >> 23) & 0xff) as i32 - 150;
        if gt1(2 * m + 1, e - 1) {
            break;
        }
        c += 1;
    }
    for _ in 0..8 {
        let frac = c & 0x7f_ffff;
        let m = u64::from(frac | 0x80_0000);
        let e = ((c >> 23) & 0xff) as i32 - 150;
        let (k, f) = if frac == 0 { (4 * m - 1, e - 2) } else { (2 * m - 1, e - 1) };
        if !gt1(k, f) {
            break;
        }
        c -= 1;
    }
    f32::from_bits(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_rsqrt_equals_opencvs_double_formula() {
        let mut n = 1u64;
        let mut checked = 0;
        while n < 1 << 40 {
            for d in 0..200u64 {
                let v = n + d;
                assert_eq!(rsqrt_rn(v).to_bits(), rsqrt_f32(v).to_bits(), "n = {v}");
                checked += 1;
            }
            n = n * 9 / 8 + 1;
        }
        for v in 1..200_000u64 {
            assert_eq!(rsqrt_rn(v).to_bits(), rsqrt_f32(v).to_bits(), "n = {v}");
        }
        assert!(checked > 10_000);
    }
}
