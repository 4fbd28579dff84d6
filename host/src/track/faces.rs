//! The tracker's face detector: OpenCV's Haar cascade (the paper's
//! Viola-Jones detector), run on the engine's CPU twin of the cascade over
//! the whole frame while the head is missing and over a region of interest
//! around the head for the periodic re-detection.
//!
//! A cascade fires now and then on texture; a face the tracker will follow
//! must also be skin, so boxes whose central part holds too little skin
//! (from the frame's skin mask) are dropped. The cascade itself runs with
//! the engine's skin gate (`cascade::SkinGate`): windows with less than a
//! quarter of skin are never evaluated, which makes the full-frame search
//! several times faster on a person in a room.

use std::path::Path;

use marionette_engine::cascade::{self, Cascade, DetectParams};
use marionette_engine::pyramid::cpu::gray_pixel;

use super::perception::{FaceFinder, SkinBlobFaces};
use super::tracker::Rect;
use crate::{Frame, HostError};

/// Faces by a Haar (or LBP) cascade, checked against the skin mask.
#[derive(Debug)]
pub struct HaarFaces {
    cascade: Cascade,
    /// OpenCV's `detectMultiScale` parameters (default: scaleFactor 1.1,
    /// minNeighbors 3, minSize 24).
    pub params: DetectParams,
    /// Least share of skin pixels in the middle half of a face box.
    pub min_skin: f64,
    /// The skin gate of the cascade: least share of skin in a window
    /// (0 = off).
    pub gate: f64,
    gray: Vec<u8>,
    skin: Vec<u8>,
}

impl HaarFaces {
    pub fn new(cascade: Cascade) -> Self {
        let params = DetectParams { min_size: (24, 24), ..DetectParams::default() };
        Self { cascade, params, min_skin: 0.25, gate: cascade::FAST_MIN_SKIN, gray: Vec::new(), skin: Vec::new() }
    }

    /// The cascade at `explicit`, else `$MARIONETTE_CASCADE`, else the
    /// default frontal-face cascade of Debian's `opencv-data`.
    pub fn locate(explicit: Option<&Path>) -> Result<Self, HostError> {
        let path = cascade::locate(explicit, cascade::DEFAULT_CASCADE)?;
        Ok(Self::new(Cascade::from_file(&path)?))
    }

    /// Share of skin pixels in the middle half of `r` (clipped to the frame).
    fn skin_share(skin: &[u8], width: u32, height: u32, r: &Rect) -> f64 {
        let inner = Rect::new(r.x + r.width / 4, r.y + r.height / 4, r.width / 2, r.height / 2).clip(width, height);
        if inner.is_empty() || skin.len() != width as usize * height as usize {
            return 0.0;
        }
        let mut n = 0usize;
        for y in inner.y..inner.y + inner.height {
            let row = y as usize * width as usize;
            n += skin[row + inner.x as usize..row + (inner.x + inner.width) as usize].iter().filter(|&&v| v != 0).count();
        }
        n as f64 / (inner.width as f64 * inner.height as f64)
    }
}

/// The tracker's face finder: the cascade at `explicit` (which must load),
/// else the default cascade of [`HaarFaces::locate`], else, with a warning,
/// the skin-blob finder (no cascade file installed).
pub fn face_finder(explicit: Option<&Path>) -> Result<Box<dyn FaceFinder>, HostError> {
    match HaarFaces::locate(explicit) {
        Ok(f) => Ok(Box::new(f)),
        Err(e) if explicit.is_some() => Err(e),
        Err(e) => {
            tracing::warn!("{e}; finding the face as a skin blob instead");
            Ok(Box::new(SkinBlobFaces))
        }
    }
}

impl FaceFinder for HaarFaces {
    fn name(&self) -> &'static str {
        "haar"
    }

    fn find(&mut self, frame: &Frame, skin: &[u8], roi: Option<Rect>) -> Result<Vec<Rect>, HostError> {
        let (w, h) = (frame.width, frame.height);
        let area = roi.unwrap_or(Rect::new(0, 0, w as i32, h as i32)).clip(w, h);
        if area.is_empty() {
            return Ok(Vec::new());
        }
        let (aw, ah) = (area.width as u32, area.height as u32);
        self.gray.clear();
        self.gray.reserve(aw as usize * ah as usize);
        for y in area.y..area.y + area.height {
            let row = (y as usize * w as usize + area.x as usize) * 3;
            let px = frame.rgb.get(row..row + aw as usize * 3).ok_or_else(|| HostError::Invalid("frame smaller than its size".into()))?;
            self.gray.extend(px.chunks_exact(3).map(|p| gray_pixel(p[0], p[1], p[2])));
        }
        let (win_w, win_h) = self.cascade.window;
        if aw < win_w || ah < win_h {
            return Ok(Vec::new());
        }
        let found = if self.gate > 0.0 && skin.len() == w as usize * h as usize {
            self.skin.clear();
            for y in area.y..area.y + area.height {
                let row = y as usize * w as usize + area.x as usize;
                let px = skin.get(row..row + aw as usize).ok_or_else(|| HostError::Invalid("skin mask smaller than the frame".into()))?;
                self.skin.extend_from_slice(px);
            }
            let integral = marionette_engine::skin::cpu::byte_integral(&self.skin, aw, ah);
            let min_256 = cascade::SkinGate::new(self.gate)?.min_256();
            let counts = cascade::cpu::SkinCounts { integral: &integral, width: aw, min_256 };
            cascade::cpu::detect_gated(&self.cascade, &self.gray, aw, ah, &self.params, &counts)?
        } else {
            cascade::cpu::detect(&self.cascade, &self.gray, aw, ah, &self.params)?
        };
        let mut faces: Vec<(Rect, f64)> = found
            .iter()
            .map(|f| Rect::new(f[0] + area.x, f[1] + area.y, f[2], f[3]))
            .map(|r| (r, Self::skin_share(skin, w, h, &r)))
            .filter(|(_, s)| *s >= self.min_skin)
            .collect();
        faces.sort_by_key(|(r, _)| std::cmp::Reverse(r.width * r.height));
        tracing::debug!(?area, candidates = found.len(), kept = faces.len(), "Haar faces");
        Ok(faces.into_iter().map(|(r, _)| r).collect())
    }
}
