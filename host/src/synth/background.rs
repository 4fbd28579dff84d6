//! Backgrounds: plain, textured (multi-octave value noise on a wall and a
//! floor), cluttered (the textured room plus furniture-like boxes and
//! discs, among them skin-coloured distractors that never move). Rendered
//! once per performer.

use glam::Vec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::raster::{Canvas, ConvexPolygon, Ellipse, Rgb, scale};

/// Which background the performer stands in front of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Background {
    #[default]
    Plain,
    Textured,
    Cluttered,
}

impl std::str::FromStr for Background {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "plain" => Ok(Self::Plain),
            "textured" => Ok(Self::Textured),
            "cluttered" => Ok(Self::Cluttered),
            _ => Err(format!("unknown background {s:?} (plain, textured, cluttered)")),
        }
    }
}

/// Where distractors are: pixel rectangles `(x0, y0, x1, y1)` of the
/// skin-coloured objects, for tests and for the truth's consumers.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BackgroundInfo {
    pub skin_distractors: Vec<[f32; 4]>,
}

/// Value noise: a lattice of random values, smoothly interpolated.
struct ValueNoise {
    cols: usize,
    rows: usize,
    cell: f32,
    v: Vec<f32>,
}

impl ValueNoise {
    fn new(rng: &mut ChaCha8Rng, width: u32, height: u32, cell: f32) -> Self {
        let cols = (width as f32 / cell).ceil() as usize + 2;
        let rows = (height as f32 / cell).ceil() as usize + 2;
        let v = (0..cols * rows).map(|_| rng.random::<f32>() * 2.0 - 1.0).collect();
        Self { cols, rows, cell, v }
    }

    fn at(&self, x: f32, y: f32) -> f32 {
        let (gx, gy) = (x / self.cell, y / self.cell);
        let (ix, iy) = (gx.floor() as usize, gy.floor() as usize);
        let (fx, fy) = (gx - ix as f32, gy - iy as f32);
        let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
        let g = |i: usize, j: usize| self.v[(j.min(self.rows - 1)) * self.cols + i.min(self.cols - 1)];
        let top = g(ix, iy) + (g(ix + 1, iy) - g(ix, iy)) * sx;
        let bottom = g(ix, iy + 1) + (g(ix + 1, iy + 1) - g(ix, iy + 1)) * sx;
        top + (bottom - top) * sy
    }
}

/// Renders a background. `horizon` is the image row of the wall's foot (the
/// floor below it); `skin_tones` are the colours distractors are drawn in.
pub fn render(
    kind: Background,
    width: u32,
    height: u32,
    horizon: f32,
    seed: u64,
    skin_tones: &[Rgb],
) -> (Canvas, BackgroundInfo) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xB4C4_6A0D);
    let (w, h) = (width as f32, height as f32);
    let wall: Rgb = [118.0, 128.0, 142.0];
    let floor: Rgb = [92.0, 98.0, 96.0];
    let mut canvas = Canvas::new(width, height, wall);
    let mut info = BackgroundInfo::default();
    match kind {
        Background::Plain => {
            // A soft vignette so the wall is not perfectly flat.
            let c = Vec2::new(w / 2.0, h / 2.0);
            let r2 = c.length_squared();
            for (i, p) in canvas.px.iter_mut().enumerate() {
                let d = Vec2::new((i % width as usize) as f32, (i / width as usize) as f32) - c;
                *p = scale(wall, 1.0 - 0.12 * d.length_squared() / r2);
            }
        }
        Background::Textured | Background::Cluttered => {
            let scale_px = w / 640.0;
            let octaves = [
                ValueNoise::new(&mut rng, width, height, 64.0 * scale_px),
                ValueNoise::new(&mut rng, width, height, 16.0 * scale_px),
                ValueNoise::new(&mut rng, width, height, 4.0 * scale_px),
            ];
            for (i, p) in canvas.px.iter_mut().enumerate() {
                let (x, y) = ((i % width as usize) as f32, (i / width as usize) as f32);
                let n = 0.55 * octaves[0].at(x, y) + 0.3 * octaves[1].at(x, y) + 0.15 * octaves[2].at(x, y);
                let base = if y > horizon { floor } else { wall };
                // Wallpaper stripes on the wall, planks on the floor.
                let pattern = if y > horizon {
                    if ((y - horizon) / (14.0 * scale_px)).fract() < 0.08 { 0.85 } else { 1.0 }
                } else if ((x / (40.0 * scale_px)).fract() - 0.5).abs() < 0.06 {
                    0.9
                } else {
                    1.0
                };
                *p = scale(base, (1.0 + 0.28 * n) * pattern);
            }
        }
    }
    if kind == Background::Cluttered {
        clutter(&mut canvas, &mut rng, horizon, skin_tones, &mut info);
    }
    (canvas, info)
}

/// Furniture-like boxes and discs at the sides and top of the frame (where
/// the performer's hands do not go), some in skin tones.
fn clutter(canvas: &mut Canvas, rng: &mut ChaCha8Rng, horizon: f32, skin_tones: &[Rgb], info: &mut BackgroundInfo) {
    let (w, h) = (canvas.width as f32, canvas.height as f32);
    let palette: [Rgb; 7] = [
        [40.0, 70.0, 140.0],
        [50.0, 120.0, 70.0],
        [200.0, 200.0, 205.0],
        [30.0, 30.0, 35.0],
        [90.0, 150.0, 170.0],
        [140.0, 140.0, 150.0],
        [70.0, 60.0, 120.0],
    ];
    // Shelves: two columns of boxes at the left and right edges.
    for side in [0.0f32, 1.0] {
        let x0 = if side == 0.0 { 0.01 * w } else { 0.81 * w };
        let x1 = x0 + 0.18 * w;
        let mut y = 0.05 * h;
        while y < horizon.min(h * 0.9) {
            let bh = (0.06 + 0.08 * rng.random::<f32>()) * h;
            let mut x = x0;
            while x < x1 - 4.0 {
                let bw = ((0.02 + 0.04 * rng.random::<f32>()) * w).min(x1 - x);
                let c = palette[rng.random_range(0..palette.len())];
                let shade = 0.8 + 0.4 * rng.random::<f32>();
                let verts = [Vec2::new(x, y + bh * 0.1), Vec2::new(x + bw, y + bh * 0.1), Vec2::new(x + bw, y + bh), Vec2::new(x, y + bh)];
                if let Some(p) = ConvexPolygon::new(&verts) {
                    canvas.fill_convex(&p, |_| scale(c, shade));
                }
                x += bw + 1.0;
            }
            // The shelf board.
            let verts = [Vec2::new(x0, y + bh), Vec2::new(x1, y + bh), Vec2::new(x1, y + bh + 4.0), Vec2::new(x0, y + bh + 4.0)];
            if let Some(p) = ConvexPolygon::new(&verts) {
                canvas.fill_convex(&p, |_| [60.0, 62.0, 70.0]);
            }
            y += bh + 10.0;
        }
    }
    // A picture frame and a lamp near the top corners.
    for (cx, cy) in [(0.3 * w, 0.07 * h), (0.7 * w, 0.08 * h)] {
        if let Some(e) = Ellipse::new(Vec2::new(cx, cy), Vec2::new(0.05 * w, 0.0), Vec2::new(0.0, 0.04 * h)) {
            let c = palette[rng.random_range(0..palette.len())];
            canvas.fill_ellipse(&e, |l| scale(c, 1.0 - 0.2 * l.y));
        }
    }
    // Skin-coloured distractors: a round one and a box on each side.
    for (k, (cx, cy)) in [(0.08 * w, 0.25 * h), (0.92 * w, 0.55 * h), (0.1 * w, 0.72 * h)].into_iter().enumerate() {
        let Some(&tone) = skin_tones.get(k % skin_tones.len().max(1)) else { break };
        let (rx, ry) = ((0.03 + 0.015 * rng.random::<f32>()) * w, (0.035 + 0.02 * rng.random::<f32>()) * h);
        if k % 2 == 0 {
            if let Some(e) = Ellipse::new(Vec2::new(cx, cy), Vec2::new(rx, 0.0), Vec2::new(0.0, ry)) {
                canvas.fill_ellipse(&e, |l| scale(tone, 1.0 - 0.15 * l.length_squared()));
            }
        } else {
            let verts = [Vec2::new(cx - rx, cy - ry), Vec2::new(cx + rx, cy - ry), Vec2::new(cx + rx, cy + ry), Vec2::new(cx - rx, cy + ry)];
            if let Some(p) = ConvexPolygon::new(&verts) {
                canvas.fill_convex(&p, |q| scale(tone, 0.92 + 0.08 * ((q.y - cy) / ry)));
            }
        }
        info.skin_distractors.push([cx - rx - 1.0, cy - ry - 1.0, cx + rx + 1.0, cy + ry + 1.0]);
    }
}

/// A photograph as the background: scaled (bilinear) to cover the frame,
/// the part shown chosen by the seed.
pub fn photo(path: &std::path::Path, width: u32, height: u32, seed: u64) -> Result<Canvas, super::SynthError> {
    let err = |reason: String| super::SynthError::Io { what: format!("background image {}", path.display()), reason };
    let img = image::open(path).map_err(|e| err(e.to_string()))?.to_rgb8();
    let (iw, ih) = img.dimensions();
    if iw < 8 || ih < 8 {
        return Err(err(format!("the image is {iw}x{ih}; it needs at least 8x8 pixels")));
    }
    // Cover the frame, with up to a fifth more to pan over.
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_F070);
    let s = (width as f32 / iw as f32).max(height as f32 / ih as f32) * (1.0 + 0.2 * rng.random::<f32>());
    let (sw, sh) = (((iw as f32 * s).ceil() as u32).max(width), ((ih as f32 * s).ceil() as u32).max(height));
    let scaled = image::imageops::resize(&img, sw, sh, image::imageops::FilterType::Triangle);
    let (ox, oy) = (rng.random_range(0..=sw - width), rng.random_range(0..=sh - height));
    let mut canvas = Canvas::new(width, height, [0.0; 3]);
    for (i, p) in canvas.px.iter_mut().enumerate() {
        let (x, y) = (i as u32 % width + ox, i as u32 / width + oy);
        let q = scaled.get_pixel(x, y).0;
        *p = [f32::from(q[0]), f32::from(q[1]), f32::from(q[2])];
    }
    Ok(canvas)
}
