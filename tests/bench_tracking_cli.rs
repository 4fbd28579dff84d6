//! `marionette bench --tracking` end to end: both paths run the real loop
//! and report per-frame times with the adapter's name.

use std::process::Command;

#[test]
fn tracking_bench_reports_both_paths() {
    let out = Command::new(env!("CARGO_BIN_EXE_marionette"))
        .args(["bench", "--tracking", "--sizes", "320x240", "--frames", "12", "--warmup", "3", "--json"])
        .env("XDG_RUNTIME_DIR", std::env::var_os("XDG_RUNTIME_DIR").unwrap_or_else(|| "/tmp".into()))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["adapter"]["name"].as_str().is_some_and(|n| !n.is_empty()), "{v}");
    let paths = v["results"][0]["paths"].as_array().unwrap();
    let names: Vec<&str> = paths.iter().map(|p| p["path"].as_str().unwrap()).collect();
    assert_eq!(names, ["gpu", "cpu-twins"]);
    for p in paths {
        assert!(p["ms"].as_f64().unwrap() > 0.0, "{p}");
        // The loop really tracks: head and both hands on most timed frames.
        assert!(p["all_parts"].as_u64().unwrap() >= 10, "{p}");
    }
    // The GPU path's parts, each timed alone on the last frame.
    let parts = v["results"][0]["gpu_parts"].as_array().unwrap();
    let names: Vec<&str> = parts.iter().map(|p| p[0].as_str().unwrap()).collect();
    // 320 is a multiple of 16: the skin colour test runs inside the
    // back-projection; the skin mask with morphology only on face-search frames.
    assert_eq!(
        names,
        ["upload", "back-projection + skin test + grid", "CAMshift, all parts", "skin mask with morphology (face search frames)"]
    );
    assert!(parts.iter().all(|p| p[1].as_f64().unwrap() > 0.0), "{parts:?}");
}
