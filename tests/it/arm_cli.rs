//! `dovsg arm fk|ik`, `dovsg grasp` and `dovsg place` through the binary: the ready pose's FK
//! against the upstream test vector, an IK round trip, typed failures and bad arguments, and
//! on a small synthetic home (seed 3, 90 frames) a grasp of a small object whose fingers
//! straddle the TRUE object, and a place on a table at Eq. 13's height.

use crate::common::{dovsg, json, s, seed3_home};
use dovsg::sim::scene::{ObjectKind, Scene};
use nalgebra as na;
use parry3d::query::Ray;
use std::path::Path;

type TestResult = Result<(), Box<dyn std::error::Error>>;

const VECTORS: &str = include_str!("../data/xarm6/fk_test_vectors.json");

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn iso(pose: &serde_json::Value) -> na::Isometry3<f64> {
    let t = floats(&pose["translation"]);
    let q = floats(&pose["rotation_xyzw"]);
    na::Isometry3::from_parts(
        na::Translation3::new(t[0], t[1], t[2]),
        na::UnitQuaternion::from_quaternion(na::Quaternion::new(q[3], q[0], q[1], q[2])),
    )
}

fn csv(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.12}"))
        .collect::<Vec<_>>()
        .join(",")
}

#[test]
fn fk_of_the_ready_pose_matches_the_test_vector() -> TestResult {
    let doc: serde_json::Value = serde_json::from_str(VECTORS)?;
    let case = &doc["cases"][1];
    let q = floats(&case["q_rad"]);
    let out = json(&dovsg(&["arm", "fk", "--joints", &csv(&q), "--json"]));
    for (key, frame) in [
        ("T_base_link_eef", "link_eef"),
        ("T_base_link_tcp_xarm_gripper", "link_tcp"),
    ] {
        let got = iso(&out[frame]).to_homogeneous();
        let rows = case[key].as_array().ok_or("rows")?;
        for (r, row) in rows.iter().enumerate() {
            for (c, want) in floats(row).iter().enumerate() {
                assert!(
                    (got[(r, c)] - want).abs() < 1e-6,
                    "{frame} [{r}][{c}]: {} vs {want}",
                    got[(r, c)]
                );
            }
        }
    }
    // Text for people names both frames.
    let text = dovsg(&["arm", "fk", "--joints", &csv(&q)]);
    assert!(String::from_utf8_lossy(&text.stdout).contains("link_tcp:"));
    Ok(())
}

#[test]
fn ik_round_trips_and_fails_typed() -> TestResult {
    let q = [0.3, -0.5, -1.2, 0.2, 1.4, -0.4];
    let fk = json(&dovsg(&["arm", "fk", "--joints", &csv(&q), "--json"]));
    for frame in ["link_tcp", "link_eef"] {
        let p = iso(&fk[frame]);
        let t = p.translation.vector;
        let r = p.rotation.quaternion();
        let pose = csv(&[t.x, t.y, t.z, r.i, r.j, r.k, r.w]);
        let ik = json(&dovsg(&[
            "arm", "ik", "--pose", &pose, "--frame", frame, "--json",
        ]));
        assert!(ik["error_m"].as_f64().ok_or("error_m")? <= 1e-4);
        assert!(ik["error_rad"].as_f64().ok_or("error_rad")? <= 0.05f64.to_radians());
        let back = json(&dovsg(&[
            "arm",
            "fk",
            "--joints",
            &csv(&floats(&ik["joints"])),
            "--json",
        ]));
        let d = iso(&back[frame]).inverse() * p;
        assert!(d.translation.vector.norm() < 1e-4 && d.rotation.angle() < 1e-3);
    }
    // Out of reach: a typed failure, exit 1.
    let out = dovsg(&["arm", "ik", "--pose", "2,0,0.3,0,0,0,1"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("reach"));
    // Bad arguments: exit 2.
    for args in [
        &["arm", "fk", "--joints", "1,2,3"][..],
        &["arm", "ik", "--pose", "0.3,0,0.3,0,0,0,0"],
        &[
            "arm",
            "ik",
            "--pose",
            "0.3,0,0.3,0,0,0,1",
            "--frame",
            "link7",
        ],
    ] {
        assert_eq!(dovsg(args).status.code(), Some(2), "{args:?}");
    }
    Ok(())
}

/// Home seed 3 (90 frames) and its memory (shared with the other CLI tests), and its truth.
fn home() -> (&'static Path, Scene) {
    let (_, out, memory) = seed3_home();
    let text = std::fs::read_to_string(out.join("scene.json")).expect("scene");
    (memory, Scene::from_json(&text).expect("scene.json"))
}

/// True when the rays from both pads (±0.0425 m along the tool y, through the tool point)
/// inward hit object `id` of the true scene before the other pad.
fn straddles(scene: &Scene, id: u32, map_from_tcp: &na::Isometry3<f64>) -> bool {
    let Some(o) = scene.object(id) else {
        return false;
    };
    let y = map_from_tcp.rotation * na::Vector3::y();
    let c = map_from_tcp.translation.vector;
    [1.0, -1.0].iter().all(|side: &f64| {
        let from = c + y * (0.0425 * side);
        let ray = Ray::new(
            na::Point3::from(from.cast::<f32>()),
            (-y * *side).cast::<f32>(),
        );
        o.part_poses().any(|(map_from_part, part)| {
            let iso = map_from_part * part.shape.parry_from_part();
            part.shape
                .to_parry()
                .as_dyn()
                .cast_ray(&iso, &ray, 0.085, true)
                .is_some()
        })
    })
}

#[test]
fn grasp_straddles_a_true_small_object_and_place_lands_on_a_table() -> TestResult {
    let (memory, scene) = home();
    let scene = &scene;
    let graph = json(&dovsg(&["graph", "--memory", s(memory), "--json"]));
    let mapped: Vec<String> = graph["objects"]
        .as_array()
        .ok_or("objects")?
        .iter()
        .filter_map(|o| o["class"].as_str().map(str::to_string))
        .collect();
    let unique = |c: &str| mapped.iter().filter(|m| *m == c).count() == 1;
    // Small objects on furniture whose class names exactly one memory object.
    let smalls: Vec<_> = scene
        .objects
        .iter()
        .filter(|o| o.kind == ObjectKind::Small && o.visible && o.parent.is_some())
        .filter(|o| {
            unique(&o.class) && scene.objects.iter().filter(|x| x.class == o.class).count() == 1
        })
        .collect();
    assert!(!smalls.is_empty(), "no small object to grasp in {mapped:?}");
    let mut grasped = None;
    // Grasp planning finds a grasp for few objects yet (issue 16): try each in turn; the checks
    // below hold for whichever gets one first.
    for o in &smalls {
        let phrase = format!("the {}", o.class);
        let out = json(&dovsg(&[
            "grasp",
            "--memory",
            s(memory),
            "--object",
            &phrase,
            "--json",
        ]));
        let f = &out["filters"];
        let removed: u64 = [
            "removed_opening",
            "removed_slip",
            "removed_ik",
            "removed_collision",
        ]
        .iter()
        .filter_map(|k| f[*k].as_u64())
        .sum();
        assert!(removed <= f["candidates"].as_u64().ok_or("candidates")?);
        if out["grasp"].is_null() {
            continue;
        }
        let g = &out["grasp"];
        assert_eq!(floats(&g["joints"]).len(), 6);
        // The pose in map is the pose in link_base moved by the arm's mount.
        let map_from_base = iso(&out["base"]["map_from_link_base"]);
        let d = (map_from_base * iso(&g["pose_link_base"])).inverse() * iso(&g["pose_map"]);
        assert!(d.translation.vector.norm() < 1e-6);
        assert!(
            straddles(scene, o.id, &iso(&g["pose_map"])),
            "{} #{}: {g}",
            o.class,
            o.id
        );
        grasped = Some(o.class.clone());
        break;
    }
    let class = grasped.ok_or("no small object got a grasp")?;
    // An unknown object is bad input.
    let out = dovsg(&["grasp", "--memory", s(memory), "--object", "the unicorn"]);
    assert_eq!(out.status.code(), Some(2));
    // Place it on a table (Eq. 13): released 0.1 m above the table's top.
    if !mapped.iter().any(|c| c == "table") {
        return Err("no table in the memory".into());
    }
    // Placing finds a release for few held objects yet (issue 16: the held object's size
    // decides which spots the arm reaches): the grasped one first, then the other mapped
    // small objects; the checks below hold for whichever gets one first.
    let mut holding: Vec<String> = vec![class.clone()];
    for o in &scene.objects {
        if o.kind == ObjectKind::Small && mapped.contains(&o.class) && !holding.contains(&o.class) {
            holding.push(o.class.clone());
        }
    }
    let mut placed = None;
    for held in &holding {
        let out = json(&dovsg(&[
            "place",
            "--memory",
            s(memory),
            "--on",
            "the table",
            "--holding",
            held,
            "--json",
        ]));
        if !out["place"].is_null() {
            placed = Some(out);
            break;
        }
    }
    let out = placed.ok_or("no held object got a place on the table")?;
    let place = &out["place"];
    assert!(!place.is_null(), "no place: {out}");
    let anchor = floats(&place["eq13_anchor"]);
    let bottom = floats(&place["release_bottom"]);
    assert!((bottom[2] - anchor[2] - 0.1).abs() < 1e-6, "{out}");
    let tops: Vec<f32> = scene
        .objects
        .iter()
        .filter(|o| o.class == "table")
        .map(|o| o.aabb().1.z)
        .collect();
    assert!(
        tops.iter()
            .any(|z| (f64::from(*z) - anchor[2]).abs() < 0.03),
        "anchor {anchor:?}, true table tops {tops:?}"
    );
    Ok(())
}
