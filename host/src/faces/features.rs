//! What each recogniser channel sees of a canonical crop.
//!
//! - [`Channel::Pixels`]: the gray levels at half size (46x56), the
//!   eigenfaces' input as in Turk and Pentland.
//! - [`Channel::Lbp`]: uniform local binary pattern histograms (Ahonen,
//!   Hadid and Pietikäinen) over an 8x7 grid at 64x78 and a 5x4 grid at
//!   32x39, square-rooted so that Euclidean distance is Hellinger's. The
//!   patterns do not change with brightness or contrast.
//! - [`Channel::Gabor`]: magnitudes of 40 Gabor filters (5 wavelengths from
//!   4 to 16 pixels, 8 orientations) on the half-size crop with its mean
//!   and contrast removed, each map averaged down 4x and scaled to unit
//!   length (the Gabor-Fisher classifier of Liu and Wechsler). The filters
//!   run as products in the frequency domain (rustfft).

use std::sync::{Arc, OnceLock};

use rustfft::num_complex::Complex32;
use rustfft::{Fft, FftPlanner};
use serde::{Deserialize, Serialize};

use super::crop::{CROP_H, CROP_W, resize_area};

/// One view of a face: its feature vector's recipe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Channel {
    Pixels,
    Lbp,
    Gabor,
}

const PIXELS: (usize, usize) = (CROP_W / 2, CROP_H / 2);
/// LBP scales: image size (w, h) and grid (columns, rows).
const LBP_SCALES: [((usize, usize), (usize, usize)); 2] = [((64, 78), (7, 8)), ((32, 39), (4, 5))];
/// Uniform patterns of 8 neighbours (at most two 0/1 transitions) and one
/// bin for all the others.
const LBP_BINS: usize = 59;

impl Channel {
    /// The feature vector's length.
    pub fn dims(self) -> usize {
        match self {
            Channel::Pixels => PIXELS.0 * PIXELS.1,
            Channel::Lbp => LBP_SCALES.iter().map(|(_, (gx, gy))| gx * gy * LBP_BINS).sum(),
            Channel::Gabor => GABOR_SCALES * GABOR_ORIENTATIONS * GABOR_MAP.0 * GABOR_MAP.1,
        }
    }

    /// Whether the features change with a shift of a pixel or two (the
    /// probe is then compared at several shifts).
    pub fn shift_sensitive(self) -> bool {
        !matches!(self, Channel::Gabor)
    }

    /// The features of a canonical crop (`CROP_LEN` gray levels).
    pub fn features(self, crop: &[f32]) -> Vec<f32> {
        match self {
            Channel::Pixels => {
                let mut out = vec![0.0; self.dims()];
                resize_area(crop, CROP_W, CROP_H, &mut out, PIXELS.0, PIXELS.1);
                out
            }
            Channel::Lbp => {
                let table = uniform_table();
                let mut out = Vec::with_capacity(self.dims());
                for ((w, h), grid) in LBP_SCALES {
                    let mut img = vec![0.0; w * h];
                    resize_area(crop, CROP_W, CROP_H, &mut img, w, h);
                    lbp_histograms(&img, w, h, grid, &table, &mut out);
                }
                out
            }
            Channel::Gabor => gabor(crop),
        }
    }
}

const GABOR_SCALES: usize = 5;
const GABOR_ORIENTATIONS: usize = 8;
/// Each magnitude map averaged down to this size (columns, rows).
const GABOR_MAP: (usize, usize) = (PIXELS.0 / 4, PIXELS.1 / 4);
/// The frequency-domain grid: the half-size crop and a reflected margin
/// wider than the largest filter's three standard deviations.
const FFT: usize = 128;

/// The filters' frequency responses, and the transforms, made once.
struct GaborBank {
    forward: Arc<dyn Fft<f32>>,
    inverse: Arc<dyn Fft<f32>>,
    /// Each filter's response, and the rows of it that are not ~0 (a
    /// filter's spectrum is a Gaussian about its frequency).
    filters: Vec<(Vec<Complex32>, Vec<usize>)>,
}

fn bank() -> &'static GaborBank {
    static BANK: OnceLock<GaborBank> = OnceLock::new();
    BANK.get_or_init(|| {
        let mut planner = FftPlanner::new();
        let (forward, inverse) = (planner.plan_fft_forward(FFT), planner.plan_fft_inverse(FFT));
        let mut filters = Vec::with_capacity(GABOR_SCALES * GABOR_ORIENTATIONS);
        for s in 0..GABOR_SCALES {
            let wavelength = 4.0 * 2f32.sqrt().powi(s as i32);
            let sigma = 0.56 * wavelength;
            for o in 0..GABOR_ORIENTATIONS {
                let (sin, cos) = (std::f32::consts::PI * o as f32 / GABOR_ORIENTATIONS as f32).sin_cos();
                let mut k: Vec<Complex32> = (0..FFT * FFT)
                    .map(|i| {
                        // Coordinates about the origin, wrapped around the grid.
                        let wrap = |v: usize| if v < FFT / 2 { v as f32 } else { v as f32 - FFT as f32 };
                        let (x, y) = (wrap(i % FFT), wrap(i / FFT));
                        let along = x * cos + y * sin;
                        let envelope = (-(x * x + y * y) / (2.0 * sigma * sigma)).exp();
                        Complex32::from_polar(envelope, std::f32::consts::TAU * along / wavelength)
                    })
                    .collect();
                fft2(&mut k, &forward);
                // No response to flat gray: the real part's mean removed.
                k[0] = Complex32::new(0.0, 0.0);
                let peak = k.iter().map(|c| c.norm()).fold(0.0, f32::max);
                let rows = (0..FFT).filter(|&r| k[r * FFT..(r + 1) * FFT].iter().any(|c| c.norm() > 1e-4 * peak)).collect();
                filters.push((k, rows));
            }
        }
        GaborBank { forward, inverse, filters }
    })
}

/// In-place 2-D transform of a FFT x FFT grid: rows, then columns.
fn fft2(grid: &mut [Complex32], fft: &Arc<dyn Fft<f32>>) {
    fft.process(grid);
    transpose(grid);
    fft.process(grid);
    transpose(grid);
}

fn transpose(grid: &mut [Complex32]) {
    for y in 0..FFT {
        for x in y + 1..FFT {
            grid.swap(y * FFT + x, x * FFT + y);
        }
    }
}

fn gabor(crop: &[f32]) -> Vec<f32> {
    let (w, h) = PIXELS;
    let mut img = vec![0.0; w * h];
    resize_area(crop, CROP_W, CROP_H, &mut img, w, h);
    let n = img.len() as f32;
    let mean = img.iter().sum::<f32>() / n;
    let std = (img.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / n).sqrt().max(1e-6);
    // The image centred in the grid, mirrored beyond its edges.
    let (ox, oy) = ((FFT - w) / 2, (FFT - h) / 2);
    let reflect = |i: isize, n: usize| {
        let period = 2 * (n as isize - 1);
        let m = i.rem_euclid(period);
        (if m < n as isize { m } else { period - m }) as usize
    };
    let mut spectrum: Vec<Complex32> = (0..FFT * FFT)
        .map(|i| {
            let x = reflect((i % FFT) as isize - ox as isize, w);
            let y = reflect((i / FFT) as isize - oy as isize, h);
            Complex32::new((img[y * w + x] - mean) / std, 0.0)
        })
        .collect();
    let bank = bank();
    fft2(&mut spectrum, &bank.forward);
    let mut out = Vec::with_capacity(Channel::Gabor.dims());
    let mut response = vec![Complex32::new(0.0, 0.0); FFT * FFT];
    let mut columns = vec![Complex32::new(0.0, 0.0); w * FFT];
    let mut magnitude = vec![0.0; w * h];
    let mut small = vec![0.0; GABOR_MAP.0 * GABOR_MAP.1];
    for (filter, rows) in &bank.filters {
        // Back along the filter's rows (the others are ~0), then along the
        // image's columns only.
        response.fill(Complex32::new(0.0, 0.0));
        for &r in rows {
            let row = r * FFT..(r + 1) * FFT;
            for ((o, s), f) in response[row.clone()].iter_mut().zip(&spectrum[row.clone()]).zip(&filter[row.clone()]) {
                *o = s * f;
            }
            bank.inverse.process(&mut response[row]);
        }
        for (x, column) in columns.chunks_exact_mut(FFT).enumerate() {
            for (y, c) in column.iter_mut().enumerate() {
                *c = response[y * FFT + x + ox];
            }
        }
        bank.inverse.process(&mut columns);
        for y in 0..h {
            for x in 0..w {
                magnitude[y * w + x] = columns[x * FFT + y + oy].norm();
            }
        }
        resize_area(&magnitude, w, h, &mut small, GABOR_MAP.0, GABOR_MAP.1);
        let norm = small.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
        out.extend(small.iter().map(|v| v / norm));
    }
    out
}

/// Pattern code -> bin: the 58 uniform patterns in order, then the rest.
fn uniform_table() -> [u8; 256] {
    let mut table = [0u8; 256];
    let mut next = 0u8;
    for (code, bin) in table.iter_mut().enumerate() {
        let code = code as u8;
        if (code ^ code.rotate_left(1)).count_ones() <= 2 {
            *bin = next;
            next += 1;
        } else {
            *bin = (LBP_BINS - 1) as u8;
        }
    }
    table
}

/// Appends one normalised, square-rooted histogram per grid cell.
fn lbp_histograms(img: &[f32], w: usize, h: usize, (gx, gy): (usize, usize), table: &[u8; 256], out: &mut Vec<f32>) {
    // The 8 neighbours clockwise from the top-left.
    const AROUND: [(isize, isize); 8] = [(-1, -1), (0, -1), (1, -1), (1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0)];
    let (cw, ch) = (w - 2, h - 2);
    let codes: Vec<u8> = (0..cw * ch)
        .map(|i| {
            let (x, y) = ((i % cw + 1) as isize, (i / cw + 1) as isize);
            let centre = img[y as usize * w + x as usize];
            let code = AROUND.iter().enumerate().fold(0u8, |code, (bit, (dx, dy))| {
                let v = img[(y + dy) as usize * w + (x + dx) as usize];
                code | (u8::from(v >= centre) << bit)
            });
            table[code as usize]
        })
        .collect();
    for a in 0..gy {
        for b in 0..gx {
            let mut hist = [0u32; LBP_BINS];
            let (y0, y1) = (a * ch / gy, (a + 1) * ch / gy);
            let (x0, x1) = (b * cw / gx, (b + 1) * cw / gx);
            for y in y0..y1 {
                for &c in &codes[y * cw + x0..y * cw + x1] {
                    hist[c as usize] += 1;
                }
            }
            let total = ((y1 - y0) * (x1 - x0)).max(1) as f32;
            out.extend(hist.iter().map(|&n| (n as f32 / total).sqrt()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::faces::crop::CROP_LEN;

    #[test]
    fn fifty_eight_patterns_are_uniform() {
        let table = uniform_table();
        assert_eq!(table.iter().filter(|&&b| b < 58).count(), 58);
        assert_eq!(table[0], 0);
        assert_eq!(table[255], 57);
    }

    #[test]
    fn lbp_ignores_brightness_and_contrast() {
        let crop: Vec<f32> = (0..CROP_LEN).map(|i| ((i * 37) % 101) as f32 + (i / CROP_W) as f32).collect();
        let brighter: Vec<f32> = crop.iter().map(|v| v * 1.7 + 20.0).collect();
        let (a, b) = (Channel::Lbp.features(&crop), Channel::Lbp.features(&brighter));
        assert_eq!(a.len(), Channel::Lbp.dims());
        let d: f32 = a.iter().zip(&b).map(|(x, y)| (x - y).powi(2)).sum();
        assert!(d < 1e-6, "{d}");
        // Each cell's histogram has unit Hellinger norm.
        let first: f32 = a[..LBP_BINS].iter().map(|x| x * x).sum();
        assert!((first - 1.0).abs() < 1e-5, "{first}");
    }

    #[test]
    fn gabor_features_ignore_brightness_and_contrast() {
        // Vertical stripes: finite features, the same whatever the
        // brightness and contrast.
        let crop: Vec<f32> = (0..CROP_LEN).map(|i| if ((i % CROP_W) / 8).is_multiple_of(2) { 200.0 } else { 50.0 }).collect();
        let f = Channel::Gabor.features(&crop);
        assert_eq!(f.len(), Channel::Gabor.dims());
        assert!(f.iter().all(|v| v.is_finite()));
        let g = Channel::Gabor.features(&crop.iter().map(|v| v * 0.5 + 30.0).collect::<Vec<_>>());
        let d: f32 = f.iter().zip(&g).map(|(a, b)| (a - b).powi(2)).sum();
        assert!(d < 1e-6, "{d}");
    }
}
