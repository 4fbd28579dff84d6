//! The synthetic performer: a person facing the camera whose hands follow a
//! gesture script in the world frame {W}, rendered through the calib camera
//! model, with exact truth for every frame and the IMU log of the camera.
//!
//! ```no_run
//! use marionette_host::synth::{Performer, SynthConfig};
//! let perf = Performer::new(SynthConfig::default())?;
//! let (frame, truth) = perf.render(0)?;
//! assert_eq!(frame.width, 640);
//! println!("{}", serde_json::to_string(&truth).unwrap_or_default());
//! # Ok::<(), marionette_host::synth::SynthError>(())
//! ```
//!
//! The geometry: the head (face centre) lies on the vertical body plane
//! x = 0, planar gestures keep the hands on the gesture plane x = d; the
//! camera is at (D, 0, H), pitched and rolled, with focal length 525 px at
//! 640x480 (scaled with the width). Every body part is drawn as an ellipse,
//! capsule or polygon whose image is the projection of its 3-D extent, so
//! sizes follow depth; hands are drawn over the face (they are closer).

pub mod background;
pub mod body;
pub mod face;
pub mod imu;
pub mod raster;
pub mod script;
pub mod source;
pub mod truth;

use std::f64::consts::TAU;
use std::path::PathBuf;

use glam::{DMat3, DVec2, DVec3, Vec2};
use marionette_calib::{CameraPose, Intrinsics};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::track::{PartBox, PartState, TrackLine, WorldPoints};
use crate::{Frame, HostError};

pub use background::{Background, BackgroundInfo};
pub use body::Body;
pub use face::FaceStyle;
pub use imu::GRAVITY;
use crate::imu::ImuSample;
pub use raster::{Canvas, Rgb};
pub use source::SynthSource;
pub use script::{BUILTIN_SCRIPTS, Gesture, Script, Timeline};
pub use truth::{TruthCamera, TruthLine, read_truth};

use raster::{Capsule, ConvexPolygon, Ellipse, scale};

/// Errors of the synthetic performer.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("gesture script {what}: {reason}")]
    Script { what: String, reason: String },
    #[error("face image {path}: {reason}")]
    Face { path: String, reason: String },
    #[error("synth configuration: {0}")]
    Config(String),
    #[error(transparent)]
    Calib(#[from] marionette_calib::CalibError),
    #[error("{what}: {reason}")]
    Io { what: String, reason: String },
}

impl From<SynthError> for HostError {
    fn from(e: SynthError) -> Self {
        match e {
            SynthError::Calib(c) => HostError::Calib(c),
            SynthError::Io { what, reason } => HostError::Source { what, reason },
            other => HostError::Invalid(other.to_string()),
        }
    }
}

/// Skin tone presets; every one lies inside the skin box
/// (OpenCV YCrCb: Cr 133..173, Cb 77..127) also when shaded.
pub const SKIN_TONES: [(&str, Rgb); 6] = [
    ("light", [232.0, 190.0, 165.0]),
    ("fair", [222.0, 172.0, 140.0]),
    ("medium", [200.0, 150.0, 115.0]),
    ("tan", [172.0, 118.0, 84.0]),
    ("brown", [140.0, 95.0, 68.0]),
    ("dark", [108.0, 72.0, 53.0]),
];

/// Clothing colours (none in the skin box).
const SHIRTS: [Rgb; 6] = [
    [40.0, 55.0, 100.0],
    [45.0, 95.0, 70.0],
    [100.0, 102.0, 110.0],
    [30.0, 95.0, 110.0],
    [78.0, 60.0, 112.0],
    [36.0, 36.0, 42.0],
];
const TROUSERS: [Rgb; 3] = [[50.0, 68.0, 108.0], [32.0, 32.0, 36.0], [80.0, 80.0, 88.0]];
const HAIR: [Rgb; 3] = [[28.0, 24.0, 24.0], [52.0, 50.0, 54.0], [20.0, 20.0, 26.0]];

/// Everything that defines a synthetic sequence. Deterministic for a seed.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthConfig {
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    /// Frames to render; `None`: the script's length.
    pub frames: Option<u64>,
    /// Camera distance D from the body plane, metres.
    pub distance_m: f64,
    /// Camera height H above the ground, metres.
    pub camera_height_m: f64,
    pub pitch_deg: f64,
    pub roll_deg: f64,
    /// Amplitude of a slow camera sway (pitch and roll), degrees; 0 = still.
    pub sway_deg: f64,
    /// Focal length in pixels; `None`: 525 px scaled with the width from 640.
    pub focal_px: Option<f64>,
    /// x of the gesture plane, metres.
    pub gesture_plane_m: f64,
    pub background: Background,
    /// Gaussian pixel noise, standard deviation in 8-bit levels.
    pub noise: f64,
    /// Lighting change over time: relative amplitude (0 = constant, 0.2 = +-10 %).
    pub lighting: f64,
    /// Motion blur: sub-frames averaged over half the frame interval (0 or 1 = off).
    pub motion_blur: u32,
    pub seed: u64,
    /// Index into [`SKIN_TONES`]; `None`: chosen by the seed.
    pub skin: Option<usize>,
    /// A face image instead of the procedural face; then the hands take
    /// its cheeks' colour, varied by the seed (a person's hands are not
    /// exactly the colour of their face).
    pub face: Option<PathBuf>,
    /// The face's rectangle (x, y, w, h px) in `face`; `None`: all of it.
    pub face_box: Option<[u32; 4]>,
    /// A photograph behind the person instead of `background`.
    pub background_image: Option<PathBuf>,
    /// The head's roll, degrees: positive leans its top toward the
    /// person's left (the image's right), within +-30.
    pub head_tilt_deg: f64,
    /// Radial lens distortion k1, k2 (OpenCV's model, normalised
    /// coordinates); the truth and the calibration carry it.
    pub lens_k: [f64; 2],
    /// Camera bumps: jolts of the camera's pitch and roll of up to this
    /// many degrees, every 1.5 to 3 s, each dying out in about half a
    /// second; at most 10.
    pub bump_deg: f64,
    /// The resting hands' offset from the usual rest pose, metres (x
    /// toward the camera, y outward, z up; mirrored for the left hand).
    pub rest_offset_m: [f64; 3],
    pub script: Script,
    /// Each gesture performed in the seed's own style (sizes, periods,
    /// pointing directions varied within their classes) instead of at its
    /// nominal size and period.
    pub styled: bool,
    /// Lateral sway of the upper body, metres (0 = still).
    pub body_sway_m: f64,
    /// v_cam = camera_from_imu * v_imu.
    pub camera_from_imu: DMat3,
    pub imu_rate_hz: f64,
    /// Accelerometer noise, m/s^2 (standard deviation).
    pub imu_accel_noise: f64,
    /// Gyro noise, rad/s (standard deviation).
    pub imu_gyro_noise: f64,
}

impl Default for SynthConfig {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            fps: 30.0,
            frames: None,
            distance_m: 2.5,
            camera_height_m: 1.2,
            pitch_deg: 0.0,
            roll_deg: 0.0,
            sway_deg: 0.0,
            focal_px: None,
            gesture_plane_m: 0.35,
            background: Background::Plain,
            noise: 0.0,
            lighting: 0.0,
            motion_blur: 0,
            seed: 0,
            skin: None,
            face: None,
            face_box: None,
            background_image: None,
            head_tilt_deg: 0.0,
            lens_k: [0.0; 2],
            bump_deg: 0.0,
            rest_offset_m: [0.0; 3],
            script: Script::builtin("default").unwrap_or(Script { name: String::new(), gestures: Vec::new() }),
            styled: false,
            body_sway_m: 0.0,
            camera_from_imu: DMat3::IDENTITY,
            imu_rate_hz: 200.0,
            imu_accel_noise: 0.02,
            imu_gyro_noise: 0.002,
        }
    }
}

/// The scene at one instant: world points and the camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub t: f64,
    pub pose: CameraPose,
    pub pitch: f64,
    pub roll: f64,
    pub head: DVec3,
    pub right: DVec3,
    pub left: DVec3,
    pub sway: f64,
    pub label: String,
    pub hand: Option<script::HandSel>,
}

/// The rendered person's shapes in image space (for drawing and truth).
struct Layout {
    face: Option<Ellipse>,
    hair: Option<Ellipse>,
    /// Right then left: (sleeves, hand ellipse, depth of the hand).
    arms: [(Vec<Capsule>, Option<Ellipse>, f64); 2],
    torso: Option<ConvexPolygon>,
    collar: Option<ConvexPolygon>,
    shoulders: Option<Capsule>,
    legs: Vec<Capsule>,
    /// Exact (f64) projections of the head and hand points.
    centres: [Option<DVec2>; 3],
}

/// The synthetic performer. Frames can be rendered in any order.
#[derive(Debug, Clone)]
pub struct Performer {
    cfg: SynthConfig,
    k: Intrinsics,
    body: Body,
    timeline: Timeline,
    background: Canvas,
    background_info: BackgroundInfo,
    face: FaceStyle,
    /// The face's skin colour; the hands'.
    skin: Rgb,
    hand_skin: Rgb,
    /// Camera bumps: (start time s, pitch and roll amplitude rad).
    bumps: Vec<(f64, f64, f64)>,
    hair: Rgb,
    shirt: Rgb,
    trousers: Rgb,
    gauss: Vec<f32>,
}

/// A seeded generator for one purpose and index.
fn rng_for(seed: u64, purpose: u64, index: u64) -> ChaCha8Rng {
    let mut s = seed ^ purpose.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    s = s.wrapping_add(index.wrapping_mul(0xD1B5_4A32_D192_ED03));
    ChaCha8Rng::seed_from_u64(s)
}

/// A standard normal sample (Box-Muller).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (TAU * u2).cos()
}

fn v2(p: DVec2) -> Vec2 {
    Vec2::new(p.x as f32, p.y as f32)
}

impl Performer {
    pub fn new(cfg: SynthConfig) -> Result<Self, SynthError> {
        let bad = |s: String| Err(SynthError::Config(s));
        if cfg.width < 64 || cfg.height < 48 || cfg.width > 8192 || cfg.height > 8192 {
            return bad(format!("image size {}x{} (64x48 .. 8192x8192)", cfg.width, cfg.height));
        }
        if !(cfg.fps.is_finite() && cfg.fps > 0.0 && cfg.fps <= 1000.0) {
            return bad(format!("fps {} must be in (0, 1000]", cfg.fps));
        }
        if !(cfg.distance_m.is_finite() && cfg.distance_m > cfg.gesture_plane_m + 0.5 && cfg.distance_m < 20.0) {
            return bad(format!(
                "distance {} m must exceed the gesture plane ({} m) by 0.5 m and be under 20 m",
                cfg.distance_m, cfg.gesture_plane_m
            ));
        }
        if !(cfg.gesture_plane_m.is_finite() && (0.1..=0.7).contains(&cfg.gesture_plane_m)) {
            return bad(format!("gesture plane {} m must be in 0.1..0.7 m", cfg.gesture_plane_m));
        }
        for (name, v) in [("pitch", cfg.pitch_deg), ("roll", cfg.roll_deg)] {
            if !(v.is_finite() && v.abs() <= 45.0) {
                return bad(format!("{name} {v} degrees must be within +-45"));
            }
        }
        for (name, v) in [
            ("sway", cfg.sway_deg),
            ("noise", cfg.noise),
            ("lighting", cfg.lighting),
            ("camera height", cfg.camera_height_m),
            ("body sway", cfg.body_sway_m),
            ("imu accel noise", cfg.imu_accel_noise),
            ("imu gyro noise", cfg.imu_gyro_noise),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(format!("{name} {v} must be a non-negative number"));
            }
        }
        if !(cfg.head_tilt_deg.is_finite() && cfg.head_tilt_deg.abs() <= 30.0) {
            return bad(format!("head tilt {} degrees must be within +-30", cfg.head_tilt_deg));
        }
        if !(cfg.bump_deg.is_finite() && (0.0..=10.0).contains(&cfg.bump_deg)) {
            return bad(format!("bump {} degrees must be in 0..10", cfg.bump_deg));
        }
        if !cfg.lens_k.iter().all(|k| k.is_finite() && k.abs() <= 1.0) {
            return bad(format!("lens distortion {:?} must be within +-1", cfg.lens_k));
        }
        if !cfg.rest_offset_m.iter().all(|o| o.is_finite() && o.abs() <= 0.15) {
            return bad(format!("rest offset {:?} m must be within +-0.15 m", cfg.rest_offset_m));
        }
        if cfg.lighting >= 1.0 || cfg.sway_deg > 10.0 || cfg.body_sway_m > 0.2 {
            return bad("lighting must be < 1, sway <= 10 degrees, body sway <= 0.2 m".into());
        }
        if !(cfg.imu_rate_hz.is_finite() && cfg.imu_rate_hz >= 1.0 && cfg.imu_rate_hz <= 10_000.0) {
            return bad(format!("IMU rate {} Hz must be in 1..10000", cfg.imu_rate_hz));
        }
        if cfg.motion_blur > 32 {
            return bad(format!("motion blur {} sub-frames (at most 32)", cfg.motion_blur));
        }
        let r = cfg.camera_from_imu;
        if !((r.transpose() * r - DMat3::IDENTITY).to_cols_array().iter().all(|v| v.abs() < 1e-6) && r.determinant() > 0.0) {
            return bad("camera_from_imu is not a rotation".into());
        }
        let f = cfg.focal_px.unwrap_or(525.0 * f64::from(cfg.width) / 640.0);
        let mut k = Intrinsics::ideal(cfg.width, cfg.height, f);
        k.distortion = marionette_calib::Distortion([cfg.lens_k[0], cfg.lens_k[1], 0.0, 0.0, 0.0]);
        k.validate()?;
        let body = Body {
            gesture_plane: cfg.gesture_plane_m,
            rest_offset: DVec3::from_array(cfg.rest_offset_m),
            ..Body::default()
        };
        let timeline = if cfg.styled {
            Timeline::compile_styled(&cfg.script, &body, cfg.seed)?
        } else {
            Timeline::compile(&cfg.script, &body)?
        };
        if timeline.phases.is_empty() {
            return Err(SynthError::Script { what: cfg.script.name.clone(), reason: "no gestures".into() });
        }
        let mut pick = rng_for(cfg.seed, 1, 0);
        let skin_idx = match cfg.skin {
            Some(i) if i < SKIN_TONES.len() => i,
            Some(i) => return bad(format!("skin tone {i} (0..{})", SKIN_TONES.len() - 1)),
            None => pick.random_range(0..SKIN_TONES.len()),
        };
        let skin = SKIN_TONES[skin_idx].1;
        let shirt = SHIRTS[pick.random_range(0..SHIRTS.len())];
        let trousers = TROUSERS[pick.random_range(0..TROUSERS.len())];
        let hair = HAIR[pick.random_range(0..HAIR.len())];
        let face = match &cfg.face {
            Some(p) => FaceStyle::load(p, cfg.face_box)?,
            None => FaceStyle::Procedural,
        };
        let mut vary = rng_for(cfg.seed, 5, 0);
        let (skin, hand_skin) = match face.cheek_tone() {
            // Hands a little lighter or darker, redder or yellower than the cheeks.
            Some(tone) => {
                let gain = vary.random_range(0.85..1.08f32);
                let (red, blue) = (vary.random_range(0.98..1.06f32), vary.random_range(0.9..1.02f32));
                (tone, [tone[0] * gain * red, tone[1] * gain, tone[2] * gain * blue])
            }
            None => (skin, skin),
        };
        // Bumps at 1.5..3 s intervals over the clip, random in sign.
        let mut bumps = Vec::new();
        if cfg.bump_deg > 0.0 {
            let end = cfg.frames.map_or(timeline.duration(), |n| n as f64 / cfg.fps);
            let mut t = vary.random_range(0.5..2.0);
            while t < end {
                let mut amp = || cfg.bump_deg.to_radians() * vary.random_range(0.4..1.0) * if vary.random::<bool>() { 1.0 } else { -1.0 };
                let (p, r) = (amp(), amp());
                bumps.push((t, p, r));
                t += vary.random_range(1.5..3.0);
            }
        }
        let pose0 = CameraPose::new(cfg.distance_m, cfg.camera_height_m, cfg.pitch_deg.to_radians(), cfg.roll_deg.to_radians())?;
        // The wall's foot 1.5 m behind the person.
        let horizon = pose0
            .project(&k, DVec3::new(-1.5, 0.0, 0.0))
            .map(|p| p.y as f32)
            .unwrap_or(cfg.height as f32)
            .clamp(0.0, cfg.height as f32);
        // Distractors in other skin tones than the performer's.
        let tones: Vec<Rgb> = (1..=3).map(|o| SKIN_TONES[(skin_idx + 2 * o) % SKIN_TONES.len()].1).collect();
        let (background, background_info) = match &cfg.background_image {
            Some(p) => (background::photo(p, cfg.width, cfg.height, cfg.seed)?, BackgroundInfo::default()),
            None => background::render(cfg.background, cfg.width, cfg.height, horizon, cfg.seed, &tones),
        };
        let mut g = rng_for(cfg.seed, 2, 0);
        let gauss = (0..4096).map(|_| normal(&mut g) as f32).collect();
        Ok(Self {
            cfg,
            k,
            body,
            timeline,
            background,
            background_info,
            face,
            skin,
            hand_skin,
            bumps,
            hair,
            shirt,
            trousers,
            gauss,
        })
    }

    pub fn config(&self) -> &SynthConfig {
        &self.cfg
    }
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.k
    }
    pub fn body(&self) -> &Body {
        &self.body
    }
    pub fn timeline(&self) -> &Timeline {
        &self.timeline
    }
    /// The performer's skin colour (before shading).
    pub fn skin(&self) -> Rgb {
        self.skin
    }
    pub fn background_info(&self) -> &BackgroundInfo {
        &self.background_info
    }

    /// The calibration a user of this camera would have: the intrinsics and
    /// height, the IMU mount, the person's distance and the gesture plane;
    /// never the tilt (that comes from the IMU log).
    pub fn calibration_file(&self) -> marionette_calib::CalibFile {
        use marionette_calib::file::{CameraSection, ImuSection, PersonSection};
        let (k, cfg) = (&self.k, &self.cfg);
        let r = cfg.camera_from_imu.transpose();
        marionette_calib::CalibFile {
            camera: CameraSection {
                width: k.width,
                height: k.height,
                fx: k.fx,
                fy: k.fy,
                cx: k.cx,
                cy: k.cy,
                distortion: k.distortion.0.to_vec(),
                height_m: cfg.camera_height_m,
                pitch_deg: None,
                roll_deg: None,
            },
            imu: Some(ImuSection { camera_from_imu: [r.x_axis.to_array(), r.y_axis.to_array(), r.z_axis.to_array()] }),
            person: PersonSection {
                distance_m: Some(cfg.distance_m),
                gesture_plane_m: Some(cfg.gesture_plane_m),
                stature_m: None,
            },
        }
    }

    /// Frames in the sequence.
    pub fn frame_count(&self) -> u64 {
        self.cfg.frames.unwrap_or_else(|| (self.timeline.duration() * self.cfg.fps).ceil().max(1.0) as u64)
    }

    /// Camera pitch and roll (radians) at time t (with the sway and bumps).
    pub fn pitch_roll(&self, t: f64) -> (f64, f64) {
        let a = self.cfg.sway_deg.to_radians();
        let mut pitch = self.cfg.pitch_deg.to_radians() + a * (TAU * 0.23 * t).sin();
        let mut roll = self.cfg.roll_deg.to_radians() + 0.7 * a * (TAU * 0.31 * t + 1.0).sin();
        // A bump: a damped 2 Hz swing, smooth from its start.
        for &(t0, p, r) in &self.bumps {
            let s = t - t0;
            if s > 0.0 && s < 2.0 {
                let k = (TAU * 2.0 * s).sin() * (-s / 0.15).exp() * (1.0 - (-s / 0.02).exp());
                pitch += p * k;
                roll += r * k;
            }
        }
        (pitch, roll)
    }

    /// The camera pose at time t.
    pub fn pose(&self, t: f64) -> Result<CameraPose, SynthError> {
        let (p, r) = self.pitch_roll(t);
        Ok(CameraPose::new(self.cfg.distance_m, self.cfg.camera_height_m, p, r)?)
    }

    /// The 3-D scene at time t.
    pub fn scene(&self, t: f64) -> Result<Scene, SynthError> {
        let (pitch, roll) = self.pitch_roll(t);
        let pose = CameraPose::new(self.cfg.distance_m, self.cfg.camera_height_m, pitch, roll)?;
        let hands = self
            .timeline
            .at(t)
            .ok_or_else(|| SynthError::Script { what: self.cfg.script.name.clone(), reason: "empty timeline".into() })?;
        let sway = self.cfg.body_sway_m * (TAU * 0.17 * t).sin();
        Ok(Scene {
            t,
            pose,
            pitch,
            roll,
            head: self.body.head(sway),
            right: hands.right,
            left: hands.left,
            sway,
            label: hands.label,
            hand: hands.hand,
        })
    }

    fn proj(&self, pose: &CameraPose, p: DVec3) -> Option<Vec2> {
        pose.project(&self.k, p).map(v2)
    }

    /// Pixels per metre at the depth of `p`.
    fn px_per_m(&self, pose: &CameraPose, p: DVec3) -> Option<f32> {
        let z = pose.to_camera(p).z;
        (z > 1e-3).then(|| (self.k.fx / z) as f32)
    }

    /// A disc in a plane facing the camera, given its 3-D semi-axes.
    fn disc(&self, pose: &CameraPose, c: DVec3, a: DVec3, b: DVec3) -> Option<Ellipse> {
        let pc = self.proj(pose, c)?;
        let pa = self.proj(pose, c + a)?;
        let pb = self.proj(pose, c + b)?;
        Ellipse::new(pc, pa - pc, pb - pc)
    }

    fn capsule(&self, pose: &CameraPose, p0: DVec3, p1: DVec3, r0: f64, r1: f64) -> Option<Capsule> {
        let (a, b) = (self.proj(pose, p0)?, self.proj(pose, p1)?);
        let (s0, s1) = (self.px_per_m(pose, p0)?, self.px_per_m(pose, p1)?);
        Some(Capsule { p0: a, p1: b, r0: s0 * r0 as f32, r1: s1 * r1 as f32 })
    }

    fn polygon(&self, pose: &CameraPose, pts: &[DVec3]) -> Option<ConvexPolygon> {
        let v: Option<Vec<Vec2>> = pts.iter().map(|&p| self.proj(pose, p)).collect();
        ConvexPolygon::new(&v?)
    }

    fn hand_ellipse(&self, pose: &CameraPose, elbow: DVec3, hand: DVec3) -> Option<Ellipse> {
        let c = self.proj(pose, hand)?;
        let e = self.proj(pose, elbow)?;
        let s = self.px_per_m(pose, hand)?;
        // Foreshortening: a forearm pointing at the camera shows a shorter hand.
        let fdir = (hand - elbow).normalize_or_zero();
        let view = (hand - pose.centre).normalize_or_zero();
        let sin = fdir.cross(view).length().clamp(0.6, 1.0) as f32;
        let dir = (c - e).try_normalize().unwrap_or(Vec2::new(0.0, -1.0));
        Ellipse::oriented(c, dir, s * self.body.hand_half_length as f32 * sin, s * self.body.hand_half_width as f32)
    }

    fn layout(&self, sc: &Scene) -> Layout {
        let b = &self.body;
        let pose = &sc.pose;
        let head = sc.head;
        // The head's roll about its centre: `across` to the person's left, `down` to the chin.
        let tilt = self.cfg.head_tilt_deg.to_radians();
        let (across, down) = (DVec3::new(0.0, tilt.cos(), -tilt.sin()), DVec3::new(0.0, -tilt.sin(), -tilt.cos()));
        let face = self.disc(pose, head, across * b.face_half_width, down * b.face_half_height);
        let hair = self.disc(
            pose,
            head + DVec3::new(-0.02, 0.0, 0.0) - down * 0.032,
            across * (b.face_half_width + 0.018),
            down * (b.face_half_height + 0.028),
        );
        let sy = sc.sway;
        let chin = b.face_z - b.face_half_height;
        let collar = self.polygon(pose, &[
            DVec3::new(0.0, sy - 0.058, chin + 0.025),
            DVec3::new(0.0, sy + 0.058, chin + 0.025),
            DVec3::new(0.0, sy + 0.075, b.shoulder_z),
            DVec3::new(0.0, sy - 0.075, b.shoulder_z),
        ]);
        let top = b.shoulder_z + 0.02;
        let torso = self.polygon(pose, &[
            DVec3::new(0.0, sy - 0.2, top),
            DVec3::new(0.0, sy + 0.2, top),
            DVec3::new(0.0, sy + 0.19, 1.2),
            DVec3::new(0.0, 0.17, 0.95),
            DVec3::new(0.0, -0.17, 0.95),
            DVec3::new(0.0, sy - 0.19, 1.2),
        ]);
        let shoulders = self.capsule(
            pose,
            DVec3::new(0.0, sy - 0.17, b.shoulder_z - 0.01),
            DVec3::new(0.0, sy + 0.17, b.shoulder_z - 0.01),
            0.055,
            0.055,
        );
        let mut legs = Vec::new();
        for side in [-1.0, 1.0] {
            legs.extend(self.capsule(
                pose,
                DVec3::new(0.0, side * 0.095, 0.97),
                DVec3::new(0.0, side * 0.11, 0.1),
                0.085,
                0.055,
            ));
            legs.extend(self.capsule(
                pose,
                DVec3::new(0.02, side * 0.11, 0.05),
                DVec3::new(0.12, side * 0.115, 0.04),
                0.045,
                0.04,
            ));
        }
        let arm = |right: bool, hand: DVec3| {
            let a = b.arm(right, hand, sy);
            let mut sleeves = Vec::new();
            sleeves.extend(self.capsule(pose, a.shoulder, a.elbow, 0.05, 0.045));
            sleeves.extend(self.capsule(pose, a.elbow, a.wrist, 0.045, 0.036));
            let ell = self.hand_ellipse(pose, a.elbow, a.hand);
            let depth = pose.to_camera(hand).z;
            (sleeves, ell, depth)
        };
        Layout {
            face,
            hair,
            arms: [arm(true, sc.right), arm(false, sc.left)],
            torso,
            collar,
            shoulders,
            legs,
            centres: [sc.head, sc.right, sc.left].map(|p| pose.project(&self.k, p)),
        }
    }

    fn draw(&self, canvas: &mut Canvas, lay: &Layout) {
        let trousers = self.trousers;
        for l in &lay.legs {
            canvas.fill_capsule(l, trousers, 0.35);
        }
        let shirt = self.shirt;
        if let Some(t) = &lay.torso {
            canvas.fill_convex(t, |_| shirt);
        }
        if let Some(s) = &lay.shoulders {
            canvas.fill_capsule(s, shirt, 0.0);
        }
        if let Some(h) = &lay.hair {
            let hair = self.hair;
            canvas.fill_ellipse(h, |l| scale(hair, 1.0 - 0.25 * l.y.max(0.0)));
        }
        if let Some(c) = &lay.collar {
            canvas.fill_convex(c, |_| scale(shirt, 0.88));
        }
        if let Some(f) = &lay.face {
            let (skin, hair) = (self.skin, self.hair);
            match &self.face {
                FaceStyle::Procedural => canvas.fill_ellipse(f, |l| face::procedural(l, skin, hair)),
                FaceStyle::Image { width, height, rgb } => {
                    canvas.fill_ellipse(f, |l| face::sample_image(l, *width, *height, rgb));
                }
            }
        }
        // The farther arm first, so the nearer hand is on top.
        let mut order = [0usize, 1];
        if lay.arms[0].2 < lay.arms[1].2 {
            order = [1, 0];
        }
        let sleeve = scale(shirt, 0.93);
        let skin = self.hand_skin;
        for i in order {
            let (sleeves, hand, _) = &lay.arms[i];
            for s in sleeves {
                canvas.fill_capsule(s, sleeve, 0.3);
            }
            if let Some(h) = hand {
                canvas.fill_ellipse(h, |l| scale(skin, 1.0 - 0.14 * l.length_squared()));
            }
        }
    }

    fn part_box(&self, centre: DVec2, e: &Ellipse, state: PartState, long_axis_vertical: bool) -> PartBox {
        let (la, lb) = (e.a.length(), e.b.length());
        // h is the vertical (face) or long (hand) axis.
        let (w, h, hv) = if long_axis_vertical || lb >= la { (la, lb, e.b) } else { (lb, la, e.a) };
        let mut angle = f64::from(-hv.x).atan2(f64::from(hv.y)).to_degrees();
        if !long_axis_vertical {
            // An axis has no sign: (-90, 90].
            if angle > 90.0 {
                angle -= 180.0;
            } else if angle <= -90.0 {
                angle += 180.0;
            }
        }
        PartBox {
            x: centre.x,
            y: centre.y,
            w: 2.0 * f64::from(w),
            h: 2.0 * f64::from(h),
            angle,
            state,
        }
    }

    fn inside_image(&self, p: DVec2) -> bool {
        p.x >= 0.0 && p.y >= 0.0 && p.x <= f64::from(self.cfg.width - 1) && p.y <= f64::from(self.cfg.height - 1)
    }

    /// Whether hand `e` overlaps or touches (within 2 px) any of `others`,
    /// or more than a tenth of it is hidden under the `covering` sleeves.
    fn occluded(&self, e: &Ellipse, others: &[&Ellipse], covering: &[Capsule]) -> bool {
        let grown: Vec<Ellipse> = others.iter().filter_map(|o| o.grown(2.0)).collect();
        let ext = e.half_extent();
        let (min, max) = (e.centre - ext, e.centre + ext);
        let (x0, x1) = (min.x.floor() as i32, max.x.ceil() as i32);
        let (y0, y1) = (min.y.floor() as i32, max.y.ceil() as i32);
        let (mut inside, mut hidden) = (0usize, 0usize);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let p = Vec2::new(x as f32, y as f32);
                if e.distance(p) >= 0.0 {
                    continue;
                }
                if grown.iter().any(|o| o.distance(p) < 0.0) {
                    return true;
                }
                inside += 1;
                if covering.iter().any(|c| c.distance(p).0 < 0.0) {
                    hidden += 1;
                }
            }
        }
        hidden * 10 > inside
    }

    fn truth_from(&self, index: u64, sc: &Scene, lay: &Layout) -> TruthLine {
        let head = match (&lay.face, lay.centres[0]) {
            (Some(f), Some(c)) if self.inside_image(c) => Some(self.part_box(c, f, PartState::Tracked, true)),
            _ => None,
        };
        let hand = |i: usize| {
            let (e, c) = (lay.arms[i].1.as_ref()?, lay.centres[1 + i]?);
            if !self.inside_image(c) {
                return None;
            }
            let mut others: Vec<&Ellipse> = lay.face.iter().collect();
            others.extend(lay.arms[1 - i].1.iter());
            // The other arm's sleeves hide this hand when that arm is nearer (drawn later).
            let nearer_other = lay.arms[1 - i].2 < lay.arms[i].2;
            let covering: &[Capsule] = if nearer_other { &lay.arms[1 - i].0 } else { &[] };
            let state =
                if self.occluded(e, &others, covering) { PartState::Occluded } else { PartState::Tracked };
            Some(self.part_box(c, e, state, false))
        };
        let (right_hand, left_hand) = (hand(0), hand(1));
        TruthLine {
            track: TrackLine {
                frame: index,
                t: sc.t,
                head,
                right_hand,
                left_hand,
                world: Some(WorldPoints {
                    head: Some(sc.head.to_array()),
                    right_hand: Some(sc.right.to_array()),
                    left_hand: Some(sc.left.to_array()),
                }),
                mcs: None,
                person: None,
            },
            gesture: sc.label.clone(),
            hand: sc.hand,
            camera: Some(TruthCamera {
                distance_m: self.cfg.distance_m,
                height_m: self.cfg.camera_height_m,
                pitch_deg: sc.pitch.to_degrees(),
                roll_deg: sc.roll.to_degrees(),
            }),
        }
    }

    /// The truth of frame `index` without rendering it.
    pub fn truth(&self, index: u64) -> Result<TruthLine, SynthError> {
        let t = index as f64 / self.cfg.fps;
        let sc = self.scene(t)?;
        Ok(self.truth_from(index, &sc, &self.layout(&sc)))
    }

    /// The person drawn on the background at time t, before lighting and noise.
    pub fn render_canvas(&self, t: f64) -> Result<Canvas, SynthError> {
        let subs = self.cfg.motion_blur.max(1);
        if subs == 1 {
            let mut c = self.background.clone();
            self.draw(&mut c, &self.layout(&self.scene(t)?));
            return Ok(c);
        }
        let exposure = 0.5 / self.cfg.fps;
        let mut acc = Canvas::new(self.cfg.width, self.cfg.height, [0.0; 3]);
        let w = 1.0 / subs as f32;
        let mut c = self.background.clone();
        for k in 0..subs {
            let tk = t + exposure * (f64::from(k) / f64::from(subs - 1) - 0.5);
            c.px.copy_from_slice(&self.background.px);
            self.draw(&mut c, &self.layout(&self.scene(tk)?));
            for (a, p) in acc.px.iter_mut().zip(&c.px) {
                for j in 0..3 {
                    a[j] += p[j] * w;
                }
            }
        }
        Ok(acc)
    }

    /// Renders frame `index` (at t = index / fps) and its truth.
    pub fn render(&self, index: u64) -> Result<(Frame, TruthLine), SynthError> {
        let t = index as f64 / self.cfg.fps;
        let sc = self.scene(t)?;
        let truth = self.truth_from(index, &sc, &self.layout(&sc));
        let canvas = self.render_canvas(t)?;
        let rgb = self.finish(&canvas, index, t);
        let frame = Frame::new(index, t, self.cfg.width, self.cfg.height, rgb)
            .ok_or_else(|| SynthError::Config("frame buffer size mismatch".into()))?;
        Ok((frame, truth))
    }

    /// Lighting (a global gain and a moving side light) and pixel noise, quantised to RGB8.
    fn finish(&self, canvas: &Canvas, index: u64, t: f64) -> Vec<u8> {
        let w = self.cfg.width as usize;
        let l = self.cfg.lighting as f32;
        let tf = t as f32;
        let gain = 1.0 + 0.5 * l * (std::f32::consts::TAU * tf / 6.0).sin();
        let side = 0.3 * l * (std::f32::consts::TAU * tf / 9.0).sin();
        let column: Vec<f32> =
            (0..w).map(|x| gain + side * (2.0 * x as f32 / (w.max(2) - 1) as f32 - 1.0)).collect();
        let mut out = vec![0u8; canvas.px.len() * 3];
        let sigma = self.cfg.noise as f32;
        if sigma > 0.0 {
            let mut rng = rng_for(self.cfg.seed, 3, index);
            let mut bits = 0u64;
            let mut left = 0;
            for (i, (p, o)) in canvas.px.iter().zip(out.chunks_exact_mut(3)).enumerate() {
                let g = column[i % w];
                for k in 0..3 {
                    if left == 0 {
                        bits = rng.random();
                        left = 5;
                    }
                    let n = self.gauss[(bits & 0xFFF) as usize];
                    bits >>= 12;
                    left -= 1;
                    o[k] = (p[k] * g + sigma * n).round().clamp(0.0, 255.0) as u8;
                }
            }
        } else {
            for (i, (p, o)) in canvas.px.iter().zip(out.chunks_exact_mut(3)).enumerate() {
                let g = column[i % w];
                for k in 0..3 {
                    o[k] = (p[k] * g).round().clamp(0.0, 255.0) as u8;
                }
            }
        }
        out
    }

    /// The IMU log for the whole sequence (or `duration` seconds), on the video's clock.
    pub fn imu_samples(&self, duration: Option<f64>) -> Vec<ImuSample> {
        let dur = duration.unwrap_or(self.frame_count() as f64 / self.cfg.fps);
        let n = (dur * self.cfg.imu_rate_hz).floor() as u64 + 1;
        let imu_from_cam = self.cfg.camera_from_imu.transpose();
        let rot = |t: f64| {
            let (p, r) = self.pitch_roll(t);
            CameraPose::new(self.cfg.distance_m, self.cfg.camera_height_m, p, r)
                .map(|c| c.world_from_camera)
                .unwrap_or(DMat3::IDENTITY)
        };
        let mut rng = rng_for(self.cfg.seed, 4, 0);
        (0..n)
            .map(|i| {
                let t = i as f64 / self.cfg.imu_rate_hz;
                let mut r = imu::ideal_reading(t, &rot, imu_from_cam);
                for v in &mut r.accel {
                    *v += self.cfg.imu_accel_noise * normal(&mut rng);
                }
                if let Some(g) = &mut r.gyro {
                    for v in g {
                        *v += self.cfg.imu_gyro_noise * normal(&mut rng);
                    }
                }
                r
            })
            .collect()
    }
}

#[cfg(test)]
mod tests;
