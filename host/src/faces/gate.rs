//! Who is being tracked, frame by frame: the paper's gate between face
//! detection and hand tracking ("if the person is identified as a
//! godfather ... activating the skin color detection and the tracking of
//! the hands").
//!
//! The face is checked whenever the tracker's detector finds it at the head
//! (at the start, after the head is lost, and at each periodic re-detection,
//! every second at 30 fps). Between checks the identity is held while the
//! head is tracked; it is forgotten when the head is lost. A godfather
//! stays named until another godfather is seen there, or two checks in a
//! row see a stranger. With `only`, the hands, their world points and the
//! marionette vector are withheld from the line while the person is not a
//! godfather, so no gesture can come from a stranger. The tracker still
//! follows the hands, ready the moment the person is recognised.

use crate::Frame;
use crate::track::tracker::Rect;
use crate::track::{PartState, Person, TrackLine};

use super::{FaceError, Godfathers, Gray, Identity, Placement};

/// Stranger checks in a row that unname a godfather.
const UNNAME_AFTER: u32 = 2;

/// The running identity of the person at the head.
#[derive(Debug)]
pub struct Gate {
    db: Godfathers,
    threshold: Option<f64>,
    only: bool,
    person: Option<Identity>,
    strangers_in_a_row: u32,
}

impl Gate {
    /// `threshold` replaces the database's calibrated one; `only` withholds
    /// the hands of anyone not recognised.
    pub fn new(db: Godfathers, threshold: Option<f64>, only: bool) -> Result<Self, FaceError> {
        if db.model().is_none() {
            return Err(FaceError::Model("the godfather database has nobody enrolled (marionette faces enrol)".into()));
        }
        Ok(Self { db, threshold, only, person: None, strangers_in_a_row: 0 })
    }

    /// The identity now, `None` before the first check or after the head
    /// was lost.
    pub fn person(&self) -> Option<&Identity> {
        self.person.as_ref()
    }

    /// Checks the face the detector found this frame (`face`, if any), and
    /// adds "person" to `line` (withholding the hands if asked to).
    pub fn apply(&mut self, line: &mut TrackLine, frame: &Frame, face: Option<Rect>) -> Result<(), FaceError> {
        let head_tracked = line.head.is_some_and(|h| h.state != PartState::Lost);
        if !head_tracked {
            self.person = None;
            self.strangers_in_a_row = 0;
        }
        if let Some(f) = face {
            let pixels = frame.gray();
            let gray = Gray::new(&pixels, frame.width as usize, frame.height as usize)?;
            let seen = self.db.identify(&gray, &Placement::from_box([f.x, f.y, f.width, f.height], 0.0), self.threshold)?;
            self.person = Some(self.update(seen));
        }
        line.person = Some(Person {
            name: self.person.as_ref().and_then(|p| p.name.clone()),
            distance: self.person.as_ref().map(|p| p.distance),
        });
        if self.only && self.person.as_ref().is_none_or(|p| p.name.is_none()) {
            line.right_hand = None;
            line.left_hand = None;
            line.mcs = None;
            if let Some(w) = line.world.as_mut() {
                w.right_hand = None;
                w.left_hand = None;
            }
        }
        Ok(())
    }

    /// The identity after a check that saw `seen`.
    fn update(&mut self, seen: Identity) -> Identity {
        let named_before = self.person.as_ref().and_then(|p| p.name.clone());
        match (named_before, &seen.name) {
            (Some(before), None) => {
                self.strangers_in_a_row += 1;
                if self.strangers_in_a_row < UNNAME_AFTER {
                    tracing::debug!("{before}: one check saw a stranger (distance {:.3}); still {before}", seen.distance);
                    return Identity { name: Some(before), ..seen };
                }
                tracing::info!("{before} no longer recognised (distance {:.3})", seen.distance);
                seen
            }
            (before, now) => {
                self.strangers_in_a_row = 0;
                if before.as_ref() != now.as_ref() {
                    tracing::info!("person: {} (distance {:.3})", now.as_deref().unwrap_or("a stranger"), seen.distance);
                }
                seen
            }
        }
    }
}

