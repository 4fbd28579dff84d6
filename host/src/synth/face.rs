//! The face: procedural (shaded skin with darker eye sockets and brows, a
//! lighter nose bridge, a mouth), or a user's face image mapped onto the
//! face ellipse. Both are functions of the face ellipse's local
//! coordinates (u to the image's right, v toward the chin, the unit disc
//! is the face), so the face follows the camera's roll and perspective.

use std::path::Path;

use glam::Vec2;

use super::SynthError;
use super::raster::{Rgb, mix, scale, smoothstep};

/// How the face is drawn.
#[derive(Debug, Clone, PartialEq)]
pub enum FaceStyle {
    Procedural,
    /// An RGB image (any size) stretched over the face's bounding box.
    Image { width: u32, height: u32, rgb: Vec<u8> },
}

impl FaceStyle {
    /// Loads a face image (PNG or JPEG): the face fills the image, or the
    /// rectangle `crop` (x, y, w, h px) of it.
    pub fn load(path: &Path, crop: Option<[u32; 4]>) -> Result<Self, SynthError> {
        let err = |reason: String| SynthError::Face { path: path.display().to_string(), reason };
        let mut img = image::open(path).map_err(|e| err(e.to_string()))?.to_rgb8();
        if let Some([x, y, w, h]) = crop {
            let (iw, ih) = img.dimensions();
            if x.checked_add(w).is_none_or(|r| r > iw) || y.checked_add(h).is_none_or(|b| b > ih) {
                return Err(err(format!("the face box {x},{y},{w},{h} leaves the {iw}x{ih} image")));
            }
            img = image::imageops::crop_imm(&img, x, y, w, h).to_image();
        }
        let (width, height) = img.dimensions();
        if width < 8 || height < 8 {
            return Err(err(format!("the face is {width}x{height} pixels; it needs at least 8x8")));
        }
        Ok(Self::Image { width, height, rgb: img.into_raw() })
    }

    /// The skin colour of an image face: the per-channel median over the
    /// cheeks (below the eyes, beside the nose, above the mouth's corners),
    /// where a frontal face shows skin. `None` for the procedural face.
    pub fn cheek_tone(&self) -> Option<Rgb> {
        let Self::Image { width, height, rgb } = self else { return None };
        let mut ch: [Vec<u8>; 3] = Default::default();
        for (i, p) in rgb.chunks_exact(3).enumerate() {
            let (x, y) = ((i % *width as usize) as f32, (i / *width as usize) as f32);
            let u = 2.0 * (x + 0.5) / *width as f32 - 1.0;
            let v = 2.0 * (y + 0.5) / *height as f32 - 1.0;
            if (0.2..0.55).contains(&u.abs()) && (0.0..0.35).contains(&v) {
                for k in 0..3 {
                    ch[k].push(p[k]);
                }
            }
        }
        let median = |v: &mut Vec<u8>| {
            v.sort_unstable();
            v.get(v.len() / 2).map(|&m| f32::from(m))
        };
        let [r, g, b] = &mut ch;
        Some([median(r)?, median(g)?, median(b)?])
    }
}

/// Soft inside-ness of an axis-aligned ellipse at (cx, cy) with radii (rx, ry): 1 inside, 0 outside.
fn blob(u: f32, v: f32, cx: f32, cy: f32, rx: f32, ry: f32, soft: f32) -> f32 {
    let e = ((u - cx) / rx).powi(2) + ((v - cy) / ry).powi(2);
    1.0 - smoothstep(1.0 - soft, 1.0 + soft, e)
}

/// The procedural face's colour at local coordinates `l` for skin `skin`, hair `hair`.
pub fn procedural(l: Vec2, skin: Rgb, hair: Rgb) -> Rgb {
    let (u, v) = (l.x, l.y);
    let au = u.abs();
    let q2 = u * u + v * v;
    // Rounded: darker toward the rim, lit from above.
    let mut f = 1.0 - 0.22 * smoothstep(0.45, 1.0, q2) - 0.05 * v;
    // Eye sockets: the darkest band of a face, the Haar cascade's main cue.
    let socket = blob(au, v, 0.36, -0.17, 0.27, 0.16, 0.5);
    f *= 1.0 - 0.42 * socket;
    // Nose bridge lighter than the sockets on either side; the nose's shadow below.
    let bridge = (1.0 - smoothstep(0.0, 1.0, (u / 0.12).powi(2))) * (1.0 - smoothstep(0.0, 1.0, ((v + 0.02) / 0.3).powi(2)));
    f *= 1.0 + 0.14 * bridge;
    f *= 1.0 - 0.22 * blob(u, v, 0.0, 0.3, 0.17, 0.07, 0.6);
    // Cheeks a little lighter.
    f *= 1.0 + 0.06 * blob(au, v, 0.45, 0.16, 0.22, 0.16, 0.6);
    let mut c = scale(skin, f);
    // Mouth: darker, redder lips.
    let mouth = blob(u, v, 0.0, 0.55, 0.3, 0.085, 0.5);
    if mouth > 0.0 {
        let lips = [skin[0] * 0.72, skin[1] * 0.48, skin[2] * 0.5];
        c = mix(c, lips, mouth);
    }
    // Pupils and brows are not skin: small dark marks.
    let pupil = blob(au, v, 0.36, -0.16, 0.1, 0.075, 0.5);
    if pupil > 0.0 {
        c = mix(c, [35.0, 28.0, 28.0], pupil);
    }
    let brow = blob(au, v + 0.06 * (au - 0.36).powi(2) * 4.0, 0.36, -0.42, 0.25, 0.055, 0.5);
    if brow > 0.0 {
        c = mix(c, hair, brow * 0.9);
    }
    c
}

/// A face image sampled bilinearly at local coordinates `l` (the image's
/// corners are the face box's corners).
pub fn sample_image(l: Vec2, width: u32, height: u32, rgb: &[u8]) -> Rgb {
    let x = ((l.x + 1.0) * 0.5 * width as f32 - 0.5).clamp(0.0, width as f32 - 1.0);
    let y = ((l.y + 1.0) * 0.5 * height as f32 - 0.5).clamp(0.0, height as f32 - 1.0);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(width as usize - 1), (y0 + 1).min(height as usize - 1));
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let w = width as usize;
    let px = |xx: usize, yy: usize| -> Rgb {
        let i = (yy * w + xx) * 3;
        match rgb.get(i..i + 3) {
            Some(p) => [f32::from(p[0]), f32::from(p[1]), f32::from(p[2])],
            None => [0.0; 3],
        }
    };
    let top = mix(px(x0, y0), px(x1, y0), fx);
    let bottom = mix(px(x0, y1), px(x1, y1), fx);
    mix(top, bottom, fy)
}
