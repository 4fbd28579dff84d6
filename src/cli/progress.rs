//! Progress bars for long offline runs: on stderr, and only when stderr is
//! a terminal (never into a pipe or a log) and is not also where JSON lines
//! go to a terminal (stdout), so the two never interleave on screen.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A bar over `len` frames (a spinner where the count is unknown), with
/// frames per second and the time left; hidden where it would not show.
pub fn frames_bar(len: Option<u64>, json_to_stdout: bool) -> ProgressBar {
    let shown = std::io::stderr().is_terminal() && !(json_to_stdout && std::io::stdout().is_terminal());
    if !shown {
        return ProgressBar::hidden();
    }
    let (bar, template) = match len {
        Some(n) => (ProgressBar::new(n), "{bar:32} {pos}/{len} frames  {per_sec}  {eta} left"),
        None => (ProgressBar::new_spinner(), "{spinner} {pos} frames  {per_sec}"),
    };
    if let Ok(style) = ProgressStyle::with_template(template) {
        bar.set_style(style);
    }
    bar.set_draw_target(ProgressDrawTarget::stderr());
    bar
}
