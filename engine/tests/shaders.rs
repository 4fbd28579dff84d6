//! Every WGSL file in shaders/ parses and validates with naga, and every
//! file is registered in `marionette_engine::shaders::ALL` (so none is dead).

use std::collections::BTreeSet;

#[test]
fn every_shader_validates_with_naga() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shaders");
    let mut on_disk = BTreeSet::new();
    for entry in std::fs::read_dir(&dir).expect("shaders/ exists") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "wgsl") {
            let name = path.file_name().expect("name").to_string_lossy().into_owned();
            let src = std::fs::read_to_string(&path).expect("readable");
            let module = naga::front::wgsl::parse_str(&src)
                .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(&src)));
            naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::default())
                .validate(&module)
                .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(&src)));
            on_disk.insert(name);
        }
    }
    let registered: BTreeSet<String> =
        marionette_engine::shaders::ALL.iter().map(|(n, _)| (*n).to_owned()).collect();
    assert_eq!(on_disk, registered, "shaders/ and shaders::ALL must list the same files");
}

#[test]
fn registered_sources_are_the_files() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shaders");
    for (name, src) in marionette_engine::shaders::ALL {
        let disk = std::fs::read_to_string(dir.join(name)).expect("file exists");
        assert_eq!(&disk, src, "{name}");
    }
}

/// The kernels that read a frame declare its texture layout as
/// `engine/src/frame.rs` does.
#[test]
fn frame_readers_share_the_frame_layout() {
    let want = format!("const FRAME_ROW_LOG2: u32 = {}u;", marionette_engine::frame::TEXELS_PER_ROW_LOG2);
    // WGSL has no includes: each reader declares the accessors it uses, word
    // for word as skin.wgsl does (frame_quad in every reader; frame_word
    // where a reader has it).
    let func = |src: &str, name: &str| -> Option<String> {
        let start = src.find(&format!("fn {name}("))?;
        let close = start + src[start..].find("\n}\n")?;
        Some(src[start..close].to_owned())
    };
    let skin = marionette_engine::shaders::source("skin.wgsl").expect("registered");
    for name in ["skin.wgsl", "backproject.wgsl", "pyramid.wgsl"] {
        let src = marionette_engine::shaders::source(name).expect("registered");
        assert!(src.contains("var frame: texture_2d<u32>;"), "{name} reads the frame texture");
        assert!(src.contains(&want), "{name} declares {want}");
        let quad = func(src, "frame_quad");
        assert!(quad.is_some(), "{name}: frame_quad");
        assert_eq!(quad, func(skin, "frame_quad"), "{name}: frame_quad as skin.wgsl has it");
        if let Some(word) = func(src, "frame_word") {
            assert_eq!(Some(word), func(skin, "frame_word"), "{name}: frame_word as skin.wgsl has it");
        }
    }
    let readers = marionette_engine::shaders::ALL.iter().filter(|(_, s)| s.contains("var frame: texture_2d<u32>;")).count();
    assert_eq!(readers, 3, "no other shader reads the frame");
    let gray = format!("const GRAY_ROW_LOG2: u32 = {}u;", marionette_engine::pyramid::GRAY_ROW_LOG2);
    assert!(marionette_engine::shaders::source("pyramid.wgsl").expect("registered").contains(&gray), "pyramid.wgsl declares {gray}");
}

/// Every lane count CamShift may be built with validates.
#[test]
fn camshift_validates_for_every_lane_count() {
    for lanes in [16, 32, 64] {
        let src = marionette_engine::camshift::shader_source(lanes).expect("source");
        assert!(src.contains(&format!("const WG: u32 = {lanes}u;")));
        let module = naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{lanes}: {}", e.emit_to_string(&src)));
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::default())
            .validate(&module)
            .unwrap_or_else(|e| panic!("{lanes}: {}", e.emit_to_string(&src)));
    }
    assert!(marionette_engine::camshift::shader_source(8).is_err());
}

/// The back-projection's in-place skin test uses the skin kernel's fixed
/// point Y (WGSL has no includes: the constants are declared twice).
#[test]
fn backproject_skin_test_shares_the_skin_constants() {
    use marionette_engine::skin::{B2Y, G2Y, R2Y, SHIFT};
    let src = marionette_engine::shaders::source("backproject.wgsl").expect("registered");
    for want in [
        format!("const SKIN_R2Y: i32 = {R2Y};"),
        format!("const SKIN_G2Y: i32 = {G2Y};"),
        format!("const SKIN_B2Y: i32 = {B2Y};"),
        format!("const SKIN_SHIFT: u32 = {SHIFT}u;"),
    ] {
        assert!(src.contains(&want), "backproject.wgsl declares {want}");
    }
}

/// The pyramid with its lane scan by subgroup shuffles (devices whose
/// subgroups are the strips workgroup's 8 lanes), alone and with the
/// uniform taps, validates with subgroups and not without them; the plain
/// file has no subgroup operation.
#[test]
fn pyramid_subgroup_scan_validates() {
    use marionette_engine::pyramid::{subgroup_scan_source, uniform_taps_source};
    let src = marionette_engine::shaders::source("pyramid.wgsl").expect("registered");
    assert!(!src.contains("subgroupShuffleUp") && src.contains("scan_wg"), "the plain pyramid scans through workgroup memory");
    for (what, s) in [
        ("subgroup scan", subgroup_scan_source(src).expect("markers")),
        ("uniform taps + subgroup scan", subgroup_scan_source(&uniform_taps_source(src).expect("markers")).expect("markers")),
    ] {
        assert!(s.contains("subgroupShuffleUp") && !s.contains("scan_wg"), "{what}");
        let module = naga::front::wgsl::parse_str(&s).unwrap_or_else(|e| panic!("{what}: {}", e.emit_to_string(&s)));
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::SUBGROUP)
            .validate(&module)
            .unwrap_or_else(|e| panic!("{what}: {}", e.emit_to_string(&s)));
        assert!(
            naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::default()).validate(&module).is_err(),
            "{what}: subgroups required"
        );
    }
    assert!(subgroup_scan_source("fn main() {}").is_err(), "missing markers are an error");
}
