use std::path::PathBuf;

use super::*;
use crate::source::{SourceOptions, Y4mChroma, Y4mWriter, Y4mWriterOptions, frames, open_source};

fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("marionette-ffmpeg-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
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
        assert!(
            std::env::var_os("CI").is_none(),
            "ffmpeg must be installed under CI (.ci/setup)"
        );
        eprintln!("skipped: ffmpeg is not on PATH");
    }
    found
}

/// A Y4M clip of `n` frames, `w x h`, each a flat grey whose level encodes
/// its index.
fn write_clip(path: &Path, w: u32, h: u32, n: u64, fps: f64) {
    let opts = Y4mWriterOptions {
        chroma: Y4mChroma::C420jpeg,
        ..Default::default()
    }
    .with_fps(fps)
    .unwrap();
    let mut out = Y4mWriter::create(path, w, h, opts).unwrap();
    for i in 0..n {
        let level = level_of(i);
        out.write_frame(&Frame::new(i, 0.0, w, h, vec![level; (w * h * 3) as usize]).unwrap())
            .unwrap();
    }
    out.finish().unwrap();
}

fn level_of(i: u64) -> u8 {
    (30 + (i * 17) % 200) as u8
}

/// Encodes `y4m` into `out` (the container from its extension): H.264 where
/// ffmpeg has libx264, else MPEG-4 part 2, both at high quality.
fn encode(y4m: &Path, out: &Path) {
    let encoders = Command::new("ffmpeg")
        .args(["-hide_banner", "-encoders"])
        .output()
        .unwrap();
    let codec: &[&str] = if String::from_utf8_lossy(&encoders.stdout).contains(" libx264 ") {
        &["-c:v", "libx264", "-qp", "4"]
    } else {
        &["-c:v", "mpeg4", "-q:v", "2"]
    };
    let status = Command::new("ffmpeg")
        .args(["-v", "error", "-nostdin", "-y", "-i"])
        .arg(y4m)
        .args(codec)
        .args(["-pix_fmt", "yuv420p"])
        .arg(out)
        .status()
        .unwrap();
    assert!(
        status.success(),
        "ffmpeg could not encode {}",
        out.display()
    );
}

#[test]
fn container_signatures() {
    let mut mp4 = vec![0, 0, 0, 0x20];
    mp4.extend_from_slice(b"ftypisom");
    assert!(sniff(&mp4));
    assert!(sniff(&[0x1a, 0x45, 0xdf, 0xa3, 1, 0, 0, 0]));
    assert!(sniff(b"RIFF\x10\0\0\0AVI LIST"));
    assert!(!sniff(b"RIFF\x10\0\0\0WAVEfmt "));
    let mut ts = vec![0u8; 189];
    ts[0] = 0x47;
    ts[188] = 0x47;
    assert!(sniff(&ts));
    assert!(!sniff(&ts[..100]));
    for not_video in [
        &b"\x89PNG\r\n\x1a\n"[..],
        b"\xff\xd8\xff\xe0",
        b"YUV4MPEG2 ",
        b"hello\n",
        b"",
    ] {
        assert!(!sniff(not_video), "{not_video:?}");
    }
}

#[test]
fn missing_ffmpeg_names_the_package() {
    let e = FfmpegSource::open_with(
        OsStr::new("/nonexistent/ffmpeg"),
        Path::new("clip.mp4"),
        None,
    )
    .unwrap_err()
    .to_string();
    assert_eq!(
        e,
        "clip.mp4: a video file needs ffmpeg, which is not on PATH: install ffmpeg (Debian: apt-get install ffmpeg)"
    );
}

#[test]
fn video_files_decode_at_the_container_rate() {
    if !have_ffmpeg() {
        return;
    }
    let dir = scratch("rate");
    let (w, h, n) = (34u32, 22u32, 12u64);
    // 25 fps in mp4; NTSC 29.97 (30000:1001) in Matroska, and in a file
    // whose name does not say what it is.
    for (fps, name, expect) in [
        (25.0, "clip.mp4", 25.0),
        (29.97, "clip.mkv", 30000.0 / 1001.0),
        (29.97, "clip-without-extension", 30000.0 / 1001.0),
    ] {
        let y4m = dir.join(format!("{name}.y4m"));
        write_clip(&y4m, w, h, n, fps);
        let video = dir.join(name);
        if name.contains('.') {
            encode(&y4m, &video);
        } else {
            let mp4 = dir.join("tmp.mp4");
            encode(&y4m, &mp4);
            std::fs::rename(&mp4, &video).unwrap();
        }
        // --fps applies only where the stream has no rate, as for Y4M.
        let opts = SourceOptions {
            size: None,
            fps: Some(7.0),
        };
        let mut s = open_source(video.to_str().unwrap(), &opts).unwrap();
        assert_eq!((s.width(), s.height()), (w, h), "{name}");
        assert!(
            (s.fps().unwrap() - expect).abs() < 1e-9,
            "{name}: {:?}",
            s.fps()
        );
        let got: Vec<Frame> = frames(s.as_mut()).map(|f| f.unwrap()).collect();
        assert_eq!(got.len() as u64, n, "{name}");
        for (i, f) in got.iter().enumerate() {
            assert_eq!((f.index, f.width, f.height), (i as u64, w, h), "{name}");
            assert!(
                (f.timestamp - i as f64 / expect).abs() < 1e-9,
                "{name} frame {i}: {}",
                f.timestamp
            );
            // Lossy, limited range, 4:2:0: a flat grey comes back close.
            let want = level_of(i as u64);
            let worst = f.rgb.iter().map(|&v| v.abs_diff(want)).max().unwrap();
            assert!(
                worst <= 6,
                "{name} frame {i}: {want} came back off by {worst}"
            );
        }
        assert!(s.next_frame().unwrap().is_none());
    }
}

#[test]
fn dropping_early_kills_and_reaps_ffmpeg() {
    if !have_ffmpeg() {
        return;
    }
    let dir = scratch("drop");
    let y4m = dir.join("long.y4m");
    // Far more than the pipe holds, so ffmpeg is blocked writing.
    write_clip(&y4m, 160, 120, 300, 30.0);
    let video = dir.join("long.mp4");
    encode(&y4m, &video);
    let mut s = FfmpegSource::open(&video, None).unwrap();
    assert!(s.next_frame().unwrap().is_some());
    let pid = s.pid().unwrap();
    assert!(Path::new(&format!("/proc/{pid}")).exists());
    drop(s);
    // Reaped: not even a zombie is left.
    assert!(
        !Path::new(&format!("/proc/{pid}")).exists(),
        "ffmpeg {pid} is still there"
    );
}

#[test]
fn corrupt_video_is_an_error_naming_it() {
    if !have_ffmpeg() {
        return;
    }
    let dir = scratch("corrupt");
    // Random bytes: ffmpeg finds no container in them.
    let noise = dir.join("noise.mp4");
    let mut x = 0x2545_f491_u32;
    let bytes: Vec<u8> = (0..64 * 1024)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x as u8
        })
        .collect();
    std::fs::write(&noise, &bytes).unwrap();
    let e = open_source(noise.to_str().unwrap(), &SourceOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(&format!("{}: ffmpeg cannot decode it: ", noise.display()))
            && !e.contains('\n'),
        "{e}"
    );
    assert!(!e.contains("file:"), "{e}");

    // Sound only.
    let sound = dir.join("sound.mkv");
    let status = Command::new("ffmpeg")
        .args([
            "-v",
            "error",
            "-nostdin",
            "-y",
            "-f",
            "lavfi",
            "-i",
            "sine=d=0.2",
        ])
        .arg(&sound)
        .status()
        .unwrap();
    assert!(status.success());
    let e = open_source(sound.to_str().unwrap(), &SourceOptions::default())
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        format!(
            "{}: ffmpeg cannot decode it: the file has no video stream",
            sound.display()
        )
    );

    // An mp4 cut short: ffmpeg writes its index last, so the cut loses it.
    let y4m = dir.join("clip.y4m");
    write_clip(&y4m, 64, 48, 30, 30.0);
    let mp4 = dir.join("clip.mp4");
    encode(&y4m, &mp4);
    let whole = std::fs::read(&mp4).unwrap();
    let cut = dir.join("cut.mp4");
    std::fs::write(&cut, &whole[..whole.len() / 2]).unwrap();
    let e = match open_source(cut.to_str().unwrap(), &SourceOptions::default()) {
        Err(e) => e,
        Ok(mut s) => frames(s.as_mut()).find_map(Result::err).unwrap(),
    }
    .to_string();
    assert!(
        e.starts_with(cut.to_str().unwrap()) && e.contains("ffmpeg cannot decode it: "),
        "{e}"
    );
}
