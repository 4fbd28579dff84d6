//! What one 32-bit load at a per-invocation address costs on the adapter,
//! from a storage buffer (one word or a vec4), a uniform buffer and a
//! texture (one word or four a texel), and what a storage store costs (one
//! word or a vec4; vec4s over 8 MiB a quarter row at a time, as the
//! pyramid's strips once were, and in order), against an empty kernel: the
//! cost model behind the
//! engine's choice of buffers on CPU adapters (on llvmpipe a storage load is
//! a per-lane loop, a uniform one a plain gather; stores cost less than
//! loads). Then what a branch costs:
//! a heavy block that 7 of 8 batches of 8 lanes skip, or that 7 of 8 lanes
//! of every batch skip, against every lane running it. Last, one grid as a
//! direct and as an indirect dispatch, with the process's CPU time. Last,
//! what a wait costs: small submissions under each [`WaitPolicy`].
//! `cargo run --release -p marionette-engine --example load_costs`
//!
//! Each load kernel runs 2^18 invocations doing 8 loads (or nothing); the
//! figure is (median wall time - the empty kernel's) / (invocations * 8).

use marionette_engine::{Gpu, GpuOptions, WaitPolicy, wgpu};
use wgpu::util::DeviceExt;

const SRC: &str = r#"
@group(0) @binding(0) var<storage, read_write> out: array<u32>;
@group(0) @binding(1) var<storage, read> data: array<u32>;
@group(0) @binding(2) var<uniform> ubo: array<vec4<u32>, 1024>;
@group(0) @binding(3) var tex: texture_2d<u32>;
@group(0) @binding(4) var tex4: texture_2d<u32>;

fn addr(i: u32, k: u32) -> u32 {
    return i * 37u + k * 1031u;
}

@compute @workgroup_size(64)
fn empty(@builtin(global_invocation_id) g: vec3<u32>) {
    out[g.x] = g.x;
}

@compute @workgroup_size(64)
fn from_storage(@builtin(global_invocation_id) g: vec3<u32>) {
    var acc = 0u;
    for (var k = 0u; k < 8u; k++) { acc += data[addr(g.x, k) & 0xfffffu]; }
    out[g.x] = acc;
}

@group(0) @binding(6) var<storage, read> data4: array<vec4<u32>>;

@compute @workgroup_size(64)
fn from_storage4(@builtin(global_invocation_id) g: vec3<u32>) {
    var acc = 0u;
    for (var k = 0u; k < 8u; k++) {
        let v = data4[addr(g.x, k) & 0x3ffffu];
        acc += v.x ^ v.y ^ v.z ^ v.w;
    }
    out[g.x] = acc;
}

@group(0) @binding(7) var<storage, read_write> wide: array<u32>;
@group(0) @binding(8) var<storage, read_write> wide4: array<vec4<u32>>;

@compute @workgroup_size(64)
fn store_words(@builtin(global_invocation_id) g: vec3<u32>) {
    for (var k = 0u; k < 8u; k++) { wide[(addr(g.x, k) & 0x3ffffu) * 4u] = g.x + k; }
    out[g.x] = g.x;
}

@compute @workgroup_size(64)
fn store_vec4(@builtin(global_invocation_id) g: vec3<u32>) {
    for (var k = 0u; k < 8u; k++) { wide4[addr(g.x, k) & 0x3ffffu] = vec4<u32>(g.x + k); }
    out[g.x] = g.x;
}

// vec4 stores over 8 MiB, 8 lanes side by side (128 bytes) as in the
// pyramid's strips: rows of 128 bytes every 512 (a strip's columns a
// quarter at a time), and the same stores in order (whole 512-byte rows).
@compute @workgroup_size(64)
fn store_strided(@builtin(global_invocation_id) g: vec3<u32>) {
    for (var k = 0u; k < 8u; k++) { wide4[g.x % 8u + (((g.x / 8u) * 8u + k) & 0x3fffu) * 32u] = vec4<u32>(g.x + k); }
    out[g.x] = g.x;
}

@compute @workgroup_size(64)
fn store_in_order(@builtin(global_invocation_id) g: vec3<u32>) {
    for (var k = 0u; k < 8u; k++) { wide4[g.x % 8u + 8u * (k % 4u) + (((g.x / 8u) * 2u + k / 4u) & 0x3fffu) * 32u] = vec4<u32>(g.x + k); }
    out[g.x] = g.x;
}

@compute @workgroup_size(64)
fn from_uniform(@builtin(global_invocation_id) g: vec3<u32>) {
    var acc = 0u;
    for (var k = 0u; k < 8u; k++) { acc += ubo[addr(g.x, k) & 0x3ffu].x; }
    out[g.x] = acc;
}

@compute @workgroup_size(64)
fn from_texture(@builtin(global_invocation_id) g: vec3<u32>) {
    var acc = 0u;
    for (var k = 0u; k < 8u; k++) {
        let a = addr(g.x, k);
        acc += textureLoad(tex, vec2<u32>(a & 1023u, (a >> 10u) & 1023u), 0).x;
    }
    out[g.x] = acc;
}

@compute @workgroup_size(64)
fn from_texture4(@builtin(global_invocation_id) g: vec3<u32>) {
    var acc = 0u;
    for (var k = 0u; k < 8u; k++) {
        let a = addr(g.x, k);
        let v = textureLoad(tex4, vec2<u32>(a & 1023u, (a >> 10u) & 255u), 0);
        acc += v.x ^ v.y ^ v.z ^ v.w;
    }
    out[g.x] = acc;
}

fn heavy(i: u32) -> u32 {
    var acc = i;
    for (var k = 0u; k < 64u; k++) { acc = (acc * 1664525u + 1013904223u) ^ (acc >> 7u); }
    return acc;
}

@compute @workgroup_size(64)
fn branch_all(@builtin(global_invocation_id) g: vec3<u32>) {
    out[g.x] = heavy(g.x);
}

@compute @workgroup_size(64)
fn branch_batches(@builtin(global_invocation_id) g: vec3<u32>) {
    var v = g.x;
    if (g.x / 8u) % 8u == 0u { v = heavy(g.x); }
    out[g.x] = v;
}

// The indirect arguments of one small dispatch (16 workgroups).
@group(0) @binding(5) var<storage, read_write> args_out: array<u32, 3>;

@compute @workgroup_size(1)
fn write_args() {
    args_out = array<u32, 3>(16u, 1u, 1u);
}

@compute @workgroup_size(64)
fn branch_lanes(@builtin(global_invocation_id) g: vec3<u32>) {
    var v = g.x;
    if g.x % 8u == 0u { v = heavy(g.x); }
    out[g.x] = v;
}
"#;

const INVOCATIONS: u32 = 1 << 18;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // Sleeping waits, like the measurements of the rounds before the spin.
    let gpu = Gpu::with_options(&GpuOptions { wait: Some(WaitPolicy::Block), ..Default::default() })?;
    println!("adapter: {}", gpu.report().name);
    let dev = gpu.device();
    let module = gpu.shader("load_costs", SRC)?;
    let data: Vec<u32> = (0..1u32 << 20).map(|i| i.wrapping_mul(2_654_435_761)).collect();
    let storage = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: None,
        contents: bytemuck::cast_slice(&data),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let uniform = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: None,
        contents: bytemuck::cast_slice(&data[..4096]),
        usage: wgpu::BufferUsages::UNIFORM,
    });
    let size = wgpu::Extent3d { width: 1024, height: 1024, depth_or_array_layers: 1 };
    let texture = dev.create_texture_with_data(
        gpu.queue(),
        &wgpu::TextureDescriptor {
            label: None,
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::R32Uint,
            usage: wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        bytemuck::cast_slice(&data),
    );
    let view = texture.create_view(&Default::default());
    let texture4 = dev.create_texture_with_data(
        gpu.queue(),
        &wgpu::TextureDescriptor {
            label: None,
            size: wgpu::Extent3d { width: 1024, height: 256, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba32Uint,
            usage: wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        bytemuck::cast_slice(&data),
    );
    let view4 = texture4.create_view(&Default::default());
    let out = dev.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: u64::from(INVOCATIONS) * 4,
        usage: wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    let wide = dev.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: 8 << 20,
        usage: wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    let mut empty_ms = 0.0;
    let mut all_ms = 0.0;
    let kernels = ["empty", "from_storage", "from_storage4", "store_words", "store_vec4", "store_strided", "store_in_order", "from_uniform", "from_texture", "from_texture4", "branch_all", "branch_batches", "branch_lanes"];
    for entry in kernels {
        let pipeline = gpu.compute_pipeline(entry, &module, entry)?;
        let mut entries = vec![wgpu::BindGroupEntry { binding: 0, resource: out.as_entire_binding() }];
        match entry {
            "from_storage" => entries.push(wgpu::BindGroupEntry { binding: 1, resource: storage.as_entire_binding() }),
            "from_storage4" => entries.push(wgpu::BindGroupEntry { binding: 6, resource: storage.as_entire_binding() }),
            "store_words" => entries.push(wgpu::BindGroupEntry { binding: 7, resource: wide.as_entire_binding() }),
            "store_vec4" | "store_strided" | "store_in_order" => {
                entries.push(wgpu::BindGroupEntry { binding: 8, resource: wide.as_entire_binding() });
            }
            "from_uniform" => entries.push(wgpu::BindGroupEntry { binding: 2, resource: uniform.as_entire_binding() }),
            "from_texture" => entries.push(wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(&view) }),
            "from_texture4" => entries.push(wgpu::BindGroupEntry { binding: 4, resource: wgpu::BindingResource::TextureView(&view4) }),
            _ => {}
        }
        let bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        let mut times = Vec::new();
        for _ in 0..9 {
            let t = std::time::Instant::now();
            let mut enc = dev.create_command_encoder(&Default::default());
            {
                let mut pass = enc.begin_compute_pass(&Default::default());
                pass.set_pipeline(&pipeline);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(INVOCATIONS / 64, 1, 1);
            }
            gpu.queue().submit(Some(enc.finish()));
            gpu.wait()?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        times.sort_by(f64::total_cmp);
        let ms = times[times.len() / 2];
        match entry {
            "empty" => {
                empty_ms = ms;
                println!("{entry:14} {ms:8.3} ms");
            }
            "branch_all" => {
                all_ms = ms;
                println!("{entry:14} {ms:8.3} ms  every lane runs the block");
            }
            "branch_batches" | "branch_lanes" => {
                let who = if entry == "branch_batches" { "1 batch of 8 in 8" } else { "1 lane in 8, every batch" };
                println!("{entry:14} {ms:8.3} ms  {who} runs it: {:.0} % of branch_all", 100.0 * ms / all_ms);
            }
            _ => {
                let ns = (ms - empty_ms) * 1e6 / f64::from(INVOCATIONS) / 8.0;
                let what = match entry {
                    "from_texture4" => "fetch of 4 words",
                    "from_storage4" => "load of 4 words",
                    "store_words" => "store",
                    "store_vec4" => "store of 4 words",
                    "store_strided" => "store of 4 words (8 MiB, 128 of every 512 bytes)",
                    "store_in_order" => "store of 4 words (8 MiB, in order)",
                    _ => "load",
                };
                println!("{entry:14} {ms:8.3} ms  {ns:.2} ns a {what} per invocation");
            }
        }
    }
    dispatch_kinds(&gpu, &module, &out)?;
    waits()?;
    Ok(())
}

/// Small submissions (none, one, four dispatches of 3 workgroups of 16,
/// like the tracker's CAMshift) and a 300 KiB clear, each followed by a
/// wait, under a blocking and a spinning [`WaitPolicy`] on two contexts:
/// 300 of each case, in turns of 50 rounds of the cases a policy; medians
/// and 10th and 90th percentiles.
fn waits() -> Result<(), Box<dyn std::error::Error>> {
    const TINY: &str = "@group(0) @binding(0) var<storage, read_write> out: array<u32>;
var<workgroup> red: array<u32, 16>;
@compute @workgroup_size(16)
fn tiny(@builtin(global_invocation_id) g: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    red[lid] = g.x;
    workgroupBarrier();
    if lid == 0u { out[g.x] = red[3]; }
}";
    let policies = [("block", WaitPolicy::Block), ("spin", WaitPolicy::DEFAULT)];
    let cases: [(&str, u32, bool); 4] = [("empty", 0, false), ("1 dispatch", 1, false), ("4 dispatches", 4, false), ("clear 300 KiB", 0, true)];
    let mut setups = Vec::new();
    for (name, wait) in policies {
        let gpu = Gpu::with_options(&GpuOptions { wait: Some(wait), ..Default::default() })?;
        let module = gpu.shader("tiny", TINY)?;
        let pipeline = gpu.compute_pipeline("tiny", &module, "tiny")?;
        let buf = gpu.device().create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: 300 << 10,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind = gpu.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: buf.as_entire_binding() }],
        });
        setups.push((name, gpu, pipeline, buf, bind));
    }
    let mut times = vec![vec![Vec::new(); cases.len()]; setups.len()];
    for _ in 0..6 {
        for (s, (_, gpu, pipeline, buf, bind)) in setups.iter().enumerate() {
            for (c, &(_, dispatches, clear)) in (0..50).flat_map(|_| cases.iter().enumerate()) {
                let t = std::time::Instant::now();
                let mut enc = gpu.device().create_command_encoder(&Default::default());
                if clear {
                    enc.clear_buffer(buf, 0, None);
                }
                {
                    let mut pass = enc.begin_compute_pass(&Default::default());
                    pass.set_pipeline(pipeline);
                    pass.set_bind_group(0, bind, &[]);
                    for _ in 0..dispatches {
                        pass.dispatch_workgroups(3, 1, 1);
                    }
                }
                gpu.queue().submit(Some(enc.finish()));
                gpu.wait()?;
                times[s][c].push(t.elapsed().as_secs_f64() * 1e3);
            }
        }
    }
    for (s, (name, ..)) in setups.iter().enumerate() {
        for (c, (case, ..)) in cases.iter().enumerate() {
            let t = &mut times[s][c];
            t.sort_by(f64::total_cmp);
            let at = |q: usize| t[(t.len() - 1) * q / 100];
            println!("wait {name:5} {case:14} {:8.3} ms  (p10 {:.3}, p90 {:.3})", at(50), at(10), at(90));
        }
    }
    Ok(())
}

/// The same grid of `branch_all` as direct and as indirect dispatches:
/// one dispatch of the whole grid, then 256 dispatches of 16 workgroups
/// each (as the cascade's tiled passes make), and those with their
/// arguments written by a pass just before each (as the cascade's
/// `prepare` passes did). Wall time and the process's CPU time (all
/// threads), medians of 9.
fn dispatch_kinds(gpu: &Gpu, module: &wgpu::ShaderModule, out: &wgpu::Buffer) -> Result<(), Box<dyn std::error::Error>> {
    let dev = gpu.device();
    let pipeline = gpu.compute_pipeline("branch_all", module, "branch_all")?;
    let writer = gpu.compute_pipeline("write_args", module, "write_args")?;
    let bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[wgpu::BindGroupEntry { binding: 0, resource: out.as_entire_binding() }],
    });
    let groups = INVOCATIONS / 64;
    let args = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: None,
        contents: bytemuck::cast_slice(&[groups, 1, 1, 16, 1, 1]),
        usage: wgpu::BufferUsages::INDIRECT | wgpu::BufferUsages::STORAGE,
    });
    let small = dev.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: 12,
        usage: wgpu::BufferUsages::INDIRECT | wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    let write_bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &writer.get_bind_group_layout(0),
        entries: &[wgpu::BindGroupEntry { binding: 5, resource: small.as_entire_binding() }],
    });
    let cases = [
        ("direct", 1, false, false),
        ("indirect", 1, true, false),
        ("direct", 256, false, false),
        ("indirect", 256, true, false),
        ("indirect", 256, true, true),
    ];
    for (what, n, indirect, written) in cases {
        let mut times = Vec::new();
        for _ in 0..9 {
            let (t, c) = (std::time::Instant::now(), cpu_ms());
            let mut enc = dev.create_command_encoder(&Default::default());
            {
                let mut pass = enc.begin_compute_pass(&Default::default());
                for _ in 0..n {
                    if written {
                        pass.set_pipeline(&writer);
                        pass.set_bind_group(0, &write_bind, &[]);
                        pass.dispatch_workgroups(1, 1, 1);
                    }
                    pass.set_pipeline(&pipeline);
                    pass.set_bind_group(0, &bind, &[]);
                    match (indirect, written, n) {
                        (true, true, _) => pass.dispatch_workgroups_indirect(&small, 0),
                        (true, false, 1) => pass.dispatch_workgroups_indirect(&args, 0),
                        (true, false, _) => pass.dispatch_workgroups_indirect(&args, 12),
                        (false, _, 1) => pass.dispatch_workgroups(groups, 1, 1),
                        (false, _, _) => pass.dispatch_workgroups(16, 1, 1),
                    }
                }
            }
            gpu.queue().submit(Some(enc.finish()));
            gpu.wait()?;
            times.push((t.elapsed().as_secs_f64() * 1e3, c.map(|c0| cpu_ms().unwrap_or(c0) - c0)));
        }
        times.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (ms, cpu) = times[times.len() / 2];
        let cpu = cpu.map_or_else(|| "CPU time n/a".to_owned(), |c| format!("CPU {c:7.3} ms"));
        let size = if n == 1 { format!("1 {what} dispatch of {groups} workgroups") } else { format!("{n} {what} dispatches of 16") };
        let args = if written { ", arguments written by a pass before each" } else { "" };
        println!("{what:14} {ms:8.3} ms  {cpu}: {size}{args}");
    }
    Ok(())
}

/// The CPU time of all this process's threads so far, in ms (Linux:
/// /proc/self/task/*/schedstat), or None.
fn cpu_ms() -> Option<f64> {
    let mut ns = 0u64;
    for task in std::fs::read_dir("/proc/self/task").ok()?.flatten() {
        let stat = std::fs::read_to_string(task.path().join("schedstat")).ok()?;
        ns += stat.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(ns as f64 / 1e6)
}
