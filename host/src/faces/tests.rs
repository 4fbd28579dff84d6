//! Face recognition on the shared ORL faces (`../shared/identities/orl`),
//! which nothing in the model was tuned on beyond docs/faces.md's choices,
//! and the database's file format.

use super::*;

/// ORL person `p`'s image `i` as a canonical crop (the images are 92x112).
fn orl(p: usize, i: usize) -> Option<Vec<u8>> {
    let dir = marionette_engine::testing::shared_dir()?.join("identities/orl");
    let img = image::open(dir.join(format!("s{p}/{i}.pgm"))).ok()?.to_luma8();
    assert_eq!(img.dimensions(), (CROP_W as u32, CROP_H as u32));
    Some(img.into_raw())
}

fn enrol_orl(people: &[usize], images: std::ops::RangeInclusive<usize>, method: Method) -> Option<Godfathers> {
    let mut db = Godfathers::new(method);
    for &p in people {
        let crops = images.clone().map(|i| Some((format!("s{p}/{i}.pgm"), orl(p, i)?))).collect::<Option<Vec<_>>>()?;
        db.add(&format!("s{p}"), crops).unwrap();
    }
    db.learn().unwrap();
    Some(db)
}

fn whole() -> Placement {
    Placement::whole(CROP_W, CROP_H)
}

/// The protocol: enrol 10 people from images 1-5, probe their
/// images 6-10 and all of 10 strangers; every split is scored.
/// Returns (named right, probes, strangers named, strangers).
fn protocol(enrolled: &[usize], strangers: &[usize], method: Method) -> Option<(usize, usize, usize, usize)> {
    let db = enrol_orl(enrolled, 1..=5, method)?;
    let (mut right, mut probes, mut named, mut seen) = (0, 0, 0, 0);
    for &p in enrolled {
        for i in 6..=10 {
            let crop = orl(p, i)?;
            let who = db.identify(&Gray::new(&crop, CROP_W, CROP_H).unwrap(), &whole(), None).unwrap();
            probes += 1;
            right += usize::from(who.name.as_deref() == Some(&format!("s{p}")[..]));
        }
    }
    for &p in strangers {
        for i in 1..=10 {
            let crop = orl(p, i)?;
            let who = db.identify(&Gray::new(&crop, CROP_W, CROP_H).unwrap(), &whole(), None).unwrap();
            seen += 1;
            named += usize::from(who.name.is_some());

        }
    }
    Some((right, probes, named, seen))
}

/// The splits the tests score, as enrolled people (the other ten are the
/// strangers): s1-s10 (the reference split), its mirror, and five drawn
/// once at random. `tests/eval/faces_opencv.py` scores the same splits.
const SPLITS: [[usize; 10]; 7] = [
    [1, 2, 3, 4, 5, 6, 7, 8, 9, 10],
    [11, 12, 13, 14, 15, 16, 17, 18, 19, 20],
    [2, 4, 5, 6, 8, 9, 11, 12, 18, 19],
    [1, 3, 5, 6, 9, 12, 13, 14, 15, 17],
    [2, 3, 4, 6, 7, 9, 14, 15, 16, 18],
    [3, 4, 6, 7, 8, 9, 10, 14, 17, 19],
    [2, 4, 5, 8, 9, 10, 11, 16, 18, 19],
];

fn splits() -> Vec<(Vec<usize>, Vec<usize>)> {
    SPLITS.iter().map(|e| (e.to_vec(), (1..=20).filter(|p| !e.contains(p)).collect())).collect()
}

#[test]
fn orl_open_set_meets_the_target_on_every_split() {
    let (mut right, mut probes, mut named, mut seen) = (0, 0, 0, 0);
    for (enrolled, strangers) in splits() {
        let Some((r, p, n, s)) = protocol(&enrolled, &strangers, Method::Fisher) else { return };
        eprintln!("enrolled {enrolled:?}: {r}/{p} named right, {n}/{s} strangers named");
        // No split may fall far from the target.
        assert!(r * 100 >= p * 90, "split {enrolled:?}: {r}/{p} named right");
        assert!(n * 100 <= s * 10, "split {enrolled:?}: {n}/{s} strangers named");
        (right, probes, named, seen) = (right + r, probes + p, named + n, seen + s);
    }
    eprintln!("all splits: {right}/{probes} named right, {named}/{seen} strangers named");
    assert!(right * 100 >= probes * 95, "{right}/{probes} named right");
    assert!(named * 100 <= seen * 3, "{named}/{seen} strangers named");
}

#[test]
fn orl_eigenfaces_name_the_enrolled_people() {
    // The paper's method on the reference split: closed set (the nearest
    // person), as OpenCV's EigenFaceRecognizer is scored (98 % there).
    let Some(db) = enrol_orl(&(1..=10).collect::<Vec<_>>(), 1..=5, Method::Eigen) else { return };
    let mut right = 0;
    for p in 1..=10 {
        for i in 6..=10 {
            let crop = orl(p, i).unwrap();
            let who = db.identify(&Gray::new(&crop, CROP_W, CROP_H).unwrap(), &whole(), None).unwrap();
            right += usize::from(who.nearest.as_deref() == Some(&format!("s{p}")[..]));
        }
    }
    assert!(right >= 47, "{right}/50 nearest right");
}

#[test]
fn the_database_round_trips_and_refuses_damage() {
    let Some(db) = enrol_orl(&[1, 2, 3], 1..=2, Method::Fisher) else { return };
    let stored = db::Stored { people: db.people().to_vec(), strangers: vec!["s2".into()], samples: db.samples().to_vec(), model: db.model().cloned() };
    let bytes = db::encode(&stored).unwrap();
    assert_eq!(db::decode(&bytes, "t").unwrap(), stored);
    // Cut short, a flipped byte, another file, another version: each named.
    let cut = db::decode(&bytes[..bytes.len() / 2], "t.db").unwrap_err().to_string();
    assert!(cut.contains("t.db") && cut.contains("checksum"), "{cut}");
    let mut flipped = bytes.clone();
    flipped[bytes.len() / 3] ^= 1;
    assert!(db::decode(&flipped, "t").unwrap_err().to_string().contains("checksum"));
    assert!(db::decode(b"P5\n92 112\n255\n", "t").unwrap_err().to_string().contains("not a marionette godfather database"));
    let mut newer = bytes.clone();
    newer[8] = 9;
    let n = newer.len() - 8;
    let sum = newer[..n].iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3));
    newer[n..].copy_from_slice(&sum.to_le_bytes());
    assert!(db::decode(&newer, "t").unwrap_err().to_string().contains("format version 9"));
    // A model whose channels are not its method's.
    let mut odd = stored.clone();
    if let Some(m) = odd.model.as_mut() {
        m.method = Method::Eigen;
    }
    let e = db::decode(&db::encode(&odd).unwrap(), "t").unwrap_err().to_string();
    assert!(e.contains("not those of method"), "{e}");
}

#[test]
fn saving_replaces_the_file_whole_and_removing_relearns() {
    let Some(mut db) = enrol_orl(&[4, 5, 6], 1..=3, Method::Fisher) else { return };
    let dir = std::env::temp_dir().join(format!("marionette-faces-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("godfathers.db");
    db.save(&path).unwrap();
    assert_eq!(Godfathers::open(&path).unwrap(), db);
    db.remove("s5").unwrap();
    assert_eq!(db.people(), ["s4", "s6"]);
    assert!(db.samples().iter().all(|s| s.person < 2));
    db.save(&path).unwrap();
    let back = Godfathers::open(&path).unwrap();
    assert_eq!(back.people(), ["s4", "s6"]);
    // Nothing is left beside the file.
    let names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names, ["godfathers.db"]);
    let e = db.remove("s5").unwrap_err().to_string();
    assert!(e.contains("\"s5\" is not enrolled") && e.contains("s4, s6"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn one_person_names_nobody_without_a_threshold() {
    let Some(db) = enrol_orl(&[7], 1..=5, Method::Fisher) else { return };
    assert_eq!(db.model().unwrap().threshold, None);
    let crop = orl(7, 6).unwrap();
    let gray = Gray::new(&crop, CROP_W, CROP_H).unwrap();
    let who = db.identify(&gray, &whole(), None).unwrap();
    assert_eq!((who.name, who.nearest.as_deref()), (None, Some("s7")));
    let who = db.identify(&gray, &whole(), Some(who.distance * 1.01)).unwrap();
    assert_eq!(who.name.as_deref(), Some("s7"));
}

#[test]
fn bad_enrolments_are_refused() {
    let mut db = Godfathers::default();
    assert!(db.enrol(" ", vec![("a".into(), vec![0; CROP_LEN])]).unwrap_err().to_string().contains("needs a name"));
    assert!(db.enrol("anna", vec![]).unwrap_err().to_string().contains("no face to enrol for anna"));
    let e = db.enrol("anna", vec![("a.png".into(), vec![0; 10])]).unwrap_err().to_string();
    assert!(e.contains("a.png") && e.contains("92x112"), "{e}");
}

#[test]
fn known_strangers_give_one_godfather_a_threshold_and_are_never_named() {
    // One godfather (s1) and nine known strangers; s11-s20 unknown.
    let Some(mut db) = enrol_orl(&(1..=10).collect::<Vec<_>>(), 1..=5, Method::Fisher) else { return };
    for p in 2..=10 {
        db.mark_stranger(&format!("s{p}")).unwrap();
    }
    assert!(db.model().unwrap().threshold.is_some());
    let who = |p: usize, i: usize| {
        let crop = orl(p, i).unwrap();
        db.identify(&Gray::new(&crop, CROP_W, CROP_H).unwrap(), &whole(), None).unwrap()
    };
    let named_s1 = (6..=10).filter(|&i| who(1, i).name.as_deref() == Some("s1")).count();
    assert!(named_s1 >= 4, "{named_s1}/5 probes of the godfather named");
    for p in 2..=10 {
        assert!((6..=10).all(|i| who(p, i).name.is_none()), "known stranger s{p} named");
    }
    let named: usize = (11..=20).map(|p| (1..=10).filter(|&i| who(p, i).name.is_some()).count()).sum();
    assert!(named <= 3, "{named}/100 unknown strangers named");
    assert!(db.mark_stranger("zed").is_err());
}
