//! Godfather recognition's cost: identifying one face (crop, features,
//! projection, nearest person) with 10 and 100 people enrolled, from a
//! 640x480 frame and its detector box, and enrolling the 10th and the 20th
//! person (learning face space and calibrating the threshold).
//!
//! People are the shared ORL faces (s1-s20, images 1-5); for 100 people
//! each ORL face also stands mirrored, shifted and both, as other people.

#![expect(clippy::unwrap_used, clippy::expect_used, reason = "a benchmark: a failure must stop it")]

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use marionette_host::faces::{CROP_H, CROP_LEN, CROP_W, Godfathers, Gray, Method, Placement};

/// ORL person `p`'s image `i`, as a variant: 0 as is, 1 mirrored, 2
/// shifted 3 pixels, 3 both, 4 darker.
fn face(p: usize, i: usize, variant: usize) -> Vec<u8> {
    let dir = marionette_engine::testing::shared_dir().expect("../shared/identities/orl").join("identities/orl");
    let img = image::open(dir.join(format!("s{p}/{i}.pgm"))).unwrap().to_luma8().into_raw();
    (0..CROP_LEN)
        .map(|k| {
            let (x, y) = (k % CROP_W, k / CROP_W);
            let x = if variant % 2 == 1 { CROP_W - 1 - x } else { x };
            let x = if variant == 2 || variant == 3 { (x + 3).min(CROP_W - 1) } else { x };
            let v = img[y * CROP_W + x];
            if variant == 4 { (f32::from(v) * 0.7) as u8 } else { v }
        })
        .collect()
}

fn database(people: usize) -> Godfathers {
    let mut db = Godfathers::new(Method::Fisher);
    let mut all = Vec::new();
    for k in 0..people {
        let crops = (1..=5).map(|i| (format!("s{}/{i} v{}", k % 20 + 1, k / 20), face(k % 20 + 1, i, k / 20))).collect();
        all.push((format!("p{k}"), crops));
    }
    // One learning for the whole database: the people are enrolled at once.
    let start = Instant::now();
    for (name, crops) in all {
        db.add(&name, crops).unwrap();
    }
    db.learn().unwrap();
    eprintln!("{people} people learnt in {:.2} s", start.elapsed().as_secs_f64());
    db
}

/// A 640x480 frame with ORL face `p`/10 pasted at 2x (a 184x224 face).
fn frame(p: usize) -> (Vec<u8>, Placement) {
    let (w, h) = (640, 480);
    let crop = face(p, 10, 0);
    let mut gray = vec![90u8; w * h];
    for y in 0..2 * CROP_H {
        for x in 0..2 * CROP_W {
            gray[(100 + y) * w + 200 + x] = crop[(y / 2) * CROP_W + x / 2];
        }
    }
    (gray, Placement { x: 200.0, y: 100.0, width: 2.0 * CROP_W as f64, height: 2.0 * CROP_H as f64, angle: 0.0 })
}

fn faces(c: &mut Criterion) {
    let mut g = c.benchmark_group("faces");
    g.sample_size(10);
    let (gray, placement) = frame(3);
    for people in [10, 100] {
        let db = database(people);
        let view = Gray::new(&gray, 640, 480).unwrap();
        g.bench_function(format!("identify one face, {people} enrolled"), |b| {
            b.iter(|| black_box(db.identify(&view, &placement, None).unwrap()));
        });
    }
    for people in [10, 20] {
        let db = database(people - 1);
        let crops: Vec<_> = (1..=5).map(|i| (format!("s20/{i} darker"), face(20, i, 4))).collect();
        g.bench_function(format!("enrol the {people}th person"), |b| {
            b.iter(|| {
                let mut d = db.clone();
                d.enrol("new", crops.clone()).unwrap();
                black_box(d)
            });
        });
    }
    g.finish();
}

criterion_group!(benches, faces);
criterion_main!(benches);
