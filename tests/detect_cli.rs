//! `marionette detect --json` prints OpenCV's faces for a shared photo.
#![expect(clippy::unwrap_used, reason = "test")]

use std::process::Command;

#[test]
fn detect_json_matches_opencv_on_a_photo() {
    let Some(dir) = marionette_engine::testing::shared_dir() else { return };
    if !std::path::Path::new("/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml").is_file() {
        assert!(std::env::var_os("CI").is_none(), "opencv-data must be installed under CI");
        eprintln!("SKIPPED: opencv-data not installed");
        return;
    }
    let img = dir.join("faces/images/grace_hopper.png");
    let out = Command::new(env!("CARGO_BIN_EXE_marionette"))
        .args(["detect", "--cpu", "--json", "--cascade", "haarcascade_frontalface_default.xml"])
        .arg(&img)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let line: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let recs: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(dir.join("faces/opencv_detections.json")).unwrap()).unwrap();
    let want = recs
        .iter()
        .find(|r| {
            r["image"] == "images/grace_hopper.png"
                && r["cascade"] == "haarcascade_frontalface_default.xml"
                && r["params"]["minNeighbors"] == 3
        })
        .unwrap();
    let mut ours: Vec<Vec<i64>> = serde_json::from_value(line["faces"].clone()).unwrap();
    let mut theirs: Vec<Vec<i64>> = serde_json::from_value(want["rects"].clone()).unwrap();
    ours.sort();
    theirs.sort();
    assert_eq!(ours, theirs);
    assert_eq!(line["frame"], 0);
    assert!(line["image"].as_str().unwrap().ends_with("grace_hopper.png"));
}

#[test]
fn detect_reports_a_missing_cascade_clearly() {
    let out = Command::new(env!("CARGO_BIN_EXE_marionette"))
        .args(["detect", "--cpu", "--cascade", "/nonexistent/c.xml", "x.png"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/c.xml"), "{err}");
}

fn cascade_installed() -> bool {
    let ok = std::path::Path::new("/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml").is_file();
    if !ok {
        assert!(std::env::var_os("CI").is_none(), "opencv-data must be installed under CI");
        eprintln!("SKIPPED: opencv-data not installed");
    }
    ok
}

fn json_lines(stdout: &[u8]) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// The synthetic performer, written to Y4M with its truth, is found by the
/// default cascade in every frame, at the head the truth file names; the
/// GPU path gives the CPU twin's faces.
#[test]
fn detect_finds_the_synthetic_face_in_a_y4m_video() {
    if !cascade_installed() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("marionette_detect_cli_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let video = dir.join("synth.y4m");
    let truth = dir.join("truth.jsonl");
    let out = Command::new(env!("CARGO_BIN_EXE_marionette"))
        .args(["synth", "--frames", "3", "-o"])
        .arg(&video)
        .arg("--truth")
        .arg(&truth)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let truths: Vec<serde_json::Value> =
        std::fs::read_to_string(&truth).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();

    let cpu = Command::new(env!("CARGO_BIN_EXE_marionette")).args(["detect", "--cpu", "--json"]).arg(&video).output().unwrap();
    assert!(cpu.status.success(), "{}", String::from_utf8_lossy(&cpu.stderr));
    let lines = json_lines(&cpu.stdout);
    assert_eq!(lines.len(), 3, "one line per frame");
    for (n, (line, t)) in lines.iter().zip(&truths).enumerate() {
        assert_eq!(line["frame"], n as u64);
        assert_eq!(line["image"].as_str().unwrap(), video.display().to_string());
        let faces: Vec<[f64; 4]> = serde_json::from_value(line["faces"].clone()).unwrap();
        assert_eq!(faces.len(), 1, "frame {n}: one face ({faces:?})");
        let [x, y, w, h] = faces[0];
        let head = &t["head"];
        let (hx, hy, hh) = (head["x"].as_f64().unwrap(), head["y"].as_f64().unwrap(), head["h"].as_f64().unwrap());
        // The face's centre on the head's, its size the head's within a factor 1.5.
        assert!((x + w / 2.0 - hx).abs() < 0.25 * w && (y + h / 2.0 - hy).abs() < 0.25 * h, "frame {n}: {faces:?} vs {head}");
        assert!(w > hh / 1.5 && w < hh * 1.5, "frame {n}: face side {w} for a head {hh} tall");
    }

    // The GPU path (lavapipe here: one frame) gives the same faces.
    let gpu = Command::new(env!("CARGO_BIN_EXE_marionette"))
        .args(["detect", "--json", "--frames", "1"])
        .arg(&video)
        .output()
        .unwrap();
    if gpu.status.success() {
        let g = json_lines(&gpu.stdout);
        assert_eq!(g.len(), 1);
        assert_eq!(g[0]["faces"], lines[0]["faces"], "GPU vs CPU twin");
    } else {
        let err = String::from_utf8_lossy(&gpu.stderr);
        assert!(std::env::var_os("CI").is_none() && err.contains("adapter"), "GPU detect failed: {err}");
        eprintln!("SKIPPED GPU half: {err}");
    }

    // The fast mode (variance floor and skin gate) keeps the performer's face,
    // on the CPU twin and on the GPU.
    let fast = Command::new(env!("CARGO_BIN_EXE_marionette")).args(["detect", "--cpu", "--fast", "--json"]).arg(&video).output().unwrap();
    assert!(fast.status.success(), "{}", String::from_utf8_lossy(&fast.stderr));
    let f = json_lines(&fast.stdout);
    assert_eq!(f.len(), 3);
    for (a, b) in f.iter().zip(&lines) {
        assert_eq!(a["faces"], b["faces"], "fast vs plain");
    }
    let gpu_fast = Command::new(env!("CARGO_BIN_EXE_marionette"))
        .args(["detect", "--fast", "--json", "--frames", "1"])
        .arg(&video)
        .output()
        .unwrap();
    if gpu.status.success() {
        assert!(gpu_fast.status.success(), "{}", String::from_utf8_lossy(&gpu_fast.stderr));
        assert_eq!(json_lines(&gpu_fast.stdout)[0]["faces"], f[0]["faces"], "GPU fast vs CPU twin fast");
    }
    let bad = Command::new(env!("CARGO_BIN_EXE_marionette")).args(["detect", "--cpu", "--min-skin", "2"]).arg(&video).output().unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("skin fraction"), "{}", String::from_utf8_lossy(&bad.stderr));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `synth` itself is a source: one line per frame, named `synth`.
#[test]
fn detect_reads_the_synth_source_directly() {
    if !cascade_installed() {
        return;
    }
    let out = Command::new(env!("CARGO_BIN_EXE_marionette"))
        .args(["detect", "--cpu", "--json", "--frames", "2", "synth"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines = json_lines(&out.stdout);
    assert_eq!(lines.len(), 2);
    for (n, l) in lines.iter().enumerate() {
        assert_eq!(l["image"], "synth");
        assert_eq!(l["frame"], n as u64);
        assert_eq!(l["faces"].as_array().unwrap().len(), 1, "{l}");
    }
}

/// `--cpus` splits each detection between one device per CPU: the same
/// faces as one device (`--no-split`) and as the default (a split over all
/// CPUs on a software adapter with several, as its log says), on two shared
/// photos; a CPU the process may not use and the skin gate are refused with
/// errors that say so.
#[test]
fn detect_split_between_cpus_finds_the_same_faces() {
    let Some(dir) = marionette_engine::testing::shared_dir() else { return };
    if !cascade_installed() || marionette_engine::testing::test_gpu().is_none() {
        return;
    }
    let imgs = ["feat_multi_face.png", "fr_obama3.png"].map(|n| dir.join("faces/images").join(n));
    let cpus = marionette_engine::affinity::allowed_cpus();
    let list = format!("{},{}", cpus[0], cpus.get(1).unwrap_or(&cpus[0]));
    let run = |extra: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_marionette")).arg("detect").arg("--json").args(extra).args(&imgs).output().unwrap();
        assert!(out.status.success(), "{extra:?}: {}", String::from_utf8_lossy(&out.stderr));
        json_lines(&out.stdout)
    };
    let one = run(&["--no-split"]);
    assert_eq!(one.len(), 2);
    assert!(one.iter().all(|l| !l["faces"].as_array().unwrap().is_empty()), "{one:?}");
    assert_eq!(run(&["--cpus", &list]), one);
    assert_eq!(run(&[]), one);
    let out = Command::new(env!("CARGO_BIN_EXE_marionette")).args(["-v", "detect"]).arg(&imgs[0]).env_remove("RUST_LOG").output().unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    let software = marionette_engine::testing::test_gpu().is_some_and(|g| g.report().is_software());
    if software && cpus.len() > 1 {
        assert!(log.contains("each detection is split between one device per CPU"), "{log}");
    } else {
        assert!(log.contains("one device on"), "{log}");
    }
    for (args, want) in [(["--cpus", "100000"], "CPU 100000"), (["--cpus", "0"], "skin gate")] {
        let mut a: Vec<&str> = vec!["detect"];
        a.extend(args);
        if want == "skin gate" {
            a.push("--fast");
        }
        let out = Command::new(env!("CARGO_BIN_EXE_marionette")).args(&a).arg(&imgs[0]).output().unwrap();
        assert!(!out.status.success(), "{a:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(want), "{a:?}: {err}");
    }
}
