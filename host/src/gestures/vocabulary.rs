//! The vocabulary: the paper's three sets of gestures by name, and the
//! robot command each one maps to, from a TOML file (built in, and
//! overridable; `vocabulary.toml` beside this file is the schema).

use std::collections::BTreeMap;

use serde::Deserialize;

use super::GestureError;

/// The built-in vocabulary file.
pub const BUILTIN: &str = include_str!("vocabulary.toml");

/// The schema version this build reads.
pub const VERSION: u32 = 1;

/// Set 2 and Set 3 by name.
pub const SET2: [&str; 1] = ["point"];
pub const SET3: [&str; 4] = ["speak_louder", "be_quiet", "hungry", "bye_bye"];

/// The gestures that are holds (their event comes during the hold); the
/// others are rhythms (theirs after the performance).
pub const HOLDS: [&str; 3] = ["point", "speak_louder", "be_quiet"];

/// The 24 planar oscillations of Cohen's lexicon (Set 1): shape, size, speed.
pub fn set1_names() -> Vec<String> {
    let mut v = Vec::with_capacity(24);
    for shape in ["circle_cw", "circle_ccw", "line_horizontal", "line_vertical", "line_diagonal_up", "line_diagonal_down"] {
        for size in ["large", "small"] {
            for speed in ["slow", "fast"] {
                v.push(format!("{shape}_{size}_{speed}"));
            }
        }
    }
    v
}

/// Every gesture name, Set 1 (Cohen's 24) first.
pub fn names() -> Vec<String> {
    let mut v = set1_names();
    v.extend(SET2.iter().chain(SET3.iter()).map(|s| s.to_string()));
    v
}

/// The set (1, 2 or 3) a name belongs to; `None` for a name outside the vocabulary.
pub fn set_of(name: &str) -> Option<u8> {
    if SET2.contains(&name) {
        Some(2)
    } else if SET3.contains(&name) {
        Some(3)
    } else if set1_names().iter().any(|n| n == name) {
        Some(1)
    } else {
        None
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    version: u32,
    #[serde(default)]
    gesture: Vec<Entry>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    name: toml::Spanned<String>,
    command: String,
}

/// Gesture name -> robot command (`None`: recognised, no command).
#[derive(Debug, Clone, PartialEq)]
pub struct Vocabulary {
    commands: BTreeMap<String, Option<String>>,
}

impl Vocabulary {
    /// The built-in mapping.
    pub fn builtin() -> Result<Self, GestureError> {
        let mut v = Self { commands: names().into_iter().map(|n| (n, None)).collect() };
        v.merge(BUILTIN, "the built-in vocabulary")?;
        Ok(v)
    }

    /// The built-in mapping with the file at `path` merged over it.
    pub fn load(path: &std::path::Path) -> Result<Self, GestureError> {
        let what = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| GestureError::Vocabulary { what: what.clone(), reason: e.to_string() })?;
        let mut v = Self::builtin()?;
        v.merge(&text, &what)?;
        Ok(v)
    }

    /// Merges TOML `text` (named `what` in errors): its gestures take its commands.
    pub fn merge(&mut self, text: &str, what: &str) -> Result<(), GestureError> {
        let bad = |reason: String| GestureError::Vocabulary { what: what.to_string(), reason };
        let file: File = toml::from_str(text).map_err(|e| bad(e.to_string().trim_end().to_string()))?;
        if file.version != VERSION {
            return Err(bad(format!("schema version {} (this build reads version {VERSION})", file.version)));
        }
        for e in file.gesture {
            let name = e.name.get_ref();
            let Some(slot) = self.commands.get_mut(name) else {
                let line = text[..e.name.span().start.min(text.len())].matches('\n').count() + 1;
                return Err(bad(format!("line {line}: unknown gesture {name:?} (the names are in docs/gestures.md)")));
            };
            let c = e.command.trim();
            *slot = (!c.is_empty()).then(|| c.to_string());
        }
        Ok(())
    }

    /// The command of a gesture.
    pub fn command(&self, gesture: &str) -> Option<&str> {
        self.commands.get(gesture).and_then(|c| c.as_deref())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_vocabulary_maps_every_gesture() {
        let v = Vocabulary::builtin().unwrap();
        assert_eq!(names().len(), 29);
        for n in names() {
            assert!(v.command(&n).is_some(), "{n} has no command");
            assert!(set_of(&n).is_some());
        }
        assert_eq!(v.command("circle_cw_large_slow"), Some("turn_right"));
        assert_eq!(set_of("circle_cw_large_slow"), Some(1));
        assert_eq!(set_of("point"), Some(2));
        assert_eq!(set_of("bye_bye"), Some(3));
        assert_eq!(set_of("wave"), None);
    }

    #[test]
    fn a_file_overrides_and_bad_names_are_errors_naming_the_line() {
        let mut v = Vocabulary::builtin().unwrap();
        v.merge("version = 1\n[[gesture]]\nname = \"point\"\ncommand = \"look_there\"\n[[gesture]]\nname = \"hungry\"\ncommand = \"\"\n", "mine.toml")
            .unwrap();
        assert_eq!(v.command("point"), Some("look_there"));
        assert_eq!(v.command("hungry"), None);
        assert_eq!(v.command("bye_bye"), Some("say_goodbye"));
        let e = v.merge("version = 1\n\n[[gesture]]\nname = \"juggle\"\ncommand = \"x\"\n", "bad.toml").unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains("line 4") && e.contains("juggle"), "{e}");
        let e = v.merge("version = 2\n", "new.toml").unwrap_err().to_string();
        assert!(e.contains("version 2"), "{e}");
        let e = v.merge("version = 1\n[[gesture]]\nname = \"point\"\n", "short.toml").unwrap_err().to_string();
        assert!(e.contains("short.toml") && e.contains("command"), "{e}");
    }
}
