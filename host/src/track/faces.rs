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
//!
//! Where an IMU gives the camera's roll, every search runs on the frame
//! turned upright ([`FaceFinder::set_upright`]). A whole-frame search that
//! finds no face that way also tries the frame turned by the next of
//! [`HaarFaces::turns`] ([`super::turn`]), so that a tilted head or a
//! rolled camera is found within a few frames.

use std::path::Path;

use marionette_engine::cascade::{self, Cascade, DetectParams};
use marionette_engine::pyramid::cpu::gray_pixel;

use super::perception::{FaceFinder, SkinBlobFaces};
use super::tracker::{Rect, Search};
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
    /// Turns (degrees) a whole-frame search tries when none finds a face
    /// upright; empty: upright only.
    pub turns: Vec<f64>,
    /// minNeighbors of the turned searches: a turned frame shows the
    /// cascade more false faces (on shared photos turned by OpenCV, 3
    /// neighbours kept boxes on collars and shoulders that 10 dropped).
    pub turned_min_neighbors: u32,
    gray: Vec<u8>,
    skin: Vec<u8>,
    turned_gray: Vec<u8>,
    turned_skin: Vec<u8>,
    /// The turn the next whole-frame search tries.
    next_turn: usize,
    /// The turn that makes the world's upright upright in the frame (the
    /// camera's roll, from an IMU): every search starts there.
    upright: Option<f64>,
}

impl HaarFaces {
    pub fn new(cascade: Cascade) -> Self {
        let params = DetectParams { min_size: (24, 24), ..DetectParams::default() };
        Self {
            cascade,
            params,
            min_skin: 0.25,
            gate: cascade::FAST_MIN_SKIN,
            turns: super::turn::DEFAULT_TURNS.to_vec(),
            turned_min_neighbors: 10,
            gray: Vec::new(),
            skin: Vec::new(),
            turned_gray: Vec::new(),
            turned_skin: Vec::new(),
            next_turn: 0,
            upright: None,
        }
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

    fn set_upright(&mut self, turn: Option<f64>) {
        self.upright = turn;
    }

    fn find(&mut self, frame: &Frame, skin: &[u8], search: Search) -> Result<Vec<Rect>, HostError> {
        let roi = search.roi;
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
        let gated = self.gate > 0.0 && skin.len() == w as usize * h as usize;
        if gated {
            self.skin.clear();
            for y in area.y..area.y + area.height {
                let row = y as usize * w as usize + area.x as usize;
                let px = skin.get(row..row + aw as usize).ok_or_else(|| HostError::Invalid("skin mask smaller than the frame".into()))?;
                self.skin.extend_from_slice(px);
            }
        }
        // Upright, or turned upright where the camera's roll is known (a
        // turn under a degree would change nothing but OpenCV parity).
        let first = self.upright.filter(|t| t.abs() >= 1.0).unwrap_or(0.0);
        // A face of a known size: only the scales that hold it.
        let params = match search.size {
            Some((fw, fh)) => DetectParams {
                min_size: ((fw * 4 / 5).max(self.params.min_size.0), (fh * 4 / 5).max(self.params.min_size.1)),
                max_size: Some((fw * 5 / 4 + 1, fh * 5 / 4 + 1)),
                ..self.params
            },
            None => self.params,
        };
        let found =
            if first == 0.0 { self.detect(&self.gray, &self.skin, aw, ah, gated, &params) } else { self.turned(first, aw, ah, gated, &params) };
        let mut faces = self.keep(&found?, area, skin, w, h, first);
        // One turn a search, round the list: a tilted face is found within
        // as many frames as there are turns, and a frame with no face at
        // all costs two searches, not one per turn.
        if faces.is_empty() && roi.is_none() && !self.turns.is_empty() {
            let deg = self.turns[self.next_turn % self.turns.len()];
            self.next_turn = (self.next_turn + 1) % self.turns.len();
            let min_neighbors = self.turned_min_neighbors.max(self.params.min_neighbors);
            let found = self.turned(deg, aw, ah, gated, &DetectParams { min_neighbors, ..self.params });
            faces = self.keep(&found?, area, skin, w, h, deg);
            if !faces.is_empty() {
                tracing::debug!(deg, "face found in the frame turned");
                self.next_turn = 0;
            }
        }
        faces.sort_by_key(|(r, _)| std::cmp::Reverse(r.width * r.height));
        tracing::debug!(?area, kept = faces.len(), "Haar faces");
        Ok(faces.into_iter().map(|(r, _)| r).collect())
    }
}

impl HaarFaces {
    /// The cascade's faces on the area turned by `deg`.
    fn turned(&mut self, deg: f64, aw: u32, ah: u32, gated: bool, params: &DetectParams) -> Result<Vec<cascade::Rect>, HostError> {
        let mut g = std::mem::take(&mut self.turned_gray);
        let mut m = std::mem::take(&mut self.turned_skin);
        super::turn::turn(&self.gray, aw, ah, 1, deg, &mut g)?;
        if gated {
            super::turn::turn(&self.skin, aw, ah, 1, deg, &mut m)?;
        }
        let found = self.detect(&g, &m, aw, ah, gated, params);
        (self.turned_gray, self.turned_skin) = (g, m);
        found
    }

    /// The cascade's faces on a gray area (and its skin mask, gated).
    fn detect(&self, gray: &[u8], skin: &[u8], aw: u32, ah: u32, gated: bool, params: &DetectParams) -> Result<Vec<cascade::Rect>, HostError> {
        Ok(if gated {
            let integral = marionette_engine::skin::cpu::byte_integral(skin, aw, ah);
            let min_256 = cascade::SkinGate::new(self.gate)?.min_256();
            let counts = cascade::cpu::SkinCounts { integral: &integral, width: aw, min_256 };
            cascade::cpu::detect_gated(&self.cascade, gray, aw, ah, params, &counts)?
        } else {
            cascade::cpu::detect(&self.cascade, gray, aw, ah, params)?
        })
    }

    /// Boxes found in the area turned by `deg`, in frame coordinates, with
    /// enough skin in their middle.
    fn keep(&self, found: &[cascade::Rect], area: Rect, skin: &[u8], w: u32, h: u32, deg: f64) -> Vec<(Rect, f64)> {
        found
            .iter()
            .map(|f| super::turn::unturn(Rect::new(f[0], f[1], f[2], f[3]), area.width as u32, area.height as u32, deg))
            .map(|r| Rect::new(r.x + area.x, r.y + area.y, r.width, r.height))
            .map(|r| (r, Self::skin_share(skin, w, h, &r)))
            .filter(|(_, s)| *s >= self.min_skin)
            .collect()
    }
}
