//! Our detectMultiScale against OpenCV 4.14's on the shared real photos
//! (shared/faces/opencv_detections.json), and the GPU against the CPU twin.
#![expect(clippy::unwrap_used, clippy::panic, reason = "test helpers outside #[test] fns unwrap too")]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use marionette_engine::cascade::tiles::{IntegralSpace, tile_layout, tiles_fit};
use marionette_engine::cascade::{Cascade, DetectParams, GROUP_EPS, Rect, cpu, gpu::GpuCascade, group_rectangles, iou, scale_levels};
use marionette_engine::testing::{shared_dir, test_gpu};

fn cascade_path(name: &str) -> Option<PathBuf> {
    let p = Path::new("/usr/share/opencv4/haarcascades").join(name);
    if p.is_file() {
        return Some(p);
    }
    assert!(std::env::var_os("CI").is_none(), "opencv-data must be installed under CI");
    eprintln!("SKIPPED: {name} not installed (apt install opencv-data)");
    None
}

/// OpenCV's gray (COLOR_BGR2GRAY of the BGR-loaded PNG = RGB2GRAY of RGB).
fn gray_of(path: &Path) -> (Vec<u8>, u32, u32) {
    let img = image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgb8();
    let (w, h) = img.dimensions();
    let g = img
        .pixels()
        .map(|p| ((u32::from(p[0]) * 4899 + u32::from(p[1]) * 9617 + u32::from(p[2]) * 1868 + (1 << 13)) >> 14) as u8)
        .collect();
    (g, w, h)
}

#[derive(serde::Deserialize)]
struct Record {
    image: String,
    cascade: String,
    params: RecordParams,
    rects: Vec<Rect>,
}

#[derive(serde::Deserialize)]
#[serde(rename_all = "camelCase")]
struct RecordParams {
    min_neighbors: u32,
}

fn records(dir: &Path) -> Vec<Record> {
    let text = std::fs::read_to_string(dir.join("faces/opencv_detections.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}


fn matched(of: &[Rect], by: &[Rect], t: f64) -> usize {
    of.iter().filter(|r| by.iter().any(|s| iou(r, s) >= t)).count()
}

fn sorted(mut v: Vec<Rect>) -> Vec<Rect> {
    v.sort_unstable();
    v
}

/// The GPU's raw candidates for an RGB frame and the CPU twin's (on the
/// frame's gray, OpenCV 4's 15-bit conversion), both sorted.
fn gpu_and_twin(
    gpu: &marionette_engine::Gpu,
    gc: &mut GpuCascade,
    c: &Cascade,
    rgb: &image::RgbImage,
    p: &DetectParams,
) -> (Vec<Rect>, Vec<Rect>) {
    let (w, h) = rgb.dimensions();
    let mut g = vec![0u8; (w * h) as usize];
    marionette_engine::pyramid::cpu::rgb_to_gray(rgb.as_raw(), w, h, &mut g).unwrap();
    let gpu_raw = gc.detect_raw_rgb(gpu, rgb.as_raw(), w, h, p).unwrap();
    (sorted(gpu_raw), sorted(cpu::detect_raw(c, &g, w, h, p).unwrap()))
}

fn params() -> DetectParams {
    DetectParams { scale_factor: 1.1, min_neighbors: 0, min_size: (24, 24), max_size: None }
}

#[test]
fn cpu_twin_matches_opencv_on_shared_photos() {
    let Some(dir) = shared_dir() else { return };
    let recs = records(&dir);
    let mut by_cascade: BTreeMap<String, Vec<&Record>> = BTreeMap::new();
    let only = std::env::var("CASCADE_TEST_IMAGE").ok();
    for r in recs.iter().filter(|r| only.as_ref().is_none_or(|o| r.image.contains(o.as_str()))) {
        by_cascade.entry(r.cascade.clone()).or_default().push(r);
    }
    // One thread per cascade (the CPU twin on 26 photos each).
    let failures: Vec<String> = std::thread::scope(|scope| {
        let handles: Vec<_> = by_cascade
            .iter()
            .map(|(name, list)| {
                let dir = dir.clone();
                scope.spawn(move || check_cascade(&dir, name, list))
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    assert!(failures.is_empty(), "{failures:?}");
}

/// Compares one cascade's results on every photo; returns what failed.
fn check_cascade(dir: &Path, name: &str, list: &[&Record]) -> Vec<String> {
    let mut failures = Vec::new();
    let Some(path) = cascade_path(name) else { return failures };
    let c = Cascade::from_file(&path).unwrap();
    // (identical images, ours, theirs, theirs matched by ours, ours matched by theirs) per minNeighbors
    let mut stats: BTreeMap<u32, [usize; 5]> = BTreeMap::new();
    let mut raw_cache: BTreeMap<String, Vec<Rect>> = BTreeMap::new();
    for r in list {
        let raw = raw_cache
            .entry(r.image.clone())
            .or_insert_with(|| {
                let (g, w, h) = gray_of(&dir.join("faces").join(&r.image));
                cpu::detect_raw(&c, &g, w, h, &params()).unwrap()
            })
            .clone();
        let ours = group_rectangles(&raw, r.params.min_neighbors, GROUP_EPS);
        let theirs = &r.rects;
        let t = if r.params.min_neighbors == 0 { 0.9 } else { 0.7 };
        let s = stats.entry(r.params.min_neighbors).or_default();
        let same = sorted(ours.clone()) == sorted(theirs.clone());
        if !same {
            let only_ours: Vec<_> = ours.iter().filter(|x| !theirs.contains(x)).collect();
            let only_theirs: Vec<_> = theirs.iter().filter(|x| !ours.contains(x)).collect();
            eprintln!(
                "{name} {} minNeighbors {}: ours {} opencv {}; only ours {only_ours:?}, only opencv {only_theirs:?}",
                r.image,
                r.params.min_neighbors,
                ours.len(),
                theirs.len()
            );
        }
        s[0] += usize::from(same);
        s[1] += ours.len();
        s[2] += theirs.len();
        s[3] += matched(theirs, &ours, t);
        s[4] += matched(&ours, theirs, t);
    }
    for (mn, s) in &stats {
        let images = list.iter().filter(|r| r.params.min_neighbors == *mn).count();
        eprintln!(
            "{name} minNeighbors {mn}: {}/{images} images identical; ours {} opencv {}; opencv's matched {} ours matched {}",
            s[0], s[1], s[2], s[3], s[4]
        );
        let need = if *mn == 0 { 0.95 } else { 0.97 };
        if (s[3] as f64) < need * s[2] as f64 {
            failures.push(format!("{name} minNeighbors {mn}: OpenCV's rects matched {}/{}", s[3], s[2]));
        }
        if *mn > 0 && (s[4] as f64) < need * s[1] as f64 {
            failures.push(format!("{name} minNeighbors {mn}: our rects matched {}/{}", s[4], s[1]));
        }
    }
    failures
}

#[test]
fn gpu_raw_candidates_equal_cpu_twin() {
    let Some(dir) = shared_dir() else { return };
    let Some(gpu) = test_gpu() else { return };
    // A few photos (lavapipe runs shaders at CPU speed), both cascades,
    // both places the passes read the integral images from.
    let spaces = [IntegralSpace::Storage, IntegralSpace::Tiles];
    for (name, space) in ["haarcascade_frontalface_default.xml", "haarcascade_frontalface_alt2.xml"]
        .into_iter()
        .flat_map(|n| spaces.map(|s| (n, s)))
    {
        let Some(path) = cascade_path(name) else { return };
        let c = Cascade::from_file(&path).unwrap();
        let mut gc = GpuCascade::with_space(gpu, &c, space).unwrap();
        assert_eq!(gc.space(), space);
        let name = format!("{name} ({space:?})");
        {
            let img = "images/grace_hopper.png";
            let (g, w, h) = gray_of(&dir.join("faces").join(img));
            let levels = scale_levels(&c, w, h, &params()).unwrap();
            let layers: Vec<_> = levels.iter().map(|l| cpu::make_layer(&c, &g, w, h, l).unwrap()).collect();
            let gpu_raw = gc.detect_raw_uploaded(gpu, &levels, &layers).unwrap();
            let cpu_raw = cpu::detect_raw(&c, &g, w, h, &params()).unwrap();
            eprintln!("{name} {img}: gpu {} cpu {}", gpu_raw.len(), cpu_raw.len());
            assert_eq!(sorted(gpu_raw), sorted(cpu_raw), "{name} {img}");
        }
        {
            // The whole GPU path: RGB frame -> gray -> pyramid -> integrals ->
            // cascade, against the CPU twin of each step (OpenCV 4's 15-bit gray).
            let img = "images/grace_hopper.png";
            let rgb = image::open(dir.join("faces").join(img)).unwrap().to_rgb8();
            let (w, h) = rgb.dimensions();
            let (gpu_raw, cpu_raw) = gpu_and_twin(gpu, &mut gc, &c, &rgb, &params());
            eprintln!("{name} {img} (GPU pyramid): gpu {} cpu {}", gpu_raw.len(), cpu_raw.len());
            assert!(!cpu_raw.is_empty(), "{name} {img}: candidates on a face photo");
            assert_eq!(gpu_raw, cpu_raw, "{name} {img} (GPU pyramid)");
            let levels = scale_levels(&c, w, h, &params()).unwrap();
            assert_eq!(gc.pyramid().unwrap().levels().len(), levels.len());
            // Both cascades' tiles lie a multiple of 4 columns apart and
            // have no tilted features: the pyramid writes the tiled strips
            // where the device's subgroups are 8 lanes (llvmpipe's).
            let strips = space == IntegralSpace::Tiles && gpu.subgroup_size() == Some(marionette_engine::pyramid::STRIP_WG);
            assert_eq!(gc.pyramid().unwrap().writes_strips(), strips, "{name}");
        }
    }
}

#[test]
fn empty_and_tiny_images_give_no_candidates_and_bad_buffers_errors() {
    let Some(path) = cascade_path("haarcascade_frontalface_default.xml") else { return };
    let c = Cascade::from_file(&path).unwrap();
    assert!(cpu::detect_raw(&c, &[], 0, 0, &params()).unwrap().is_empty());
    assert!(cpu::detect_raw(&c, &[7; 23 * 40], 23, 40, &params()).unwrap().is_empty());
    // A flat image: every window fails the variance test.
    assert!(cpu::detect_raw(&c, &[128; 64 * 64], 64, 64, &params()).unwrap().is_empty());
    assert!(cpu::detect_raw(&c, &[0; 10], 64, 64, &params()).is_err());
    let bad = DetectParams { scale_factor: 1.0, ..params() };
    assert!(cpu::detect_raw(&c, &[0; 64 * 64], 64, 64, &bad).is_err());
}

#[test]
fn gpu_pyramid_with_tilted_and_lbp_cascades_equals_cpu_twin() {
    let Some(dir) = shared_dir() else { return };
    let Some(gpu) = test_gpu() else { return };
    let rgb = image::open(dir.join("faces/images/grace_hopper.png")).unwrap().to_rgb8();
    // The face and its surroundings, small: lavapipe runs shaders at CPU speed.
    let rgb = image::imageops::crop_imm(&rgb, 60, 20, 320, 300).to_image();
    let cascades = [
        ("/usr/share/opencv4/haarcascades", "haarcascade_smile.xml", true),
        ("/usr/share/opencv4/haarcascades", "haarcascade_eye_tree_eyeglasses.xml", true),
        ("/usr/share/opencv4/lbpcascades", "lbpcascade_frontalface_improved.xml", false),
        // A 22-wide window: tiles 106 columns apart, so the tiled columns
        // pass runs a column an invocation (not tile_columns4's four), as on
        // the LBP cascade's layers of step 1 (45-wide window).
        ("/usr/share/opencv4/haarcascades", "haarcascade_upperbody.xml", true),
    ];
    let spaces = [IntegralSpace::Storage, IntegralSpace::Tiles];
    for ((folder, name, tilted), space) in cascades.into_iter().flat_map(|c| spaces.map(|s| (c, s))) {
        let path = Path::new(folder).join(name);
        if !path.is_file() {
            assert!(std::env::var_os("CI").is_none(), "opencv-data must be installed under CI");
            eprintln!("SKIPPED: {name} not installed");
            continue;
        }
        let c = Cascade::from_file(&path).unwrap();
        assert_eq!(c.has_tilted, tilted, "{name}: tilted features");
        assert!(tiles_fit(&c), "{name}: fits a tile");
        let (_, per_layer) = tile_layout(&c, &scale_levels(&c, rgb.width(), rgb.height(), &params()).unwrap());
        // Layers whose tiles lie a multiple of 4 columns apart run
        // tile_columns4, the others tile_columns: both run here.
        let quads = per_layer.iter().filter(|lt| lt.pitch % 4 == 0).count();
        if name.contains("upperbody") || name.contains("lbp") {
            assert!(quads < per_layer.len(), "{name}: layers for tile_columns");
        }
        let mut gc = GpuCascade::with_space(gpu, &c, space).unwrap();
        let name = format!("{name} ({space:?})");
        let p = DetectParams { min_size: (0, 0), ..params() };
        let (gpu_raw, cpu_raw) = gpu_and_twin(gpu, &mut gc, &c, &rgb, &p);
        eprintln!("{name}: gpu {} cpu {}", gpu_raw.len(), cpu_raw.len());
        assert!(!cpu_raw.is_empty(), "{name}: some candidates on a face");
        assert_eq!(gpu_raw, cpu_raw, "{name}");
        // Tilted sums, or strips not a multiple of 4 columns apart: the
        // pyramid leaves row prefixes for the tiled columns pass.
        assert!(!gc.pyramid().unwrap().writes_strips(), "{name}");
    }
}

/// A device without subgroups (`GpuOptions::no_subgroups`): the tiled path
/// keeps the rows and columns passes (the pyramid's strips would scan rows
/// through workgroup memory, slower; tests/pyramid_gpu.rs checks that form),
/// the cooperative phases add their lanes' sums through workgroup memory;
/// the raw candidates are the CPU twin's.
#[test]
fn without_subgroups_the_tiled_path_equals_the_cpu_twin() {
    let Some(dir) = shared_dir() else { return };
    if test_gpu().is_none() {
        return;
    }
    let Some(path) = cascade_path("haarcascade_frontalface_default.xml") else { return };
    let gpu = marionette_engine::Gpu::with_options(&marionette_engine::GpuOptions { no_subgroups: true, ..Default::default() }).unwrap();
    assert_eq!(gpu.subgroup_size(), None);
    let c = Cascade::from_file(&path).unwrap();
    let rgb = image::open(dir.join("faces/images/grace_hopper.png")).unwrap().to_rgb8();
    let rgb = image::imageops::crop_imm(&rgb, 60, 20, 320, 300).to_image();
    let mut gc = GpuCascade::with_space(&gpu, &c, IntegralSpace::Tiles).unwrap();
    let (gpu_raw, cpu_raw) = gpu_and_twin(&gpu, &mut gc, &c, &rgb, &params());
    eprintln!("no subgroups: gpu {} cpu {}", gpu_raw.len(), cpu_raw.len());
    assert!(!cpu_raw.is_empty(), "candidates on the face");
    assert!(!gc.pyramid().unwrap().writes_strips());
    assert_eq!(gpu_raw, cpu_raw);
}

/// Without f64 (`GpuOptions::no_f64`) the variance factor comes from the
/// shader's exact integer search, as on every GPU (lavapipe otherwise
/// takes OpenCV's double formula): the raw candidates are still the CPU
/// twin's, on both places the passes read the integral images from.
#[test]
fn the_integer_variance_factor_that_gpus_run_equals_the_cpu_twin() {
    let Some(dir) = shared_dir() else { return };
    if test_gpu().is_none() {
        return;
    }
    let gpu = marionette_engine::Gpu::with_options(&marionette_engine::GpuOptions { no_f64: true, ..Default::default() }).unwrap();
    assert!(!gpu.device().features().contains(wgpu::Features::SHADER_F64));
    for name in ["haarcascade_frontalface_default.xml", "haarcascade_frontalface_alt2.xml"] {
        let Some(path) = cascade_path(name) else { return };
        let c = Cascade::from_file(&path).unwrap();
        for space in [IntegralSpace::Storage, IntegralSpace::Tiles] {
            let mut gc = GpuCascade::with_space(&gpu, &c, space).unwrap();
            for img in ["images/grace_hopper.png", "images/feat_multi_face.png"] {
                let rgb = image::open(dir.join("faces").join(img)).unwrap().to_rgb8();
                let (gpu_raw, cpu_raw) = gpu_and_twin(&gpu, &mut gc, &c, &rgb, &params());
                eprintln!("no f64, {name} ({space:?}) {img}: gpu {} cpu {}", gpu_raw.len(), cpu_raw.len());
                assert!(!cpu_raw.is_empty(), "{name} {img}: candidates on a face photo");
                assert_eq!(gpu_raw, cpu_raw, "no f64, {name} ({space:?}) {img}");
            }
        }
    }
}

/// A 1920x1080 frame: its integral pyramid (about 91 MiB) needs more than
/// the limits' floor, which the device raises where the adapter allows;
/// the GPU gives the CPU twin's raw candidates there too.
#[test]
fn a_1080p_frame_on_the_gpu_equals_the_cpu_twin() {
    let Some(dir) = shared_dir() else { return };
    let Some(gpu) = test_gpu() else { return };
    let Some(path) = cascade_path("haarcascade_frontalface_default.xml") else { return };
    let c = Cascade::from_file(&path).unwrap();
    let rgb = image::open(dir.join("faces/images/grace_hopper.png")).unwrap().to_rgb8();
    let rgb = image::imageops::resize(&rgb, 1920, 1080, image::imageops::FilterType::Triangle);
    let (w, h) = rgb.dimensions();
    let p = params();
    let levels = scale_levels(&c, w, h, &p).unwrap();
    let words = marionette_engine::cascade::gpu::pack_layout(&c, &levels).1;
    assert!(words * 4 > 64 << 20, "the pyramid is past the floor ({} MiB)", (words * 4) >> 20);
    let mut gc = GpuCascade::new(gpu, &c).unwrap();
    let (gpu_raw, cpu_raw) = gpu_and_twin(gpu, &mut gc, &c, &rgb, &p);
    eprintln!("1920x1080 ({:?}): gpu {} cpu {}", gc.space(), gpu_raw.len(), cpu_raw.len());
    assert!(!cpu_raw.is_empty(), "candidates on the face");
    assert_eq!(gpu_raw, cpu_raw);
}

/// Odd frame sizes (a single window, partial tiles, layers of one row or
/// column of windows): the GPU's raw candidates equal the CPU twin's on
/// both spaces.
#[test]
fn odd_frame_sizes_on_the_gpu_equal_the_cpu_twin() {
    let Some(dir) = shared_dir() else { return };
    let Some(gpu) = test_gpu() else { return };
    let Some(path) = cascade_path("haarcascade_frontalface_default.xml") else { return };
    let c = Cascade::from_file(&path).unwrap();
    let photo = image::open(dir.join("faces/images/grace_hopper.png")).unwrap().to_rgb8();
    let p = DetectParams { min_size: (0, 0), ..params() };
    for space in [IntegralSpace::Storage, IntegralSpace::Tiles] {
        let mut gc = GpuCascade::with_space(gpu, &c, space).unwrap();
        let mut total = 0;
        for (w, h) in [(24, 24), (25, 31), (57, 200), (130, 129), (300, 97), (23, 60)] {
            let rgb = image::imageops::resize(&photo, w, h, image::imageops::FilterType::Triangle);
            let (gpu_raw, cpu_raw) = gpu_and_twin(gpu, &mut gc, &c, &rgb, &p);
            total += cpu_raw.len();
            assert_eq!(gpu_raw, cpu_raw, "{w}x{h} ({space:?})");
        }
        assert!(total > 0, "some candidates among the sizes ({space:?})");
    }
}
