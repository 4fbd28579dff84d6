//! Every WGSL source of the engine, loaded from `shaders/` at build time.
//!
//! One file per kernel family. Constants that Rust and WGSL share are
//! declared in both places; `tests/shaders.rs` checks that they agree and
//! that naga validates every file in the folder.

use crate::GpuError;

/// `(file name, source)` for every shader, so tests can validate them all.
pub const ALL: &[(&str, &str)] = &[
    // Each kernel module adds its file here.
    ("cascade.wgsl", include_str!("../../shaders/cascade.wgsl")),
    ("pyramid.wgsl", include_str!("../../shaders/pyramid.wgsl")),
    ("integral.wgsl", include_str!("../../shaders/integral.wgsl")),
    ("cells.wgsl", crate::cells::SHADER),
    ("backproject.wgsl", crate::backproject::SHADER),
    ("camshift.wgsl", crate::camshift::SHADER),
    ("skin.wgsl", crate::skin::SHADER),
    ("plane.wgsl", crate::plane::SHADER),
];

/// The source of the shader file `name` from [`ALL`].
pub fn source(name: &str) -> Result<&'static str, GpuError> {
    ALL.iter().find(|(n, _)| *n == name).map(|(_, s)| *s).ok_or_else(|| GpuError::Shader {
        label: name.to_owned(),
        message: "not registered in engine::shaders::ALL".to_owned(),
    })
}
