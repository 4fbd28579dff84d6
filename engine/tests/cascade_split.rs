//! A detection split between devices on single cores (`SplitCascade`)
//! finds the candidates of one device, on the shared photos; its level
//! split and its errors.

use marionette_engine::affinity::{allowed_cpus, pin_current_thread};
use marionette_engine::cascade::split::{SplitCascade, chunk_levels};
use marionette_engine::cascade::{Cascade, DetectParams, gpu::GpuCascade, scale_levels};
use marionette_engine::testing::{shared_dir, test_gpu};

fn cascade() -> Option<Cascade> {
    marionette_engine::testing::default_cascade()
}

fn params() -> DetectParams {
    DetectParams { scale_factor: 1.1, min_neighbors: 3, min_size: (24, 24), max_size: None }
}

/// Two workers on the first two CPUs this process may use (one CPU twice
/// where it has one), and three, so that a core carries two workers; three
/// frames of each photo (each worker takes several chunks a frame, which
/// share its upload and gray frame), and then frames of one size whose
/// pixels change every frame, so that a worker that kept the frame before's
/// upload or gray frame would miss or invent candidates.
#[test]
fn split_detection_finds_the_candidates_of_one_device() {
    let (Some(gpu), Some(c), Some(shared)) = (test_gpu(), cascade(), shared_dir()) else { return };
    let cpus = allowed_cpus();
    let two = vec![cpus[0], *cpus.get(1).unwrap_or(&cpus[0])];
    let three = vec![two[0], two[1], two[0]];
    let mut one = GpuCascade::new(gpu, &c).unwrap();
    let mut splits: Vec<SplitCascade> =
        [two, three].iter().map(|cpus| SplitCascade::new(&Default::default(), &c, cpus).unwrap()).collect();
    assert_eq!(splits[0].adapter_name(), gpu.report().name);
    let mut total = 0;
    for name in ["feat_multi_face.png", "fr_obama3.png", "sk_astronaut.png"] {
        let path = shared.join("faces/images").join(name);
        let img = image::open(&path).unwrap().to_rgb8();
        let (w, h) = img.dimensions();
        let mut want = one.detect_raw_rgb(gpu, img.as_raw(), w, h, &params()).unwrap();
        want.sort_unstable();
        assert!(!want.is_empty(), "{name}: no candidates at all");
        total += want.len();
        for s in &mut splits {
            // A device's own order depends on its atomic appends: compare
            // sets.
            for frame in 0..3 {
                let mut got = s.detect_raw_rgb(img.as_raw(), w, h, &params()).unwrap();
                got.sort_unstable();
                assert_eq!(got, want, "{name} frame {frame}: split over CPUs {:?}", s.cpus());
            }
        }
    }
    // One size, new pixels every frame: a photo, it mirrored, it again.
    let img = image::open(shared.join("faces/images/feat_multi_face.png")).unwrap().to_rgb8();
    let flipped = image::imageops::flip_horizontal(&img);
    let (w, h) = img.dimensions();
    let mut want = Vec::new();
    for frame in [&img, &flipped] {
        let mut v = one.detect_raw_rgb(gpu, frame.as_raw(), w, h, &params()).unwrap();
        v.sort_unstable();
        want.push(v);
    }
    assert_ne!(want[0], want[1], "a mirrored photo gives other candidates");
    for s in &mut splits {
        for (k, frame) in [&img, &flipped, &img, &flipped].into_iter().enumerate() {
            let mut got = s.detect_raw_rgb(frame.as_raw(), w, h, &params()).unwrap();
            got.sort_unstable();
            assert_eq!(got, want[k % 2], "frame {k} of changing pixels: split over CPUs {:?}", s.cpus());
        }
    }
    eprintln!("{total} candidates, identical split and whole");
}

#[test]
fn levels_are_chunked_in_order_largest_windows_first() {
    let Some(c) = cascade() else { return };
    for (w, h) in [(640, 480), (1280, 720), (100, 80)] {
        let levels = scale_levels(&c, w, h, &params()).unwrap();
        let windows = |ls: &[marionette_engine::cascade::ScaleLevel]| -> u64 {
            ls.iter().map(|l| u64::from(l.grid().0) * u64::from(l.grid().1)).sum()
        };
        for workers in 1..=4 {
            let chunks = chunk_levels(&levels, workers);
            // In order, complete, none empty, at most 4 a worker and one.
            assert_eq!(chunks.concat(), levels, "{w}x{h}, {workers} workers");
            assert!(chunks.iter().all(|c| !c.is_empty()));
            assert!(chunks.len() <= 4 * workers + 1);
            // The last chunks are the small ones: the last has at most the
            // windows of the first.
            let (first, last) = (windows(chunks[0]), windows(chunks[chunks.len() - 1]));
            assert!(last <= first, "{w}x{h}, {workers} workers: first {first}, last {last}");
            if levels.len() >= 20 {
                assert!(chunks.len() >= 2 * workers, "{w}x{h}, {workers} workers: {} chunks", chunks.len());
            }
        }
    }
    assert!(chunk_levels(&[], 2).is_empty());
}

#[test]
fn bad_cpus_are_errors_that_name_them() {
    let (Some(_gpu), Some(c)) = (test_gpu(), cascade()) else { return };
    let e = SplitCascade::new(&Default::default(), &c, &[]).unwrap_err().to_string();
    assert!(e.contains("at least one CPU"), "{e}");
    let e = SplitCascade::new(&Default::default(), &c, &[100_000]).unwrap_err().to_string();
    assert!(e.contains("CPU 100000") && e.contains("may run on"), "{e}");
    let e = pin_current_thread(100_000).unwrap_err().to_string();
    assert!(e.contains("CPU 100000"), "{e}");
    // A bad frame from a good detector is an error too, and the workers live on.
    let mut s = SplitCascade::new(&Default::default(), &c, &allowed_cpus()[..1]).unwrap();
    assert!(s.detect_raw_rgb(&[0; 10], 64, 64, &params()).is_err());
    assert!(s.detect_raw_rgb(&vec![0; 64 * 64 * 3], 64, 64, &params()).unwrap().is_empty());
}

/// One device searching runs of levels that change from frame to frame, as
/// a split's workers do: each run's plan is parked and taken up again
/// (`GpuCascade`'s spare plans, more runs than it keeps), and every run
/// finds what a fresh device finds at those levels.
#[test]
fn runs_of_levels_that_change_keep_their_candidates() {
    let (Some(gpu), Some(c), Some(shared)) = (test_gpu(), cascade(), shared_dir()) else { return };
    let img = image::open(shared.join("faces/images/fr_obama3.png")).unwrap().to_rgb8();
    let (w, h) = img.dimensions();
    let levels = scale_levels(&c, w, h, &params()).unwrap();
    let cuts = [3, 5, 3, 7, 9, 11, 3, 5, 11];
    assert!(levels.len() > 11, "{} levels", levels.len());
    let mut want = Vec::new();
    for &cut in &cuts[..6] {
        let mut fresh = GpuCascade::new(gpu, &c).unwrap();
        let mut rects = fresh.detect_raw_rgb_levels(gpu, img.as_raw(), w, h, &levels[..cut]).unwrap();
        rects.sort_unstable();
        want.push((cut, rects));
    }
    let mut one = GpuCascade::new(gpu, &c).unwrap();
    for &cut in &cuts {
        let mut got = one.detect_raw_rgb_levels(gpu, img.as_raw(), w, h, &levels[..cut]).unwrap();
        got.sort_unstable();
        let expected = &want.iter().find(|(k, _)| *k == cut).unwrap().1;
        assert_eq!(&got, expected, "levels 0..{cut}");
    }
    assert!(want.iter().any(|(_, r)| !r.is_empty()), "some run finds candidates");
}
