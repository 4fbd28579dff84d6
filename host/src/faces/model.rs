//! Learning face space from the enrolled crops, calibrating the stranger
//! threshold on them, and naming a probe.
//!
//! A probe's distance to a person is, in each channel, the smallest
//! face-space distance between any of the probe's nine shifted crops (a
//! 3x3 grid, 2 crop pixels apart: the detector's box wanders) and any of
//! the person's samples. Channels are added in units of their spread: a
//! fused distance of 1 is the mean distance from an enrolled face to its
//! nearest *other* person.
//!
//! The threshold comes from the enrolment alone, by leaving people out:
//! the people are split into up to ten folds, each fold's face space and
//! gallery are learnt again without it, and its samples are probed as
//! strangers. Those strangers' nearest distances set each channel's spread
//! and the threshold ([`IMPOSTOR_TAIL_SD`]). docs/faces.md
//! shows what this gives on the ORL faces.

use serde::{Deserialize, Serialize};

use super::FaceError;
use super::crop::{CROP_H, CROP_LEN, CROP_W, Gray, Placement, crop, crop_with_margin};
use super::features::Channel;
use super::subspace::{self, Subspace};

/// The threshold is the smaller of the smallest left-out distance (no
/// enrolled person, left out, would have been named) and this many
/// standard deviations under their mean: the 1 % tail of a normal fitted
/// to them, which stays strict when few faces are enrolled.
/// docs/faces.md shows the trade-off.
pub const IMPOSTOR_TAIL_SD: f64 = 2.33;
/// At most this many folds of people for the calibration.
const MAX_FOLDS: usize = 10;
/// A person with fewer samples gets jittered copies of each, so that face
/// space sees how one person's crops vary.
const FEW_SAMPLES: usize = 3;
/// The jittered copies: (scale, turn in degrees).
const JITTER: [(f64, f64); 4] = [(1.0, -4.0), (1.0, 4.0), (0.95, 0.0), (1.05, 0.0)];
/// Probe shifts in canonical crop pixels, each way.
const SHIFT: usize = 2;

/// How faces are compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Fisherfaces of the gray levels, of Gabor magnitudes and of LBP
    /// histograms, their distances added (the default: what meets the
    /// open-set target).
    #[default]
    Fisher,
    /// The paper's eigenfaces: principal components of the gray levels,
    /// nearest neighbour in face space.
    Eigen,
}

impl Method {
    pub fn channels(self) -> &'static [Channel] {
        match self {
            Method::Fisher => &[Channel::Pixels, Channel::Gabor, Channel::Lbp],
            Method::Eigen => &[Channel::Pixels],
        }
    }
}

/// One enrolled face: whose it is, where it came from, its canonical crop.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Index into the people's names.
    pub person: usize,
    /// The image or frame it was taken from, for `faces list`.
    pub source: String,
    /// `CROP_LEN` gray levels.
    pub crop: Vec<u8>,
}

/// One channel's face space, its gallery and its spread.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelModel {
    pub channel: Channel,
    pub space: Subspace,
    /// Face-space points of the gallery, one per [`Model::gallery`] row.
    pub points: Vec<Vec<f32>>,
    /// Mean and standard deviation of the left-out faces' nearest distance.
    pub spread: (f64, f64),
}

/// The learnt recogniser.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub method: Method,
    pub channels: Vec<ChannelModel>,
    /// Person of each gallery row (the samples and their jittered copies).
    pub gallery: Vec<usize>,
    /// Fused distance under which a face is named; `None` with one person,
    /// where nothing tells a stranger apart.
    pub threshold: Option<f64>,
    /// The left-out faces' fused nearest distances, ascending: what the
    /// threshold was calibrated on.
    pub impostors: Vec<f64>,
}

/// The nearest person to a probe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    pub person: usize,
    /// Fused distance (1: the mean nearest-stranger distance).
    pub distance: f64,
}

impl Model {
    /// Learns face space from `samples` of `people` people and calibrates
    /// the threshold.
    pub fn train(method: Method, people: usize, samples: &[Sample]) -> Result<Self, FaceError> {
        let gallery = Gallery::prepare(method, people, samples)?;
        let all: Vec<usize> = (0..gallery.person.len()).collect();
        let mut model = Space::learn(method, &gallery, &all, &gallery.person)?.into_model(method);
        if people >= 2 {
            let folds = people.min(MAX_FOLDS);
            // Per left-out face (each is left out once): per channel, its
            // distance to the nearest remaining person.
            let mut nearest: Vec<Vec<f64>> = Vec::new();
            for fold in 0..folds {
                let keep: Vec<usize> = (0..people).filter(|p| p % folds != fold).collect();
                let rows: Vec<usize> = all.iter().copied().filter(|&r| gallery.person[r] % folds != fold).collect();
                let labels: Vec<usize> =
                    rows.iter().map(|&r| keep.iter().position(|&k| k == gallery.person[r]).unwrap_or(0)).collect();
                let space = Space::learn(method, &gallery, &rows, &labels)?;
                for sample in samples.iter().filter(|s| s.person % folds == fold) {
                    let probe = probe_features(method, &Gray::new(&sample.crop, CROP_W, CROP_H)?, &Placement::whole(CROP_W, CROP_H))?;
                    let per_channel = per_channel(&space.channels, &space.gallery, &probe);
                    nearest.push(per_channel.iter().map(|d| d.iter().copied().fold(f64::INFINITY, f64::min)).collect());
                }
            }
            for (c, cm) in model.channels.iter_mut().enumerate() {
                cm.spread = mean_std(&nearest.iter().map(|d| d[c]).collect::<Vec<_>>());
            }
            // Each channel's nearest person separately: a lower bound of
            // the fused nearest distance, so the threshold errs strict.
            let mut fused: Vec<f64> = nearest.iter().map(|d| model.fuse_one(d)).collect();
            fused.sort_by(f64::total_cmp);
            let (mean, sd) = mean_std(&fused);
            model.threshold = fused.first().map(|&smallest| smallest.min(mean - IMPOSTOR_TAIL_SD * sd));
            model.impostors = fused;
        }
        Ok(model)
    }

    /// The nearest person to the face at `placement` in `gray`.
    pub fn nearest(&self, gray: &Gray<'_>, placement: &Placement) -> Result<Nearest, FaceError> {
        let probe = probe_features(self.method, gray, placement)?;
        let per_channel = per_channel(&self.channels, &self.gallery, &probe);
        let people = per_channel.first().map_or(0, Vec::len);
        let fused: Vec<f64> = (0..people).map(|p| self.fuse_one(&per_channel.iter().map(|d| d[p]).collect::<Vec<_>>())).collect();
        let (person, distance) = fused
            .iter()
            .copied()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .ok_or_else(|| FaceError::Model("nobody is enrolled".into()))?;
        if !distance.is_finite() {
            return Err(FaceError::Model("a face-space distance is not finite".into()));
        }
        Ok(Nearest { person, distance })
    }

    /// One person's channel distances added in units of their spread,
    /// scaled so that the mean nearest-stranger distance is 1.
    fn fuse_one(&self, per_channel: &[f64]) -> f64 {
        let weight = |cm: &ChannelModel| 1.0 / cm.spread.1.max(1e-12);
        let unit: f64 = self.channels.iter().map(|cm| cm.spread.0 * weight(cm)).sum::<f64>().max(1e-12);
        self.channels.iter().zip(per_channel).map(|(cm, d)| d * weight(cm)).sum::<f64>() / unit
    }
}

/// Every channel's features of the gallery rows (the samples and their
/// jittered copies), computed once for the model and all the calibration
/// folds.
struct Gallery {
    /// Per channel, per row.
    features: Vec<Vec<Vec<f32>>>,
    /// Person of each row.
    person: Vec<usize>,
}

impl Gallery {
    fn prepare(method: Method, people: usize, samples: &[Sample]) -> Result<Self, FaceError> {
        if samples.is_empty() || people == 0 {
            return Err(FaceError::Model("nobody is enrolled".into()));
        }
        let mut crops: Vec<Vec<f32>> = Vec::new();
        let mut person = Vec::new();
        for p in 0..people {
            let own: Vec<&Sample> = samples.iter().filter(|s| s.person == p).collect();
            if own.is_empty() {
                return Err(FaceError::Model(format!("person {p} has no sample")));
            }
            for s in &own {
                let gray = Gray::new(&s.crop, CROP_W, CROP_H)?;
                crops.push(s.crop.iter().map(|&v| f32::from(v)).collect());
                person.push(p);
                if own.len() < FEW_SAMPLES {
                    for (scale, turn) in JITTER {
                        let mut out = vec![0.0; CROP_LEN];
                        crop(&gray, &Placement::whole(CROP_W, CROP_H).jittered(0.0, 0.0, scale, turn), &mut out)?;
                        crops.push(out);
                        person.push(p);
                    }
                }
            }
        }
        let features = method.channels().iter().map(|c| crops.iter().map(|crop| c.features(crop)).collect()).collect();
        Ok(Self { features, person })
    }
}

/// Face space and gallery without calibration: what each fold learns.
struct Space {
    channels: Vec<ChannelModel>,
    gallery: Vec<usize>,
}

impl Space {
    /// Learns from the gallery's `rows`, `labels` numbering their people 0..
    fn learn(method: Method, gallery: &Gallery, rows: &[usize], labels: &[usize]) -> Result<Self, FaceError> {
        let people = labels.iter().max().map_or(0, |&m| m + 1);
        let mut channels = Vec::new();
        for (&channel, all) in method.channels().iter().zip(&gallery.features) {
            let features: Vec<Vec<f32>> = rows.iter().map(|&r| all[r].clone()).collect();
            // Fisher's discriminants need two people; one person gets
            // principal components, and no threshold.
            let space = match method {
                Method::Fisher if people >= 2 => subspace::fisher(&features, labels)?,
                _ => subspace::pca(&features, features.len() - 1)?,
            };
            let points = space.project_all(&features);
            channels.push(ChannelModel { channel, space, points, spread: (1.0, 1.0) });
        }
        Ok(Self { channels, gallery: labels.to_vec() })
    }

    fn into_model(self, method: Method) -> Model {
        Model { method, channels: self.channels, gallery: self.gallery, threshold: None, impostors: Vec::new() }
    }
}

/// Per channel, the probe's features: at nine shifts (a 3x3 grid, `SHIFT`
/// crop pixels apart: windows of one crop with a margin) where the channel
/// is shift-sensitive, else once.
fn probe_features(method: Method, gray: &Gray<'_>, placement: &Placement) -> Result<Vec<Vec<Vec<f32>>>, FaceError> {
    let w = CROP_W + 2 * SHIFT;
    let mut wide = vec![0.0; w * (CROP_H + 2 * SHIFT)];
    crop_with_margin(gray, placement, SHIFT, &mut wide)?;
    let window = |dx: usize, dy: usize| -> Vec<f32> { (0..CROP_H).flat_map(|y| wide[(y + dy) * w + dx..][..CROP_W].iter().copied()).collect() };
    let offsets = [0, SHIFT, 2 * SHIFT];
    let crops: Vec<Vec<f32>> = offsets.iter().flat_map(|&dy| offsets.iter().map(move |&dx| (dx, dy))).map(|(dx, dy)| window(dx, dy)).collect();
    let centre = &crops[4];
    Ok(method
        .channels()
        .iter()
        .map(|c| if c.shift_sensitive() { crops.iter().map(|crop| c.features(crop)).collect() } else { vec![c.features(centre)] })
        .collect())
}

/// Per channel, the probe's distance to each person.
fn per_channel(channels: &[ChannelModel], gallery: &[usize], probe: &[Vec<Vec<f32>>]) -> Vec<Vec<f64>> {
    channels.iter().zip(probe).map(|(cm, f)| distances(cm, gallery, f)).collect()
}

/// One channel: each person's smallest distance over shifts and samples.
fn distances(cm: &ChannelModel, gallery: &[usize], probe: &[Vec<f32>]) -> Vec<f64> {
    let people = gallery.iter().max().map_or(0, |&m| m + 1);
    let mut best = vec![f64::INFINITY; people];
    for q in cm.space.project_all(probe) {
        for (point, &p) in cm.points.iter().zip(gallery) {
            let d: f64 = point.iter().zip(&q).map(|(a, b)| f64::from(a - b).powi(2)).sum::<f64>().sqrt();
            best[p] = best[p].min(d);
        }
    }
    best
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}
