//! Tilted faces: real photographs turned by OpenCV (cv2.warpAffine, not this
//! project's own turn), then found by `detect --rotations` and by the
//! tracker's face search, their boxes mapped back to where OpenCV's matrix
//! puts the upright face. OpenCV comes from python3-opencv; under CI its
//! absence fails, locally it skips with a message.
#![expect(clippy::unwrap_used, reason = "test")]

use std::path::{Path, PathBuf};
use std::process::Command;

use marionette_engine::testing::{gpu_required, shared_dir, test_gpu};

const PYTHON: &str = "/usr/bin/python3";

/// Photos with one frontal face, found upright by OpenCV.
const PHOTOS: [&str; 2] = ["grace_hopper.png", "sk_astronaut.png"];

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("marionette-turned-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn ready() -> Option<PathBuf> {
    let dir = shared_dir()?;
    let cv = Command::new(PYTHON).args(["-c", "import cv2"]).output().is_ok_and(|o| o.status.success());
    if !cv || test_gpu().is_none() {
        assert!(!gpu_required(), "a GPU adapter and python3-opencv are required under CI");
        eprintln!("SKIPPED: no GPU adapter or no OpenCV for Python");
        return None;
    }
    Some(dir.join("faces/images"))
}

/// `photo` turned by `deg` (OpenCV's sense: counterclockwise as displayed)
/// about its centre, written to `out`; returns OpenCV's 2x3 matrix.
fn cv_turn(photo: &Path, deg: f64, out: &Path) -> [[f64; 3]; 2] {
    let script = "import sys, cv2\n\
        img = cv2.imread(sys.argv[1]); h, w = img.shape[:2]\n\
        m = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), float(sys.argv[2]), 1.0)\n\
        cv2.imwrite(sys.argv[3], cv2.warpAffine(img, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE))\n\
        print(' '.join(repr(v) for v in m.flatten()))\n";
    let o = Command::new(PYTHON).args(["-c", script]).arg(photo).arg(deg.to_string()).arg(out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Vec<f64> = String::from_utf8_lossy(&o.stdout).split_whitespace().map(|s| s.parse().unwrap()).collect();
    [[v[0], v[1], v[2]], [v[3], v[4], v[5]]]
}

fn detect(args: &[&str]) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_marionette")).arg("detect").arg("--json").args(args).output().unwrap();
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(String::from_utf8_lossy(&o.stdout).lines().next().unwrap().as_bytes()).unwrap()
}

fn centre(f: &serde_json::Value) -> (f64, f64, f64) {
    let v: Vec<f64> = f.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    (v[0] + v[2] / 2.0, v[1] + v[3] / 2.0, v[2])
}

/// The upright face's centre, where OpenCV's matrix takes it.
fn expected(photo: &Path, m: &[[f64; 3]; 2]) -> (f64, f64, f64) {
    let line = detect(&[photo.to_str().unwrap()]);
    let faces = line["faces"].as_array().unwrap();
    assert_eq!(faces.len(), 1, "{photo:?}: {line}");
    let (x, y, w) = centre(&faces[0]);
    let (px, py) = (x - 0.5, y - 0.5);
    (m[0][0] * px + m[0][1] * py + m[0][2] + 0.5, m[1][0] * px + m[1][1] * py + m[1][2] + 0.5, w)
}

#[test]
fn detect_rotations_finds_turned_faces_where_they_are() {
    let Some(images) = ready() else { return };
    let dir = scratch("detect");
    for name in PHOTOS {
        let photo = images.join(name);
        for deg in [20.0, -20.0, 15.0, 30.0, -30.0] {
            let turned = dir.join(format!("{deg}_{name}"));
            let m = cv_turn(&photo, deg, &turned);
            let (ex, ey, ew) = expected(&photo, &m);
            let line = detect(&["--rotations", "10,-10,20,-20", turned.to_str().unwrap()]);
            let (faces, angles) = (line["faces"].as_array().unwrap(), line["angles"].as_array().unwrap());
            assert_eq!(faces.len(), angles.len(), "{line}");
            let near: Vec<(usize, f64)> = faces
                .iter()
                .enumerate()
                .map(|(i, f)| {
                    let (x, y, _) = centre(f);
                    (i, ((x - ex).powi(2) + (y - ey).powi(2)).sqrt())
                })
                .filter(|&(i, d)| d < 0.2 * ew && (centre(&faces[i]).2 - ew).abs() < 0.3 * ew)
                .collect();
            assert_eq!(near.len(), 1, "{name} turned {deg}: expected one face {ew:.0} wide near ({ex:.0}, {ey:.0}): {line}");
            // OpenCV turned the content counterclockwise; the face that
            // stands upright again was found at a clockwise-leaning turn, or
            // upright where the cascade tolerates the tilt.
            let found_at = angles[near[0].0].as_f64().unwrap();
            assert!(found_at == 0.0 || found_at.signum() == -deg.signum(), "{name} turned {deg}: found at {found_at}");
            // Past the cascade's own tolerance only a turn finds it.
            if deg.abs() >= 30.0 {
                assert_ne!(found_at, 0.0, "{name} turned {deg}: found upright");
            }
        }
    }
    // Without --rotations the line is OpenCV's: no angles.
    let line = detect(&[images.join(PHOTOS[0]).to_str().unwrap()]);
    assert!(line.get("angles").is_none(), "{line}");
}

/// The tracker's whole-frame search tries one turn a frame: a face turned
/// 20 degrees is found within as many frames as there are turns, where it
/// is.
#[test]
fn the_tracker_finds_a_turned_face_within_a_few_frames() {
    let Some(images) = ready() else { return };
    let dir = scratch("track");
    let photo = images.join(PHOTOS[0]);
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    let m = cv_turn(&photo, 20.0, &frames.join("f0.png"));
    for k in 1..8 {
        std::fs::copy(frames.join("f0.png"), frames.join(format!("f{k}.png"))).unwrap();
    }
    let (ex, ey, ew) = expected(&photo, &m);
    let o = Command::new(env!("CARGO_BIN_EXE_marionette")).arg("track").arg(&frames).arg("--json").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lines: Vec<serde_json::Value> =
        String::from_utf8_lossy(&o.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 8);
    let first = lines.iter().position(|l| !l["head"].is_null()).unwrap_or(usize::MAX);
    assert!(first <= 4, "the face was found at frame {first}");
    let head = &lines[first]["head"];
    let (x, y) = (head["x"].as_f64().unwrap(), head["y"].as_f64().unwrap());
    assert!(((x - ex).powi(2) + (y - ey).powi(2)).sqrt() < 0.25 * ew, "head at ({x:.0}, {y:.0}), face at ({ex:.0}, {ey:.0})");
}

/// With an IMU, the search starts turned by the camera's roll: a photo
/// turned as a camera rolled by 20 degrees shows it (the IMU log and the
/// calibration are the synthetic performer's for that roll) has its face
/// found in the first frame, where it is; without the IMU, not there.
#[test]
fn the_imu_roll_turns_the_search_upright() {
    let Some(images) = ready() else { return };
    let dir = scratch("imu");
    let photo = images.join(PHOTOS[0]);
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    // A camera rolled by +20 degrees shows the world turned the way
    // OpenCV's +20 turns it.
    let m = cv_turn(&photo, 20.0, &frames.join("f0.png"));
    for k in 1..4 {
        std::fs::copy(frames.join("f0.png"), frames.join(format!("f{k}.png"))).unwrap();
    }
    let (calib, imu) = (dir.join("roll.toml"), dir.join("roll.csv"));
    let synth = Command::new(env!("CARGO_BIN_EXE_marionette"))
        .args(["synth", "--size", "512x512", "--roll-deg", "20", "--frames", "4", "-o"])
        .arg(dir.join("roll.y4m"))
        .arg("--calib")
        .arg(&calib)
        .arg("--imu")
        .arg(&imu)
        .output()
        .unwrap();
    assert!(synth.status.success(), "{}", String::from_utf8_lossy(&synth.stderr));
    let (ex, ey, ew) = expected(&photo, &m);
    let track = |extra: &[&std::ffi::OsStr]| {
        let o = Command::new(env!("CARGO_BIN_EXE_marionette")).arg("track").arg(&frames).arg("--json").args(extra).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect::<Vec<serde_json::Value>>()
    };
    // Without the IMU the first frame's upright search finds nothing (the
    // face is found a frame or more later, at a turn).
    let without = track(&[]);
    assert!(without[0]["head"].is_null(), "found upright: {}", without[0]);
    let with_imu = track(&["--calib".as_ref(), calib.as_os_str(), "--imu".as_ref(), imu.as_os_str()]);
    let head = &with_imu[0]["head"];
    assert!(!head.is_null(), "no face in the first frame: {}", with_imu[0]);
    let (x, y) = (head["x"].as_f64().unwrap(), head["y"].as_f64().unwrap());
    assert!(((x - ex).powi(2) + (y - ey).powi(2)).sqrt() < 0.25 * ew, "head at ({x:.0}, {y:.0}), face at ({ex:.0}, {ey:.0})");
}
