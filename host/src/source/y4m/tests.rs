use std::io::Cursor;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

fn frame(index: u64, w: u32, h: u32, rgb: Vec<u8>) -> Frame {
    Frame::new(index, 0.0, w, h, rgb).unwrap()
}

/// A frame in which every 2x2 block (aligned at even coordinates) has one
/// colour, so 4:2:0 subsampling loses nothing but rounding.
fn blocky(rng: &mut ChaCha8Rng, w: u32, h: u32) -> Frame {
    let bw = w.div_ceil(2) as usize;
    let colours: Vec<[u8; 3]> = (0..bw * h.div_ceil(2) as usize)
        .map(|_| rng.random())
        .collect();
    let mut rgb = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h as usize {
        for x in 0..w as usize {
            rgb.extend_from_slice(&colours[(y / 2) * bw + x / 2]);
        }
    }
    frame(0, w, h, rgb)
}

fn write(frames: &[Frame], options: Y4mWriterOptions) -> Vec<u8> {
    let (w, h) = (frames[0].width, frames[0].height);
    let mut wr = Y4mWriter::new(Vec::new(), "mem.y4m", w, h, options).unwrap();
    for f in frames {
        wr.write_frame(f).unwrap();
    }
    wr.finish().unwrap()
}

fn read_all(bytes: &[u8]) -> Result<Vec<Frame>, HostError> {
    let mut r = Y4mReader::new(Cursor::new(bytes), "mem.y4m", None)?;
    let mut out = Vec::new();
    while let Some(f) = r.next_frame()? {
        out.push(f);
    }
    Ok(out)
}

fn max_diff(a: &Frame, b: &Frame) -> u8 {
    a.rgb
        .iter()
        .zip(&b.rgb)
        .map(|(x, y)| x.abs_diff(*y))
        .max()
        .unwrap_or(0)
}

#[test]
fn header_written_as_ffmpeg_would() {
    let f = frame(0, 3, 1, vec![255, 0, 0, 0, 255, 0, 0, 0, 255]);
    let bytes = write(&[f], Y4mWriterOptions::default().with_fps(29.97).unwrap());
    let text = String::from_utf8_lossy(&bytes[..bytes.iter().position(|&b| b == b'\n').unwrap()])
        .to_string();
    assert_eq!(
        text,
        "YUV4MPEG2 W3 H1 F30000:1001 Ip A1:1 C444 XCOLORRANGE=FULL"
    );
    // Full-range BT.601 of red, green, blue: Y = 0.299 R + 0.587 G + 0.114 B,
    // Cb = 128 + (B - Y)/1.772, Cr = 128 + (R - Y)/1.402 (rounded, clamped).
    let planes = &bytes[text.len() + 1 + b"FRAME\n".len()..];
    assert_eq!(&planes[0..3], &[76, 150, 29], "Y");
    assert_eq!(&planes[3..6], &[85, 44, 255], "Cb");
    assert_eq!(&planes[6..9], &[255, 21, 107], "Cr");
}

#[test]
fn reads_a_hand_made_limited_420_stream() {
    // 2x2, one chroma sample: limited-range BT.601 codes.
    let mut bytes = b"YUV4MPEG2 W2 H2 F25:1 C420mpeg2\nFRAME\n".to_vec();
    bytes.extend_from_slice(&[16, 235, 126, 126]); // black, white, two mid greys
    bytes.extend_from_slice(&[128, 128]); // Cb, Cr neutral
    bytes.extend_from_slice(b"FRAME Ixyz\n");
    bytes.extend_from_slice(&[81, 81, 81, 81, 90, 240]); // BT.601 limited red
    let frames = read_all(&bytes).unwrap();
    assert_eq!(frames.len(), 2);
    assert_eq!(&frames[0].rgb[0..6], &[0, 0, 0, 255, 255, 255]);
    // (126-16)*255/219 = 128.08
    assert_eq!(&frames[0].rgb[6..9], &[128, 128, 128]);
    for px in frames[1].rgb.chunks_exact(3) {
        assert!(px[0] >= 253 && px[1] <= 2 && px[2] <= 2, "{px:?}");
    }
    assert_eq!(frames[1].index, 1);
    assert!((frames[1].timestamp - 0.04).abs() < 1e-12);
}

#[test]
fn round_trip_444_full_and_limited() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for (range, tol) in [(ColorRange::Full, 2), (ColorRange::Limited, 3)] {
        let frames: Vec<Frame> = (0..3)
            .map(|i| {
                let rgb: Vec<u8> = (0..5 * 4 * 3).map(|_| rng.random()).collect();
                frame(i, 5, 4, rgb)
            })
            .collect();
        let opts = Y4mWriterOptions {
            range,
            ..Default::default()
        };
        let bytes = write(&frames, opts);
        let back = read_all(&bytes).unwrap();
        assert_eq!(back.len(), 3);
        for (a, b) in frames.iter().zip(&back) {
            assert_eq!((b.width, b.height), (5, 4));
            let d = max_diff(a, b);
            assert!(d <= tol, "{range:?}: max difference {d}");
        }
    }
}

#[test]
fn round_trip_420_on_odd_sizes() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for (w, h) in [(1, 1), (3, 5), (7, 2), (33, 17)] {
        for (range, tol) in [(ColorRange::Full, 2), (ColorRange::Limited, 3)] {
            let f = blocky(&mut rng, w, h);
            let opts = Y4mWriterOptions {
                chroma: Y4mChroma::C420jpeg,
                range,
                fps_num: 24,
                fps_den: 1,
            };
            let bytes = write(std::slice::from_ref(&f), opts);
            let header_len = bytes.iter().position(|&b| b == b'\n').unwrap() + 1;
            let (cw, ch) = (w.div_ceil(2) as usize, h.div_ceil(2) as usize);
            assert_eq!(bytes.len(), header_len + 6 + (w * h) as usize + 2 * cw * ch);
            let back = read_all(&bytes).unwrap();
            assert_eq!(back.len(), 1);
            let d = max_diff(&f, &back[0]);
            assert!(d <= tol, "{w}x{h} {range:?}: max difference {d}");
        }
    }
}

#[test]
fn full_and_limited_range_decode_differently() {
    // Code 16 is black in limited range and a dark grey (16) in full range.
    let mk = |range: &str| format!("YUV4MPEG2 W1 H1 F1:1 C444 {range}\nFRAME\n").into_bytes();
    let mut lim = mk("");
    lim.extend_from_slice(&[16, 128, 128]);
    let mut full = mk("XCOLORRANGE=FULL");
    full.extend_from_slice(&[16, 128, 128]);
    assert_eq!(read_all(&lim).unwrap()[0].rgb, vec![0, 0, 0]);
    assert_eq!(read_all(&full).unwrap()[0].rgb, vec![16, 16, 16]);
}

#[test]
fn mono_and_422_and_bt709() {
    let mut mono = b"YUV4MPEG2 W2 H1 F30:1 Cmono XCOLORRANGE=FULL\nFRAME\n".to_vec();
    mono.extend_from_slice(&[0, 200]);
    assert_eq!(
        read_all(&mono).unwrap()[0].rgb,
        vec![0, 0, 0, 200, 200, 200]
    );

    let mut c422 = b"YUV4MPEG2 W3 H1 F30:1 C422\nFRAME\n".to_vec();
    c422.extend_from_slice(&[235, 235, 16, 128, 128, 128, 128]);
    assert_eq!(
        read_all(&c422).unwrap()[0].rgb,
        vec![255, 255, 255, 255, 255, 255, 0, 0, 0]
    );

    // BT.709 limited red is Y 63, Cb 102, Cr 240; under BT.601 it would not be red.
    let mut c709 = b"YUV4MPEG2 W1 H1 F30:1 C444 XCOLORMATRIX=BT709\nFRAME\n".to_vec();
    c709.extend_from_slice(&[63, 102, 240]);
    let px = read_all(&c709).unwrap()[0].rgb.clone();
    assert!(px[0] >= 253 && px[1] <= 2 && px[2] <= 3, "{px:?}");
}

#[test]
fn truncated_file_names_the_file_and_frame() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let frames: Vec<Frame> = (0..3).map(|_| blocky(&mut rng, 6, 4)).collect();
    let bytes = write(
        &frames,
        Y4mWriterOptions {
            chroma: Y4mChroma::C420jpeg,
            ..Default::default()
        },
    );
    // Cut inside frame 2's planes.
    let cut = &bytes[..bytes.len() - 5];
    let mut r = Y4mReader::new(Cursor::new(cut), "clip.y4m", None).unwrap();
    assert!(r.next_frame().unwrap().is_some());
    assert!(r.next_frame().unwrap().is_some());
    let e = r.next_frame().unwrap_err().to_string();
    assert!(
        e.contains("clip.y4m") && e.contains("frame 2") && e.contains("truncated"),
        "{e}"
    );
    assert!(!e.contains('\n'));
    // After an error the stream is over.
    assert!(r.next_frame().unwrap().is_none());

    // Cut inside a FRAME marker.
    let marker = bytes.len() - (6 + 24 + 2 * 3 * 2);
    let e = read_all(&bytes[..marker + 3]).unwrap_err().to_string();
    assert!(e.contains("frame 2"), "{e}");
}

#[test]
fn garbage_headers_are_errors() {
    let cases: &[(&[u8], &str)] = &[
        (b"", "empty"),
        (b"hello world\n", "not a Y4M"),
        (b"YUV4MPEG2 W10 H10 F30:1", "truncated"),
        (b"YUV4MPEG2 H10 F30:1\n", "width"),
        (b"YUV4MPEG2 W10 F30:1\n", "height"),
        (b"YUV4MPEG2 W0 H10 F30:1\n", "width"),
        (b"YUV4MPEG2 W99999999999 H10 F30:1\n", "width"),
        (b"YUV4MPEG2 W10 H10 F30:0\n", "frame rate"),
        (b"YUV4MPEG2 W10 H10\n", "frame rate"),
        (b"YUV4MPEG2 W10 H10 F30:1 C420p10\n", "C420p10"),
        (b"YUV4MPEG2 W10 H10 F30:1 C444alpha\n", "C444alpha"),
        (b"YUV4MPEG2 W10 H10 F30:1 XCOLORRANGE=WIDE\n", "XCOLORRANGE"),
        (b"YUV4MPEG2 W2 H2 F30:1\nFRAMX\n", "FRAME"),
        (b"YUV4MPEG2 W2 H2 F30:1\n\xff\xfe\n", "FRAME"),
    ];
    for (bytes, want) in cases {
        let e = read_all(bytes).unwrap_err().to_string();
        assert!(
            e.contains(want),
            "{:?}: {e}",
            String::from_utf8_lossy(bytes)
        );
        assert!(e.starts_with("mem.y4m"), "{e}");
        assert!(!e.contains('\n'), "{e}");
    }
    // The header's F may come from the caller when absent.
    let mut ok = b"YUV4MPEG2 W1 H1 C444\nFRAME\n".to_vec();
    ok.extend_from_slice(&[16, 128, 128]);
    let r = Y4mReader::new(Cursor::new(&ok[..]), "mem.y4m", Some(12.5)).unwrap();
    assert_eq!(r.fps(), Some(12.5));
}

#[test]
fn writer_rejects_a_frame_of_the_wrong_size() {
    let mut wr = Y4mWriter::new(Vec::new(), "out.y4m", 4, 4, Y4mWriterOptions::default()).unwrap();
    let e = wr
        .write_frame(&frame(0, 2, 2, vec![0; 12]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("out.y4m frame 0") && e.contains("2x2"), "{e}");
}

#[test]
fn random_bytes_never_panic() {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let valid = write(
        &[blocky(&mut rng, 8, 6), blocky(&mut rng, 8, 6)],
        Y4mWriterOptions {
            chroma: Y4mChroma::C420jpeg,
            ..Default::default()
        },
    );
    for case in 0..3000 {
        let bytes: Vec<u8> = match case % 3 {
            // Pure noise, sometimes behind the signature.
            0 => {
                let n = rng.random_range(0..200);
                let mut b: Vec<u8> = if rng.random() {
                    b"YUV4MPEG2 ".to_vec()
                } else {
                    Vec::new()
                };
                b.extend((0..n).map(|_| rng.random::<u8>()));
                b
            }
            // A valid stream with a few bytes flipped.
            1 => {
                let mut b = valid.clone();
                for _ in 0..rng.random_range(1..6) {
                    let i = rng.random_range(0..b.len());
                    b[i] = rng.random();
                }
                b
            }
            // Headers assembled from plausible tokens.
            _ => {
                let toks = [
                    "W", "H", "F", "C", "I", "A", "X", "FRAME", "\n", " ", ":", "0", "1", "7",
                    "420", "444", "mono",
                ];
                let mut s = String::from("YUV4MPEG2 ");
                for _ in 0..rng.random_range(0..30) {
                    s.push_str(toks[rng.random_range(0..toks.len())]);
                }
                let mut b = s.into_bytes();
                b.extend((0..rng.random_range(0..100)).map(|_| rng.random::<u8>()));
                b
            }
        };
        if let Ok(mut r) = Y4mReader::new(Cursor::new(&bytes[..]), "fuzz.y4m", None) {
            for _ in 0..4 {
                match r.next_frame() {
                    Ok(Some(f)) => assert_eq!(f.rgb.len(), (f.width * f.height * 3) as usize),
                    Ok(None) | Err(_) => break,
                }
            }
        }
    }
}

/// A file of bare `FRAME` lines knows its length (the progress bar's total);
/// one whose frames carry parameters, or that is cut short, does not claim one.
#[test]
fn file_length_from_its_size() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let frames: Vec<Frame> = (0..3).map(|_| blocky(&mut rng, 6, 4)).collect();
    let bytes = write(&frames, Y4mWriterOptions::default());
    let dir = std::env::temp_dir().join(format!("marionette-y4m-len-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("three.y4m");
    std::fs::write(&path, &bytes).unwrap();
    assert_eq!(Y4mReader::open(&path, None).unwrap().len_hint(), Some(3));
    std::fs::write(&path, &bytes[..bytes.len() - 1]).unwrap();
    assert_eq!(Y4mReader::open(&path, None).unwrap().len_hint(), None);
    let mut b = bytes.clone();
    let at = b.windows(6).position(|w| w == b"FRAME\n").unwrap();
    b.splice(at..at + 6, b"FRAME Ixyz\n".iter().copied());
    std::fs::write(&path, &b).unwrap();
    assert_eq!(Y4mReader::open(&path, None).unwrap().len_hint(), None);
    let _ = std::fs::remove_dir_all(&dir);
}
