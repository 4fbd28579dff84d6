//! The variance factor as GPUs compute it: shaders/cascade.wgsl's exact
//! integer search for the correctly rounded f32 of 1/sqrt(n)
//! (`rsqrt_rn`, `rsqrt_search`). CPU adapters with f64 (lavapipe) replace
//! it by OpenCV's double formula (`cascade::gpu::f64_rsqrt_source`), so
//! the detection tests there never run it; this one runs the shader's own
//! functions on the device, from the device's `inverseSqrt` and from first
//! guesses up to 8 ulps off (Vulkan lets `inverseSqrt` be 2 ulps off, and
//! lavapipe's is 1 ulp off for some n), against OpenCV's
//! `(float)(1 / sqrt((double)n))` (`cpu::rsqrt_f32`) and the CPU mirror.

#![expect(clippy::unwrap_used, reason = "test helpers outside #[test] fns unwrap too")]

use marionette_engine::cascade::cpu::{rsqrt_f32, rsqrt_rn, rsqrt_search};
use marionette_engine::cascade::gpu::shader_source;
use marionette_engine::testing::{default_cascade, test_gpu};
use marionette_engine::wgpu;
use marionette_engine::wgpu::util::DeviceExt;
use rand::{Rng, SeedableRng};

/// A probe kernel over the cascade shader's own functions (bindings above
/// the shader's, which it does not use): for each (n, first guess),
/// `rsqrt_rn(n)` and `rsqrt_search(first, n)`.
const PROBE: &str = "
@group(0) @binding(40) var<storage, read> probe_in: array<vec4<u32>>;
@group(0) @binding(41) var<storage, read_write> probe_out: array<vec2<u32>>;

@compute @workgroup_size(64)
fn rsqrt_probe(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= arrayLength(&probe_in) { return; }
    let n = probe_in[i].xy;
    probe_out[i] = vec2<u32>(bitcast<u32>(rsqrt_rn(n)), bitcast<u32>(rsqrt_search(probe_in[i].z, n)));
}
";

/// The values of n: every n up to 2^17, runs of 64 around a geometric
/// sequence up to 2^62 (the shader's domain), and random ones (seeded)
/// below 2^44 (what windows give: area times squared sum, at most about
/// 2^40 for 64 x 64 windows) and below 2^62.
fn values() -> Vec<u64> {
    let mut v: Vec<u64> = (1..1u64 << 17).collect();
    let mut n = 1u64 << 17;
    while n < 1 << 62 {
        v.extend((0..64).map(|d| n + d));
        n = n / 8 * 9 + 1;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    v.extend((0..40_000).map(|_| rng.random_range(1..1u64 << 44)));
    v.extend((0..20_000).map(|_| rng.random_range(1..1u64 << 62)));
    v.retain(|&n| n < 1 << 62);
    v
}

/// The probe on the device: the bits of (rsqrt_rn(n), rsqrt_search(first,
/// n)) for every (n, first).
fn probe(gpu: &marionette_engine::Gpu, src: &str, ns: &[u64], firsts: &[u32]) -> Vec<(u32, u32)> {
    let module = gpu.shader("rsqrt probe", src).unwrap();
    let pipeline = gpu.compute_pipeline("rsqrt probe", &module, "rsqrt_probe").unwrap();
    let words: Vec<u32> = ns.iter().zip(firsts).flat_map(|(&n, &f)| [n as u32, (n >> 32) as u32, f, 0]).collect();
    let dev = gpu.device();
    let input = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("probe n"),
        contents: bytemuck::cast_slice(&words),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let size = (ns.len() * 8) as u64;
    let output = dev.create_buffer(&wgpu::BufferDescriptor {
        label: Some("probe out"),
        size,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("probe"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry { binding: 40, resource: input.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 41, resource: output.as_entire_binding() },
        ],
    });
    let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("probe") });
    {
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("probe"), timestamp_writes: None });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups((ns.len() as u32).div_ceil(64), 1, 1);
    }
    gpu.queue().submit(Some(enc.finish()));
    let bytes = gpu.read_buffer(&output, 0, size).unwrap();
    bytemuck::cast_slice::<u8, u32>(&bytes).chunks(2).map(|p| (p[0], p[1])).collect()
}

#[test]
fn the_shaders_exact_rsqrt_is_opencvs_float_from_guesses_up_to_8_ulps_off() {
    let Some(gpu) = test_gpu() else { return };
    let Some(c) = default_cascade() else { return };
    let src = format!("{}\n{PROBE}", shader_source(&c).unwrap());
    let ns = values();
    assert!(ns.len() > 150_000);
    let want: Vec<u32> = ns.iter().map(|&n| rsqrt_rn(n).to_bits()).collect();
    // OpenCV's double formula, where (double)n is exact and windows go: the
    // same floats (the search is correctly rounded; OpenCV's double
    // rounding could differ, which no value here does).
    for (&n, &w) in ns.iter().zip(&want) {
        if n < 1 << 44 {
            assert_eq!(w, rsqrt_f32(n).to_bits(), "n = {n}: the CPU mirror against OpenCV's formula");
        }
    }
    // First guesses up to 8 ulps either side of the answer.
    for offset in [0, 1, -1, 2, -2, 5, -5, 8, -8] {
        let firsts: Vec<u32> = want.iter().map(|w| w.wrapping_add_signed(offset)).collect();
        let got = probe(gpu, &src, &ns, &firsts);
        let wrong: Vec<_> = ns
            .iter()
            .zip(&got)
            .zip(&want)
            .filter(|((_, g), w)| g.1 != **w || (offset == 0 && g.0 != **w))
            .take(5)
            .map(|((n, g), w)| format!("n = {n}: rsqrt_rn {:#x}, search {:#x}, want {w:#x}", g.0, g.1))
            .collect();
        assert!(wrong.is_empty(), "first guess {offset:+} ulps: of {} values, wrong: {wrong:?}", ns.len());
    }
}

/// The CPU mirror walks to the same float from any first guess at most 8
/// ulps off, as the shader does (the test above).
#[test]
fn the_cpu_mirror_of_the_search_corrects_guesses_up_to_8_ulps_off() {
    for n in values().into_iter().step_by(7) {
        let exact = rsqrt_rn(n).to_bits();
        for off in -8i32..=8 {
            let first = exact.wrapping_add_signed(off);
            assert_eq!(rsqrt_search(first, n).to_bits(), exact, "n = {n}, guess {off:+} ulps");
        }
    }
}
