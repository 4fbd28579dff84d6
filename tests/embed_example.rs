//! `examples/track_lines.rs`, the embedding example: built by `cargo test`
//! beside this test, it must print one JSON track line per frame, the same
//! lines as `marionette track --json`, and with a calibration the world
//! points.
#![expect(clippy::unwrap_used, reason = "test")]

use std::path::PathBuf;
use std::process::{Command, Output};

use marionette::TrackLine;

/// `target/<profile>/examples/track_lines`, which `cargo test` builds (a
/// `cargo test --test embed_example` alone does not: build it first with
/// `cargo build --release --examples`).
fn example() -> Option<PathBuf> {
    let exe = std::env::current_exe().unwrap();
    let profile_dir = exe.parent()?.parent()?;
    let path = profile_dir.join("examples").join(format!("track_lines{}", std::env::consts::EXE_SUFFIX));
    if path.is_file() {
        return Some(path);
    }
    assert!(std::env::var_os("CI").is_none(), "{} is missing: cargo test builds it under CI", path.display());
    eprintln!("SKIPPED: {} is missing (cargo build --release --examples)", path.display());
    None
}

fn run(cmd: &mut Command) -> Output {
    let out = cmd
        .env("XDG_RUNTIME_DIR", std::env::var_os("XDG_RUNTIME_DIR").unwrap_or_else(|| "/tmp".into()))
        .output()
        .unwrap();
    assert!(out.status.success(), "{cmd:?}: {}", String::from_utf8_lossy(&out.stderr));
    out
}

fn lines(out: &Output) -> Vec<TrackLine> {
    String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

#[test]
fn example_prints_a_track_line_per_frame() {
    if marionette_engine::testing::test_gpu().is_none() {
        return;
    }
    let Some(example) = example() else { return };
    let out = run(Command::new(&example).args(["synth", "30"]));
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(text.lines().count(), 30, "{text}");
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        for key in ["frame", "t", "head", "right_hand", "left_hand"] {
            assert!(v.get(key).is_some(), "no {key:?} in {line}");
        }
    }
    let parsed = lines(&out);
    assert!(parsed.iter().enumerate().all(|(i, l)| l.frame == i as u64));
    assert!(parsed.last().is_some_and(|l| l.head.is_some() && l.right_hand.is_some() && l.left_hand.is_some()), "{text}");
    // The builder's defaults are the CLI's.
    let cli = run(Command::new(env!("CARGO_BIN_EXE_marionette")).args(["track", "synth", "--json", "--frames", "30"]));
    assert_eq!(parsed, lines(&cli));

    // With a calibration every line has the world points.
    let dir = std::env::temp_dir().join(format!("marionette-embed-example-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let calib = dir.join("rig.toml");
    std::fs::write(
        &calib,
        "[camera]\nwidth = 640\nheight = 480\nfx = 525.0\nfy = 525.0\ncx = 319.5\ncy = 239.5\nheight_m = 1.2\n[person]\ndistance_m = 2.5\n",
    )
    .unwrap();
    let out = run(Command::new(&example).arg("synth").arg("10").arg(&calib));
    let world = lines(&out);
    assert_eq!(world.len(), 10);
    assert!(world.iter().all(|l| l.world.is_some()));
    assert!(world.last().is_some_and(|l| l.mcs.is_some()), "{}", String::from_utf8_lossy(&out.stdout));
    std::fs::remove_dir_all(&dir).unwrap();
}
