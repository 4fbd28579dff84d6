//! `marionette track --pin-cpu N` runs the same tracker on one core: the
//! same lines as unpinned; a CPU the process may not use is an error that
//! names it.
#![expect(clippy::unwrap_used, reason = "test")]

use std::process::Command;

fn track(extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_marionette"))
        .args(["track", "synth", "--json", "--frames", "40"])
        .args(extra)
        .env("XDG_RUNTIME_DIR", std::env::var_os("XDG_RUNTIME_DIR").unwrap_or_else(|| "/tmp".into()))
        .output()
        .unwrap()
}

#[test]
fn pinned_tracking_gives_the_same_lines() {
    if marionette_engine::testing::test_gpu().is_none() || !std::path::Path::new("/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml").is_file() {
        assert!(std::env::var_os("CI").is_none(), "a GPU adapter and opencv-data are required under CI");
        eprintln!("SKIPPED: no GPU adapter or no opencv-data");
        return;
    }
    let free = track(&[]);
    assert!(free.status.success(), "{}", String::from_utf8_lossy(&free.stderr));
    assert_eq!(String::from_utf8_lossy(&free.stdout).lines().count(), 40);
    let cpu = marionette_engine::affinity::allowed_cpus()[0].to_string();
    let pinned = track(&["--pin-cpu", &cpu]);
    assert!(pinned.status.success(), "{}", String::from_utf8_lossy(&pinned.stderr));
    assert_eq!(pinned.stdout, free.stdout);
    let bad = track(&["--pin-cpu", "100000"]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("CPU 100000"), "{err}");
}
