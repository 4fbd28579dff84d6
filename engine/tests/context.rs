//! The context reports an adapter and turns GPU errors into values.

use marionette_engine::testing::test_gpu;

#[test]
fn reports_an_adapter() {
    let Some(gpu) = test_gpu() else { return };
    let r = gpu.report();
    assert!(!r.name.is_empty());
    assert!(r.max_compute_workgroups_per_dimension >= 65535);
}

#[test]
fn a_broken_shader_is_an_error_not_a_panic() {
    let Some(gpu) = test_gpu() else { return };
    let err = gpu.shader("broken", "@compute @workgroup_size(1) fn main() { let x: u32 = 1.5; }");
    assert!(err.is_err(), "invalid WGSL must be refused");
    // The device stays usable afterwards.
    assert!(gpu.shader("ok", "@compute @workgroup_size(1) fn main() {}").is_ok());
}

#[test]
fn an_unknown_adapter_name_is_a_clear_error() {
    let Some(_) = test_gpu() else { return };
    let e = marionette_engine::Gpu::with_options(&marionette_engine::GpuOptions {
        adapter_name: Some("no-such-adapter-xyz".into()),
        ..Default::default()
    })
    .expect_err("no adapter has that name");
    assert!(e.to_string().contains("no-such-adapter-xyz"), "{e}");
}

#[test]
fn wait_policies_parse_and_bad_values_name_the_variable() {
    use marionette_engine::{DEFAULT_SPIN, WaitPolicy};
    use std::time::Duration;
    assert_eq!(WaitPolicy::parse("block").unwrap(), WaitPolicy::Block);
    assert_eq!(WaitPolicy::parse("spin").unwrap(), WaitPolicy::Spin { budget: DEFAULT_SPIN });
    assert_eq!(WaitPolicy::parse(" spin:250 ").unwrap(), WaitPolicy::Spin { budget: Duration::from_micros(250) });
    assert_eq!(WaitPolicy::parse("spin:0").unwrap(), WaitPolicy::Spin { budget: Duration::ZERO });
    for bad in ["", "busy", "spin:", "spin:-3", "spin:1.5", "block:2"] {
        let e = WaitPolicy::parse(bad).expect_err(bad).to_string();
        assert!(e.contains("MARIONETTE_GPU_WAIT") && e.contains("spin:MICROSECONDS"), "{bad:?}: {e}");
    }
}

/// Every policy reads back what the GPU wrote: blocking, spinning past the
/// work, and a zero budget (straight to the blocking wait).
#[test]
fn every_wait_policy_reads_back_the_same_bytes() {
    use marionette_engine::{GpuOptions, WaitPolicy, wgpu};
    use std::time::Duration;
    let Some(_) = test_gpu() else { return };
    let words: Vec<u32> = (0..4096u32).map(|i| i.wrapping_mul(2_654_435_761)).collect();
    for wait in [WaitPolicy::Block, WaitPolicy::Spin { budget: Duration::from_secs(1) }, WaitPolicy::Spin { budget: Duration::ZERO }] {
        let gpu = marionette_engine::Gpu::with_options(&GpuOptions { wait: Some(wait), ..Default::default() }).expect("the test adapter");
        assert_eq!(gpu.wait_policy(), wait);
        let buf = gpu.device().create_buffer(&wgpu::BufferDescriptor {
            label: Some("wait test"),
            size: 4 * words.len() as u64,
            usage: wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        gpu.queue().write_buffer(&buf, 0, bytemuck::cast_slice(&words));
        let back = gpu.read_buffer(&buf, 0, buf.size()).expect("read back");
        assert_eq!(bytemuck::cast_slice::<u8, u32>(&back), &words[..], "{wait:?}");
        gpu.wait().expect("an idle queue waits at once");
    }
}

#[test]
fn kernels_compile_once_per_source_and_entry() {
    let Some(gpu) = test_gpu() else { return };
    let src = "@compute @workgroup_size(1) fn one() {}\n@compute @workgroup_size(1) fn two() {}";
    let a = gpu.kernel("cached", src, "one").unwrap();
    // The same source and entry point: the same pipeline, from the cache
    // (a clone of the Gpu shares it).
    assert_eq!(a, gpu.kernel("cached", src, "one").unwrap());
    assert_eq!(a, gpu.clone().kernel("cached", src, "one").unwrap());
    // Another entry point, or another source: another pipeline.
    let b = gpu.kernel("cached", src, "two").unwrap();
    assert_ne!(a, b);
    let other = format!("{src}\n// another source");
    assert_ne!(a, gpu.kernel("cached", &other, "one").unwrap());
    // Errors name the kernel, and are not cached: they come again.
    for _ in 0..2 {
        let e = gpu.kernel("cached", src, "three").expect_err("no such entry point");
        assert!(e.to_string().contains("cached"), "{e}");
        let e = gpu.kernel("broken kernel", "fn (", "main").expect_err("invalid WGSL");
        assert!(e.to_string().contains("broken kernel"), "{e}");
    }
    // The device stays usable.
    assert_eq!(b, gpu.kernel("cached", src, "two").unwrap());
    // The context's Debug counts the cached kernels; it does not print them.
    let debug = format!("{gpu:?}");
    assert!(debug.contains("KernelCache") && !debug.contains("@compute"), "{debug}");
}
