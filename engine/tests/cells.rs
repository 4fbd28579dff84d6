//! The occupancy grid: GPU == CPU twin exactly, and counts that are right.

use marionette_engine::cells::{Cells, GridShape, cpu};
use marionette_engine::testing::test_gpu;
use rand::{Rng, SeedableRng};
use wgpu::util::DeviceExt;

fn upload(gpu: &marionette_engine::Gpu, bytes: &[u8]) -> wgpu::Buffer {
    let mut padded = bytes.to_vec();
    padded.resize(bytes.len().div_ceil(4) * 4, 0);
    gpu.device().create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("test image"),
        contents: &padded,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
    })
}

#[test]
fn known_counts() {
    // A 10x6 image with one 3x2 block of 255 straddling the cells (4,0)-(5,1).
    let mut img = vec![0u8; 60];
    for y in 1..3 {
        for x in 3..6 {
            img[y * 10 + x] = 255;
        }
    }
    let shape = GridShape::new(10, 6, 4).unwrap();
    assert_eq!((shape.cols, shape.rows), (3, 2));
    let mut cells = vec![0; shape.len()];
    cpu::count_cells(&img, shape, 128, &mut cells).unwrap();
    assert_eq!(cells, vec![2, 4, 0, 0, 0, 0]);
}

#[test]
fn gpu_matches_cpu_on_random_images() {
    let Some(gpu) = test_gpu() else { return };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    // Word-aligned rows and cells (the fast path) and not.
    for &(w, h, cell, thr) in
        &[(641u32, 479u32, 8u32, 1u8), (33, 17, 5, 128), (1, 9, 4, 200), (320, 240, 16, 30), (64, 50, 4, 1), (36, 9, 8, 7)]
    {
        let img: Vec<u8> = (0..w * h).map(|_| if rng.random_bool(0.3) { rng.random() } else { 0 }).collect();
        let shape = GridShape::new(w, h, cell).unwrap();
        let mut want = vec![0; shape.len()];
        cpu::count_cells(&img, shape, thr, &mut want).unwrap();
        let k = Cells::new(gpu, shape, thr).unwrap();
        let got = k.run(gpu, &upload(gpu, &img)).unwrap();
        assert_eq!(got, want, "{w}x{h} cell {cell} threshold {thr}");
    }
}

#[test]
fn too_small_a_buffer_is_an_error() {
    let Some(gpu) = test_gpu() else { return };
    let k = Cells::new(gpu, GridShape::new(64, 64, 8).unwrap(), 1).unwrap();
    assert!(k.run(gpu, &upload(gpu, &[0u8; 16])).is_err());
}

#[test]
fn clear_rects_gpu_matches_cpu() {
    use marionette_engine::cells::RectMask;
    let Some(gpu) = test_gpu() else { return };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let odd: &[[i32; 4]] = &[[-5, -3, 20, 10], [40, 30, 200, 5], [90, 50, 7, 11], [10, 10, 0, 5]];
    let face: &[[i32; 4]] = &[[13, 7, 21, 17]];
    let outside: &[[i32; 4]] = &[[-30, -30, 10, 10], [200, 5, 10, 10]];
    for (w, h, rects) in [(97u32, 61u32, odd), (64, 48, face), (97, 61, face), (64, 48, outside), (64, 48, &[][..])] {
        let img: Vec<u8> = (0..w * h).map(|_| rng.random_range(1..=255)).collect();
        let mut want = img.clone();
        cpu::clear_rects(&mut want, w, rects);
        let src = upload(gpu, &img);
        let dst = gpu.device().create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: src.size(),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let k = RectMask::new(gpu, w, h).unwrap();
        let mut enc = gpu.device().create_command_encoder(&Default::default());
        k.encode(gpu, &mut enc, &src, &dst, rects).unwrap();
        gpu.queue().submit(Some(enc.finish()));
        let got = gpu.read_buffer(&dst, 0, src.size()).unwrap();
        assert_eq!(&got[..(w * h) as usize], &want[..], "{w}x{h} {rects:?}");
        // Something was cleared where a rectangle meets the image, nothing elsewhere.
        let cleared = want.iter().filter(|&&v| v == 0).count();
        assert_eq!(cleared > 0, rects == odd || rects == face, "{w}x{h} {rects:?}: {cleared} cleared");
    }
}

/// The bit-mask count equals the CPU twin on images that are zero wherever
/// the mask is, as a back-projection under the skin bits is.
#[test]
fn bit_mask_counts_match_the_cpu_twin() {
    let Some(gpu) = test_gpu() else { return };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    for &(w, h, cell, thr) in &[(640u32, 480u32, 4u32, 32u8), (68, 45, 4, 1), (100, 37, 8, 128), (96, 20, 16, 7), (4, 3, 4, 1)] {
        let wpr = w.div_ceil(32);
        let mut bits = vec![0u32; (wpr * h) as usize];
        for (i, b) in bits.iter_mut().enumerate() {
            if rng.random_bool(0.2) || w * h < 64 {
                let valid = (w - 32 * (i as u32 % wpr)).min(32);
                *b = rng.random::<u32>() & if valid == 32 { u32::MAX } else { (1 << valid) - 1 };
            }
        }
        let img: Vec<u8> = (0..w * h)
            .map(|p| {
                let on = bits[((p / w) * wpr + (p % w) / 32) as usize] >> (p % w % 32) & 1 != 0;
                if on { rng.random() } else { 0 }
            })
            .collect();
        let shape = GridShape::new(w, h, cell).unwrap();
        let mut want = vec![0; shape.len()];
        cpu::count_cells(&img, shape, thr, &mut want).unwrap();
        let cells = Cells::new(gpu, shape, thr).unwrap();
        let image = upload(gpu, &img);
        let bits_buf = gpu.device().create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("test bits"),
            contents: bytemuck::cast_slice(&bits),
            usage: wgpu::BufferUsages::STORAGE,
        });
        // Run the byte path first so a stale grid would show.
        assert_eq!(cells.run(gpu, &image).unwrap(), want);
        let mut enc = gpu.device().create_command_encoder(&Default::default());
        cells.encode_bits(gpu, &mut enc, &image, &bits_buf).unwrap();
        gpu.queue().submit(Some(enc.finish()));
        assert_eq!(cells.read(gpu).unwrap(), want, "{w}x{h} cell {cell}");
        assert!(want.iter().any(|&c| c > 0), "{w}x{h}");
    }
    // A cell the bit test cannot split is refused.
    let shape = GridShape::new(64, 8, 5).unwrap();
    let cells = Cells::new(gpu, shape, 1).unwrap();
    let image = upload(gpu, &[0u8; 512]);
    let mut enc = gpu.device().create_command_encoder(&Default::default());
    assert!(cells.encode_bits(gpu, &mut enc, &image, &image).unwrap_err().to_string().contains("cell of 4, 8 or 16"));
}
