//! Geometric normalisation: a face box of a gray frame becomes the
//! canonical crop, 92x112 like the ORL faces, upright and at one scale.
//!
//! The crop spans the detector's box widened to the ORL framing (forehead
//! and chin included): OpenCV's frontal cascade on the ORL crops finds a
//! box 0.98 of the crop wide, 0.19 of its width below the crop's top (the
//! median over the 200 shared faces). Turning follows the head's `angle`.

use super::FaceError;

/// Width of the canonical crop, pixels.
pub const CROP_W: usize = 92;
/// Height of the canonical crop, pixels.
pub const CROP_H: usize = 112;
/// Pixels of one canonical crop.
pub const CROP_LEN: usize = CROP_W * CROP_H;

/// The crop's region relative to the detector's box `[x, y, w, h]`:
/// left, top, width, height in units of the box's side.
const FRAME_OF_BOX: [f64; 4] = [0.01, -0.19, 1.02, 1.245];

/// A gray image borrowed row-major, one byte a pixel.
#[derive(Debug, Clone, Copy)]
pub struct Gray<'a> {
    pub pixels: &'a [u8],
    pub width: usize,
    pub height: usize,
}

impl<'a> Gray<'a> {
    /// Checks that `pixels` holds `width * height` bytes.
    pub fn new(pixels: &'a [u8], width: usize, height: usize) -> Result<Self, FaceError> {
        if width == 0 || height == 0 || width.checked_mul(height) != Some(pixels.len()) {
            return Err(FaceError::Image(format!("{} bytes are not a {width}x{height} gray image", pixels.len())));
        }
        Ok(Self { pixels, width, height })
    }

    /// Bilinear sample at (x, y) in pixel centres, the border repeated.
    fn sample(&self, x: f64, y: f64) -> f64 {
        let (w, h) = (self.width as f64, self.height as f64);
        let x = (x - 0.5).clamp(0.0, w - 1.0);
        let y = (y - 0.5).clamp(0.0, h - 1.0);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let at = |x: usize, y: usize| f64::from(self.pixels[y * self.width + x]);
        let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
        let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
        top * (1.0 - fy) + bottom * fy
    }
}

/// Where the canonical crop lies in the source: the crop's top-left
/// corner, its size in source pixels, and its turn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    pub x: f64,
    pub y: f64,
    pub width: f64,
    pub height: f64,
    /// Degrees; positive when the face's top leans to the image's right
    /// (the head's `angle` in the tracker's output).
    pub angle: f64,
}

impl Placement {
    /// The crop framing a detector's box `[x, y, w, h]`.
    pub fn from_box(rect: [i32; 4], angle: f64) -> Self {
        let [x, y, w, h] = rect.map(f64::from);
        let [l, t, fw, fh] = FRAME_OF_BOX;
        Self { x: x + l * w, y: y + t * h, width: fw * w, height: fh * h, angle }
    }

    /// The whole of an image that already is a face crop.
    pub fn whole(width: usize, height: usize) -> Self {
        Self { x: 0.0, y: 0.0, width: width as f64, height: height as f64, angle: 0.0 }
    }

    /// The same crop moved by (dx, dy) canonical pixels and scaled by
    /// `scale` about its centre, turned by `turn` more degrees.
    pub fn jittered(&self, dx: f64, dy: f64, scale: f64, turn: f64) -> Self {
        let (sx, sy) = (self.width / CROP_W as f64, self.height / CROP_H as f64);
        let (cx, cy) = (self.x + self.width / 2.0 + dx * sx, self.y + self.height / 2.0 + dy * sy);
        let (w, h) = (self.width * scale, self.height * scale);
        Self { x: cx - w / 2.0, y: cy - h / 2.0, width: w, height: h, angle: self.angle + turn }
    }
}

/// Samples the canonical crop at `placement` into `dst` (`CROP_LEN`
/// values, gray levels). Each crop pixel averages up to 4x4 bilinear
/// samples, so a large face is not aliased.
pub fn crop(gray: &Gray<'_>, placement: &Placement, dst: &mut [f32]) -> Result<(), FaceError> {
    crop_with_margin(gray, placement, 0, dst)
}

/// [`crop`] with `margin` more canonical pixels on every side: `dst` holds
/// (`CROP_W` + 2 margin) x (`CROP_H` + 2 margin) values. Shifted crops are
/// windows of it.
pub fn crop_with_margin(gray: &Gray<'_>, placement: &Placement, margin: usize, dst: &mut [f32]) -> Result<(), FaceError> {
    let p = placement;
    let (w, h) = (CROP_W + 2 * margin, CROP_H + 2 * margin);
    if dst.len() != w * h {
        return Err(FaceError::Image(format!("crop destination holds {} values, not {w}x{h}", dst.len())));
    }
    if !(p.width > 0.0 && p.height > 0.0 && p.x.is_finite() && p.y.is_finite() && p.angle.is_finite()) {
        return Err(FaceError::Image(format!("face crop {p:?} is empty or not finite")));
    }
    let (sx, sy) = (p.width / CROP_W as f64, p.height / CROP_H as f64);
    let n = sx.max(sy).ceil().clamp(1.0, 4.0) as usize;
    let (cx, cy) = (p.x + p.width / 2.0, p.y + p.height / 2.0);
    // Positive angles lean the face's top to the right: the crop's up
    // direction in the image is (sin a, -cos a).
    let (s, c) = p.angle.to_radians().sin_cos();
    for (i, d) in dst.iter_mut().enumerate() {
        let (u, v) = ((i % w) as f64 - margin as f64, (i / w) as f64 - margin as f64);
        let mut sum = 0.0;
        for a in 0..n {
            for b in 0..n {
                let du = (u + (b as f64 + 0.5) / n as f64 - CROP_W as f64 / 2.0) * sx;
                let dv = (v + (a as f64 + 0.5) / n as f64 - CROP_H as f64 / 2.0) * sy;
                sum += gray.sample(cx + du * c - dv * s, cy + du * s + dv * c);
            }
        }
        *d = (sum / (n * n) as f64) as f32;
    }
    Ok(())
}

/// Area-averaging resize of a `sw` x `sh` image to `dw` x `dh` (each
/// destination pixel the mean of the source area it covers).
pub fn resize_area(src: &[f32], sw: usize, sh: usize, dst: &mut [f32], dw: usize, dh: usize) {
    let (fx, fy) = (sw as f64 / dw as f64, sh as f64 / dh as f64);
    // Weights of source index j in destination index i along one axis.
    let spans = |n: usize, f: f64, sn: usize| -> Vec<Vec<(usize, f64)>> {
        (0..n)
            .map(|i| {
                let (a, b) = (i as f64 * f, (i as f64 + 1.0) * f);
                (a.floor() as usize..(b.ceil() as usize).min(sn))
                    .map(|j| (j, ((j + 1) as f64).min(b) - (j as f64).max(a)))
                    .filter(|&(_, w)| w > 0.0)
                    .collect()
            })
            .collect()
    };
    let (xs, ys) = (spans(dw, fx, sw), spans(dh, fy, sh));
    let area = fx * fy;
    for (y, ry) in ys.iter().enumerate() {
        for (x, rx) in xs.iter().enumerate() {
            let mut sum = 0.0;
            for &(j, wy) in ry {
                for &(i, wx) in rx {
                    sum += f64::from(src[j * sw + i]) * wx * wy;
                }
            }
            dst[y * dw + x] = (sum / area) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_whole_crop_sized_image_is_copied() {
        let pixels: Vec<u8> = (0..CROP_LEN).map(|i| (i * 7 % 251) as u8).collect();
        let gray = Gray::new(&pixels, CROP_W, CROP_H).unwrap();
        let mut out = vec![0.0; CROP_LEN];
        crop(&gray, &Placement::whole(CROP_W, CROP_H), &mut out).unwrap();
        for (o, p) in out.iter().zip(&pixels) {
            assert!((o - f32::from(*p)).abs() < 1e-3, "{o} vs {p}");
        }
    }

    #[test]
    fn a_turned_crop_follows_the_face() {
        // A bright dot right of the centre: a crop turned by 90 degrees (its
        // top leaning right, onto the image's right) sees it straight above its centre.
        let (w, h) = (200, 200);
        let mut pixels = vec![0u8; w * h];
        for y in 95..105 {
            for x in 145..155 {
                pixels[y * w + x] = 255;
            }
        }
        let gray = Gray::new(&pixels, w, h).unwrap();
        let p = Placement { x: 54.0, y: 44.0, width: 92.0, height: 112.0, angle: 90.0 };
        let mut out = vec![0.0; CROP_LEN];
        crop(&gray, &p, &mut out).unwrap();
        let (i, _) = out.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap();
        let (u, v) = (i % CROP_W, i / CROP_W);
        assert!(u.abs_diff(CROP_W / 2) < 6 && v.abs_diff(CROP_H / 2 - 50) < 6, "dot at ({u}, {v})");
    }

    #[test]
    fn area_resize_keeps_the_mean() {
        let src: Vec<f32> = (0..CROP_LEN).map(|i| (i % 97) as f32).collect();
        let mut dst = vec![0.0; 64 * 78];
        resize_area(&src, CROP_W, CROP_H, &mut dst, 64, 78);
        let mean = |v: &[f32]| v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64;
        assert!((mean(&src) - mean(&dst)).abs() < 0.05, "{} vs {}", mean(&src), mean(&dst));
    }

    #[test]
    fn bad_sizes_are_named() {
        assert!(Gray::new(&[0; 10], 3, 3).unwrap_err().to_string().contains("3x3"));
    }
}
