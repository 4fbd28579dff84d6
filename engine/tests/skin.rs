//! Skin kernel: the CPU twin against plain references, and the GPU against
//! the CPU twin (exact) on random frames, odd sizes and real photos.

use marionette_engine::GpuFrame;
use marionette_engine::skin::{self, HsvBox, Range, Skin, SkinMask, SkinParams, Uniform, cpu};
use marionette_engine::testing::{shared_dir, test_gpu};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_range(rng: &mut ChaCha8Rng) -> Range {
    let a: u8 = rng.random();
    let b: u8 = rng.random();
    // Mostly proper ranges, sometimes empty or full.
    match rng.random_range(0..10) {
        0 => Range::new(a.max(b), a.min(b)),
        1 => Range::FULL,
        _ => Range::new(a.min(b), a.max(b)),
    }
}

fn random_params(rng: &mut ChaCha8Rng) -> SkinParams {
    SkinParams {
        y: random_range(rng),
        cr: random_range(rng),
        cb: random_range(rng),
        hsv: rng.random_bool(0.5).then(|| HsvBox { h: random_range(rng), s: random_range(rng), v: random_range(rng) }),
        morphology: rng.random_bool(0.5),
    }
}

/// Random RGB with skin-coloured blobs so masks have structure, not only noise.
fn random_frame(rng: &mut ChaCha8Rng, w: u32, h: u32) -> Vec<u8> {
    let mut rgb: Vec<u8> = (0..w * h * 3).map(|_| rng.random()).collect();
    for _ in 0..3 {
        let (cx, cy) = (rng.random_range(0..w) as i64, rng.random_range(0..h) as i64);
        let r = rng.random_range(1..=(w.max(h) as i64 / 3).max(2));
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                if (x - cx).pow(2) + (y - cy).pow(2) <= r * r && rng.random_bool(0.9) {
                    let o = ((y * w as i64 + x) * 3) as usize;
                    rgb[o..o + 3].copy_from_slice(&[200, 140, 110]);
                }
            }
        }
    }
    rgb
}

#[test]
fn wgsl_constants_match_rust() {
    let src = skin::SHADER;
    let value = |name: &str| -> i64 {
        let line = src
            .lines()
            .find(|l| l.starts_with(&format!("const {name}:")))
            .unwrap_or_else(|| panic!("skin.wgsl declares no const {name}"));
        let v = line.split('=').nth(1).expect("a value").trim().trim_end_matches(';').trim_end_matches('u');
        v.parse().unwrap_or_else(|_| panic!("const {name}: {v:?}"))
    };
    assert_eq!(value("WORKGROUP"), i64::from(skin::WORKGROUP));
    assert_eq!(value("SHIFT"), i64::from(skin::SHIFT));
    assert_eq!(value("R2Y"), i64::from(skin::R2Y));
    assert_eq!(value("G2Y"), i64::from(skin::G2Y));
    assert_eq!(value("B2Y"), i64::from(skin::B2Y));
    assert_eq!(value("HSV_SHIFT"), i64::from(skin::HSV_SHIFT));
    // The uniform is the WGSL struct, word for word.
    let fields = src.split("struct Params {").nth(1).expect("struct Params").split("};").next().expect("end");
    let n = fields.lines().filter(|l| l.trim().contains(": ") && !l.trim().starts_with("//")).count();
    assert_eq!(n * 4, size_of::<Uniform>());
}

#[test]
fn fixed_point_box_equals_the_plain_box_for_every_colour() {
    let p = SkinParams::default();
    let u = Uniform::new(1, 1, &p);
    let mut skin = 0u32;
    for c in 0u32..1 << 24 {
        let (r, g, b) = ((c >> 16) as u8, (c >> 8) as u8, c as u8);
        let twin = cpu::is_skin(r, g, b, &u);
        assert_eq!(twin, cpu::in_box_reference(r, g, b, &p), "rgb {r} {g} {b}");
        skin += u32::from(twin);
    }
    // The default box is a real fraction of the colour cube.
    assert!(skin > 100_000 && skin < 8_000_000, "{skin}");
}

#[test]
fn fixed_point_box_equals_the_plain_box_for_random_boxes() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..40 {
        let mut p = random_params(&mut rng);
        if rng.random_bool(0.3) {
            // Edge boxes: the ends of the byte range.
            p.cr = Range::new(0, rng.random());
            p.cb = Range::new(rng.random(), 255);
        }
        let u = Uniform::new(1, 1, &p);
        for _ in 0..50_000 {
            let (r, g, b) = (rng.random(), rng.random(), rng.random());
            assert_eq!(cpu::is_skin(r, g, b, &u), cpu::in_box_reference(r, g, b, &p), "rgb {r} {g} {b} {p:?}");
        }
    }
}

#[test]
fn ycrcb_and_hsv_follow_opencv_formulas_on_known_colours() {
    // Values from OpenCV's documented formulas: Y = 0.299 R + 0.587 G + 0.114 B,
    // Cr = (R - Y) 0.713 + 128, Cb = (B - Y) 0.564 + 128; H = 60 deg steps / 2.
    assert_eq!(cpu::ycrcb(0, 0, 0), [0, 128, 128]);
    assert_eq!(cpu::ycrcb(255, 255, 255), [255, 128, 128]);
    assert_eq!(cpu::ycrcb(255, 0, 0), [76, 255, 85]);
    assert_eq!(cpu::hsv(255, 0, 0), [0, 255, 255]);
    assert_eq!(cpu::hsv(0, 255, 0), [60, 255, 255]);
    assert_eq!(cpu::hsv(0, 0, 255), [120, 255, 255]);
    assert_eq!(cpu::hsv(128, 128, 128), [0, 0, 128]);
}

#[test]
fn bit_morphology_equals_naive_open_close() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut sizes: Vec<(u32, u32)> = vec![(1, 1), (1, 9), (9, 1), (2, 2), (31, 17), (32, 16), (33, 33), (64, 5), (95, 40)];
    for _ in 0..30 {
        sizes.push((rng.random_range(1..140), rng.random_range(1..60)));
    }
    for (w, h) in sizes {
        for density in [0.1, 0.5, 0.8, 0.97] {
            let mask: Vec<u8> = (0..w * h).map(|_| if rng.random_bool(density) { 255 } else { 0 }).collect();
            let mut bits = vec![0u32; (skin::words_per_row(w) * h) as usize];
            for y in 0..h {
                for x in 0..w {
                    if mask[(y * w + x) as usize] != 0 {
                        bits[(y * skin::words_per_row(w) + x / 32) as usize] |= 1 << (x % 32);
                    }
                }
            }
            let twin = cpu::expand(&cpu::morph_bits(&bits, w, h), w, h);
            assert_eq!(twin, cpu::open_close_reference(&mask, w, h), "{w}x{h} density {density}");
        }
    }
}

#[expect(clippy::expect_used, reason = "a test helper: failing here fails the test")]
fn gpu_mask(
    gpu: &marionette_engine::Gpu,
    skin: &Skin,
    rgb: &[u8],
    w: u32,
    h: u32,
    p: &SkinParams,
) -> (Vec<u8>, Vec<u32>) {
    let frame = GpuFrame::new(gpu, w, h).expect("frame");
    frame.upload(gpu, rgb).expect("upload");
    let mask = SkinMask::new(gpu, w, h, p).expect("mask");
    skin.run(gpu, &frame, &mask).expect("run");
    (mask.read_mask(gpu).expect("read mask"), mask.read_bits(gpu).expect("read bits"))
}

#[test]
fn gpu_matches_cpu_twin_on_random_frames() {
    let Some(gpu) = test_gpu() else { return };
    let skin = Skin::new(gpu).expect("skin kernels");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut cases: Vec<(u32, u32, SkinParams)> = vec![
        (1, 1, SkinParams::default()),
        (3, 5, SkinParams::default()),
        (7, 3, SkinParams::default().raw()),
        (33, 19, SkinParams::default()),
        (64, 48, SkinParams::default()),
        (97, 61, SkinParams::default()),
        (100, 37, SkinParams::default().raw()),
        (32, 40, SkinParams::default()),
    ];
    for _ in 0..12 {
        let p = random_params(&mut rng);
        cases.push((rng.random_range(1..150), rng.random_range(1..90), p));
    }
    // Widths that are multiples of 16 take the whole-texel kernels
    // (skin_color_quads, skin_color_hsv_quads), the others the word ones;
    // frames over 32 KiB span several rows of the frame texture.
    let hsv = SkinParams {
        hsv: Some(HsvBox { h: Range::new(0, 25), s: Range::new(40, 200), v: Range::new(60, 255) }),
        ..SkinParams::default()
    };
    cases.extend([
        (16, 3, SkinParams::default()),
        (48, 21, hsv),
        (176, 70, SkinParams::default()),
        (176, 70, hsv),
        (200, 64, hsv.raw()),
        (200, 64, SkinParams::default()),
    ]);
    for (w, h, p) in cases {
        let rgb = random_frame(&mut rng, w, h);
        let (bytes, bits) = gpu_mask(gpu, &skin, &rgb, w, h, &p);
        let raw = cpu::color_bits(&rgb, w, h, &p);
        let want_bits = if p.morphology { cpu::morph_bits(&raw, w, h) } else { raw };
        assert_eq!(bits, want_bits, "bits {w}x{h} {p:?}");
        assert_eq!(bytes, cpu::skin_mask(&rgb, w, h, &p), "bytes {w}x{h} {p:?}");
    }
}

/// The skin integral by brute force from the byte mask.
fn naive_integral(mask: &[u8], w: u32, h: u32) -> Vec<u32> {
    let stride = w as usize + 1;
    let mut out = vec![0u32; stride * (h as usize + 1)];
    for y in 0..h as usize {
        for x in 0..w as usize {
            let ones = u32::from(mask[y * w as usize + x] != 0);
            out[(y + 1) * stride + x + 1] = out[y * stride + x + 1] + out[(y + 1) * stride + x] - out[y * stride + x] + ones;
        }
    }
    out
}

#[test]
fn skin_integral_gpu_matches_cpu_twin_and_brute_force() {
    let Some(gpu) = test_gpu() else { return };
    let skin = Skin::new(gpu).expect("skin kernels");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut cases: Vec<(u32, u32, SkinParams)> = vec![
        (1, 1, SkinParams::default()),
        (32, 4, SkinParams::default()),
        (33, 19, SkinParams::default().raw()),
        (64, 48, SkinParams::default()),
        (97, 61, SkinParams::default()),
    ];
    for _ in 0..6 {
        cases.push((rng.random_range(1..150), rng.random_range(1..90), random_params(&mut rng)));
    }
    for (w, h, p) in cases {
        let rgb = random_frame(&mut rng, w, h);
        let frame = GpuFrame::new(gpu, w, h).expect("frame");
        frame.upload(gpu, &rgb).expect("upload");
        let mask = SkinMask::new(gpu, w, h, &p).expect("mask");
        let binding = skin.bind(gpu, &frame, &mask).expect("bind");
        let mut enc = gpu.device().create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            skin.record(&mut pass, &binding);
            skin.record_integral(&mut pass, &binding);
        }
        gpu.queue().submit(Some(enc.finish()));
        let got = mask.read_integral(gpu).expect("read integral");
        let raw = cpu::color_bits(&rgb, w, h, &p);
        let bits = if p.morphology { cpu::morph_bits(&raw, w, h) } else { raw };
        let twin = cpu::integral(&bits, w, h);
        assert_eq!(got, twin, "{w}x{h} {p:?}");
        let bytes = cpu::skin_mask(&rgb, w, h, &p);
        assert_eq!(twin, naive_integral(&bytes, w, h), "{w}x{h} {p:?}");
        assert_eq!(cpu::byte_integral(&bytes, w, h), twin, "{w}x{h} {p:?}");
    }
}

#[test]
fn gpu_matches_cpu_twin_on_real_photos() {
    let Some(gpu) = test_gpu() else { return };
    let Some(shared) = shared_dir() else { return };
    let skin = Skin::new(gpu).expect("skin kernels");
    let dir = shared.join("faces/images");
    let mut paths: Vec<_> = std::fs::read_dir(&dir).expect("faces/images").map(|e| e.expect("entry").path()).collect();
    paths.sort();
    assert!(paths.len() >= 5, "photos in {}", dir.display());
    let hsv = SkinParams {
        hsv: Some(HsvBox { h: Range::new(0, 25), s: Range::new(40, 200), v: Range::new(60, 255) }),
        ..SkinParams::default()
    };
    let mut skin_pixels = 0usize;
    for (i, path) in paths.iter().enumerate() {
        let img = image::open(path).expect("photo").to_rgb8();
        let (w, h) = img.dimensions();
        // Every photo with the default box; a few with --raw and an HSV box too.
        let mut params = vec![SkinParams::default()];
        if i % 5 == 0 {
            params.push(SkinParams::default().raw());
            params.push(hsv);
        }
        for p in params {
            let (bytes, _) = gpu_mask(gpu, &skin, img.as_raw(), w, h, &p);
            let want = cpu::skin_mask(img.as_raw(), w, h, &p);
            let differ = bytes.iter().zip(&want).filter(|(a, b)| a != b).count();
            assert_eq!(differ, 0, "{}: {differ} pixels differ ({p:?})", path.display());
            skin_pixels += bytes.iter().filter(|&&v| v == 255).count();
        }
    }
    assert!(skin_pixels > 10_000, "photos of people have skin: {skin_pixels}");
}

#[test]
fn a_mismatched_frame_is_an_error() {
    let Some(gpu) = test_gpu() else { return };
    let skin = Skin::new(gpu).expect("skin kernels");
    let frame = GpuFrame::new(gpu, 8, 8).expect("frame");
    let mask = SkinMask::new(gpu, 9, 8, &SkinParams::default()).expect("mask");
    let e = skin.bind(gpu, &frame, &mask).expect_err("sizes differ");
    assert!(e.to_string().contains("8x8") && e.to_string().contains("9x8"), "{e}");
}

#[test]
fn ranges_parse_as_min_colon_max() {
    assert_eq!("133:173".parse::<Range>().expect("ok"), Range::new(133, 173));
    assert_eq!(" 0 : 255 ".parse::<Range>().expect("ok"), Range::FULL);
    for bad in ["", "133", "173:133", "0:256", "a:b", "-1:3"] {
        assert!(bad.parse::<Range>().is_err(), "{bad:?}");
    }
}
