//! The gesture recogniser's cost per frame, over the whole vocabulary
//! performed by the synthetic performer (its exact hands put on the gesture
//! plane), and, printed once, how long after each performance's end its
//! event came out.

#![expect(clippy::unwrap_used, reason = "a benchmark: a failure must stop it")]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use marionette_host::gestures::eval::{perfect_frames, rhythm_latencies, truth_gestures};
use marionette_host::gestures::{Geometry, GestureFrame, Recognizer, Vocabulary};
use marionette_host::synth::{Performer, Script, SynthConfig};

fn scene() -> (Geometry, Vec<GestureFrame>, Vec<marionette_host::synth::TruthLine>) {
    let cfg = SynthConfig { script: Script::builtin("vocabulary").unwrap(), seed: 61, styled: true, ..SynthConfig::default() };
    perfect_frames(&Performer::new(cfg).unwrap()).unwrap()
}

fn recogniser(c: &mut Criterion) {
    let (geometry, frames, truth) = scene();
    let vocab = Vocabulary::builtin().unwrap();
    // Latency: the frame an event comes out at, less its performance's end
    // (the first frame past its label).
    let performances = truth_gestures(&truth);
    let mut r = Recognizer::new(geometry, vocab.clone());
    let emitted: Vec<_> = frames.iter().flat_map(|f| r.push(*f).into_iter().map(|e| (f.t, e))).collect();
    let late = rhythm_latencies(&performances, &emitted, 1.0 / 30.0);
    let rhythm: Vec<f64> = late.iter().map(|l| l.1).collect();
    eprintln!(
        "{} events; rhythms out {:.2} s (mean) and {:.2} s (worst) after the performance's end; holds out before their return",
        emitted.len(),
        rhythm.iter().sum::<f64>() / rhythm.len().max(1) as f64,
        rhythm.iter().copied().fold(f64::MIN, f64::max)
    );
    if std::env::var_os("GESTURES_LATE").is_some() {
        eprintln!("{late:.2?}");
    }
    let mut g = c.benchmark_group("gestures");
    g.throughput(Throughput::Elements(frames.len() as u64));
    g.bench_function("recogniser per frame (vocabulary scene)", |b| {
        b.iter(|| {
            let mut r = Recognizer::new(geometry, vocab.clone());
            let mut n = 0;
            for f in &frames {
                n += r.push(black_box(*f)).len();
            }
            black_box(n)
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = recogniser
}
criterion_main!(benches);
