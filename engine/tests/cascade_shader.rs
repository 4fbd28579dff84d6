//! The cascade shader specialised for each opencv-data cascade (its shape
//! constants) parses and validates with naga, and its stage groups cover
//! every stage, each group's data within one uniform buffer.

use marionette_engine::cascade::Cascade;
use marionette_engine::cascade::gpu::{UNIFORM_WORDS, shader_source, stage_words, uniform_stage_groups};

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
    let validate = |path: &std::path::Path, full: &str| {
        let module =
            naga::front::wgsl::parse_str(full).unwrap_or_else(|e| panic!("{}: {}", path.display(), e.emit_to_string(full)));
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::default())
            .validate(&module)
            .unwrap_or_else(|e| panic!("{}: {}", path.display(), e.emit_to_string(full)));
    };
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
    }
    assert!(files.len() >= 5, "opencv-data's cascades ({})", files.len());
}
