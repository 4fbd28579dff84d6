use std::io::Cursor;
use std::path::PathBuf;

use super::*;

/// A fresh, empty scratch directory for one test.
fn scratch(test: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("marionette-sources-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn solid_png(path: &Path, w: u32, h: u32, rgb: [u8; 3]) {
    ::image::RgbImage::from_pixel(w, h, ::image::Rgb(rgb))
        .save(path)
        .unwrap();
}

fn err_of(spec: &str, options: &SourceOptions) -> String {
    let e = open_source(spec, options).unwrap_err().to_string();
    assert!(!e.contains('\n'), "{e}");
    e
}

#[test]
fn missing_file() {
    let e = err_of("/nonexistent/clip.y4m", &SourceOptions::default());
    assert_eq!(e, "/nonexistent/clip.y4m: no such file or directory");
}

#[test]
fn not_an_image() {
    let dir = scratch("not-an-image");
    let p = dir.join("notes.txt");
    std::fs::write(&p, "just some text\n").unwrap();
    let e = err_of(p.to_str().unwrap(), &SourceOptions::default());
    assert!(
        e.starts_with(p.to_str().unwrap()) && e.contains("not an image"),
        "{e}"
    );
    // A PNG signature with garbage after it is a corrupt image.
    let p = dir.join("broken.png");
    std::fs::write(&p, b"\x89PNG\r\n\x1a\n\0\0\0garbage").unwrap();
    let e = err_of(p.to_str().unwrap(), &SourceOptions::default());
    assert!(e.starts_with(p.to_str().unwrap()), "{e}");
}

#[test]
fn still_image_is_one_frame() {
    let dir = scratch("still");
    let p = dir.join("photo.png");
    let mut img = ::image::RgbImage::new(3, 2);
    img.put_pixel(2, 1, ::image::Rgb([10, 20, 30]));
    img.save(&p).unwrap();
    let mut s = open_source(p.to_str().unwrap(), &SourceOptions::default()).unwrap();
    assert_eq!((s.width(), s.height(), s.fps()), (3, 2, None));
    let f = s.next_frame().unwrap().unwrap();
    assert_eq!((f.index, f.width, f.height), (0, 3, 2));
    assert_eq!(&f.rgb[15..18], &[10, 20, 30]);
    assert!(s.next_frame().unwrap().is_none());

    // JPEG, decoded by the image crate: a solid colour survives closely.
    let j = dir.join("photo.jpg");
    ::image::RgbImage::from_pixel(16, 8, ::image::Rgb([200, 40, 90]))
        .save(&j)
        .unwrap();
    let f = open_source(j.to_str().unwrap(), &SourceOptions::default())
        .unwrap()
        .next_frame()
        .unwrap()
        .unwrap();
    assert!(
        f.rgb
            .chunks_exact(3)
            .all(|p| p[0].abs_diff(200) < 6 && p[1].abs_diff(40) < 6 && p[2].abs_diff(90) < 6)
    );
}

#[test]
fn directory_in_numeric_order() {
    let dir = scratch("dir");
    // Lexical order would be 1, 10, 2.
    solid_png(&dir.join("frame_10.png"), 4, 2, [10, 0, 0]);
    solid_png(&dir.join("frame_2.png"), 4, 2, [2, 0, 0]);
    solid_png(&dir.join("frame_1.png"), 4, 2, [1, 0, 0]);
    std::fs::write(dir.join("README.txt"), "ignored").unwrap();
    solid_png(&dir.join("cover.png"), 9, 9, [0, 0, 0]); // no number: ignored
    let opts = SourceOptions {
        fps: Some(10.0),
        ..Default::default()
    };
    let mut s = open_source(dir.to_str().unwrap(), &opts).unwrap();
    assert_eq!(
        (s.width(), s.height(), s.fps(), s.len_hint()),
        (4, 2, Some(10.0), Some(3))
    );
    let got: Vec<(u64, f64, u8)> = frames(s.as_mut())
        .map(|f| f.unwrap())
        .map(|f| (f.index, f.timestamp, f.rgb[0]))
        .collect();
    assert_eq!(got, vec![(0, 0.0, 1), (1, 0.1, 2), (2, 0.2, 10)]);
}

#[test]
fn directory_errors() {
    let dir = scratch("dir-errors");
    let e = err_of(dir.to_str().unwrap(), &SourceOptions::default());
    assert!(e.contains("no numbered PNG or JPEG frames"), "{e}");

    solid_png(&dir.join("0.png"), 4, 2, [0, 0, 0]);
    solid_png(&dir.join("1.png"), 5, 2, [0, 0, 0]);
    let mut s = open_source(dir.to_str().unwrap(), &SourceOptions::default()).unwrap();
    assert!(s.next_frame().unwrap().is_some());
    let e = s.next_frame().unwrap_err().to_string();
    assert!(
        e.contains("1.png") && e.contains("frame 1") && e.contains("5x2"),
        "{e}"
    );
    assert!(s.next_frame().unwrap().is_none());

    solid_png(&dir.join("01.png"), 4, 2, [0, 0, 0]);
    let e = err_of(dir.to_str().unwrap(), &SourceOptions::default());
    assert!(e.contains("two frames numbered 1"), "{e}");
}

#[test]
fn raw_stream_and_its_short_last_frame() {
    let bytes: Vec<u8> = (0..(2 * 2 * 3 * 2 + 5)).map(|i| i as u8).collect();
    let mut s = RawRgbSource::new(Cursor::new(bytes), "stdin", 2, 2, 25.0).unwrap();
    let mut f = Frame {
        index: 0,
        timestamp: 0.0,
        width: 0,
        height: 0,
        rgb: Vec::new(),
    };
    assert!(s.read_into(&mut f).unwrap());
    assert_eq!((f.index, f.width, f.height, f.rgb[0]), (0, 2, 2, 0));
    assert!(s.read_into(&mut f).unwrap());
    assert_eq!((f.index, f.timestamp, f.rgb[0]), (1, 0.04, 12));
    let e = s.read_into(&mut f).unwrap_err().to_string();
    assert_eq!(
        e,
        "stdin frame 2: short frame: 5 of 12 bytes (2x2 RGB24); is --size right for this stream?"
    );

    let mut s = RawRgbSource::new(Cursor::new(vec![0u8; 24]), "stdin", 2, 2, 25.0).unwrap();
    assert_eq!(frames(&mut s).count(), 2);
}

#[test]
fn raw_file_needs_a_size() {
    let dir = scratch("raw-file");
    let p = dir.join("clip.rgb");
    std::fs::write(&p, [7u8; 18]).unwrap();
    let e = err_of(p.to_str().unwrap(), &SourceOptions::default());
    assert!(e.contains("--size"), "{e}");
    let opts = SourceOptions {
        size: Some((3, 1)),
        fps: None,
    };
    let mut s = open_source(p.to_str().unwrap(), &opts).unwrap();
    assert_eq!(frames(s.as_mut()).filter(Result::is_ok).count(), 2);
}

#[test]
fn y4m_by_extension_or_signature() {
    let dir = scratch("y4m");
    let f = Frame::new(0, 0.0, 2, 2, vec![50; 12]).unwrap();
    for name in ["a.y4m", "b.video"] {
        let p = dir.join(name);
        let mut w = Y4mWriter::create(
            &p,
            2,
            2,
            Y4mWriterOptions::default().with_fps(15.0).unwrap(),
        )
        .unwrap();
        w.write_frame(&f).unwrap();
        w.finish().unwrap();
        let mut s = open_source(p.to_str().unwrap(), &SourceOptions::default()).unwrap();
        assert_eq!(s.fps(), Some(15.0));
        let back = s.next_frame().unwrap().unwrap();
        assert!(
            back.rgb.iter().all(|&v| v.abs_diff(50) <= 1),
            "{:?}",
            back.rgb
        );
    }
    let p = dir.join("empty.y4m");
    std::fs::write(&p, b"").unwrap();
    assert!(err_of(p.to_str().unwrap(), &SourceOptions::default()).contains("empty"));
}

/// [`open_stream`] on bytes, as `-` opens stdin.
fn stream_of(bytes: &[u8], options: &SourceOptions) -> Result<Box<dyn FrameSource>, HostError> {
    open_stream(Cursor::new(bytes.to_vec()), "stdin", options)
}

#[test]
fn stream_is_y4m_by_its_signature_else_raw() {
    let mut y4m = Vec::new();
    let mut w = Y4mWriter::new(
        &mut y4m,
        "mem",
        2,
        2,
        Y4mWriterOptions::default().with_fps(12.0).unwrap(),
    )
    .unwrap();
    for v in [20u8, 200] {
        w.write_frame(&Frame::new(0, 0.0, 2, 2, vec![v; 12]).unwrap()).unwrap();
    }
    w.finish().unwrap();
    // --size does not turn a Y4M stream into raw.
    for size in [None, Some((4, 4))] {
        let mut s = stream_of(&y4m, &SourceOptions { size, fps: None }).unwrap();
        assert_eq!((s.name(), s.width(), s.height(), s.fps()), ("stdin", 2, 2, Some(12.0)));
        let got: Vec<(f64, u8)> = frames(s.as_mut()).map(|f| f.unwrap()).map(|f| (f.timestamp, f.rgb[0])).collect();
        assert_eq!(got.len(), 2);
        assert_eq!(got[1].0, 1.0 / 12.0);
        assert!(got[0].1.abs_diff(20) <= 1 && got[1].1.abs_diff(200) <= 1, "{got:?}");
    }
    // A stream shorter than the signature, and bytes that only resemble it.
    let e = stream_of(b"YUV4", &SourceOptions::default()).err().unwrap().to_string();
    assert!(e.starts_with("stdin: ") && e.contains("--size"), "{e}");
    let raw = b"YUV4MPEG2_and_more_bytes";
    let opts = SourceOptions { size: Some((2, 2)), fps: None };
    let mut s = stream_of(raw, &opts).unwrap();
    // The peeked bytes are part of the first raw frame.
    assert_eq!(&s.next_frame().unwrap().unwrap().rgb[..], &raw[..12]);
    let e = stream_of(b"YUV4MPEG2 W2\n", &SourceOptions::default()).err().unwrap().to_string();
    assert!(e.starts_with("stdin: ") && e.contains("height"), "{e}");
}

#[test]
fn specs_that_are_not_files() {
    let e = stream_of(b"", &SourceOptions::default()).err().unwrap().to_string();
    assert_eq!(e, "stdin: no input (expected a Y4M stream, or raw RGB24 frames with --size WxH)");
    let e = stream_of(&[0u8; 24], &SourceOptions::default()).err().unwrap().to_string();
    assert!(e.starts_with("stdin: ") && e.contains("--size"), "{e}");
    assert!(err_of("synth:nonexistent.toml", &SourceOptions::default()).starts_with("synth:nonexistent.toml: "));
    #[cfg(not(feature = "camera"))]
    assert!(err_of("/dev/video0", &SourceOptions::default()).contains("--features camera"));
    let e = err_of(
        "-",
        &SourceOptions {
            size: Some((2, 2)),
            fps: Some(0.0),
        },
    );
    assert!(e.contains("frame rate"), "{e}");
}

#[test]
fn sizes() {
    assert_eq!(parse_size("640x480").unwrap(), (640, 480));
    assert_eq!(parse_size("1920X1080").unwrap(), (1920, 1080));
    for bad in ["640", "0x480", "640x", "x", "-1x2", "640x480x3", "99999x2"] {
        assert!(parse_size(bad).is_err(), "{bad}");
    }
}
