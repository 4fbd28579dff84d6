//! End to end: `marionette probe` on good and bad inputs. Bad input must
//! exit non-zero with one line on stderr and never panic.
#![expect(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Output, Stdio};

use marionette_host::Frame;
use marionette_host::source::{Y4mChroma, Y4mWriter, Y4mWriterOptions};

fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("marionette-e2e-sources-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn marionette(args: &[&str], stdin: Option<&[u8]>) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_marionette"))
        .args(args)
        .env_remove("RUST_LOG")
        .stdin(if stdin.is_some() { Stdio::piped() } else { Stdio::null() })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    if let Some(bytes) = stdin {
        // The reader may stop early; a broken pipe here is fine.
        let _ = child.stdin.take().unwrap().write_all(bytes);
    }
    child.wait_with_output().unwrap()
}

/// Asserts a clean failure and returns its one stderr line.
fn fails(args: &[&str], stdin: Option<&[u8]>) -> String {
    let out = marionette(args, stdin);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "{args:?} succeeded: {}", String::from_utf8_lossy(&out.stdout));
    assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{args:?}: not one line: {err:?}");
    assert!(lines[0].starts_with("marionette: "), "{err}");
    lines[0].to_owned()
}

fn write_y4m(path: &std::path::Path, frames: u64) {
    let mut w = Y4mWriter::create(path, 6, 4, Y4mWriterOptions {
        chroma: Y4mChroma::C420jpeg,
        ..Default::default()
    })
    .unwrap();
    for i in 0..frames {
        w.write_frame(&Frame::new(i, 0.0, 6, 4, vec![(i * 40) as u8; 72]).unwrap()).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn bad_inputs_fail_with_one_line() {
    let dir = scratch("bad");
    let missing = dir.join("missing.y4m");
    let line = fails(&["probe", missing.to_str().unwrap()], None);
    assert!(line.contains("missing.y4m") && line.contains("no such file"), "{line}");

    let text = dir.join("notes.txt");
    std::fs::write(&text, "hello\n").unwrap();
    let line = fails(&["probe", text.to_str().unwrap()], None);
    assert!(line.contains("notes.txt") && line.contains("not an image"), "{line}");

    let clip = dir.join("clip.y4m");
    write_y4m(&clip, 3);
    let bytes = std::fs::read(&clip).unwrap();
    let cut = dir.join("cut.y4m");
    std::fs::write(&cut, &bytes[..bytes.len() - 10]).unwrap();
    let line = fails(&["probe", cut.to_str().unwrap()], None);
    assert!(line.contains("cut.y4m frame 2") && line.contains("truncated"), "{line}");

    let deep = dir.join("deep.y4m");
    std::fs::write(&deep, b"YUV4MPEG2 W4 H4 F30:1 C420p10 XCOLORRANGE=FULL\nFRAME\n").unwrap();
    let line = fails(&["probe", deep.to_str().unwrap()], None);
    assert!(line.contains("deep.y4m") && line.contains("unsupported colour space C420p10"), "{line}");

    // 2.5 frames of 4x2 RGB24 on stdin.
    let line = fails(&["probe", "-", "--size", "4x2"], Some(&[0u8; 60]));
    assert!(line.contains("stdin frame 2") && line.contains("--size"), "{line}");
    // Raw stdin without a size.
    let line = fails(&["probe", "-"], Some(&[0u8; 24]));
    assert!(line.contains("--size"), "{line}");
    // A malformed --size is a usage error (clap's exit code 2), not a panic.
    let out = marionette(&["probe", "-", "--size", "640by480"], None);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn probe_reads_and_converts() {
    let dir = scratch("good");
    let clip = dir.join("clip.y4m");
    write_y4m(&clip, 3);
    let out = marionette(&["probe", clip.to_str().unwrap(), "--json"], None);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((v["width"].as_u64(), v["height"].as_u64(), v["frames"].as_u64()), (Some(6), Some(4), Some(3)));
    assert_eq!(v["fps"].as_f64(), Some(30.0));

    // Raw RGB24 on stdin, the ffmpeg pipe, converted to Y4M and read back.
    let raw: Vec<u8> = (0..2 * 4 * 2 * 3).map(|i| (i * 5) as u8).collect();
    let conv = dir.join("conv.y4m");
    let out = marionette(&["probe", "-", "--size", "4x2", "--fps", "25", "--y4m", conv.to_str().unwrap()], Some(&raw));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), "-: 4x2, 25.000 fps, 2 frames");
    let out = marionette(&["probe", conv.to_str().unwrap(), "--json"], None);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((v["frames"].as_u64(), v["fps"].as_f64()), (Some(2), Some(25.0)));
}

#[test]
fn y4m_on_stdin_is_recognised_by_its_signature() {
    let dir = scratch("stdin-y4m");
    let clip = dir.join("clip.y4m");
    write_y4m(&clip, 3);
    let bytes = std::fs::read(&clip).unwrap();
    let out = marionette(&["probe", "-", "--json"], Some(&bytes));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((v["width"].as_u64(), v["height"].as_u64(), v["frames"].as_u64()), (Some(6), Some(4), Some(3)));
    assert_eq!((v["fps"].as_f64(), v["last_timestamp"].as_f64()), (Some(30.0), Some(2.0 / 30.0)));

    let line = fails(&["probe", "-"], Some(&[]));
    assert!(line.contains("stdin: no input") && line.contains("Y4M"), "{line}");
}

/// True when ffmpeg is on PATH; outside CI a test without it is skipped with
/// a message, under CI (`CI` set) its absence fails the test.
fn have_ffmpeg() -> bool {
    let found = Command::new("ffmpeg")
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !found {
        assert!(std::env::var_os("CI").is_none(), "ffmpeg must be installed under CI (.ci/setup)");
        eprintln!("skipped: ffmpeg is not on PATH");
    }
    found
}

/// `marionette ARGS` with `env` set, failing the test if it runs longer
/// than a minute (a decoder that hangs must not hang the suite).
fn marionette_timed(args: &[&str], env: &[(&str, &std::ffi::OsStr)]) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_marionette"))
        .args(args)
        .env_remove("RUST_LOG")
        .envs(env.iter().copied())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let drain = |mut pipe: Box<dyn std::io::Read + Send>| {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            let _ = pipe.read_to_end(&mut bytes);
            bytes
        })
    };
    let stdout = drain(Box::new(child.stdout.take().unwrap()));
    let stderr = drain(Box::new(child.stderr.take().unwrap()));
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        let timed_out = std::time::Instant::now() > deadline;
        if timed_out {
            let _ = child.kill();
            let _ = child.wait();
        }
        assert!(!timed_out, "marionette {args:?} still running after a minute");
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    Output { status, stdout: stdout.join().unwrap(), stderr: stderr.join().unwrap() }
}

/// The one stderr line of a clean failure.
fn one_line_failure(args: &[&str], out: &Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{args:?}: not one line: {err:?}");
    lines[0].to_owned()
}

#[test]
fn video_files_open_through_ffmpeg() {
    if !have_ffmpeg() {
        return;
    }
    let dir = scratch("ffmpeg");
    let y4m = dir.join("synth.y4m");
    let out = marionette_timed(
        &["synth", "-o", y4m.to_str().unwrap(), "--frames", "20", "--size", "160x120", "--fps", "25"],
        &[],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let encoders = Command::new("ffmpeg").args(["-hide_banner", "-encoders"]).output().unwrap();
    let codec = if String::from_utf8_lossy(&encoders.stdout).contains(" libx264 ") { "libx264" } else { "mpeg4" };
    let mp4 = dir.join("clip.mp4");
    let status = Command::new("ffmpeg")
        .args(["-v", "error", "-nostdin", "-y", "-i"])
        .arg(&y4m)
        .args(["-c:v", codec, "-pix_fmt", "yuv420p"])
        .arg(&mp4)
        .status()
        .unwrap();
    assert!(status.success(), "ffmpeg could not encode {}", mp4.display());

    let out = marionette_timed(&["probe", mp4.to_str().unwrap(), "--json"], &[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((v["width"].as_u64(), v["height"].as_u64(), v["frames"].as_u64()), (Some(160), Some(120), Some(20)));
    assert_eq!(v["fps"].as_f64(), Some(25.0));
    assert!((v["last_timestamp"].as_f64().unwrap() - 19.0 / 25.0).abs() < 1e-9, "{v}");

    // ffmpeg's own pipe: `ffmpeg -i clip.mp4 -f yuv4mpegpipe - | marionette probe -`.
    let mut ffmpeg = Command::new("ffmpeg")
        .args(["-v", "error", "-nostdin", "-i"])
        .arg(&mp4)
        .args(["-f", "yuv4mpegpipe", "-"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_marionette"))
        .args(["probe", "-"])
        .env_remove("RUST_LOG")
        .stdin(Stdio::from(ffmpeg.stdout.take().unwrap()))
        .output()
        .unwrap();
    assert!(ffmpeg.wait().unwrap().success());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), "-: 160x120, 25.000 fps, 20 frames");

    // A file of random bytes named .mp4 fails on one line, and soon.
    let noise = dir.join("noise.mp4");
    // Bytes of no container: a sequence with no signature in it.
    let bytes: Vec<u8> = (0u32..32 * 1024).map(|i| (i.wrapping_mul(7919) % 251) as u8).collect();
    std::fs::write(&noise, &bytes).unwrap();
    let args = ["probe", noise.to_str().unwrap()];
    let line = one_line_failure(&args, &marionette_timed(&args, &[]));
    assert!(line.starts_with(&format!("marionette: {}: ffmpeg cannot decode it: ", noise.display())), "{line}");
}

#[test]
fn without_ffmpeg_the_error_names_the_package() {
    let dir = scratch("no-ffmpeg");
    let clip = dir.join("clip.mkv");
    std::fs::write(&clip, [0x1a, 0x45, 0xdf, 0xa3, 0, 0, 0, 0]).unwrap();
    let empty = dir.join("empty-path");
    std::fs::create_dir_all(&empty).unwrap();
    let args = ["probe", clip.to_str().unwrap()];
    let out = marionette_timed(&args, &[("PATH", empty.as_os_str())]);
    let line = one_line_failure(&args, &out);
    assert!(
        line.contains("clip.mkv") && line.contains("ffmpeg, which is not on PATH")
            && line.contains("install ffmpeg (Debian: apt-get install ffmpeg)"),
        "{line}"
    );
}
