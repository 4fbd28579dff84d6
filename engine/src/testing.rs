//! Test support shared by every crate's GPU tests: one device per test
//! binary (creating a lavapipe device per test is slow), and the rule that
//! under CI a missing adapter fails instead of skipping.

use std::sync::OnceLock;

use crate::Gpu;

/// True when the environment demands a GPU adapter: `CI` is set (to
/// anything but `false`/`0`) or `MARIONETTE_REQUIRE_GPU=1`.
pub fn gpu_required() -> bool {
    let set = |k: &str| std::env::var(k).is_ok_and(|v| !v.is_empty() && v != "0" && v != "false");
    set("CI") || set("MARIONETTE_REQUIRE_GPU")
}

/// The shared test GPU. `None` (with a message on stderr) when there is no
/// adapter and none is required; under CI a missing adapter is a panic, so
/// the test fails rather than skipping silently.
#[expect(clippy::panic, reason = "a test helper: under CI a missing GPU must fail the test")]
pub fn test_gpu() -> Option<&'static Gpu> {
    static GPU: OnceLock<Result<Gpu, String>> = OnceLock::new();
    match GPU.get_or_init(|| Gpu::new().map_err(|e| e.to_string())) {
        Ok(gpu) => Some(gpu),
        Err(e) if gpu_required() => panic!("a GPU adapter is required here (CI or MARIONETTE_REQUIRE_GPU) but: {e}"),
        Err(e) => {
            eprintln!("SKIPPED: no GPU adapter ({e}); set MARIONETTE_REQUIRE_GPU=1 to make this a failure");
            None
        }
    }
}

/// The `shared/` data folder beside the repository (`../shared`), or
/// `MARIONETTE_SHARED` if set. `None` (with a message) when it is missing
/// outside CI; under CI its absence fails the test.
#[expect(clippy::panic, reason = "a test helper: under CI missing test data must fail the test")]
pub fn shared_dir() -> Option<std::path::PathBuf> {
    let candidates = std::env::var_os("MARIONETTE_SHARED")
        .map(std::path::PathBuf::from)
        .into_iter()
        .chain(std::iter::once(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared")))
        .chain(std::iter::once(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared")));
    for c in candidates {
        if c.join("faces").is_dir() {
            return Some(c);
        }
    }
    if gpu_required() {
        panic!("the shared/ test data folder beside the repository is missing (set MARIONETTE_SHARED)");
    }
    eprintln!("SKIPPED: no ../shared test data beside the repository (set MARIONETTE_SHARED)");
    None
}

/// opencv-data's `haarcascade_frontalface_default.xml`, loaded. `None`
/// (with a message) when opencv-data is not installed outside CI; under CI
/// its absence, or a file that does not load, fails the test.
#[expect(clippy::panic, reason = "a test helper: under CI the missing cascade must fail the test")]
pub fn default_cascade() -> Option<crate::cascade::Cascade> {
    let p = std::path::Path::new("/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml");
    if !p.is_file() {
        if std::env::var_os("CI").is_some() {
            panic!("opencv-data must be installed under CI ({} is missing)", p.display());
        }
        eprintln!("SKIPPED: opencv-data not installed");
        return None;
    }
    match crate::cascade::Cascade::from_file(p) {
        Ok(c) => Some(c),
        Err(e) => panic!("{}: {e}", p.display()),
    }
}
