//! `marionette faces` and the godfather gate end to end: the database made
//! and changed through the CLI, its JSON lines, a process killed while it
//! writes the file, and `track --godfathers` naming a rendered person
//! enrolled from another clip of them.

#![expect(clippy::expect_used, reason = "test helpers: a failure is the test failing")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn marionette(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_marionette")).args(args).output().expect("run marionette")
}

fn ok(args: &[&str]) -> String {
    let out = marionette(args);
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).expect("utf-8")
}

fn shared() -> Option<PathBuf> {
    marionette::engine::testing::shared_dir()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("marionette-faces-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// ORL person `p`'s images `images` as paths.
fn orl(shared: &Path, p: usize, images: std::ops::RangeInclusive<usize>) -> Vec<String> {
    images.map(|i| shared.join(format!("identities/orl/s{p}/{i}.pgm")).display().to_string()).collect()
}

fn enrol(db: &str, name: &str, files: &[String], extra: &[&str]) -> String {
    let mut args = vec!["faces", "enrol", "--db", db, name];
    args.extend(files.iter().map(String::as_str));
    args.extend(extra);
    ok(&args)
}

#[test]
fn enrol_identify_list_remove() {
    let Some(shared) = shared() else { return };
    let dir = scratch("cli");
    let db = dir.join("g.db").display().to_string();
    for p in [1, 2, 3, 4] {
        enrol(&db, &format!("s{p}"), &orl(&shared, p, 1..=5), &["--crop"]);
    }
    let probes = [orl(&shared, 2, 7..=7), orl(&shared, 15, 1..=1)].concat();
    let mut args = vec!["faces", "identify", "--db", &db, "--crop", "--json"];
    args.extend(probes.iter().map(String::as_str));
    let out = ok(&args);
    let lines: Vec<serde_json::Value> = out.lines().map(|l| serde_json::from_str(l).expect("json")).collect();
    assert_eq!(lines.len(), 2, "{out}");
    assert_eq!(lines[0]["image"], probes[0].as_str());
    assert_eq!(lines[0]["faces"][0]["rect"], serde_json::json!([0, 0, 92, 112]));
    assert_eq!(lines[0]["faces"][0]["name"], "s2");
    assert!(lines[0]["faces"][0]["distance"].as_f64().expect("distance") > 0.0);
    // s15 was never enrolled: a stranger.
    assert_eq!(lines[1]["faces"][0]["name"], serde_json::Value::Null);
    assert!(lines[0].get("frame").is_none(), "images carry no frame number");

    let list: serde_json::Value = serde_json::from_str(&ok(&["faces", "list", "--db", &db, "--json"])).expect("json");
    assert_eq!(list["people"].as_array().expect("people").len(), 4);
    assert_eq!(list["people"][1]["samples"].as_array().expect("samples").len(), 5);
    assert!(list["threshold"].as_f64().is_some());
    // A known stranger shapes the model but is never named.
    enrol(&db, "s5", &orl(&shared, 5, 1..=5), &["--crop", "--stranger"]);
    let probe = orl(&shared, 5, 8..=8);
    let line: serde_json::Value =
        serde_json::from_str(&ok(&["faces", "identify", "--db", &db, "--crop", "--json", &probe[0]])).expect("json");
    assert_eq!(line["faces"][0]["name"], serde_json::Value::Null);
    let list: serde_json::Value = serde_json::from_str(&ok(&["faces", "list", "--db", &db, "--json"])).expect("json");
    assert_eq!((list["people"][4]["name"].as_str(), list["people"][4]["stranger"].as_bool()), (Some("s5"), Some(true)));
    ok(&["faces", "remove", "--db", &db, "s5"]);
    ok(&["faces", "remove", "--db", &db, "s2"]);
    let list = ok(&["faces", "list", "--db", &db]);
    assert!(list.contains("3 people") && !list.contains("s2:"), "{list}");

    // Clear errors: an unknown name, a missing database, a file that is not one.
    let e = marionette(&["faces", "remove", "--db", &db, "zed"]);
    assert!(!e.status.success() && String::from_utf8_lossy(&e.stderr).contains("\"zed\" is not enrolled"));
    let missing = dir.join("none.db").display().to_string();
    let e = marionette(&["faces", "list", "--db", &missing]);
    assert!(String::from_utf8_lossy(&e.stderr).contains("faces enrol"), "{}", String::from_utf8_lossy(&e.stderr));
    let e = marionette(&["faces", "list", "--db", &probes[0]]);
    assert!(String::from_utf8_lossy(&e.stderr).contains("not a marionette godfather database"));
    std::fs::remove_dir_all(&dir).expect("clean up");
}

#[test]
fn a_process_killed_while_writing_leaves_the_database_whole() {
    // `enrol` is killed while it writes the file: halfway through the
    // temporary file (held there by the fault-injection pause), and at
    // spread moments before. After each kill the file opens and holds the
    // people of before; a later enrolment succeeds and clears the remains.
    let Some(shared) = shared() else { return };
    let dir = scratch("kill");
    let db = dir.join("g.db").display().to_string();
    for p in 1..=4 {
        enrol(&db, &format!("s{p}"), &orl(&shared, p, 1..=5), &["--crop"]);
    }
    let before = std::fs::read(&db).expect("db");
    let args = |name: &str| {
        let mut a = vec!["faces".to_owned(), "enrol".into(), "--db".into(), db.clone(), name.to_owned(), "--crop".into()];
        a.extend(orl(&shared, 9, 1..=5));
        a
    };
    // Mid-write: wait until the temporary file is there, half full.
    let mut child = Command::new(env!("CARGO_BIN_EXE_marionette"))
        .args(args("new"))
        .env("MARIONETTE_FAULT_PAUSE_WRITE_MS", "60000")
        .spawn()
        .expect("spawn");
    let tmp = dir.join(format!(".g.db.{}.tmp", child.id()));
    let start = std::time::Instant::now();
    while std::fs::metadata(&tmp).map_or(0, |m| m.len()) == 0 {
        assert!(start.elapsed().as_secs() < 60, "the writer never started writing");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    child.kill().expect("kill");
    let _ = child.wait();
    assert!(tmp.exists(), "the killed writer's half file is there");
    assert_eq!(std::fs::read(&db).expect("db"), before, "the database changed under a killed writer");
    // Killed at spread moments of learning.
    for delay_ms in [5u64, 50, 100, 200, 300] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_marionette")).args(args("new")).spawn().expect("spawn");
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        let _ = child.kill();
        let _ = child.wait();
        let list: serde_json::Value = serde_json::from_str(&ok(&["faces", "list", "--db", &db, "--json"])).expect("json");
        let names: Vec<&str> = list["people"].as_array().expect("people").iter().map(|p| p["name"].as_str().expect("name")).collect();
        assert!(names == ["s1", "s2", "s3", "s4"] || names == ["s1", "s2", "s3", "s4", "new"], "{names:?}");
        if names.len() == 5 {
            ok(&["faces", "remove", "--db", &db, "new"]);
        }
    }
    let a = args("new");
    ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(!tmp.exists(), "the killed writer's half file is cleared");
    assert!(ok(&["faces", "list", "--db", &db]).contains("5 people"));
    std::fs::remove_dir_all(&dir).expect("clean up");
}

#[test]
fn track_names_a_godfather_and_gates_a_stranger() {
    // Enrolled from one rendered clip of a photographed face (and three ORL
    // people, so the threshold is calibrated); tracked in another clip of
    // her (another seed and script); the procedural performer is a stranger.
    let Some(shared) = shared() else { return };
    let dir = scratch("gate");
    let db = dir.join("g.db").display().to_string();
    let face = shared.join("faces/images/grace_hopper.png").display().to_string();
    let clip = |name: &str, extra: &[&str]| {
        let path = dir.join(name).display().to_string();
        let mut args = vec!["synth", "-o", &path, "--frames", "60"];
        args.extend(extra);
        ok(&args);
        path
    };
    let with_face = ["--face", face.as_str(), "--face-box", "150,60,235,290"];
    let enrolment = clip("enrol.y4m", &with_face);
    enrol(&db, "hopper", &[enrolment], &["--samples", "5"]);
    for p in 1..=3 {
        enrol(&db, &format!("s{p}"), &orl(&shared, p, 1..=5), &["--crop"]);
    }
    let lines = |video: &str, only: bool| -> Vec<serde_json::Value> {
        let mut args = vec!["track", video, "--json", "--cpu", "--godfathers", &db];
        if only {
            args.push("--godfathers-only");
        }
        ok(&args).lines().map(|l| serde_json::from_str(l).expect("json")).collect()
    };
    let her = clip("her.y4m", &[&with_face[..], &["--seed", "7", "--script", "wave"]].concat());
    let seen = lines(&her, true);
    let named = seen.iter().filter(|l| l["person"]["name"] == "hopper").count();
    assert!(named * 10 >= seen.len() * 9, "{named}/{} frames name her", seen.len());
    assert!(seen.iter().any(|l| !l["right_hand"].is_null()), "her hands are tracked");

    let stranger = clip("stranger.y4m", &["--seed", "7", "--script", "wave"]);
    let seen = lines(&stranger, true);
    assert!(seen.iter().all(|l| l["person"]["name"].is_null()), "the procedural performer is named");
    assert!(seen.iter().any(|l| l["person"]["distance"].is_number()), "the stranger's face is checked");
    assert!(seen.iter().all(|l| l["right_hand"].is_null() && l["left_hand"].is_null()), "a stranger's hands are withheld");
    // Without --godfathers-only the stranger's hands are there.
    assert!(lines(&stranger, false).iter().any(|l| !l["right_hand"].is_null()));
    std::fs::remove_dir_all(&dir).expect("clean up");
}
