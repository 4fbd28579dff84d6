//! The fast mode against the plain one on the shared photos: a variance
//! floor (`Cascade::with_min_stddev`) and a search restricted to a region
//! around a face (`search_region` + `crop`), and a skin gate (`SkinGate`). Recall = the plain mode's faces
//! (minNeighbors 3) that the fast mode finds at IoU >= 0.7.
#![expect(clippy::unwrap_used, reason = "test helpers outside #[test] fns unwrap too")]

use std::path::{Path, PathBuf};

use marionette_engine::cascade::{
    Cascade, DetectParams, FAST_MIN_SKIN, FAST_MIN_STDDEV, Rect, SkinGate, cpu, crop, gpu::GpuCascade, iou, offset_rects,
    search_region,
};
use marionette_engine::cascade::tiles::IntegralSpace;
use marionette_engine::testing::{shared_dir, test_gpu};

fn cascade() -> Option<Cascade> {
    marionette_engine::testing::default_cascade()
}

/// The search region: the face grown by this much of its size on every side.
const MARGIN: f64 = 1.0;

fn params() -> DetectParams {
    DetectParams { scale_factor: 1.1, min_neighbors: 3, min_size: (24, 24), max_size: None }
}

fn photos(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("faces/images"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "png" || e == "jpg"))
        .collect();
    v.sort();
    v
}

fn gray(path: &Path) -> (Vec<u8>, u32, u32) {
    let img = image::open(path).unwrap().to_rgb8();
    let (w, h) = img.dimensions();
    let mut g = vec![0u8; (w * h) as usize];
    marionette_engine::pyramid::cpu::rgb_to_gray(img.as_raw(), w, h, &mut g).unwrap();
    (g, w, h)
}


fn matched(of: &[Rect], by: &[Rect]) -> usize {
    of.iter().filter(|r| by.iter().any(|s| iou(r, s) >= 0.7)).count()
}

/// Adds one photo to `s` = (plain faces, found by the fast mode, fast-mode
/// faces, matched by plain, raw plain candidates, raw fast candidates).
fn tally(s: &mut [usize; 6], plain: &[Rect], fast: &[Rect], raw_plain: usize, raw_fast: usize) {
    s[0] += plain.len();
    s[1] += matched(plain, fast);
    s[2] += fast.len();
    s[3] += matched(fast, plain);
    s[4] += raw_plain;
    s[5] += raw_fast;
}

#[test]
fn variance_floor_keeps_the_faces_of_the_plain_mode() {
    let Some(dir) = shared_dir() else { return };
    let Some(c) = cascade() else { return };
    // FAST_SWEEP=1 prints the sweep the default was chosen from.
    let sds: Vec<f64> =
        if std::env::var_os("FAST_SWEEP").is_some() { vec![8.0, 12.0, 16.0, 20.0, 24.0, 28.0] } else { vec![FAST_MIN_STDDEV] };
    let fast: Vec<Cascade> = sds.iter().map(|&sd| c.with_min_stddev(sd).unwrap()).collect();
    let mut stats = vec![[0usize; 6]; sds.len()];
    for path in photos(&dir) {
        let (g, w, h) = gray(&path);
        let raw = cpu::detect_raw(&c, &g, w, h, &params()).unwrap();
        let plain = marionette_engine::cascade::group_rectangles(&raw, 3, marionette_engine::cascade::GROUP_EPS);
        for (k, f) in fast.iter().enumerate() {
            let fraw = cpu::detect_raw(f, &g, w, h, &params()).unwrap();
            let ours = marionette_engine::cascade::group_rectangles(&fraw, 3, marionette_engine::cascade::GROUP_EPS);
            tally(&mut stats[k], &plain, &ours, raw.len(), fraw.len());
        }
    }
    for (sd, s) in sds.iter().zip(&stats) {
        eprintln!(
            "min stddev {sd}: plain faces found {}/{}, fast faces in plain {}/{}, raw candidates {} -> {}",
            s[1], s[0], s[3], s[2], s[4], s[5]
        );
    }
    let k = sds.iter().position(|&sd| sd == FAST_MIN_STDDEV).unwrap_or(0);
    let s = stats[k];
    assert!(s[0] >= 40, "the shared photos hold faces ({})", s[0]);
    assert!(s[1] as f64 >= 0.95 * s[0] as f64, "recall {}/{}", s[1], s[0]);
    assert!(s[3] as f64 >= 0.95 * s[2] as f64, "precision {}/{}", s[3], s[2]);
    assert!(s[5] < s[4], "the floor removes candidates ({} -> {})", s[4], s[5]);
}

fn rgb(path: &Path) -> (Vec<u8>, u32, u32) {
    let img = image::open(path).unwrap().to_rgb8();
    let (w, h) = img.dimensions();
    (img.into_raw(), w, h)
}

/// Gray photos (every pixel R = G = B) have no skin colour: the gate is for colour cameras.
fn is_colour(rgb: &[u8]) -> bool {
    rgb.chunks_exact(3).any(|p| p[0] != p[1] || p[1] != p[2])
}

#[test]
fn skin_gate_keeps_the_faces_of_the_plain_mode() {
    let Some(dir) = shared_dir() else { return };
    let Some(c) = cascade() else { return };
    // FAST_SWEEP=1 prints the sweep the default was chosen from.
    let fractions: Vec<f64> =
        if std::env::var_os("FAST_SWEEP").is_some() { vec![0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5] } else { vec![FAST_MIN_SKIN] };
    let mut stats = vec![[0usize; 6]; fractions.len()];
    let mut gray_photos = 0;
    for path in photos(&dir) {
        let (px, w, h) = rgb(&path);
        if !is_colour(&px) {
            gray_photos += 1;
            continue;
        }
        let (g, _, _) = gray(&path);
        let raw = cpu::detect_raw(&c, &g, w, h, &params()).unwrap();
        let plain = marionette_engine::cascade::group_rectangles(&raw, 3, marionette_engine::cascade::GROUP_EPS);
        for (k, &f) in fractions.iter().enumerate() {
            let gate = SkinGate::new(f).unwrap();
            let graw = cpu::detect_raw_rgb_gated(&c, &px, w, h, &params(), &gate).unwrap();
            let ours = marionette_engine::cascade::group_rectangles(&graw, 3, marionette_engine::cascade::GROUP_EPS);
            tally(&mut stats[k], &plain, &ours, raw.len(), graw.len());
        }
    }
    // The whole fast mode (`detect --fast`): the variance floor and the gate.
    let floor = c.with_min_stddev(FAST_MIN_STDDEV).unwrap();
    let gate = SkinGate::new(FAST_MIN_SKIN).unwrap();
    let mut both = [0usize; 6];
    for path in photos(&dir) {
        let (px, w, h) = rgb(&path);
        if !is_colour(&px) {
            continue;
        }
        let (g, _, _) = gray(&path);
        let plain = cpu::detect(&c, &g, w, h, &params()).unwrap();
        let raw = cpu::detect_raw_rgb_gated(&floor, &px, w, h, &params(), &gate).unwrap();
        let ours = marionette_engine::cascade::group_rectangles(&raw, 3, marionette_engine::cascade::GROUP_EPS);
        tally(&mut both, &plain, &ours, 0, raw.len());
    }
    eprintln!(
        "min stddev {FAST_MIN_STDDEV} + min skin {FAST_MIN_SKIN}: plain faces found {}/{}, fast faces in plain {}/{}",
        both[1], both[0], both[3], both[2]
    );
    assert!(both[1] as f64 >= 0.85 * both[0] as f64, "recall {}/{}", both[1], both[0]);
    assert!(both[3] as f64 >= 0.95 * both[2] as f64, "precision {}/{}", both[3], both[2]);
    eprintln!("{gray_photos} gray photos left out");
    for (f, s) in fractions.iter().zip(&stats) {
        eprintln!(
            "min skin {f}: plain faces found {}/{}, gated faces in plain {}/{}, raw candidates {} -> {}",
            s[1], s[0], s[3], s[2], s[4], s[5]
        );
    }
    let k = fractions.iter().position(|&f| f == FAST_MIN_SKIN).unwrap_or(0);
    let s = stats[k];
    assert!(s[0] >= 30, "the colour photos hold faces ({})", s[0]);
    // Faces under a colour cast or in shadow fall outside the YCrCb box:
    // 42 of the 48 plain-mode faces keep a quarter of skin (45 at 0.05).
    assert!(s[1] as f64 >= 0.85 * s[0] as f64, "recall {}/{}", s[1], s[0]);
    assert!(s[3] as f64 >= 0.95 * s[2] as f64, "precision {}/{}", s[3], s[2]);
    assert!(s[5] < s[4], "the gate removes candidates ({} -> {})", s[4], s[5]);
}

#[test]
fn skin_gate_on_the_gpu_equals_its_cpu_twin() {
    let Some(dir) = shared_dir() else { return };
    let Some(gpu) = test_gpu() else { return };
    let Some(c) = cascade() else { return };
    let p = DetectParams { min_neighbors: 0, ..params() };
    // Both places the passes read the integral images from: the storage
    // path on one photo (lavapipe is slow there), the tiles on both.
    let cases = [
        (IntegralSpace::Tiles, "grace_hopper.png", (60, 20, 320, 300)),
        (IntegralSpace::Tiles, "feat_multi_face.png", (0, 0, 400, 260)),
        (IntegralSpace::Storage, "grace_hopper.png", (60, 20, 320, 300)),
    ];
    for (space, file, crop_rect) in cases {
        let mut gc = GpuCascade::with_space(gpu, &c, space).unwrap();
        let name = format!("{file} ({space:?})");
        let img = image::open(dir.join("faces/images").join(file)).unwrap().to_rgb8();
        let (x, y, w, h) = crop_rect;
        let img = image::imageops::crop_imm(&img, x, y, w.min(img.width() - x), h.min(img.height() - y)).to_image();
        let (w, h) = img.dimensions();
        for f in [0.0, FAST_MIN_SKIN, 0.6] {
            let gate = SkinGate::new(f).unwrap();
            gc.set_skin_gate(gpu, Some(gate)).unwrap();
            let mut a = gc.detect_raw_rgb(gpu, img.as_raw(), w, h, &p).unwrap();
            let mut b = cpu::detect_raw_rgb_gated(&c, img.as_raw(), w, h, &p, &gate).unwrap();
            a.sort_unstable();
            b.sort_unstable();
            assert!(!b.is_empty(), "{name} at {f}");
            assert_eq!(a, b, "{name} at {f}");
        }
        // Off again: the plain candidates, which a gate at 0 gave too.
        gc.set_skin_gate(gpu, Some(SkinGate::new(0.0).unwrap())).unwrap();
        let mut zero = gc.detect_raw_rgb(gpu, img.as_raw(), w, h, &p).unwrap();
        gc.set_skin_gate(gpu, None).unwrap();
        let mut g = vec![0u8; (w * h) as usize];
        marionette_engine::pyramid::cpu::rgb_to_gray(img.as_raw(), w, h, &mut g).unwrap();
        let mut a = gc.detect_raw_rgb(gpu, img.as_raw(), w, h, &p).unwrap();
        let mut b = cpu::detect_raw(&c, &g, w, h, &p).unwrap();
        a.sort_unstable();
        b.sort_unstable();
        zero.sort_unstable();
        assert_eq!(a, b, "{name} ungated");
        assert_eq!(zero, b, "{name} gated at 0");
    }
    // One gated device on frames of two sizes in turn: the plan of each
    // size is parked and taken up again, with the skin mask of its size.
    let mut gc = GpuCascade::with_space(gpu, &c, IntegralSpace::Tiles).unwrap();
    let gate = SkinGate::new(FAST_MIN_SKIN).unwrap();
    gc.set_skin_gate(gpu, Some(gate)).unwrap();
    let photo = image::open(dir.join("faces/images/feat_multi_face.png")).unwrap().to_rgb8();
    let crops: Vec<image::RgbImage> =
        [(0, 0, 400, 260), (40, 10, 300, 240)].iter().map(|&(x, y, w, h)| image::imageops::crop_imm(&photo, x, y, w, h).to_image()).collect();
    for round in 0..2 {
        for img in &crops {
            let (w, h) = img.dimensions();
            let mut a = gc.detect_raw_rgb(gpu, img.as_raw(), w, h, &p).unwrap();
            let mut b = cpu::detect_raw_rgb_gated(&c, img.as_raw(), w, h, &p, &gate).unwrap();
            a.sort_unstable();
            b.sort_unstable();
            assert!(!b.is_empty(), "{w}x{h} round {round}");
            assert_eq!(a, b, "{w}x{h} round {round}: gated, sizes in turn");
        }
    }
}

#[test]
fn a_skin_fraction_outside_0_to_1_is_refused() {
    assert!(SkinGate::new(-0.1).is_err());
    assert!(SkinGate::new(1.5).is_err());
    assert!(SkinGate::new(f64::NAN).is_err());
    assert_eq!(SkinGate::new(0.25).unwrap().min_256(), 64);
    assert_eq!(SkinGate::new(1.0).unwrap().min_256(), 256);
}

#[test]
fn a_search_region_around_each_face_finds_it() {
    let Some(dir) = shared_dir() else { return };
    let Some(c) = cascade() else { return };
    let (mut faces, mut found, mut pixels, mut searched) = (0, 0, 0u64, 0u64);
    for path in photos(&dir) {
        let (g, w, h) = gray(&path);
        let plain = cpu::detect(&c, &g, w, h, &params()).unwrap();
        for f in &plain {
            let region = search_region(*f, MARGIN, w, h).unwrap();
            let sub = crop(&g, w, 1, region).unwrap();
            let mut got = cpu::detect(&c, &sub, region[2] as u32, region[3] as u32, &params()).unwrap();
            offset_rects(&mut got, region);
            faces += 1;
            let hit = got.iter().any(|r| iou(r, f) >= 0.7);
            if !hit {
                let raw = cpu::detect_raw(&c, &sub, region[2] as u32, region[3] as u32, &DetectParams { min_neighbors: 0, ..params() }).unwrap();
                eprintln!("{}: {f:?} not found in {region:?}: {got:?} ({} raw)", path.display(), raw.len());
            }
            found += usize::from(hit);
            pixels += u64::from(w * h);
            searched += (region[2] * region[3]) as u64;
        }
    }
    eprintln!("ROI search: {found}/{faces} faces found; {:.1}% of the frame's pixels searched", 100.0 * searched as f64 / pixels as f64);
    assert!(faces >= 40);
    // The crop is resampled on its own pyramid (OpenCV's layer sizes depend on
    // the image size), so faces with few neighbours can drop under
    // minNeighbors; 42 of the 51 plain-mode faces are found again.
    assert!(found as f64 >= 0.8 * faces as f64, "{found}/{faces}");
}

#[test]
fn search_regions_and_crops() {
    // Grown by half the face each side, snapped out to 16 px, clipped.
    assert_eq!(search_region([100, 50, 40, 40], 0.5, 640, 480), Some([80, 16, 80, 96]));
    assert_eq!(search_region([600, 440, 60, 60], 0.5, 640, 480), Some([560, 400, 80, 80]));
    assert_eq!(search_region([700, 10, 20, 20], 0.0, 640, 480), None);
    let img: Vec<u8> = (0..4 * 3).map(|v| v as u8).collect();
    assert_eq!(crop(&img, 4, 1, [1, 1, 2, 2]).unwrap(), vec![5, 6, 9, 10]);
    assert!(crop(&img, 4, 1, [3, 1, 2, 2]).is_err());
    let mut r = vec![[1, 2, 3, 4]];
    offset_rects(&mut r, [10, 20, 0, 0]);
    assert_eq!(r, vec![[11, 22, 3, 4]]);
}

#[test]
fn fast_mode_on_the_gpu_equals_its_cpu_twin() {
    let Some(dir) = shared_dir() else { return };
    let Some(gpu) = test_gpu() else { return };
    let Some(c) = cascade() else { return };
    let f = c.with_min_stddev(FAST_MIN_STDDEV).unwrap();
    let rgb = image::open(dir.join("faces/images/grace_hopper.png")).unwrap().to_rgb8();
    let rgb = image::imageops::crop_imm(&rgb, 60, 20, 320, 300).to_image();
    let (w, h) = rgb.dimensions();
    let mut g = vec![0u8; (w * h) as usize];
    marionette_engine::pyramid::cpu::rgb_to_gray(rgb.as_raw(), w, h, &mut g).unwrap();
    let p = DetectParams { min_neighbors: 0, ..params() };
    let mut gc = GpuCascade::new(gpu, &f).unwrap();
    let mut a = gc.detect_raw_rgb(gpu, rgb.as_raw(), w, h, &p).unwrap();
    let mut b = cpu::detect_raw(&f, &g, w, h, &p).unwrap();
    a.sort_unstable();
    b.sort_unstable();
    assert!(!b.is_empty());
    assert_eq!(a, b);
    let plain = cpu::detect_raw(&c, &g, w, h, &p).unwrap();
    assert!(b.len() <= plain.len(), "{} fast vs {} plain", b.len(), plain.len());
}
