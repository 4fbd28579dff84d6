//! The GPU scale pyramid and integral images == their CPU twins, word for
//! word (gray, and every level's sum, squared and tilted sums of the CPU
//! twin's resized image: the GPU never stores its resized images, it sums
//! each row as it resizes it).
#![expect(clippy::unwrap_used, reason = "test helpers outside #[test] fns unwrap too")]

use marionette_engine::GpuFrame;
use marionette_engine::integral::cpu::{integral, integral_len};
use marionette_engine::pyramid::{IntegralTarget, Pyramid, STRIP_TILE, StripTarget, packed_offsets};
use marionette_engine::pyramid::cpu::{PyramidParams, levels, resize_linear_exact, rgb_to_gray};
use marionette_engine::testing::{shared_dir, test_gpu};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn check(name: &str, rgb: &[u8], w: u32, h: u32, params: &PyramidParams, tilted: bool) -> usize {
    let Some(gpu) = test_gpu() else { return 0 };
    let frame = GpuFrame::new(gpu, w, h).unwrap();
    frame.upload(gpu, rgb).unwrap();
    let lv = levels(w, h, params).unwrap();
    let pyr = Pyramid::new(gpu, w, h, &lv, tilted).unwrap();
    pyr.run(gpu, &frame).unwrap();
    let mut gray = vec![0u8; (w * h) as usize];
    rgb_to_gray(rgb, w, h, &mut gray).unwrap();
    assert_eq!(pyr.read_gray(gpu).unwrap(), gray, "{name}: gray");
    for (l, level) in lv.iter().enumerate() {
        let (lw, lh) = (level.width, level.height);
        let tag = format!("{name} level {l} ({lw}x{lh})");
        let mut img = vec![0u8; (lw * lh) as usize];
        resize_linear_exact(&gray, w, h, &mut img, lw, lh).unwrap();
        let n = integral_len(lw, lh);
        let (mut sum, mut sq, mut ti) = (vec![0u32; n], vec![0u32; n], vec![0u32; n]);
        integral(&img, lw, lh, &mut sum, Some(&mut sq), Some(&mut ti)).unwrap();
        let t = pyr.read_tables(gpu, l).unwrap();
        let (gs, gq, gt) = (t.sum, t.sqsum, t.tilted);
        assert_eq!(gs, sum, "{tag}: sum");
        assert_eq!(gq, sq, "{tag}: sqsum");
        match gt {
            Some(t) => assert_eq!(t, ti, "{tag}: tilted"),
            None => assert!(!tilted, "{tag}: tilted missing"),
        }
    }
    lv.len()
}

#[test]
fn random_images_match_the_twins() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    // A 1x1 window so that even 1-pixel-wide images have levels.
    let tiny = PyramidParams::new(1.3, 1, 1);
    for (w, h) in [(1, 1), (1, 37), (37, 1), (13, 7), (97, 61), (250, 3)] {
        let rgb: Vec<u8> = (0..w * h * 3).map(|_| rng.random()).collect();
        check(&format!("random {w}x{h}"), &rgb, w, h, &tiny, true);
    }
    // Wider than a workgroup's 256 invocations (runs of 2+ pixels per thread).
    let (w, h) = (700, 90);
    let rgb: Vec<u8> = (0..w * h * 3).map(|_| rng.random()).collect();
    let p = PyramidParams { min_width: 30, min_height: 30, ..PyramidParams::new(1.25, 24, 24) };
    let n = check("random 700x90", &rgb, w, h, &p, true);
    assert!(n >= 2, "several levels ({n})");
    check("random 700x90 without tilted", &rgb, w, h, &p, false);
}

#[test]
fn a_shared_photo_matches_the_twins() {
    let Some(dir) = shared_dir() else { return };
    let img = image::open(dir.join("faces/images/grace_hopper.png")).unwrap().to_rgb8();
    let img = image::imageops::crop_imm(&img, 100, 40, 240, 200).to_image();
    let (w, h) = img.dimensions();
    let p = PyramidParams { min_width: 24, min_height: 24, ..PyramidParams::new(1.1, 24, 24) };
    let n = check("grace_hopper crop", img.as_raw(), w, h, &p, true);
    if let Some(gpu) = test_gpu() {
        assert!(n > 10, "{n} levels");
        // Both resize kernels ran: chunks of 4 on the large levels, pixel by
        // pixel on the smallest.
        let pyr = Pyramid::new(gpu, w, h, &levels(w, h, &p).unwrap(), false).unwrap();
        let (wide, rows) = pyr.wide_rows();
        assert!(wide > 0 && wide < rows, "wide rows {wide} of {rows}");
    }
}

/// `resize_strips_*` (a strip target, the cascade's tiled sums) against the
/// twins: every strip word is the sum or squared sum of the CPU twin's
/// resized level at that table column and row, 0 past the table. Strips
/// `pitch` columns apart (128: side by side; 64: every column in two).
fn check_strips(gpu: &marionette_engine::Gpu, name: &str, rgb: &[u8], w: u32, h: u32, params: &PyramidParams, pitch: u32) -> (u32, u32) {
    let frame = GpuFrame::new(gpu, w, h).unwrap();
    frame.upload(gpu, rgb).unwrap();
    let lv = levels(w, h, params).unwrap();
    let tile = STRIP_TILE as usize;
    let mut geometry = Vec::new();
    let mut words = 0u32;
    for l in &lv {
        let n = (l.width + 1).saturating_sub(STRIP_TILE).div_ceil(pitch) + 1;
        // Two rows more than the table: the strips' rows past it stay 0.
        let strip = (l.height + 3) * STRIP_TILE;
        geometry.push([words, strip, pitch, n]);
        words += n * strip;
    }
    let buffer = |label: &str| {
        gpu.device().create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: u64::from(words) * 4,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        })
    };
    let strips = StripTarget { sums: buffer("test sums"), squares: buffer("test squares"), geometry: geometry.clone() };
    let (offsets, ii_words) = packed_offsets(lv.iter().map(|l| (l.width, l.height)), false);
    // The tables' buffer, which a strip target leaves alone.
    let ii = gpu.device().create_buffer(&wgpu::BufferDescriptor {
        label: Some("test ii"),
        size: ii_words.max(1) * 4,
        usage: wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    let target = IntegralTarget { buffer: ii, offsets, columns: false, strips: Some(strips.clone()) };
    let pyr = Pyramid::with_target(gpu, w, h, &lv, target, false).unwrap();
    assert!(pyr.writes_strips());
    pyr.run(gpu, &frame).unwrap();
    let read = |b: &wgpu::Buffer| -> Vec<u32> { bytemuck::pod_collect_to_vec(&gpu.read_buffer(b, 0, u64::from(words) * 4).unwrap()) };
    let (gs, gq) = (read(&strips.sums), read(&strips.squares));
    let mut gray = vec![0u8; (w * h) as usize];
    rgb_to_gray(rgb, w, h, &mut gray).unwrap();
    for (l, (level, &[base, strip, _, n])) in lv.iter().zip(&geometry).enumerate() {
        let (lw, lh) = (level.width, level.height);
        let mut img = vec![0u8; (lw * lh) as usize];
        resize_linear_exact(&gray, w, h, &mut img, lw, lh).unwrap();
        let len = integral_len(lw, lh);
        let (mut sum, mut sq) = (vec![0u32; len], vec![0u32; len]);
        integral(&img, lw, lh, &mut sum, Some(&mut sq), None).unwrap();
        let stride = (lw + 1) as usize;
        for j in 0..n as usize {
            for y in 0..(strip as usize / tile) {
                for c in 0..tile {
                    let x = j * pitch as usize + c;
                    let at = base as usize + j * strip as usize + y * tile + c;
                    let inside = x < stride && y <= lh as usize;
                    let (es, eq) = if inside { (sum[y * stride + x], sq[y * stride + x]) } else { (0, 0) };
                    assert_eq!((gs[at], gq[at]), (es, eq), "{name} level {l} ({lw}x{lh}) strip {j} row {y} column {x}");
                }
            }
        }
    }
    let lay = pyr.wide_rows();
    (lay.0, lay.1)
}

#[test]
fn strips_match_the_twins() {
    let Some(gpu) = test_gpu() else { return };
    // The workgroup-memory form of the lane scan too, on a device without
    // subgroups (on llvmpipe the shared device has them).
    let plain = marionette_engine::Gpu::with_options(&marionette_engine::GpuOptions { no_subgroups: true, ..Default::default() }).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let p = PyramidParams { min_width: 24, min_height: 24, ..PyramidParams::new(1.2, 24, 24) };
    for (w, h) in [(280, 130), (61, 27)] {
        let rgb: Vec<u8> = (0..w * h * 3).map(|_| rng.random()).collect();
        for (g, form) in [(gpu, "subgroups"), (&plain, "workgroup")] {
            for pitch in [128, 64, 104] {
                let (wide, rows) = check_strips(g, &format!("random {w}x{h} ({form}, pitch {pitch})"), &rgb, w, h, &p, pitch);
                if w == 280 {
                    // Both kernels: chunks of 4 on the large levels, pixel
                    // by pixel on the smallest.
                    assert!(wide > 0 && wide < rows, "wide rows {wide} of {rows}");
                }
            }
        }
    }
}

#[test]
fn mismatched_frames_and_empty_pyramids() {
    let Some(gpu) = test_gpu() else { return };
    let p = PyramidParams::new(1.1, 24, 24);
    let lv = levels(64, 48, &p).unwrap();
    let pyr = Pyramid::new(gpu, 64, 48, &lv, false).unwrap();
    let other = GpuFrame::new(gpu, 48, 64).unwrap();
    let mut enc = gpu.device().create_command_encoder(&Default::default());
    assert!(pyr.encode(gpu, &mut enc, &other).is_err(), "a frame of another size is refused");
    // Smaller than the window: no levels, and encoding still works (gray only).
    let none = levels(16, 16, &p).unwrap();
    assert!(none.is_empty());
    let small = Pyramid::new(gpu, 16, 16, &none, true).unwrap();
    let f = GpuFrame::new(gpu, 16, 16).unwrap();
    f.upload(gpu, &[200; 16 * 16 * 3]).unwrap();
    small.run(gpu, &f).unwrap();
    assert_eq!(small.read_gray(gpu).unwrap(), vec![200; 256]);
    assert!(Pyramid::new(gpu, 0, 16, &none, false).is_err());
}
