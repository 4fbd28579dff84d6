//! The cascade shader specialised for each opencv-data cascade (its shape
//! constants, and for the tiled passes its phases) parses and validates
//! with naga, and its stage groups cover every stage, each group's data
//! within one uniform buffer. The tile layout covers every grid window once,
//! with everything the window reads inside its tile.

use marionette_engine::cascade::Cascade;
use marionette_engine::cascade::gpu::{
    COMPACT_WORDS, UNIFORM_WORDS, compact_stumps, f64_rsqrt_source, pack_layout, shader_source, stage_words,
    uniform_stage_groups,
};
use marionette_engine::cascade::tiles::{
    BAKED_STUMPS, CoopReduce, TILE, baked_stage_fns, column_bands, strip_layout, tile_layout, tile_phases, tiled_source, tiles_fit,
};
use marionette_engine::cascade::{DetectParams, scale_levels};

#[test]
fn every_specialised_cascade_shader_validates() {
    let mut files = Vec::new();
    for dir in ["/usr/share/opencv4/haarcascades", "/usr/share/opencv4/lbpcascades"] {
        if let Ok(rd) = std::fs::read_dir(dir) {
            files.extend(rd.map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "xml")));
        }
    }
    if files.is_empty() {
        assert!(std::env::var_os("CI").is_none(), "opencv-data must be installed under CI");
        eprintln!("SKIPPED: opencv-data not installed");
        return;
    }
    files.sort();
    let validate_with = |path: &std::path::Path, full: &str, caps: naga::valid::Capabilities| {
        let module =
            naga::front::wgsl::parse_str(full).unwrap_or_else(|e| panic!("{}: {}", path.display(), e.emit_to_string(full)));
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), caps)
            .validate(&module)
            .unwrap_or_else(|e| panic!("{}: {}", path.display(), e.emit_to_string(full)));
    };
    let validate = |path: &std::path::Path, full: &str| validate_with(path, full, naga::valid::Capabilities::default());
    let mut fitting = 0;
    let mut cooperative = 0;
    for path in &files {
        let c = Cascade::from_file(path).unwrap();
        validate(path, &shader_source(&c).unwrap());
        // The stage groups cover every stage in order, stage 0 alone first,
        // and each group's data fits one uniform buffer.
        let groups = uniform_stage_groups(&c).unwrap();
        assert_eq!(groups[0], (0, 1), "{}", path.display());
        assert_eq!(groups.last().unwrap().1 as usize, c.stages.len(), "{}", path.display());
        for (g, pair) in groups.iter().zip(groups.iter().skip(1)) {
            assert_eq!(g.1, pair.0, "{}: {groups:?}", path.display());
        }
        for &(a, b) in &groups {
            assert!(a < b && stage_words(&c, a as usize, b as usize).len() <= UNIFORM_WORDS, "{}: {a}..{b}", path.display());
        }
        // The tiled shader: every group after stage 0 in exactly one phase,
        // in order, within the budget of uniform buffers.
        if tiles_fit(&c) {
            fitting += 1;
            let after = &groups[1..];
            for budget in [1, 8] {
                let phases = tile_phases(after.len(), budget);
                let flat: Vec<usize> = phases.iter().flatten().copied().collect();
                assert_eq!(flat, (0..after.len()).collect::<Vec<_>>(), "{}", path.display());
                assert!(phases.iter().all(|p| !p.is_empty() && p.len() <= budget));
                let marionette_engine::cascade::tiles::TiledSource { src, bound, windows } =
                    tiled_source(&c, &shader_source(&c).unwrap(), after, &phases, CoopReduce::Workgroup).unwrap();
                validate(path, &src);
                // The cooperative phases with subgroupAdd (CPU adapters whose
                // subgroups are COOP lanes): the same phases, no workgroup
                // memory.
                let sg = tiled_source(&c, &shader_source(&c).unwrap(), after, &phases, CoopReduce::Subgroup).unwrap();
                assert_eq!((&sg.bound, &sg.windows), (&bound, &windows), "{}", path.display());
                if windows.contains(&1) {
                    assert!(sg.src.contains("subgroupAdd") && !sg.src.contains("coop_part"), "{}", path.display());
                }
                validate_with(path, &sg.src, naga::valid::Capabilities::SUBGROUP);
                // CPU adapters with f64 take the variance factor in f64.
                let f64_src = f64_rsqrt_source(&src).unwrap();
                assert!(f64_src.contains("sqrt(nd)") && !f64_src.contains("mid_sq_times_n_gt1(2u * m"), "{}", path.display());
                validate_with(path, &f64_src, naga::valid::Capabilities::FLOAT64);
                // Haar stump cascades get their leading stages baked; a phase
                // binds the uniform buffers of its other groups only.
                let (_, baked) = baked_stage_fns(&c, BAKED_STUMPS);
                let haar = c.kind == marionette_engine::cascade::FeatureKind::Haar;
                assert_eq!(baked > 0, haar && c.is_stump_based(), "{}", path.display());
                for (p, b) in phases.iter().zip(&bound) {
                    let unbaked: Vec<usize> = p.iter().copied().filter(|&g| after[g].1 as usize > baked).collect();
                    assert_eq!(b, &unbaked, "{}", path.display());
                }
                // The default cascade's stages after the baked ones run
                // cooperatively (one survivor a workgroup), so that the GPU
                // parity tests (cascade_opencv.rs) cover that form.
                assert_eq!(windows.len(), phases.len());
                if path.ends_with("haarcascade_frontalface_default.xml") {
                    assert_eq!(windows.last(), Some(&1), "{}: {windows:?}", path.display());
                    cooperative += 1;
                }
            }
        }
    }
    assert!(files.len() >= 5, "opencv-data's cascades ({})", files.len());
    assert!(fitting >= 5, "cascades that fit a tile: {fitting} of {}", files.len());
    assert_eq!(cooperative, 2, "frontalface_default with both budgets");
    // The GPU parity tests (cascade_opencv.rs) run the compact records with
    // and without tilted features, and the general sections.
    let at = |name: &str| files.iter().find(|p| p.ends_with(name)).map(|p| Cascade::from_file(p).unwrap());
    if let (Some(d), Some(s), Some(a)) =
        (at("haarcascade_frontalface_default.xml"), at("haarcascade_smile.xml"), at("haarcascade_frontalface_alt2.xml"))
    {
        assert!(compact_stumps(&d) && !d.has_tilted);
        // A compact group: the header, a record a stage, a record a stump.
        let stumps = (d.stages[1].ntrees + d.stages[2].ntrees) as usize;
        assert_eq!(stage_words(&d, 1, 3).len(), 16 + 2 * 4 + stumps * COMPACT_WORDS);
        assert!(compact_stumps(&s) && s.has_tilted);
        assert!(!compact_stumps(&a));
    }
}

/// Every grid window of every layer lies in exactly one tile, its lists'
/// regions are disjoint and in order, and a window's reads (origin to
/// origin + window, inclusive) stay inside its tile. Each tile's view of
/// the sums' strips starts where `tile_columns` writes its strip's row
/// `ty0` (strip `tx0 / px` of its layer, px the tiles' origin pitch), on a
/// uniform binding's alignment, and ends inside the strips.
#[test]
fn tiles_cover_every_window_once() {
    let path = std::path::Path::new("/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml");
    if !path.is_file() {
        assert!(std::env::var_os("CI").is_none(), "opencv-data must be installed under CI");
        eprintln!("SKIPPED: opencv-data not installed");
        return;
    }
    let c = Cascade::from_file(path).unwrap();
    for (w, h) in [(640, 480), (1280, 720), (173, 91)] {
        let levels = scale_levels(&c, w, h, &DetectParams::default()).unwrap();
        let (tiles, per_layer) = tile_layout(&c, &levels);
        assert_eq!(per_layer.len(), levels.len());
        let ii_rows: Vec<u32> = levels.iter().map(|l| l.height + 1).collect();
        let strips = strip_layout(&tiles, &per_layer, &ii_rows);
        let mut next_base = 0;
        for (k, l) in levels.iter().enumerate() {
            let (cols, rows) = (l.scan_width.div_ceil(l.ystep), l.scan_height.div_ceil(l.ystep));
            let mut seen = vec![0u8; (cols * rows) as usize];
            let lt = per_layer[k];
            for (ti, t) in tiles.iter().enumerate().filter(|(_, t)| t.layer == k as u32) {
                assert_eq!(t.list_base, next_base, "{w}x{h} layer {k}: list regions in order");
                next_base += t.gc * t.gr;
                assert_eq!((t.tx0, t.ty0), (t.c0 * l.ystep, t.r0 * l.ystep));
                let px = lt.block.0 * l.ystep;
                assert!(px >= TILE / 2 && t.tx0.is_multiple_of(px), "{w}x{h} layer {k}: tile origin pitch {px}");
                let (base, strip) = strips.layers[k];
                let view = strips.tiles[ti];
                let want = u64::from(base) + u64::from(t.tx0 / px) * u64::from(strip) + u64::from(t.ty0 * TILE);
                assert_eq!(view, want, "{w}x{h} layer {k} tile {ti}: its strip's row ty0");
                assert!(view.is_multiple_of(64) && view + u64::from(TILE * TILE) <= strips.words, "{w}x{h} tile {ti}: view {view}");
                assert!(strip >= (l.height + 1) * TILE, "a strip holds every table row");
                for r in t.r0..t.r0 + t.gr {
                    for col in t.c0..t.c0 + t.gc {
                        seen[(r * cols + col) as usize] += 1;
                        // The tile `tile_scan` appends the window to.
                        let at = lt.first + (r / lt.block.1) * lt.tiles_x + col / lt.block.0;
                        assert_eq!(at as usize, ti, "{w}x{h} layer {k}: window ({col}, {r})");
                        let (x, y) = (col * l.ystep - t.tx0, r * l.ystep - t.ty0);
                        assert!(x + c.window.0 < TILE && y + c.window.1 < TILE, "{w}x{h} layer {k}: window ({col}, {r})");
                    }
                }
            }
            assert!(seen.iter().all(|&n| n == 1), "{w}x{h} layer {k}: every window in one tile");
            assert_eq!(lt.first as usize, tiles.iter().position(|t| t.layer == k as u32).unwrap());
        }
        // The columns pass's bands: every table row of every layer once, in
        // order, each band's rows inside both of its aligned 64 KiB views,
        // and no view past the tables by more than 64 KiB.
        let (offsets, ii_words) = pack_layout(&c, &levels);
        for align in [16, 256] {
            let bands = column_bands(&offsets, &ii_rows, &per_layer, align).unwrap();
            for (k, (o, &rows)) in offsets.iter().zip(&ii_rows).enumerate() {
                let mine: Vec<_> = bands.iter().filter(|b| b.layer == k as u32).collect();
                let mut next = 0;
                for b in &mine {
                    assert_eq!((b.r0, b.stride), (next, o.stride), "{w}x{h} layer {k}: bands in order");
                    assert_eq!(b.quad, per_layer[k].pitch % 4 == 0);
                    assert_eq!(per_layer[k].pitch, per_layer[k].block.0 * levels[k].ystep);
                    next += b.rows;
                    for (view, skew, table) in [(b.sum_view, b.sum_skew, o.sum), (b.sq_view, b.sq_skew, o.sqsum)] {
                        assert!((view * 4).is_multiple_of(align), "{w}x{h} layer {k}: view {view} aligned to {align}");
                        assert_eq!(view + u64::from(skew), u64::from(table) + u64::from(b.r0 * b.stride));
                        assert!(skew + b.rows * b.stride <= TILE * TILE, "{w}x{h} layer {k}: band rows in the view");
                        assert!(view + u64::from(TILE * TILE) <= ii_words + u64::from(TILE * TILE));
                    }
                }
                assert_eq!(next, rows, "{w}x{h} layer {k}: every table row in a band");
            }
        }
    }
}

/// A compact record holds its leaves as f32 bits, which the shader turns
/// into fixed point (`leaf_fixed`): on the GPU that gives `to_fixed` for
/// every leaf of every compact opencv-data cascade, and of both signs.
#[test]
fn compact_leaves_in_the_shader_equal_their_fixed_point() {
    use marionette_engine::wgpu;
    use wgpu::util::DeviceExt;
    let Some(gpu) = marionette_engine::testing::test_gpu() else { return };
    let mut leaves: Vec<f32> = vec![0.0, -0.0, 1.0, -1.0, 0.5, -2.75, 3.0e-5, -3.0e-5, 1_000_000.0];
    if let Ok(rd) = std::fs::read_dir("/usr/share/opencv4/haarcascades") {
        for p in rd.map(|e| e.unwrap().path()) {
            let c = Cascade::from_file(&p).unwrap();
            if compact_stumps(&c) {
                leaves.extend(&c.leaves);
            }
        }
    } else {
        assert!(std::env::var_os("CI").is_none(), "opencv-data must be installed under CI");
    }
    assert!(leaves.len() > 1000, "leaves: {}", leaves.len());
    let src = shader_source(&Cascade::from_file(std::path::Path::new(
        "/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml",
    ))
    .unwrap())
    .unwrap();
    let function = |name: &str| {
        let at = src.find(&format!("fn {name}(")).unwrap();
        let end = at + src[at..].find("\n}\n").unwrap() + 3;
        src[at..end].to_owned()
    };
    let kernel = format!(
        "{}\n{}\n@group(0) @binding(0) var<storage, read> leaves: array<u32>;\n\
         @group(0) @binding(1) var<storage, read_write> fixed: array<vec2<u32>>;\n\
         @compute @workgroup_size(64)\nfn main(@builtin(global_invocation_id) g: vec3<u32>) {{\n\
         if g.x < arrayLength(&leaves) {{ fixed[g.x] = leaf_fixed(leaves[g.x]); }}\n}}\n",
        function("sub64"),
        function("leaf_fixed")
    );
    let module = gpu.shader("leaf_fixed test", &kernel).unwrap();
    let pipeline = gpu.compute_pipeline("leaf_fixed test", &module, "main").unwrap();
    let dev = gpu.device();
    let bits: Vec<u32> = leaves.iter().map(|v| v.to_bits()).collect();
    let input = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: None,
        contents: bytemuck::cast_slice(&bits),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let size = bits.len() as u64 * 8;
    let output = dev.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: input.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: output.as_entire_binding() },
        ],
    });
    let mut enc = dev.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups((bits.len() as u32).div_ceil(64), 1, 1);
    }
    gpu.queue().submit(Some(enc.finish()));
    let got: Vec<u32> = bytemuck::pod_collect_to_vec(&gpu.read_buffer(&output, 0, size).unwrap());
    for (v, w) in leaves.iter().zip(got.chunks_exact(2)) {
        let f = u64::from(w[0]) | (u64::from(w[1]) << 32);
        assert_eq!(f as i64, marionette_engine::cascade::to_fixed(*v), "leaf {v:e}");
    }
}
