//! What one 32-bit load at a per-invocation address costs on the adapter,
//! from a storage buffer, a uniform buffer and a texture, against an empty
//! kernel: the cost model behind the engine's choice of buffers on CPU
//! adapters (on llvmpipe a storage load is a per-lane loop, a uniform one a
//! plain gather). `cargo run --release -p marionette-engine --example load_costs`
//!
//! Each kernel runs 2^18 invocations doing 8 loads (or nothing); the figure
//! is (median wall time - the empty kernel's) / (invocations * 8).

use marionette_engine::{Gpu, wgpu};
use wgpu::util::DeviceExt;

const SRC: &str = r#"
@group(0) @binding(0) var<storage, read_write> out: array<u32>;
@group(0) @binding(1) var<storage, read> data: array<u32>;
@group(0) @binding(2) var<uniform> ubo: array<vec4<u32>, 1024>;
@group(0) @binding(3) var tex: texture_2d<u32>;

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
"#;

const INVOCATIONS: u32 = 1 << 18;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let gpu = Gpu::new()?;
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
    let out = dev.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: u64::from(INVOCATIONS) * 4,
        usage: wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    let mut empty_ms = 0.0;
    for entry in ["empty", "from_storage", "from_uniform", "from_texture"] {
        let pipeline = gpu.compute_pipeline(entry, &module, entry)?;
        let mut entries = vec![wgpu::BindGroupEntry { binding: 0, resource: out.as_entire_binding() }];
        match entry {
            "from_storage" => entries.push(wgpu::BindGroupEntry { binding: 1, resource: storage.as_entire_binding() }),
            "from_uniform" => entries.push(wgpu::BindGroupEntry { binding: 2, resource: uniform.as_entire_binding() }),
            "from_texture" => entries.push(wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(&view) }),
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
        if entry == "empty" {
            empty_ms = ms;
            println!("{entry:14} {ms:8.3} ms");
        } else {
            let ns = (ms - empty_ms) * 1e6 / f64::from(INVOCATIONS) / 8.0;
            println!("{entry:14} {ms:8.3} ms  {ns:.2} ns a load per invocation");
        }
    }
    Ok(())
}
