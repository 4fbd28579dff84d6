//! The Human Tracking Module's output: three image trajectories (head,
//! right hand, left hand), one [`TrackLine`] per frame.

pub mod eval;
pub mod faces;
pub mod kalman;
pub mod output;
pub mod perception;
pub mod tracker;
pub mod turn;

pub use kalman::{Kalman, KalmanTuning};
pub use output::{Part, PartBox, PartState, Person, TrackLine, WorldPoints};
