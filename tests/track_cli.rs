//! `marionette track`'s placements give the same lines: the default (on a
//! software adapter with several cores, pinned with decoding on another
//! core, and the log says so), `--no-pin` and `--pin-cpu N`; a CPU the
//! process may not use is an error that names it. A headless run prints no
//! driver warnings, with `XDG_RUNTIME_DIR` unset.
#![expect(clippy::unwrap_used, reason = "test")]

use std::process::Command;

fn track(extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_marionette"))
        .args(["track", "synth", "--json", "--frames", "40"])
        .args(extra)
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("LP_NUM_THREADS")
        .env_remove("RUST_LOG")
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
    let free = track(&["--no-pin"]);
    assert!(free.status.success(), "{}", String::from_utf8_lossy(&free.stderr));
    assert_eq!(String::from_utf8_lossy(&free.stdout).lines().count(), 40);
    let default = track(&["-v"]);
    assert!(default.status.success(), "{}", String::from_utf8_lossy(&default.stderr));
    assert_eq!(default.stdout, free.stdout);
    let log = String::from_utf8_lossy(&default.stderr);
    assert!(!log.contains("XDG_RUNTIME_DIR"), "a driver warning: {log}");
    let software = marionette_engine::testing::test_gpu().is_some_and(|g| g.report().is_software());
    if software && marionette_engine::affinity::allowed_cpus().len() > 1 {
        assert!(log.contains("software adapter: tracker and device pinned to CPU"), "{log}");
        assert!(log.contains("LP_NUM_THREADS=0"), "{log}");
    }
    let cpu = marionette_engine::affinity::allowed_cpus()[0].to_string();
    let pinned = track(&["--pin-cpu", &cpu]);
    assert!(pinned.status.success(), "{}", String::from_utf8_lossy(&pinned.stderr));
    assert_eq!(pinned.stdout, free.stdout);
    let bad = track(&["--pin-cpu", "100000"]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("CPU 100000"), "{err}");
}
