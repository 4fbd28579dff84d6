//! Tests of the synthetic performer against its own geometry and the skin box.

use glam::{DMat3, DVec2, DVec3};
use marionette_calib::CameraPose;

use super::*;
use crate::source::FrameSource;
use crate::track::PartState;

fn performer(script: &str, f: impl FnOnce(&mut SynthConfig)) -> Performer {
    let mut cfg = SynthConfig { script: Script::builtin(script).unwrap(), ..SynthConfig::default() };
    f(&mut cfg);
    Performer::new(cfg).unwrap()
}

/// OpenCV's RGB -> YCrCb (8-bit) chroma, and the skin box Cr 133..173, Cb 77..127.
fn is_skin(p: &[u8]) -> bool {
    let (r, g, b) = (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
    let y = 0.299 * r + 0.587 * g + 0.114 * b;
    let cr = ((r - y) * 0.713 + 128.0).round();
    let cb = ((b - y) * 0.564 + 128.0).round();
    (133.0..=173.0).contains(&cr) && (77.0..=127.0).contains(&cb)
}

fn px(f: &Frame, x: i64, y: i64) -> Option<&[u8]> {
    if x < 0 || y < 0 || x >= i64::from(f.width) || y >= i64::from(f.height) {
        return None;
    }
    let i = (y as usize * f.width as usize + x as usize) * 3;
    f.rgb.get(i..i + 3)
}

/// Pixels strictly inside a part's ellipse (shrunk by `margin` px), from its truth box.
fn inside_box(b: &PartBox, margin: f64) -> Vec<(i64, i64)> {
    let (a, c) = (b.angle.to_radians().sin(), b.angle.to_radians().cos());
    // The h axis turned clockwise on screen by `angle` from the vertical: (-sin, cos) points down... up is (sin, -cos).
    let hv = DVec2::new(a, -c);
    let wv = DVec2::new(c, a);
    let (rw, rh) = (b.w / 2.0 - margin, b.h / 2.0 - margin);
    let r = b.w.max(b.h) as i64;
    let mut out = Vec::new();
    for y in (b.y as i64 - r)..=(b.y as i64 + r) {
        for x in (b.x as i64 - r)..=(b.x as i64 + r) {
            let d = DVec2::new(x as f64 - b.x, y as f64 - b.y);
            if (d.dot(wv) / rw).powi(2) + (d.dot(hv) / rh).powi(2) < 1.0 {
                out.push((x, y));
            }
        }
    }
    out
}

fn skin_share(f: &Frame, pts: &[(i64, i64)]) -> f64 {
    let n = pts.iter().filter(|&&(x, y)| px(f, x, y).is_some_and(is_skin)).count();
    n as f64 / pts.len().max(1) as f64
}

#[test]
fn truth_centres_are_the_projections_of_the_world_points() {
    let p = performer("default", |c| {
        c.pitch_deg = 12.0;
        c.roll_deg = -9.0;
        c.distance_m = 2.3;
        c.sway_deg = 2.0;
    });
    let k = *p.intrinsics();
    let n = p.frame_count();
    assert!(n > 300);
    for i in (0..n).step_by(37) {
        let t = p.truth(i).unwrap();
        let cam = t.camera.unwrap();
        // An independent camera built from the truth's own pose numbers.
        let pose = CameraPose::new(cam.distance_m, cam.height_m, cam.pitch_deg.to_radians(), cam.roll_deg.to_radians())
            .unwrap();
        let w = t.track.world.unwrap();
        for (b, wp) in [(t.track.head, w.head), (t.track.right_hand, w.right_hand), (t.track.left_hand, w.left_hand)] {
            let proj = pose.project(&k, DVec3::from_array(wp.unwrap())).unwrap();
            let b = b.unwrap_or_else(|| panic!("frame {i}: part not visible"));
            assert!((DVec2::new(b.x, b.y) - proj).length() < 1e-6, "frame {i}: {b:?} vs {proj}");
        }
        // The head is on the body plane.
        assert_eq!(w.head.unwrap()[0], 0.0);
    }
}

#[test]
fn right_hand_is_on_the_image_left_and_planar_gestures_are_on_the_gesture_plane() {
    let p = performer("circles", |c| c.gesture_plane_m = 0.3);
    let mut planar = 0;
    for i in 0..p.frame_count() {
        let t = p.truth(i).unwrap();
        let (r, l) = (t.track.right_hand.unwrap(), t.track.left_hand.unwrap());
        assert!(r.x < l.x, "frame {i}: right hand at {} but left at {}", r.x, l.x);
        let w = t.track.world.unwrap();
        assert!(w.right_hand.unwrap()[1] < 0.0 && w.left_hand.unwrap()[1] > 0.0);
        if t.gesture.starts_with("circle") {
            for (h, rest) in [(w.right_hand.unwrap(), p.body().rest(true)), (w.left_hand.unwrap(), p.body().rest(false))] {
                if (DVec3::from_array(h) - rest).length() > 1e-9 {
                    planar += 1;
                    assert!((h[0] - 0.3).abs() < 1e-12, "frame {i}: {h:?}");
                }
            }
        }
    }
    assert!(planar > 100);
}

#[test]
fn hand_image_size_follows_depth() {
    let near = performer("rest", |c| c.distance_m = 2.0).truth(0).unwrap();
    let far = performer("rest", |c| c.distance_m = 3.0).truth(0).unwrap();
    let (hn, hf) = (near.track.right_hand.unwrap(), far.track.right_hand.unwrap());
    let zn = 2.0 - near.track.world.unwrap().right_hand.unwrap()[0];
    let zf = 3.0 - far.track.world.unwrap().right_hand.unwrap()[0];
    // Size ~ 1 / depth (the camera is level; the hand is nearly fronto-parallel).
    let ratio = hn.w / hf.w;
    assert!((ratio - zf / zn).abs() < 0.03 * zf / zn, "{ratio} vs {}", zf / zn);
}

#[test]
fn rendered_skin_regions_are_centred_on_the_truth() {
    let p = performer("default", |c| {
        c.background = Background::Textured;
        c.pitch_deg = -6.0;
        c.roll_deg = 5.0;
    });
    let mut checked = 0;
    for i in (0..p.frame_count()).step_by(29) {
        let (f, t) = p.render(i).unwrap();
        for b in [t.track.right_hand, t.track.left_hand].into_iter().flatten() {
            if b.state != PartState::Tracked {
                continue;
            }
            // The skin pixels in a window around the truth box.
            let r = (b.w.max(b.h) * 0.75) as i64;
            let (mut m, mut mx, mut my) = (0.0, 0.0, 0.0);
            for y in (b.y as i64 - r)..=(b.y as i64 + r) {
                for x in (b.x as i64 - r)..=(b.x as i64 + r) {
                    if px(&f, x, y).is_some_and(is_skin) {
                        m += 1.0;
                        mx += x as f64;
                        my += y as f64;
                    }
                }
            }
            let c = DVec2::new(mx / m, my / m);
            assert!((c - DVec2::new(b.x, b.y)).length() < 1.0, "frame {i}: skin centroid {c} vs truth {b:?}");
            checked += 1;
        }
    }
    assert!(checked > 40, "{checked}");
}

#[test]
fn rendering_is_deterministic_for_a_seed() {
    let mk = |seed| {
        performer("quick", |c| {
            c.seed = seed;
            c.noise = 3.0;
            c.background = Background::Cluttered;
            c.lighting = 0.2;
            c.motion_blur = 3;
        })
    };
    let (a, b) = (mk(7), mk(7));
    for i in [0, 17, 40] {
        let (fa, ta) = a.render(i).unwrap();
        let (fb, tb) = b.render(i).unwrap();
        assert!(fa == fb && ta == tb, "frame {i} differs between two performers with one seed");
    }
    // Order does not matter.
    assert_eq!(a.render(17).unwrap().0, mk(7).render(17).unwrap().0);
    assert_ne!(a.render(17).unwrap().0.rgb, mk(8).render(17).unwrap().0.rgb);
    assert_eq!(a.imu_samples(Some(1.0)), b.imu_samples(Some(1.0)));
}

#[test]
fn skin_is_in_the_skin_box_and_clothing_and_background_are_not() {
    for (skin, bg) in [(0, Background::Plain), (2, Background::Textured), (3, Background::Cluttered), (5, Background::Cluttered)] {
        let p = performer("rest", |c| {
            c.skin = Some(skin);
            c.background = bg;
            c.seed = skin as u64;
        });
        let (f, t) = p.render(0).unwrap();
        let head = t.track.head.unwrap();
        let hands = [t.track.right_hand.unwrap(), t.track.left_hand.unwrap()];
        let face_share = skin_share(&f, &inside_box(&head, 1.5));
        assert!(face_share > 0.85, "skin {skin}: face skin share {face_share}");
        for h in &hands {
            let s = skin_share(&f, &inside_box(h, 1.5));
            assert!(s > 0.97, "skin {skin}: hand skin share {s}");
        }
        // Everything outside the face, the hands and the distractors.
        let mut excluded = vec![false; (f.width * f.height) as usize];
        let mut mark = |x: i64, y: i64| {
            if x >= 0 && y >= 0 && x < i64::from(f.width) && y < i64::from(f.height) {
                excluded[(y * i64::from(f.width) + x) as usize] = true;
            }
        };
        for b in std::iter::once(&head).chain(&hands) {
            let grown = PartBox { w: b.w + 6.0, h: b.h + 6.0, ..*b };
            for (x, y) in inside_box(&grown, 0.0) {
                mark(x, y);
            }
        }
        for d in &p.background_info().skin_distractors {
            for y in d[1] as i64..=d[3] as i64 {
                for x in d[0] as i64..=d[2] as i64 {
                    mark(x, y);
                }
            }
        }
        let rest: Vec<usize> = (0..excluded.len()).filter(|&i| !excluded[i]).collect();
        let skin_rest = rest.iter().filter(|&&i| is_skin(&f.rgb[i * 3..i * 3 + 3])).count();
        let share = skin_rest as f64 / rest.len() as f64;
        assert!(share < 0.002, "skin {skin} {bg:?}: {share} of clothing/background is skin-coloured");
        if bg == Background::Cluttered {
            let d = &p.background_info().skin_distractors;
            assert!(d.len() >= 2);
            for r in d {
                let c = px(&f, ((r[0] + r[2]) / 2.0) as i64, ((r[1] + r[3]) / 2.0) as i64).unwrap();
                assert!(is_skin(c), "distractor {r:?} is not skin-coloured: {c:?}");
            }
        }
    }
}

#[test]
fn distractors_do_not_move() {
    let p = performer("wave", |c| c.background = Background::Cluttered);
    let (a, _) = p.render(0).unwrap();
    let (b, _) = p.render(40).unwrap();
    for r in &p.background_info().skin_distractors {
        for y in r[1] as i64..=r[3] as i64 {
            for x in r[0] as i64..=r[2] as i64 {
                assert_eq!(px(&a, x, y), px(&b, x, y));
            }
        }
    }
}

#[test]
fn every_skin_tone_stays_in_the_box_when_shaded() {
    for (name, c) in SKIN_TONES {
        for k in [0.55f32, 0.8, 1.0, 1.1] {
            let p = [c[0] * k, c[1] * k, c[2] * k].map(|v| v.round().clamp(0.0, 255.0) as u8);
            assert!(is_skin(&p), "{name} x{k}: {p:?}");
        }
    }
}

/// The up direction an IMU sample's accelerometer reports, in the camera frame.
fn up_cam(s: &ImuSample, camera_from_imu: DMat3) -> DVec3 {
    camera_from_imu * DVec3::from_array(s.accel)
}

#[test]
fn imu_gravity_matches_the_camera_pitch_and_roll() {
    let camera_from_imu = DMat3::from_rotation_y(0.4) * DMat3::from_rotation_x(-1.1);
    for (pitch, roll) in [(0.0, 0.0), (12.0, -8.0), (-15.0, 15.0)] {
        let p = performer("rest", |c| {
            c.pitch_deg = pitch;
            c.roll_deg = roll;
            c.camera_from_imu = camera_from_imu;
        });
        let samples = p.imu_samples(None);
        let dur = p.frame_count() as f64 / 30.0;
        assert!((samples.len() as f64 - dur * 200.0).abs() <= 1.0, "{} samples", samples.len());
        assert!(samples.windows(2).all(|w| (w[1].t - w[0].t - 0.005).abs() < 1e-9));
        let mean = samples.iter().map(|s| up_cam(s, camera_from_imu)).sum::<DVec3>() / samples.len() as f64;
        assert!((mean.length() - GRAVITY).abs() < 0.01, "|a| = {}", mean.length());
        // Raw IMU axes differ from the camera's when the IMU is mounted turned.
        let raw = DVec3::from_array(samples[0].accel);
        assert!((raw - mean).length() > 1.0);
        let (pe, re) = CameraPose::pitch_roll_from_up(mean).unwrap();
        assert!((pe.to_degrees() - pitch).abs() < 0.05 && (re.to_degrees() - roll).abs() < 0.05, "{pe} {re}");
        // At rest the gyro reads only noise.
        let gmax = samples.iter().map(|s| DVec3::from_array(s.gyro.unwrap()).length()).fold(0.0, f64::max);
        assert!(gmax < 0.02, "{gmax}");
    }
}

#[test]
fn imu_follows_the_camera_sway() {
    let p = performer("default", |c| {
        c.pitch_deg = 5.0;
        c.sway_deg = 3.0;
        c.imu_accel_noise = 0.0;
        c.imu_gyro_noise = 0.0;
    });
    let samples = p.imu_samples(Some(6.0));
    // Gravity at each sample agrees with the pitch/roll of the truth at that time.
    for s in samples.iter().step_by(50) {
        let (pitch, roll) = p.pitch_roll(s.t);
        let (pe, re) = CameraPose::pitch_roll_from_up(DVec3::from_array(s.accel)).unwrap();
        assert!((pe - pitch).abs() < 1e-9 && (re - roll).abs() < 1e-9);
    }
    // Integrating the gyro about the camera's x axis gives the pitch change
    // (roll stays small, so the axes barely couple).
    let mut integ = 0.0;
    for w in samples.windows(2) {
        integ += 0.5 * (w[0].gyro.unwrap()[0] + w[1].gyro.unwrap()[0]) * (w[1].t - w[0].t);
    }
    let (p0, _) = p.pitch_roll(0.0);
    let (p1, _) = p.pitch_roll(samples.last().unwrap().t);
    assert!((integ - (p1 - p0)).abs() < 0.01 * 3f64.to_radians() + 2e-3, "{integ} vs {}", p1 - p0);
}

#[test]
fn hand_to_ear_brings_the_hand_onto_the_face() {
    let p = performer("ear", |_| {});
    let mut on_face = 0;
    let mut after = None;
    for i in 0..p.frame_count() {
        let (f, t) = if i % 10 == 0 { p.render(i).map(|(f, t)| (Some(f), t)).unwrap() } else { (None, p.truth(i).unwrap()) };
        let head = t.track.head.unwrap();
        let r = t.track.right_hand.unwrap();
        let reach = (r.w.max(r.h) + head.w.max(head.h)) / 2.0;
        if t.gesture == "speak_louder" && r.state == PartState::Occluded {
            let d = DVec2::new(r.x - head.x, r.y - head.y).length();
            assert!(d < reach, "frame {i}: occluded but {d} px away from the face");
            on_face += 1;
            if let Some(f) = f {
                // Hand and face skin touch: a skin path along the line between the centres.
                let steps = 40;
                let all_skin = (0..=steps).all(|k| {
                    let a = f64::from(k) / f64::from(steps);
                    let (x, y) = (head.x + (r.x - head.x) * a, head.y + (r.y - head.y) * a);
                    px(&f, x.round() as i64, y.round() as i64).is_some_and(is_skin)
                });
                assert!(all_skin, "frame {i}: hand and face are not one skin region");
            }
        }
        if on_face > 0 && t.gesture != "speak_louder" && after.is_none() {
            after = Some(r);
        }
    }
    assert!(on_face >= 45, "only {on_face} frames with the hand at the ear");
    let after = after.unwrap();
    assert_eq!(after.state, PartState::Tracked, "the hand leaves the ear");
}

#[test]
fn crossing_and_touching_mark_both_hands_occluded() {
    for script in ["cross", "touch"] {
        let p = performer(script, |_| {});
        let both = (0..p.frame_count())
            .map(|i| p.truth(i).unwrap())
            .filter(|t| {
                t.track.right_hand.unwrap().state == PartState::Occluded
                    && t.track.left_hand.unwrap().state == PartState::Occluded
            })
            .count();
        let min = if script == "touch" { 30 } else { 4 };
        assert!(both >= min, "{script}: {both} frames with both hands occluded");
        let last = p.truth(p.frame_count() - 1).unwrap();
        assert_eq!(last.track.right_hand.unwrap().state, PartState::Tracked);
    }
}

#[test]
fn truth_lines_read_back_as_track_lines() {
    let p = performer("quick", |_| {});
    let t = p.truth(5).unwrap();
    let s = serde_json::to_string(&t).unwrap();
    let v: serde_json::Value = serde_json::from_str(&s).unwrap();
    assert_eq!(v["frame"], 5);
    assert_eq!(v["head"]["state"], "tracked");
    assert!(v["world"]["right_hand"].is_array());
    assert!(v["gesture"].is_string());
    let back: TrackLine = serde_json::from_str(&s).unwrap();
    assert_eq!(back, t.track);
    let again = read_truth(std::io::Cursor::new(format!("{s}\n{s}\n")), "mem").unwrap();
    assert_eq!(again, vec![t.clone(), t]);
    let e = read_truth(std::io::Cursor::new("{}\n"), "bad.jsonl").unwrap_err();
    assert!(e.to_string().contains("bad.jsonl line 1"), "{e}");
}

#[test]
fn bad_configurations_are_refused_with_a_reason() {
    let mk = |f: fn(&mut SynthConfig)| {
        let mut c = SynthConfig::default();
        f(&mut c);
        Performer::new(c).unwrap_err().to_string()
    };
    assert!(mk(|c| c.fps = 0.0).contains("fps"));
    assert!(mk(|c| c.distance_m = 0.5).contains("distance"));
    assert!(mk(|c| c.skin = Some(99)).contains("skin"));
    assert!(mk(|c| c.camera_from_imu = DMat3::from_diagonal(DVec3::new(1.0, 1.0, -1.0))).contains("rotation"));
    let e = Performer::new(SynthConfig { face: Some("/nonexistent/face.png".into()), ..SynthConfig::default() })
        .unwrap_err()
        .to_string();
    assert!(e.contains("/nonexistent/face.png"), "{e}");
}

#[test]
fn synth_is_a_frame_source() {
    let opts = crate::source::SourceOptions { size: Some((320, 240)), fps: Some(15.0) };
    let mut src = crate::source::open_source("synth:quick", &opts).unwrap();
    assert_eq!((src.width(), src.height(), src.fps()), (320, 240, Some(15.0)));
    let n = src.len_hint().unwrap();
    let frames: Vec<Frame> = crate::source::frames(src.as_mut()).map(|f| f.unwrap()).collect();
    assert_eq!(frames.len() as u64, n);
    assert_eq!(frames[3].index, 3);
    assert!((frames[3].timestamp - 0.2).abs() < 1e-12);
    // The same frames as the library renders.
    let p = performer("quick", |c| {
        c.width = 320;
        c.height = 240;
        c.fps = 15.0;
    });
    assert_eq!(frames[7], p.render(7).unwrap().0);
    let mut looped = SynthSource::new("synth", p).looping(true);
    let mut f = Frame { index: 0, timestamp: 0.0, width: 0, height: 0, rgb: Vec::new() };
    for _ in 0..=n {
        assert!(looped.read_into(&mut f).unwrap());
    }
    assert_eq!(f.index, n);
}

/// The photographed performer's parts: a face cropped from a real photo
/// (the hands in its cheeks' colour, varied by the seed), a photo behind,
/// the head tilted (the truth's head angle says so), lens distortion in the
/// truth's projection, bumps in the camera's tilt, resting hands moved.
#[test]
fn photographed_performer_parts() {
    let Some(shared) = marionette_engine::testing::shared_dir() else { return };
    let shared = shared.join("faces/images");
    let photo = |f: &mut SynthConfig| {
        f.face = Some(shared.join("grace_hopper.png"));
        f.face_box = Some([153, 58, 228, 308]);
        f.background_image = Some(shared.join("ocv_building.png"));
        f.seed = 3;
    };
    let p = performer("rest", |f| photo(f));
    let tone = p.skin();
    assert!(tone[0] > tone[1] && tone[1] > tone[2], "a face's cheeks are red over green over blue: {tone:?}");
    assert_ne!(p.hand_skin, p.skin, "the hands are not exactly the face's colour");
    let (frame, truth) = p.render(0).unwrap();
    // The building's wall, not the plain wall's grey, top left.
    assert_ne!(px(&frame, 200, 40), Performer::new(SynthConfig::default()).unwrap().render(0).unwrap().0.rgb.get(3 * (40 * 640 + 200)..3 * (40 * 640 + 200) + 3));
    let upright = truth.track.head.unwrap().angle;
    let tilted = performer("rest", |f| {
        photo(f);
        f.head_tilt_deg = 15.0;
    });
    let angle = tilted.truth(0).unwrap().track.head.unwrap().angle;
    assert!((angle - upright - 15.0).abs() < 1.0, "a head tilted 15 degrees toward the image's right: {upright} -> {angle}");
    // Distortion moves an off-centre hand in the truth as OpenCV's model does.
    let lens = performer("rest", |f| f.lens_k = [-0.2, 0.0]);
    let (plain, bent) = (performer("rest", |_| {}).truth(0).unwrap(), lens.truth(0).unwrap());
    let (a, b) = (plain.track.right_hand.unwrap(), bent.track.right_hand.unwrap());
    let k = lens.intrinsics();
    let r2 = ((a.x - k.cx) / k.fx).powi(2) + ((a.y - k.cy) / k.fy).powi(2);
    assert!(((b.x - k.cx) - (a.x - k.cx) * (1.0 - 0.2 * r2)).abs() < 0.01, "{a:?} -> {b:?}");
    // Bumps: the tilt jolts and settles; none without them.
    let bumpy = performer("default", |f| f.bump_deg = 3.0);
    let jolt = (0..300).map(|i| bumpy.pitch_roll(f64::from(i) / 30.0).0.abs()).fold(0.0, f64::max);
    assert!(jolt > 0.5f64.to_radians() && jolt <= 3.0f64.to_radians(), "bump {jolt} rad");
    assert_eq!(performer("default", |_| {}).pitch_roll(1.3), (0.0, 0.0));
    // Resting hands moved outward by 5 cm.
    let out = performer("rest", |f| f.rest_offset_m = [0.0, 0.05, 0.0]);
    let (r, l) = (out.scene(0.0).unwrap().right, out.scene(0.0).unwrap().left);
    assert!((r.y + 0.32).abs() < 1e-9 && (l.y - 0.32).abs() < 1e-9, "{r} {l}");
    // A face box outside the image is an error that says so.
    let e = Performer::new(SynthConfig { face: Some(shared.join("grace_hopper.png")), face_box: Some([400, 400, 200, 200]), ..SynthConfig::default() })
        .expect_err("the box leaves the image");
    assert!(e.to_string().contains("leaves the 512x512 image"), "{e}");
}

/// Crossings put the named hand in front and the other `behind_m` behind.
#[test]
fn crossings_put_either_hand_in_front() {
    let p = performer("crossings", |_| {});
    let d = p.body().gesture_plane;
    let fronts: Vec<(f64, f64)> = (0..p.frame_count())
        .filter_map(|i| {
            let sc = p.scene(i as f64 / 30.0).ok()?;
            (sc.label == "cross").then_some((sc.right.x, sc.left.x))
        })
        .collect();
    assert!(fronts.iter().any(|&(r, l)| (r - d).abs() < 1e-9 && (l - (d - 0.06)).abs() < 1e-9), "right in front, left 6 cm behind");
    assert!(fronts.iter().any(|&(r, l)| (l - d).abs() < 1e-9 && (r - (d - 0.03)).abs() < 1e-9), "left in front, right 3 cm behind");
}
