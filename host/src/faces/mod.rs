//! Face recognition of the "godfathers", the people the robot obeys (the
//! Human Tracking Module's second part: "we try to recognize the person if
//! belonging to the group of godfathers or not ... based on eigen-objects
//! and PCA").
//!
//! A detected face is cropped from its box, turned upright and scaled to
//! 92x112 ([`crop`]), then compared in face space ([`model`]): by default
//! Fisherfaces of its gray levels, Gabor magnitudes and LBP histograms
//! ([`features`]), or the paper's plain eigenfaces ([`Method::Eigen`]). The nearest enrolled
//! person names the face when the distance is under a threshold that the
//! enrolment calibrates itself, by probing each enrolled person as a
//! stranger to the others. The people, their crops and the model live in
//! one file ([`db`]).
//!
//! ```no_run
//! # use marionette_host::faces::{Godfathers, Gray, Placement};
//! # fn demo(crops: Vec<(String, Vec<u8>)>, frame: &[u8]) -> Result<(), marionette_host::faces::FaceError> {
//! let mut db = Godfathers::open_or_new("godfathers.db".as_ref())?;
//! db.enrol("anna", crops)?; // 92x112 gray crops, see `crop`
//! db.save("godfathers.db".as_ref())?;
//! let who = db.identify(&Gray::new(frame, 640, 480)?, &Placement::from_box([300, 120, 96, 96], 0.0), None)?;
//! println!("{:?} at {:.2}", who.name, who.distance);
//! # Ok(()) }
//! ```
//! docs/faces.md has the model, the calibration and the measured rates.

pub mod crop;
pub mod db;
pub mod features;
pub mod gate;
pub mod model;
pub mod subspace;

use std::path::Path;

pub use crop::{CROP_H, CROP_LEN, CROP_W, Gray, Placement};
pub use gate::Gate;
pub use model::{IMPOSTOR_TAIL_SD, Method, Model, Sample};

/// Errors of face recognition and its database.
#[derive(Debug, thiserror::Error)]
pub enum FaceError {
    /// An image or crop of the wrong size.
    #[error("face image: {0}")]
    Image(String),
    /// Face space cannot be learnt from these samples.
    #[error("face model: {0}")]
    Model(String),
    /// A database file that cannot be used; the message names it.
    #[error("godfather database {0}")]
    Database(String),
    #[error("godfather database {path}: {source}")]
    Io { path: String, source: std::io::Error },
    /// A name that is empty, or not in the database.
    #[error("{0}")]
    Name(String),
}

/// Who a face is.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Identity {
    /// The godfather's name, `None` for a stranger (known or not).
    pub name: Option<String>,
    /// Fused face-space distance to the nearest enrolled person (1: the
    /// mean distance from an enrolled face to its nearest other person).
    pub distance: f64,
    /// That nearest enrolled person, named or not.
    #[serde(skip)]
    pub nearest: Option<String>,
}

/// The enrolled people and their model.
#[derive(Debug, Clone, PartialEq)]
pub struct Godfathers {
    people: Vec<String>,
    /// Enrolled people who are never named: they shape face space and the
    /// threshold, and stand for the strangers the robot meets.
    strangers: Vec<String>,
    samples: Vec<Sample>,
    model: Option<Model>,
    method: Method,
}

impl Default for Godfathers {
    fn default() -> Self {
        Self::new(Method::default())
    }
}

impl Godfathers {
    /// An empty database comparing faces by `method`.
    pub fn new(method: Method) -> Self {
        Self { people: Vec::new(), strangers: Vec::new(), samples: Vec::new(), model: None, method }
    }

    /// Reads a database file.
    pub fn open(path: &Path) -> Result<Self, FaceError> {
        let bytes = std::fs::read(path).map_err(|source| FaceError::Io { path: path.display().to_string(), source })?;
        let stored = db::decode(&bytes, &path.display().to_string())?;
        let method = stored.model.as_ref().map_or(Method::default(), |m| m.method);
        Ok(Self { people: stored.people, strangers: stored.strangers, samples: stored.samples, model: stored.model, method })
    }

    /// Reads a database file, or starts an empty one where none exists.
    pub fn open_or_new(path: &Path) -> Result<Self, FaceError> {
        if path.exists() { Self::open(path) } else { Ok(Self::default()) }
    }

    /// Writes the database atomically (see [`db::write_atomically`]).
    pub fn save(&self, path: &Path) -> Result<(), FaceError> {
        let stored = db::Stored { people: self.people.clone(), strangers: self.strangers.clone(), samples: self.samples.clone(), model: self.model.clone() };
        db::write_atomically(path, &db::encode(&stored)?).map_err(|source| FaceError::Io { path: path.display().to_string(), source })
    }

    /// The enrolled names, in enrolment order.
    pub fn people(&self) -> &[String] {
        &self.people
    }

    /// The enrolled people who are never named (see [`Godfathers::mark_stranger`]).
    pub fn strangers(&self) -> &[String] {
        &self.strangers
    }

    /// Marks an enrolled person as a known stranger: their faces teach face
    /// space and calibrate the threshold, but the robot never obeys them.
    /// Enrolling a few such people (anyone's photos) gives a database of one
    /// godfather a threshold, and makes the threshold of a small one surer.
    pub fn mark_stranger(&mut self, name: &str) -> Result<(), FaceError> {
        if !self.people.iter().any(|p| p == name) {
            return Err(self.unknown(name));
        }
        if !self.strangers.iter().any(|p| p == name) {
            self.strangers.push(name.to_owned());
        }
        Ok(())
    }

    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }

    pub fn model(&self) -> Option<&Model> {
        self.model.as_ref()
    }

    pub fn method(&self) -> Method {
        self.method
    }

    /// Compares faces by `method` from now on (learnt again at once).
    pub fn set_method(&mut self, method: Method) -> Result<(), FaceError> {
        self.method = method;
        self.learn()
    }

    /// Adds `crops` (source, `CROP_LEN` gray levels) of `name`, a new
    /// person or one enrolled before, and learns the model again.
    pub fn enrol(&mut self, name: &str, crops: Vec<(String, Vec<u8>)>) -> Result<(), FaceError> {
        self.add(name, crops)?;
        self.learn()
    }

    /// [`Godfathers::enrol`] without learning: for enrolling many people
    /// at once, then [`Godfathers::learn`].
    pub fn add(&mut self, name: &str, crops: Vec<(String, Vec<u8>)>) -> Result<(), FaceError> {
        let name = name.trim();
        if name.is_empty() {
            return Err(FaceError::Name("a godfather needs a name".into()));
        }
        if crops.is_empty() {
            return Err(FaceError::Image(format!("no face to enrol for {name}")));
        }
        if let Some((source, c)) = crops.iter().find(|(_, c)| c.len() != CROP_LEN) {
            return Err(FaceError::Image(format!("{source}: a crop of {} values, not {CROP_W}x{CROP_H}", c.len())));
        }
        let person = match self.people.iter().position(|p| p == name) {
            Some(p) => p,
            None => {
                self.people.push(name.to_owned());
                self.people.len() - 1
            }
        };
        // A crop identical to one this person has adds nothing (a still
        // video); it is left out.
        let before = self.samples.len();
        let offered = crops.len();
        for (source, crop) in crops {
            if !self.samples.iter().any(|s| s.person == person && s.crop == crop) {
                self.samples.push(Sample { person, source, crop });
            }
        }
        if self.samples.len() - before < offered {
            tracing::info!("{name}: {} of {offered} faces were identical to one enrolled and are left out", offered - (self.samples.len() - before));
        }
        Ok(())
    }

    /// Removes `name` and all their samples, and learns the model again.
    pub fn remove(&mut self, name: &str) -> Result<(), FaceError> {
        let gone = self.people.iter().position(|p| p == name).ok_or_else(|| self.unknown(name))?;
        self.people.remove(gone);
        self.strangers.retain(|p| p != name);
        self.samples.retain(|s| s.person != gone);
        for s in &mut self.samples {
            if s.person > gone {
                s.person -= 1;
            }
        }
        self.learn()
    }

    fn unknown(&self, name: &str) -> FaceError {
        FaceError::Name(format!("{name:?} is not enrolled (enrolled: {})", if self.people.is_empty() { "nobody".into() } else { self.people.join(", ") }))
    }

    /// Learns face space and the threshold from all the samples.
    pub fn learn(&mut self) -> Result<(), FaceError> {
        self.model = if self.people.is_empty() { None } else { Some(Model::train(self.method, self.people.len(), &self.samples)?) };
        if let Some(m) = &self.model {
            match m.threshold {
                Some(t) => tracing::info!("{} people, {} samples: stranger threshold {t:.3} from {} left-out faces", self.people.len(), self.samples.len(), m.impostors.len()),
                None => tracing::warn!("one person enrolled: nothing yet tells a stranger from them; enrol a second person, or give a threshold"),
            }
        }
        Ok(())
    }

    /// Who the face at `placement` in `gray` is. `threshold` replaces the
    /// calibrated one; with neither (one person enrolled), nobody is named.
    pub fn identify(&self, gray: &Gray<'_>, placement: &Placement, threshold: Option<f64>) -> Result<Identity, FaceError> {
        let model = self.model.as_ref().ok_or_else(|| FaceError::Model("nobody is enrolled".into()))?;
        let near = model.nearest(gray, placement)?;
        let nearest = self.people.get(near.person).cloned();
        let godfather = nearest.as_ref().is_some_and(|n| !self.strangers.contains(n));
        let named = godfather && threshold.or(model.threshold).is_some_and(|t| near.distance < t);
        Ok(Identity { name: if named { nearest.clone() } else { None }, distance: near.distance, nearest })
    }

    /// The canonical crop (`CROP_LEN` gray levels) of the face at
    /// `placement`, to enrol.
    pub fn crop(gray: &Gray<'_>, placement: &Placement) -> Result<Vec<u8>, FaceError> {
        let mut out = vec![0.0; CROP_LEN];
        crop::crop(gray, placement, &mut out)?;
        Ok(out.iter().map(|v| v.round().clamp(0.0, 255.0) as u8).collect())
    }
}

#[cfg(test)]
mod tests;
