//! The CPU twins of the pyramid and integral kernels against real OpenCV.
//!
//! What this compares against: the `cv2` module of the first of `python3`
//! (on PATH) and `/usr/bin/python3` that imports it, through
//! `engine/tests/opencv_reference.py` (CI installs Debian 12's
//! `python3-opencv`, OpenCV 4.6, for `/usr/bin/python3` in `.ci/setup`; a
//! `python3` earlier on PATH, such as pyenv's, need not see it; locally `pip
//! install opencv-python-headless numpy` gives 4.x too, e.g. 4.14). Every
//! output must be byte-identical:
//!
//! - `rgb_to_gray` vs `cv2.cvtColor(.., COLOR_RGB2GRAY)`;
//! - `resize_linear_exact` vs `cv2.resize(.., INTER_LINEAR_EXACT)` at the
//!   pyramid's scales 1/1.1^k and odd sizes;
//! - `integral` vs `cv2.integral3(.., sdepth=CV_32S, sqdepth=CV_32S)`,
//!   including images whose squared-sum totals wrap past 2^32.
//!
//! Without python3 + cv2 the test says so and passes, except under CI
//! (`CI` or `MARIONETTE_REQUIRE_GPU` set), where it fails.

#![expect(clippy::unwrap_used, reason = "test helpers fail loudly on broken fixtures")]

use std::path::Path;
use std::process::Command;

use marionette_engine::integral::cpu::{integral, integral_len};
use marionette_engine::pyramid::cpu::{PyramidParams, levels, resize_linear_exact, rgb_to_gray};
use marionette_engine::testing::{gpu_required, shared_dir};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Interpreters tried in turn: PATH's, then Debian's, which `.ci/setup`
/// gives `python3-opencv`.
const PYTHONS: [&str; 2] = ["python3", "/usr/bin/python3"];

#[derive(Debug)]
enum Op {
    Gray { w: u32, h: u32 },
    ResizeExact { w: u32, h: u32, dw: u32, dh: u32 },
    Integral { w: u32, h: u32 },
}

struct Case {
    op: Op,
    input: Vec<u8>,
    label: String,
}

fn json(op: &Op) -> String {
    match op {
        Op::Gray { w, h } => format!(r#"{{"op":"gray","w":{w},"h":{h}}}"#),
        Op::ResizeExact { w, h, dw, dh } => {
            format!(r#"{{"op":"resize_exact","w":{w},"h":{h},"dw":{dw},"dh":{dh}}}"#)
        }
        Op::Integral { w, h } => format!(r#"{{"op":"integral","w":{w},"h":{h}}}"#),
    }
}

/// Runs OpenCV on every case; `None` when cv2 is unavailable outside CI.
fn opencv(cases: &[Case]) -> Option<(String, Vec<Vec<u8>>)> {
    let dir = std::env::temp_dir().join(format!("marionette-opencv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let list: Vec<String> = cases.iter().map(|c| json(&c.op)).collect();
    std::fs::write(dir.join("cases.json"), format!("[{}]", list.join(","))).unwrap();
    for (i, c) in cases.iter().enumerate() {
        std::fs::write(dir.join(format!("in_{i}.bin")), &c.input).unwrap();
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/opencv_reference.py");
    let unavailable = |why: String| {
        assert!(!gpu_required(), "OpenCV reference unavailable under CI: {why}");
        eprintln!("SKIPPED: OpenCV reference unavailable ({why}); apt-get install python3-opencv");
        None
    };
    // The first interpreter that imports cv2 (exit status 3 means it does not).
    let mut why = Vec::new();
    let mut found = None;
    for python in PYTHONS {
        match Command::new(python).arg(&script).arg(&dir).output() {
            Ok(o) if o.status.code() == Some(3) => {
                why.push(format!("{python}: {}", String::from_utf8_lossy(&o.stderr).trim()));
            }
            Ok(o) => {
                found = Some(o);
                break;
            }
            Err(e) => why.push(format!("{python}: {e}")),
        }
    }
    let Some(out) = found else { return unavailable(why.join("; ")) };
    assert!(out.status.success(), "opencv_reference.py failed: {}", String::from_utf8_lossy(&out.stderr));
    let version = String::from_utf8_lossy(&out.stdout).lines().next().unwrap_or("?").to_owned();
    let results = (0..cases.len()).map(|i| std::fs::read(dir.join(format!("out_{i}.bin"))).unwrap()).collect();
    let _ = std::fs::remove_dir_all(&dir);
    Some((version, results))
}

fn random(rng: &mut ChaCha8Rng, n: usize) -> Vec<u8> {
    (0..n).map(|_| rng.random()).collect()
}

/// A smooth-ish image: random blocks plus noise, so interpolation weights
/// matter (pure noise would too, but photos are what the pyramid sees).
fn blocks(rng: &mut ChaCha8Rng, w: u32, h: u32) -> Vec<u8> {
    let cell: Vec<u8> = random(rng, 64);
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| cell[((x / 7 + 3 * (y / 5)) % 64) as usize].wrapping_add((x * 31 + y * 17) as u8 % 9))
        .collect()
}

fn shared_photos(max: usize) -> Vec<(String, u32, u32, Vec<u8>)> {
    let Some(dir) = shared_dir() else { return Vec::new() };
    let mut paths: Vec<_> = std::fs::read_dir(dir.join("faces/images"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    paths.sort();
    paths
        .into_iter()
        .take(max)
        .map(|p| {
            let img = image::open(&p).unwrap().to_rgb8();
            let (w, h) = img.dimensions();
            (p.file_name().unwrap().to_string_lossy().into_owned(), w, h, img.into_raw())
        })
        .collect()
}

fn twin(op: &Op, input: &[u8]) -> Vec<u8> {
    match *op {
        Op::Gray { w, h } => {
            let mut d = vec![0; (w * h) as usize];
            rgb_to_gray(input, w, h, &mut d).unwrap();
            d
        }
        Op::ResizeExact { w, h, dw, dh } => {
            let mut d = vec![0; (dw * dh) as usize];
            resize_linear_exact(input, w, h, &mut d, dw, dh).unwrap();
            d
        }
        Op::Integral { w, h } => {
            let n = integral_len(w, h);
            let (mut s, mut q, mut t) = (vec![0u32; n], vec![0u32; n], vec![0u32; n]);
            integral(input, w, h, &mut s, Some(&mut q), Some(&mut t)).unwrap();
            s.iter().chain(&q).chain(&t).flat_map(|v| v.to_le_bytes()).collect()
        }
    }
}

#[test]
fn twins_match_opencv() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut cases = Vec::new();
    let mut push = |op: Op, input: Vec<u8>, label: String| cases.push(Case { op, input, label });

    for (w, h) in [(1, 1), (37, 23), (640, 3)] {
        push(Op::Gray { w, h }, random(&mut rng, (w * h * 3) as usize), format!("gray random {w}x{h}"));
    }
    // Random and blocky images at the pyramid's scales and at odd sizes.
    for (w, h) in [(97, 61), (320, 240), (33, 200), (1, 40), (40, 1), (5, 3)] {
        let img = if w > 20 { blocks(&mut rng, w, h) } else { random(&mut rng, (w * h) as usize) };
        let mut f = 1.0f64;
        for _ in 0..14 {
            let s = f as f32;
            let (dw, dh) = (((w as f32) / s).round_ties_even() as u32, ((h as f32) / s).round_ties_even() as u32);
            if dw >= 1 && dh >= 1 {
                push(Op::ResizeExact { w, h, dw, dh }, img.clone(), format!("resize {w}x{h} -> {dw}x{dh}"));
            }
            f *= 1.1;
        }
        for (dw, dh) in [(w.div_ceil(3), h.div_ceil(2)), (w.div_ceil(2).max(1), h)] {
            push(Op::ResizeExact { w, h, dw, dh }, img.clone(), format!("resize {w}x{h} -> {dw}x{dh}"));
        }
        let noise = random(&mut rng, (w * h) as usize);
        let (dw, dh) = ((w * 10 / 13).max(1), (h * 10 / 13).max(1));
        push(Op::ResizeExact { w, h, dw, dh }, noise, format!("resize noise {w}x{h} -> {dw}x{dh}"));
    }
    for (w, h) in [(1, 1), (1, 9), (9, 1), (2, 2), (31, 17), (64, 48), (257, 3)] {
        push(Op::Integral { w, h }, random(&mut rng, (w * h) as usize), format!("integral random {w}x{h}"));
    }
    // 300x300 of 255: the squared-sum total (5.9e9) wraps past 2^32.
    push(Op::Integral { w: 300, h: 300 }, vec![255; 90_000], "integral 300x300 of 255".into());

    // Shared photos: gray, every pyramid level (24x24 window, factor 1.1).
    for (name, w, h, rgb) in shared_photos(3) {
        let mut gray = vec![0; (w * h) as usize];
        rgb_to_gray(&rgb, w, h, &mut gray).unwrap();
        push(Op::Gray { w, h }, rgb, format!("gray {name}"));
        let params = PyramidParams::new(1.1, 24, 24);
        for l in levels(w, h, &params).unwrap() {
            let op = Op::ResizeExact { w, h, dw: l.width, dh: l.height };
            push(op, gray.clone(), format!("{name} level {}x{}", l.width, l.height));
        }
        let small = Op::ResizeExact { w, h, dw: (w / 4).max(1), dh: (h / 4).max(1) };
        push(small, gray.clone(), format!("{name} quarter"));
        push(Op::Integral { w, h }, gray, format!("integral {name}"));
    }

    let Some((version, expected)) = opencv(&cases) else { return };
    eprintln!("comparing {} cases against OpenCV {version}", cases.len());
    let mut bad = Vec::new();
    for (c, want) in cases.iter().zip(&expected) {
        let got = twin(&c.op, &c.input);
        if &got != want {
            let first = got.iter().zip(want).position(|(a, b)| a != b);
            bad.push(format!("{} ({:?}): first difference at byte {first:?}", c.label, c.op));
        }
    }
    assert!(bad.is_empty(), "{} of {} cases differ from OpenCV {version}:\n{}", bad.len(), cases.len(), bad.join("\n"));
}
