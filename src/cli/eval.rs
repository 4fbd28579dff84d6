//! `marionette eval TRUTH TRACK`: scores a track (from `marionette track
//! --json`) against a truth file (from `marionette synth --truth`).

use anyhow::Context;
use marionette_host::track::eval;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Truth JSON lines (the synthetic performer's --truth file).
    truth: std::path::PathBuf,
    /// Track JSON lines (`marionette track --json` output).
    track: std::path::PathBuf,
    /// Print the score as one JSON object.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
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
