//! Back-projection and CAMshift: GPU kernels against their CPU twins
//! (exact), the HSV conversion against OpenCV values, and CAMshift on a
//! drawn blob against the blob's true centre, size and angle.
#![expect(clippy::unwrap_used, reason = "test helpers: a failing step fails the test")]

use marionette_engine::backproject::{cpu as bp, BackProjection, BackProjector, GridCount, HistParams, HsModel, TableSpace};
use marionette_engine::camshift::{cpu as cs, CamShift, Criteria, Job, Window};
use marionette_engine::cells::{cpu as cells_cpu, Cells, GridShape};
use marionette_engine::testing::{shared_dir, test_gpu};
use marionette_engine::{Gpu, GpuFrame};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// (R, G, B) -> (H, S, V) as `cv2.cvtColor(..., cv2.COLOR_RGB2HSV)` of
/// OpenCV 4.14 prints them (computed once with pip's opencv-python-headless).
const OPENCV_HSV: &[([u8; 3], [u8; 3])] = &[
    ([0, 0, 0], [0, 0, 0]),
    ([255, 255, 255], [0, 0, 255]),
    ([255, 0, 0], [0, 255, 255]),
    ([0, 255, 0], [60, 255, 255]),
    ([0, 0, 255], [120, 255, 255]),
    ([224, 172, 105], [17, 135, 224]),
    ([10, 200, 31], [63, 242, 200]),
    ([200, 10, 31], [177, 242, 200]),
    ([1, 2, 3], [105, 170, 3]),
    ([128, 127, 127], [0, 2, 128]),
    ([37, 90, 211], [111, 210, 211]),
    ([250, 3, 251], [150, 252, 251]),
];

#[test]
fn hsv_matches_opencv() {
    for &(rgb, want) in OPENCV_HSV {
        assert_eq!(bp::rgb_to_hsv(rgb[0], rgb[1], rgb[2]), want, "rgb {rgb:?}");
    }
}

fn random_rgb(rng: &mut ChaCha8Rng, n: usize) -> Vec<u8> {
    // Mix uniform noise with skin-like tones so the model has mass.
    (0..n)
        .flat_map(|_| {
            if rng.random_bool(0.5) {
                [rng.random(), rng.random(), rng.random()]
            } else {
                let r: u8 = rng.random_range(150..=255);
                [r, r.saturating_sub(rng.random_range(30..80)), r.saturating_sub(rng.random_range(60..140))]
            }
        })
        .collect()
}

fn upload_mask(gpu: &Gpu, mask: &[u8]) -> wgpu::Buffer {
    let mut bytes = mask.to_vec();
    bytes.resize(mask.len().div_ceil(4) * 4, 0);
    let buf = gpu.device().create_buffer(&wgpu::BufferDescriptor {
        label: Some("test mask"),
        size: bytes.len() as u64,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    gpu.queue().write_buffer(&buf, 0, &bytes);
    buf
}

/// Histogram (GPU vs CPU), model, back-projection (GPU vs CPU) of one
/// frame, with the tables in either buffer space.
fn check_frame(gpu: &Gpu, rgb: &[u8], w: u32, h: u32, region: Window, mask: Option<&[u8]>, params: HistParams) -> Vec<u8> {
    let want = check_frame_in(gpu, rgb, w, h, region, mask, params, TableSpace::Uniform);
    assert_eq!(check_frame_in(gpu, rgb, w, h, region, mask, params, TableSpace::Storage), want);
    want
}

#[expect(clippy::too_many_arguments, reason = "a test helper")]
fn check_frame_in(
    gpu: &Gpu,
    rgb: &[u8],
    w: u32,
    h: u32,
    region: Window,
    mask: Option<&[u8]>,
    params: HistParams,
    space: TableSpace,
) -> Vec<u8> {
    let frame = GpuFrame::new(gpu, w, h).unwrap();
    frame.upload(gpu, rgb).unwrap();
    let mask_buf = mask.map(|m| upload_mask(gpu, m));
    let mut proj = BackProjector::with_space(gpu, params, space).unwrap();
    let gpu_counts = proj.histogram(gpu, &frame, mask_buf.as_ref(), region).unwrap();
    let cpu_counts = bp::histogram(rgb, w, h, region, mask, &params).unwrap();
    assert_eq!(gpu_counts, cpu_counts, "histogram counts");
    assert!(cpu_counts.iter().any(|&c| c > 0), "the region has mass");
    let model = HsModel::from_counts(params, cpu_counts).unwrap();
    assert_eq!(*model.prob.iter().max().unwrap(), 255, "min-max normalised");
    proj.set_model(gpu, model.clone()).unwrap();
    let out = BackProjection::new(gpu, w, h).unwrap();
    proj.run(gpu, &frame, mask_buf.as_ref(), &out).unwrap();
    let got = out.read(gpu).unwrap();
    let want = bp::back_project(rgb, w, h, &model, mask).unwrap();
    assert_eq!(got.len(), want.len());
    let bad = got.iter().zip(&want).position(|(a, b)| a != b);
    assert_eq!(bad, None, "first differing pixel of {w}x{h}");
    assert!(want.iter().any(|&p| p > 0), "something is back-projected");
    want
}

#[test]
fn gpu_back_projection_is_the_cpu_twin_on_random_frames() {
    let Some(gpu) = test_gpu() else { return };
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    // Odd sizes: the pixel count is not a multiple of 4 (partial last word).
    for &(w, h) in &[(67u32, 45u32), (64, 48), (13, 7)] {
        let rgb = random_rgb(&mut rng, (w * h) as usize);
        let mask: Vec<u8> = (0..w * h).map(|_| if rng.random_bool(0.7) { 255 } else { 0 }).collect();
        let region = Window::new(w as i32 / 4, h as i32 / 4, w as i32 / 2, h as i32 / 2);
        let params = HistParams::default();
        check_frame(gpu, &rgb, w, h, region, None, params);
        let masked = check_frame(gpu, &rgb, w, h, region, Some(&mask), params);
        assert!(masked.iter().zip(&mask).all(|(&p, &m)| m != 0 || p == 0), "mask applied");
        let odd = HistParams { hue_bins: 16, sat_bins: 7, smin: 0, vmin: 0, vmax: 255 };
        // A region that sticks out of the frame is clipped.
        check_frame(gpu, &rgb, w, h, Window::new(-5, -5, w as i32, h as i32 + 20), None, odd);
    }
}

#[test]
fn gpu_hsv_is_exact_for_every_value_and_spread() {
    // Every (max, max - min) pair in each hue sector, so the shader's
    // in-place division tables are checked entry by entry.
    let Some(gpu) = test_gpu() else { return };
    let (w, h) = (256u32, 256u32);
    for order in [[0usize, 1, 2], [1, 2, 0], [2, 0, 1], [1, 0, 2]] {
        let mut rgb = Vec::with_capacity((w * h * 3) as usize);
        for y in 0..h {
            for x in 0..w {
                let (v, lo) = (x.max(y) as u8, x.min(y) as u8);
                let c = [v, lo, lo + (v - lo) / 3];
                rgb.extend(order.iter().map(|&k| c[k]));
            }
        }
        let params = HistParams { hue_bins: 180, sat_bins: 256, smin: 0, vmin: 0, vmax: 255 };
        check_frame(gpu, &rgb, w, h, Window::new(0, 0, w as i32, h as i32), None, params);
    }
}

fn load_photo(name: &str) -> Option<(Vec<u8>, u32, u32)> {
    let dir = shared_dir()?;
    let img = image::open(dir.join("faces/images").join(name)).unwrap().to_rgb8();
    let (w, h) = img.dimensions();
    Some((img.into_raw(), w, h))
}

fn upload_prob(gpu: &Gpu, prob: &[u8], w: u32, h: u32) -> BackProjection {
    let out = BackProjection::new(gpu, w, h).unwrap();
    let mut bytes = prob.to_vec();
    bytes.resize(prob.len().div_ceil(4) * 4, 0);
    gpu.queue().write_buffer(out.buffer(), 0, &bytes);
    out
}

fn check_jobs(gpu: &Gpu, kernel: &CamShift, out: &BackProjection, prob: &[u8], jobs: &[Job]) {
    let (w, h) = (out.width(), out.height());
    let got = kernel.run(gpu, out, jobs).unwrap();
    for (job, g) in jobs.iter().zip(&got) {
        let want = cs::run_job(prob, w, h, job).unwrap();
        assert_eq!(*g, want, "job {job:?} on {w}x{h}");
    }
}

#[test]
fn shared_photo_back_projection_and_camshift_match_the_twin() {
    let Some(gpu) = test_gpu() else { return };
    let Some((rgb, w, h)) = load_photo("grace_hopper.png") else { return };
    // The face of grace_hopper.png is around the upper middle of the picture.
    let face = Window::new(w as i32 * 3 / 10, h as i32 / 6, w as i32 * 2 / 5, h as i32 * 2 / 5);
    let prob = check_frame(gpu, &rgb, w, h, face, None, HistParams::default());
    let out = upload_prob(gpu, &prob, w, h);
    let kernel = CamShift::new(gpu, 8).unwrap();
    let c = Criteria::default();
    let jobs = [
        Job::CamShift(face, c),
        Job::CamShift(Window::new(10, 10, 60, 60), c),
        Job::CamShift(Window::new(w as i32 - 30, h as i32 - 30, 80, 80), Criteria { max_iter: 30, epsilon: 0.5 }),
        Job::MeanShift(face, c),
        Job::Moments(face),
        Job::Moments(Window::new(0, 0, w as i32, h as i32)),
    ];
    check_jobs(gpu, &kernel, &out, &prob, &jobs);
}

#[test]
fn gpu_moments_and_camshift_are_the_cpu_twin_on_random_images() {
    let Some(gpu) = test_gpu() else { return };
    for lanes in [16, 32, 64] {
        moments_and_camshift_on_random_images(gpu, &CamShift::with_lanes(gpu, 16, lanes).unwrap());
    }
    assert!(CamShift::with_lanes(gpu, 1, 24).is_err(), "16, 32 or 64 lanes a job");
}

fn moments_and_camshift_on_random_images(gpu: &Gpu, kernel: &CamShift) {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for &(w, h) in &[(97u32, 61u32), (640, 480)] {
        // Blobs on noise, so mean-shift has somewhere to go.
        let mut prob: Vec<u8> = (0..w * h).map(|_| rng.random_range(0..40)).collect();
        for _ in 0..3 {
            let (cx, cy, r) = (rng.random_range(0..w) as i32, rng.random_range(0..h) as i32, rng.random_range(5..30));
            for y in (cy - r).max(0)..(cy + r).min(h as i32) {
                for x in (cx - r).max(0)..(cx + r).min(w as i32) {
                    if (x - cx).pow(2) + (y - cy).pow(2) < r * r {
                        prob[(y as u32 * w + x as u32) as usize] = rng.random_range(180..=255);
                    }
                }
            }
        }
        let out = upload_prob(gpu, &prob, w, h);
        let mut jobs = vec![
            // The whole image: m20 and m02 need more than 32 bits.
            Job::Moments(Window::new(0, 0, w as i32, h as i32)),
            Job::Moments(Window::new(-20, -20, 30, 30)),
            Job::Moments(Window::new(w as i32 + 5, 0, 10, 10)),
            Job::MeanShift(Window::new(-50, -50, 10, 10), Criteria::default()),
            Job::CamShift(Window::new(w as i32 - 3, h as i32 - 3, 40, 40), Criteria::default()),
        ];
        for _ in 0..11 {
            let win = Window::new(
                rng.random_range(-20..w as i32),
                rng.random_range(-20..h as i32),
                rng.random_range(1..w as i32 / 2),
                rng.random_range(1..h as i32 / 2),
            );
            let c = Criteria { max_iter: rng.random_range(1..20), epsilon: rng.random_range(0.0..3.0) };
            jobs.push(match rng.random_range(0..3) {
                0 => Job::Moments(win),
                1 => Job::MeanShift(win, c),
                _ => Job::CamShift(win, c),
            });
        }
        check_jobs(gpu, kernel, &out, &prob, &jobs);
        let whole = cs::moments(&prob, w, h, Window::new(0, 0, w as i32, h as i32)).unwrap();
        if w >= 640 {
            assert!(whole.m20 > u64::from(u32::MAX), "the carry path is exercised");
        }
    }
}

/// Jobs with an excluded rectangle equal the CPU twin on a copy of the
/// back-projection with that rectangle cleared, for rectangles inside,
/// across and outside the windows and the frame.
#[test]
fn excluded_rectangles_read_as_cleared() {
    let Some(gpu) = test_gpu() else { return };
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let kernel = CamShift::new(gpu, 16).unwrap();
    for &(w, h) in &[(97u32, 61u32), (160, 120), (13, 9)] {
        let prob: Vec<u8> = (0..w * h).map(|_| if rng.random_bool(0.3) { rng.random_range(100..=255) } else { rng.random_range(0..30) }).collect();
        let out = upload_prob(gpu, &prob, w, h);
        let mut jobs = Vec::new();
        let mut excluded = Vec::new();
        for k in 0..16 {
            let win = Window::new(
                rng.random_range(-10..w as i32),
                rng.random_range(-10..h as i32),
                rng.random_range(1..w as i32),
                rng.random_range(1..h as i32),
            );
            let c = Criteria { max_iter: rng.random_range(1..12), epsilon: rng.random_range(0.0..2.0) };
            jobs.push(match k % 3 {
                0 => Job::Moments(win),
                1 => Job::MeanShift(win, c),
                _ => Job::CamShift(win, c),
            });
            excluded.push((k % 4 != 3).then(|| {
                Window::new(
                    rng.random_range(-20..w as i32 + 5),
                    rng.random_range(-20..h as i32 + 5),
                    rng.random_range(0..w as i32),
                    rng.random_range(0..h as i32),
                )
            }));
        }
        let mut enc = gpu.device().create_command_encoder(&Default::default());
        kernel.encode_excluding(gpu, &mut enc, &out, &jobs, &excluded).unwrap();
        gpu.queue().submit(Some(enc.finish()));
        let got = kernel.read(gpu, &out, &jobs).unwrap();
        for ((job, ex), g) in jobs.iter().zip(&excluded).zip(&got) {
            let mut cleared = prob.clone();
            if let Some(e) = ex {
                marionette_engine::cells::cpu::clear_rects(&mut cleared, w, &[[e.x, e.y, e.width, e.height]]);
            }
            assert_eq!(*g, cs::run_job(&cleared, w, h, job).unwrap(), "job {job:?} excluding {ex:?} on {w}x{h}");
        }
    }
    let mut enc = gpu.device().create_command_encoder(&Default::default());
    let out = upload_prob(gpu, &[0; 16], 4, 4);
    let err = kernel.encode_excluding(gpu, &mut enc, &out, &[Job::Moments(Window::new(0, 0, 4, 4))], &[None, None]);
    assert!(err.is_err(), "one excluded rectangle per job, or none");
}

/// A skin-coloured filled ellipse on a blue-grey background.
fn draw_ellipse(w: u32, h: u32, c: [f64; 2], axes: [f64; 2], angle_deg: f64) -> Vec<u8> {
    let (s, co) = angle_deg.to_radians().sin_cos();
    let mut rgb = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = (x as f64 - c[0], y as f64 - c[1]);
            let (u, v) = (dx * co + dy * s, -dx * s + dy * co);
            let inside = (u / axes[0]).powi(2) + (v / axes[1]).powi(2) <= 1.0;
            rgb.extend_from_slice(if inside { &[224, 172, 125] } else { &[70, 90, 120] });
        }
    }
    rgb
}

#[test]
fn camshift_converges_onto_a_drawn_blob() {
    let Some(gpu) = test_gpu() else { return };
    let (w, h) = (160u32, 120u32);
    let kernel = CamShift::new(gpu, 2).unwrap();
    for &(cx, cy, a, b, angle) in &[(90.0, 60.0, 30.0, 15.0, 30.0), (70.0, 55.0, 25.0, 12.0, 120.0)] {
        let rgb = draw_ellipse(w, h, [cx, cy], [a, b], angle);
        let region = Window::new(cx as i32 - 8, cy as i32 - 8, 16, 16);
        let prob = check_frame(gpu, &rgb, w, h, region, None, HistParams::default());
        let out = upload_prob(gpu, &prob, w, h);
        // Start off-centre, overlapping the blob.
        let mut win = Window::new(cx as i32 - 30, cy as i32 - 5, 30, 30);
        let mut last = None;
        for _ in 0..5 {
            let got = kernel.run(gpu, &out, &[Job::CamShift(win, Criteria::default())]).unwrap()[0];
            assert_eq!(got, cs::cam_shift(&prob, w, h, win, &Criteria::default()).unwrap());
            win = got.next_window;
            last = got.rotated;
        }
        let r = last.expect("the blob has mass");
        // Centre: the box centre is the integer window's centre (within 1 px).
        assert!((f64::from(r.center[0]) - cx).abs() <= 1.0, "centre x {r:?}");
        assert!((f64::from(r.center[1]) - cy).abs() <= 1.0, "centre y {r:?}");
        // Size: 4 standard deviations of a uniform ellipse = its full axes.
        assert!((f64::from(r.height) - 2.0 * a).abs() <= 2.0, "major axis {r:?}");
        assert!((f64::from(r.width) - 2.0 * b).abs() <= 2.0, "minor axis {r:?}");
        // OpenCV's angle: the major axis at `angle` from x gives 90 + angle (mod 180).
        let want = (90.0 + angle) % 180.0;
        let d = (f64::from(r.angle) - want).abs();
        assert!(d.min(180.0 - d) <= 2.0, "angle {} want {want}", r.angle);
    }
}

#[test]
fn both_table_spaces_validate() {
    for space in [TableSpace::Uniform, TableSpace::Storage] {
        let src = space.shader().unwrap();
        let module = naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{space:?}: {}", e.emit_to_string(&src)));
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::default())
            .validate(&module)
            .unwrap_or_else(|e| panic!("{space:?}: {}", e.emit_to_string(&src)));
    }
}

#[test]
fn the_bit_mask_path_is_the_byte_mask_path() {
    let Some(gpu) = test_gpu() else { return };
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for &(w, h) in &[(68u32, 45u32), (64, 48), (100, 7), (4, 3)] {
        let rgb = random_rgb(&mut rng, (w * h) as usize);
        // Bits in the skin kernel's layout (rows of ceil(w / 32) words),
        // mostly empty words as in a real frame; the padding bits past a
        // row's end are set now and then too, and must change nothing.
        let wpr = w.div_ceil(32);
        let mut bits = vec![0u32; (wpr * h) as usize];
        for (i, b) in bits.iter_mut().enumerate() {
            if rng.random_bool(if w * h < 256 { 1.0 } else { 0.3 }) {
                let valid = (w - 32 * (i as u32 % wpr)).min(32);
                let padding = rng.random_bool(0.5);
                *b = rng.random::<u32>() & if valid == 32 || padding { u32::MAX } else { (1 << valid) - 1 };
            }
        }
        let mask: Vec<u8> =
            (0..w * h).map(|p| if bits[((p / w) * wpr + (p % w) / 32) as usize] >> (p % w % 32) & 1 != 0 { 255 } else { 0 }).collect();
        let params = HistParams::default();
        let frame = GpuFrame::new(gpu, w, h).unwrap();
        frame.upload(gpu, &rgb).unwrap();
        let mut proj = BackProjector::new(gpu, params).unwrap();
        let counts = bp::histogram(&rgb, w, h, Window::new(0, 0, w as i32, h as i32), None, &params).unwrap();
        let model = HsModel::from_counts(params, counts).unwrap();
        proj.set_model(gpu, model.clone()).unwrap();
        let bits_buf = gpu.device().create_buffer(&wgpu::BufferDescriptor {
            label: Some("test bits"),
            size: (bits.len() * 4) as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        gpu.queue().write_buffer(&bits_buf, 0, bytemuck::cast_slice(&bits));
        let out = BackProjection::new(gpu, w, h).unwrap();
        // Stale values in `out` must not survive: fill it through the byte path first.
        proj.run(gpu, &frame, None, &out).unwrap();
        let mut enc = gpu.device().create_command_encoder(&Default::default());
        proj.encode_bits(gpu, &mut enc, &frame, &bits_buf, &out).unwrap();
        gpu.queue().submit(Some(enc.finish()));
        let got = out.read(gpu).unwrap();
        let want = bp::back_project(&rgb, w, h, &model, Some(&mask)).unwrap();
        assert_eq!(got, want, "{w}x{h}");
        assert!(want.iter().any(|&p| p > 0), "{w}x{h}: something is back-projected");
        // With the occupancy grid in the same pass: the grid of a copy with
        // the excluded rectangle cleared, for no rectangle, one inside and
        // one across the frame's corner.
        let shape = GridShape::new(w, h, 4).unwrap();
        let grid = Cells::new(gpu, shape, 32).unwrap();
        let inside = Window::new(w as i32 / 4, h as i32 / 4, w as i32 / 2 + 1, h as i32 / 2 + 1);
        for excluded in [None, Some(inside), Some(Window::new(-3, h as i32 - 2, 9, 7))] {
            proj.run(gpu, &frame, None, &out).unwrap();
            let mut enc = gpu.device().create_command_encoder(&Default::default());
            proj.encode_bits_grid(gpu, &mut enc, &frame, &bits_buf, &out, GridCount { cells: &grid, excluded }).unwrap();
            gpu.queue().submit(Some(enc.finish()));
            let counts = grid.read(gpu).unwrap();
            assert_eq!(out.read(gpu).unwrap(), want, "{w}x{h} with the grid");
            let mut cleared = want.clone();
            if let Some(e) = excluded {
                cells_cpu::clear_rects(&mut cleared, w, &[[e.x, e.y, e.width, e.height]]);
            }
            let mut expect = vec![0; shape.len()];
            cells_cpu::count_cells(&cleared, shape, 32, &mut expect).unwrap();
            assert_eq!(counts, expect, "{w}x{h} grid excluding {excluded:?}");
        }
        let coarse = Cells::new(gpu, GridShape::new(w, h, 8).unwrap(), 32).unwrap();
        let mut enc = gpu.device().create_command_encoder(&Default::default());
        assert!(proj.encode_bits_grid(gpu, &mut enc, &frame, &bits_buf, &out, GridCount { cells: &coarse, excluded: None }).is_err(), "cells of 4 only");
    }
    // Widths that are not a multiple of 4 are refused with a reason.
    let frame = GpuFrame::new(gpu, 6, 2).unwrap();
    let mut proj = BackProjector::new(gpu, HistParams::default()).unwrap();
    let rgb = random_rgb(&mut rng, 12);
    proj.set_model(gpu, HsModel::from_counts(HistParams::default(), bp::histogram(&rgb, 6, 2, Window::new(0, 0, 6, 2), None, &HistParams::default()).unwrap()).unwrap()).unwrap();
    frame.upload(gpu, &rgb).unwrap();
    let out = BackProjection::new(gpu, 6, 2).unwrap();
    let buf = gpu.device().create_buffer(&wgpu::BufferDescriptor { label: None, size: 16, usage: wgpu::BufferUsages::STORAGE, mapped_at_creation: false });
    let mut enc = gpu.device().create_command_encoder(&Default::default());
    let err = proj.encode_bits(gpu, &mut enc, &frame, &buf, &out).unwrap_err();
    assert!(err.to_string().contains("multiple of 4"), "{err}");
}

/// A frame holding `rgb` and a projector with the model of the whole frame.
fn frame_and_projector(gpu: &Gpu, rgb: &[u8], w: u32, h: u32) -> (GpuFrame, BackProjector, HsModel) {
    let hist = HistParams::default();
    let frame = GpuFrame::new(gpu, w, h).unwrap();
    frame.upload(gpu, rgb).unwrap();
    let mut proj = BackProjector::new(gpu, hist).unwrap();
    let model = HsModel::from_counts(hist, bp::histogram(rgb, w, h, Window::new(0, 0, w as i32, h as i32), None, &hist).unwrap()).unwrap();
    proj.set_model(gpu, model.clone()).unwrap();
    (frame, proj, model)
}

/// The back-projection with the skin test in the pass equals, image and
/// grid, the CPU twins composed (skin colour box without morphology, then
/// the back-projection under it, then the grid of a face-cleared copy), and
/// the GPU's two-step path (the skin kernel's raw bits, then
/// `encode_bits_grid`).
#[test]
fn skin_grid_pass_matches_skin_then_bits_grid() {
    use marionette_engine::skin::{Range, Skin, SkinMask, SkinParams};
    let Some(gpu) = test_gpu() else { return };
    let gpu = &gpu;
    let skin = Skin::new(gpu).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(29);
    let narrow = SkinParams { y: Range::new(60, 230), cr: Range::new(138, 165), ..SkinParams::default() };
    for &(w, h, params) in &[(64u32, 48u32, SkinParams::default()), (48, 7, SkinParams::default()), (80, 33, narrow), (16, 1, SkinParams::default())] {
        let rgb = random_rgb(&mut rng, (w * h) as usize);
        let (frame, proj, model) = frame_and_projector(gpu, &rgb, w, h);
        let want = bp::back_project_skin(&rgb, w, h, &model, &params).unwrap();
        assert!(want.iter().any(|&p| p > 0), "{w}x{h}: something is back-projected");
        assert!(want.contains(&0), "{w}x{h}: something is not skin");
        let shape = GridShape::new(w, h, 4).unwrap();
        let grid = Cells::new(gpu, shape, 32).unwrap();
        let two_step_grid = Cells::new(gpu, shape, 32).unwrap();
        let mask = SkinMask::new(gpu, w, h, &params.raw()).unwrap();
        let binding = skin.bind(gpu, &frame, &mask).unwrap();
        let out = BackProjection::new(gpu, w, h).unwrap();
        let two_step = BackProjection::new(gpu, w, h).unwrap();
        for excluded in [None, Some(Window::new(w as i32 / 4, h as i32 / 4, w as i32 / 2 + 1, h as i32 / 2 + 1))] {
            // Stale values in `out` must not survive.
            proj.run(gpu, &frame, None, &out).unwrap();
            let mut enc = gpu.device().create_command_encoder(&Default::default());
            proj.encode_skin_grid(gpu, &mut enc, &frame, &params, &out, GridCount { cells: &grid, excluded }).unwrap();
            {
                let mut pass = enc.begin_compute_pass(&Default::default());
                skin.record(&mut pass, &binding);
            }
            proj.encode_bits_grid(gpu, &mut enc, &frame, mask.mask_bits(), &two_step, GridCount { cells: &two_step_grid, excluded }).unwrap();
            gpu.queue().submit(Some(enc.finish()));
            let mut cleared = want.clone();
            if let Some(e) = excluded {
                cells_cpu::clear_rects(&mut cleared, w, &[[e.x, e.y, e.width, e.height]]);
            }
            let mut expect = vec![0; shape.len()];
            cells_cpu::count_cells(&cleared, shape, 32, &mut expect).unwrap();
            assert_eq!(out.read(gpu).unwrap(), want, "{w}x{h} {params:?}: in-place skin test vs the CPU twins");
            assert_eq!(grid.read(gpu).unwrap(), expect, "{w}x{h} grid excluding {excluded:?}");
            assert_eq!(two_step.read(gpu).unwrap(), want, "{w}x{h}: the two-step GPU path");
            assert_eq!(two_step_grid.read(gpu).unwrap(), expect, "{w}x{h}: the two-step grid");
        }
    }
    // Refused with a reason: a width that is not a multiple of 16, an HSV box.
    let rgb = random_rgb(&mut rng, 40 * 2);
    let (frame, proj, _) = frame_and_projector(gpu, &rgb, 40, 2);
    let out = BackProjection::new(gpu, 40, 2).unwrap();
    let grid = Cells::new(gpu, GridShape::new(40, 2, 4).unwrap(), 32).unwrap();
    let mut enc = gpu.device().create_command_encoder(&Default::default());
    let err = proj.encode_skin_grid(gpu, &mut enc, &frame, &SkinParams::default(), &out, GridCount { cells: &grid, excluded: None }).unwrap_err();
    assert!(err.to_string().contains("multiple of 16"), "{err}");
    let hsv = SkinParams { hsv: Some(Default::default()), ..SkinParams::default() };
    let err = proj.encode_skin_grid(gpu, &mut enc, &frame, &hsv, &out, GridCount { cells: &grid, excluded: None }).unwrap_err();
    assert!(err.to_string().contains("HSV"), "{err}");
}

/// Regions of interest: every back-projection path (in-place skin test,
/// bit mask with the grid, byte mask) gives the whole-frame result with the
/// pixels outside the regions zeroed (`cpu::clear_outside`), and its grid
/// counts only what is left, once where regions overlap.
#[test]
fn regions_of_interest_match_the_twin() {
    use marionette_engine::skin::{Skin, SkinMask, SkinParams};
    let Some(gpu) = test_gpu() else { return };
    let gpu = &gpu;
    let skin = Skin::new(gpu).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    for &(w, h) in &[(80u32, 33u32), (112, 40), (68, 45), (62, 9)] {
        let rgb = random_rgb(&mut rng, (w * h) as usize);
        let (frame, mut proj, model) = frame_and_projector(gpu, &rgb, w, h);
        let params = SkinParams::default().raw();
        let mask = SkinMask::new(gpu, w, h, &params).unwrap();
        skin.run(gpu, &frame, &mask).unwrap();
        let whole = bp::back_project_skin(&rgb, w, h, &model, &params).unwrap();
        let (wi, hi) = (w as i32, h as i32);
        // One inside, one across the right edge overlapping it, one across
        // the top-left corner; then one region, and one wholly outside.
        let sets = [
            vec![Window::new(5, 3, 41, 11), Window::new(wi - 43, 6, 60, 9), Window::new(-4, -2, 9, 6)],
            vec![Window::new(wi / 2, hi / 3, 17, hi / 2)],
            vec![Window::new(wi + 5, 0, 10, 10), Window::new(3, 2, 33, hi - 4)],
        ];
        for regions in &sets {
            proj.set_regions(regions).unwrap();
            let mut want = whole.clone();
            bp::clear_outside(&mut want, w, regions);
            assert!(want.iter().any(|&p| p > 0) && want != whole, "{w}x{h}: the regions keep some skin and drop some");
            let excluded = Some(Window::new(wi / 3, 0, 7, hi));
            let mut cleared = want.clone();
            cells_cpu::clear_rects(&mut cleared, w, &[[wi / 3, 0, 7, hi]]);
            let shape = GridShape::new(w, h, 4).unwrap();
            let mut expect = vec![0; shape.len()];
            cells_cpu::count_cells(&cleared, shape, 32, &mut expect).unwrap();
            let grid = Cells::new(gpu, shape, 32).unwrap();
            let out = BackProjection::new(gpu, w, h).unwrap();
            let mut paths = vec!["byte mask"];
            if w.is_multiple_of(4) {
                paths.push("bit mask + grid");
            }
            if w.is_multiple_of(16) {
                paths.push("skin test + grid");
            }
            for path in paths {
                let mut enc = gpu.device().create_command_encoder(&Default::default());
                let with_grid = match path {
                    "byte mask" => {
                        proj.encode(gpu, &mut enc, &frame, Some(mask.buffer()), &out).unwrap();
                        false
                    }
                    "bit mask + grid" => {
                        proj.encode_bits_grid(gpu, &mut enc, &frame, mask.mask_bits(), &out, GridCount { cells: &grid, excluded }).unwrap();
                        true
                    }
                    _ => {
                        proj.encode_skin_grid(gpu, &mut enc, &frame, &params, &out, GridCount { cells: &grid, excluded }).unwrap();
                        true
                    }
                };
                gpu.queue().submit(Some(enc.finish()));
                assert_eq!(out.read(gpu).unwrap(), want, "{w}x{h}, {path}, {regions:?}");
                if with_grid {
                    assert_eq!(grid.read(gpu).unwrap(), expect, "{w}x{h}, {path}: grid, {regions:?}");
                }
            }
        }
        // No regions again: the whole frame.
        proj.set_regions(&[]).unwrap();
        let out = BackProjection::new(gpu, w, h).unwrap();
        proj.run(gpu, &frame, Some(mask.buffer()), &out).unwrap();
        assert_eq!(out.read(gpu).unwrap(), whole, "{w}x{h}: regions cleared");
        assert!(proj.set_regions(&[sets[1][0]; 4]).is_err(), "at most MAX_REGIONS");
    }
}
