//! `dovsg navigate` end to end on a small synthetic home: synth, `map build --offline`, then
//! navigate to a class; the goal and the path are checked against the home's TRUE geometry
//! (parry3d shapes of scene.json), not against the memory they were planned on.

use crate::common::{dovsg, s, seed3_home as home};
use dovsg::config::NavigationConfig;
use dovsg::eval::navigation::TrueGeometry;
use dovsg::sim::scene::Scene;
use std::path::Path;

/// The pieces of furniture the memory holds, in a fixed order of classes.
fn furniture_classes(memory: &Path) -> Vec<String> {
    let graph = dovsg(&["graph", "--memory", s(memory), "--json"]);
    let graph: serde_json::Value = serde_json::from_slice(&graph.stdout).expect("graph JSON");
    let classes: Vec<&str> = graph["objects"]
        .as_array()
        .expect("objects")
        .iter()
        .filter_map(|o| o["class"].as_str())
        .collect();
    let found: Vec<String> = ["table", "cabinet", "shelf", "chair"]
        .into_iter()
        .filter(|c| classes.contains(c))
        .map(str::to_string)
        .collect();
    assert!(!found.is_empty(), "no furniture in the memory: {classes:?}");
    found
}

fn pose(v: &serde_json::Value) -> [f64; 3] {
    let a = v.as_array().expect("pose array");
    assert_eq!(a.len(), 3, "{v}");
    [0, 1, 2].map(|i| a[i].as_f64().expect("number"))
}

#[test]
fn navigates_to_a_class_clear_of_the_true_geometry() {
    let (dir, out, memory) = home();
    let scene = Scene::from_json(&std::fs::read_to_string(out.join("scene.json")).expect("read"))
        .expect("scene");
    let png = dir.path().join("nav.png");
    // The default start is the last scan pose, which may already be beside the nearest piece
    // of a class (a path of one pose, nothing to check): take the first class it must drive to.
    let mut chosen = None;
    for class in furniture_classes(memory) {
        let to = format!("the {class}");
        let run = dovsg(&[
            "navigate",
            "--memory",
            s(memory),
            "--to",
            &to,
            "--json",
            "--png",
            s(&png),
        ]);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let r: serde_json::Value = serde_json::from_slice(&run.stdout).expect("one JSON document");
        assert_eq!(r["target"]["class"], class.as_str());
        assert!(r["target"]["id"].as_u64().is_some(), "{r}");
        let steps = r["path"].as_array().map_or(0, Vec::len);
        assert!(steps >= 1, "{r}");
        if steps >= 2 {
            chosen = Some((class, r));
            break;
        }
    }
    let (class, r) = chosen.expect("some furniture class needs a drive from the last scan pose");
    let class = class.as_str();
    let goal = pose(&r["goal"]);
    let path: Vec<[f64; 3]> = r["path"]
        .as_array()
        .expect("path")
        .iter()
        .map(pose)
        .collect();
    assert!(path.len() >= 2, "{r}");
    assert_eq!(path.last(), Some(&goal));
    let length = r["length_m"].as_f64().expect("length");
    let polyline: f64 = path
        .windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum();
    assert!((length - polyline).abs() < 1e-6, "{length} vs {polyline}");
    let nav = NavigationConfig::default();
    assert!(r["min_clearance_m"].as_f64().expect("clearance") >= nav.inflation_radius_m());

    // Against the truth: the goal is free and every point of the path keeps the base's disc
    // off the true geometry in the obstacle band.
    let truth = TrueGeometry::from_scene(&scene, nav.obstacle_z_min_m, nav.obstacle_z_max_m);
    let r_base = nav.robot_radius_m;
    assert!(
        truth.clearance(goal[0], goal[1], 1.0) >= r_base,
        "goal {goal:?} touches the true geometry"
    );
    let mut worst = f64::INFINITY;
    for w in path.windows(2) {
        let n = ((w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) / 0.02).ceil() as usize;
        for k in 0..=n.max(1) {
            let t = k as f64 / n.max(1) as f64;
            let (x, y) = (
                w[0][0] + t * (w[1][0] - w[0][0]),
                w[0][1] + t * (w[1][1] - w[0][1]),
            );
            worst = worst.min(truth.clearance(x, y, 1.0));
        }
    }
    assert!(worst >= r_base, "least true clearance {worst} < {r_base}");
    // The goal is beside the target: its true box is within standoff + reach.
    let target = scene
        .objects
        .iter()
        .filter(|o| o.class == class)
        .map(|o| {
            let (lo, hi) = o.aabb();
            let dx = (f64::from(lo.x) - goal[0])
                .max(goal[0] - f64::from(hi.x))
                .max(0.0);
            let dy = (f64::from(lo.y) - goal[1])
                .max(goal[1] - f64::from(hi.y))
                .max(0.0);
            dx.hypot(dy)
        })
        .fold(f64::INFINITY, f64::min);
    assert!(
        target < 1.0,
        "goal {target} m from the nearest true {class}"
    );

    let bytes = std::fs::read(&png).expect("PNG written");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");

    // Text output for people.
    let text = dovsg(&["navigate", "--memory", s(memory), "--to", class]);
    assert!(text.status.success());
    assert!(String::from_utf8_lossy(&text.stdout).contains("target #"));
}

#[test]
fn unknown_classes_and_bad_starts_fail_plainly() {
    let (_, _, memory) = home();
    let run = dovsg(&["navigate", "--memory", s(memory), "--to", "the unicorn"]);
    assert_eq!(run.status.code(), Some(1));
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("no object of class \"unicorn\""), "{err}");
    assert!(err.contains("classes: "), "{err}");
    // A start outside the map: a typed planning failure, exit 1.
    let class = furniture_classes(memory).remove(0);
    let run = dovsg(&[
        "navigate",
        "--memory",
        s(memory),
        "--to",
        &class,
        "--from",
        "100,100",
    ]);
    assert_eq!(run.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&run.stderr).contains("outside the map"));
    // Bad usage: exit 2.
    let run = dovsg(&[
        "navigate",
        "--memory",
        s(memory),
        "--to",
        &class,
        "--from",
        "1",
    ]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("X,Y"));
}
