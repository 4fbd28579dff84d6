//! `marionette eval TRUTH TRACK`: scores a track (from `marionette track
//! --json`) against a truth file (from `marionette synth --truth`); or,
//! when the second file holds gesture events (`marionette gestures --json`
//! or `run --json`), the events against the truth's gesture labels.

use anyhow::Context;
use marionette_host::track::eval;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Truth JSON lines (the synthetic performer's --truth file).
    truth: std::path::PathBuf,
    /// Track JSON lines (`marionette track --json` output), or gesture
    /// events (`marionette gestures --json`, `marionette run --json`).
    track: std::path::PathBuf,
    /// Print the score as one JSON object.
    #[arg(long)]
    json: bool,
    /// Score gesture events (found by itself unless the events file is empty).
    #[arg(long)]
    gestures: bool,
}

fn gestures(args: &Args, text: &str) -> anyhow::Result<()> {
    use marionette_host::gestures::eval as g;
    let file = std::fs::File::open(&args.truth).with_context(|| format!("cannot read {}", args.truth.display()))?;
    let truth = marionette_host::synth::read_truth(std::io::BufReader::new(file), &args.truth.display().to_string())?;
    let events = g::read_events(text, &args.track.display().to_string())?;
    let s = g::score(&g::truth_gestures(&truth), &events);
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
        return Ok(());
    }
    let pct = |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |x| format!("{:.1} %", 100.0 * x));
    println!("{:<5} {:>9} {:>10} {:>8} {:>7} {:>8} {:>10}", "set", "performed", "recognised", "recall", "events", "correct", "precision");
    for (set, sc) in &s.sets {
        println!(
            "{:<5} {:>9} {:>10} {:>8} {:>7} {:>8} {:>10}",
            set,
            sc.performed,
            sc.recognised,
            pct(sc.recall),
            sc.events,
            sc.correct,
            pct(sc.precision)
        );
    }
    let f = |v: Option<f64>, unit: &str| v.map_or_else(|| "-".to_owned(), |x| format!("{x:.2} {unit}"));
    println!("pointing error: mean {}, worst {}", f(s.pointing_mean_deg, "deg"), f(s.pointing_max_deg, "deg"));
    println!("event after the performance's end: mean {}, worst {}", f(s.end_delay_mean_s, "s"), f(s.end_delay_max_s, "s"));
    let wrong: Vec<String> = s
        .confusion
        .iter()
        .flat_map(|(t, row)| row.iter().filter(move |(e, _)| *e != t).map(move |(e, n)| format!("  {t} -> {e}: {n}")))
        .collect();
    println!("confusions (truth -> event; none: no performance or no event): {}", if wrong.is_empty() { "none" } else { "" });
    for w in wrong {
        println!("{w}");
    }
    Ok(())
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&args.track).with_context(|| format!("cannot read {}", args.track.display()))?;
    let first = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
    let v: serde_json::Value = serde_json::from_str(first).unwrap_or_default();
    let events = v.get("t_start").is_some() || matches!(v.get("type").and_then(|t| t.as_str()), Some("gesture" | "frame"));
    if events || args.gestures {
        return gestures(&args, &text);
    }
    let read = |p: &std::path::Path| -> anyhow::Result<Vec<marionette_host::track::TrackLine>> {
        let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
        Ok(eval::read_lines(&text, &p.display().to_string())?)
    };
    let truth = read(&args.truth)?;
    let track = read(&args.track)?;
    let s = eval::score(&truth, &track);
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
        return Ok(());
    }
    println!("{} truth frames, {} without a track line", s.frames, s.missing_frames);
    println!(
        "{:<11} {:>7} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>6} {:>10}",
        "part", "visible", "occl", "acquire", "mean px", "p95 px", "max px", "tracked", "occl max", "swaps", "reacquire"
    );
    let f = |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |x| format!("{x:.2}"));
    for (name, p) in &s.parts {
        let re: Vec<String> = p.reacquire_frames.iter().map(|r| r.map_or("never".into(), |n| n.to_string())).collect();
        println!(
            "{:<11} {:>7} {:>7} {:>8} {:>8} {:>8} {:>8} {:>7.1}% {:>9} {:>6} {:>10}",
            name,
            p.visible_frames,
            p.occluded_frames,
            p.acquire_frames.map_or_else(|| "never".to_owned(), |n| n.to_string()),
            f(p.mean_error_px),
            f(p.p95_error_px),
            f(p.max_error_px),
            100.0 * p.tracked_share,
            f(p.occluded_max_error_px),
            p.identity_swaps,
            re.join(",")
        );
    }
    Ok(())
}
