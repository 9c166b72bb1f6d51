//! End to end through the binary on a small synthetic home: `synth`, `map build` (twice, to
//! check the memory is byte-identical), `map update`, `graph --diff`, `map rollback`, the
//! update guards, bad input, and a process killed at random moments of an update.

use dovsg::bag::Compression;
use dovsg::config::Config;
use dovsg::jobs::synth::{SynthOptions, synth};
use dovsg::sim::NoiseSelection;
use dovsg::store::Store;
use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// Two homes (seeds 3 and 4) with a short scan, synthesised once per test binary.
pub(crate) fn homes() -> &'static (tempfile::TempDir, PathBuf, PathBuf) {
    static HOMES: OnceLock<(tempfile::TempDir, PathBuf, PathBuf)> = OnceLock::new();
    HOMES.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let mut paths = Vec::new();
        for seed in [3, 4] {
            let out = dir.path().join(format!("home-{seed}"));
            synth(
                &Config::default(),
                &SynthOptions {
                    seed,
                    out: out.clone(),
                    frames: Some(90),
                    noise: NoiseSelection::none(),
                    compression: Compression::Lz4,
                    quiet: true,
                    png_frames: Vec::new(),
                },
            )
            .expect("synth");
            paths.push(out);
        }
        let b = paths.pop().expect("two");
        let a = paths.pop().expect("two");
        (dir, a, b)
    })
}

pub(crate) fn dovsg(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dovsg"))
        .args(["--log", "warn"])
        .args(args)
        .output()
        .expect("run dovsg")
}

pub(crate) fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

pub(crate) fn build(home: &Path, memory: &Path) -> Output {
    dovsg(&[
        "map",
        "build",
        "--bag",
        s(&home.join("scan.mcap")),
        "--memory",
        s(memory),
        "--offline",
        "--quiet",
        "--json",
    ])
}

pub(crate) fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for e in std::fs::read_dir(from).expect("read dir").flatten() {
        std::fs::copy(e.path(), to.join(e.file_name())).expect("copy");
    }
}

/// A memory of home A at version 1, built once.
pub(crate) fn built() -> &'static (tempfile::TempDir, PathBuf) {
    static BUILT: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    BUILT.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let memory = dir.path().join("memory");
        let out = build(&homes().1, &memory);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        (dir, memory)
    })
}

#[test]
fn builds_are_byte_identical_and_report_what_they_did() {
    let (_, memory) = built();
    let dir = tempfile::tempdir().expect("tempdir");
    let again = dir.path().join("again");
    let out = build(&homes().1, &again);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON summary");
    assert_eq!(report["keyframes"], 30);
    assert!(
        report["objects"].as_u64().is_some_and(|n| n >= 15),
        "{report}"
    );
    assert_eq!(report["floor"]["source"], "floor_detections");
    for file in ["memory.sqlite", "scene_graph.json", "keyframes.mcap"] {
        let a = std::fs::read(memory.join(file)).expect("first");
        let b = std::fs::read(again.join(file)).expect("second");
        assert!(a == b, "{file} differs between two identical builds");
    }
    // A second build into a folder that holds a map is refused.
    let out = build(&homes().1, &again);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("already holds a map"));
}

/// CRC-32 and length of each memory file, as `name:len:crc` lines.
fn memory_digest(memory: &Path) -> String {
    let mut lines = Vec::new();
    for file in ["memory.sqlite", "keyframes.mcap", "scene_graph.json"] {
        let bytes = std::fs::read(memory.join(file)).expect("memory file");
        lines.push(format!(
            "{file}:{}:{:08x}",
            bytes.len(),
            crc32fast::hash(&bytes)
        ));
    }
    lines.join(" ")
}

/// The memory of home A (seed 3, 90 frames, offline text features), after `map build` and after
/// the `shift` update, digested before the code moved into `input/`, `jobs/`, `eval/` and
/// `store/` (issue 10), with the digest of `dovsg` at commit 4552ad2. The move must not change a
/// byte; a deliberate change of behaviour updates these digests in the same commit and says
/// why (re-pinned for issue 11: the merge pass fuses same-class pieces nested in an object's
/// box, and updates remove absent voxels and remnants, carry parts with their fronts; and again
/// when the merge pass learnt to fuse touching same-class pieces never seen apart and nested
/// pieces either way round, and one detection keeps large clusters up to 0.5 m off; and when
/// association learnt the label history and a scan kept lone objects seen twice; and for issue
/// 12, when feature crops of fractional boxes began to round as PIL's crop does: the stored
/// image features changed, both scene graphs kept every byte; and for issue 18, when the store
/// began to record the world frame and each version's summary its frames, frames lost,
/// recovery and whether it was forced: only `memory.sqlite` changed; and again for issue 11,
/// when a mask seen through a voxel stopped covering it: the update's voxels changed, its
/// scene graph kept every byte). The
/// bags are named relative to the homes' folder because the store records the bag's
/// path as given.
#[test]
fn memory_matches_the_digest_made_before_the_layout_move() {
    const BUILD: &str = "memory.sqlite:3416064:b3e5f185 keyframes.mcap:5984727:9d4dd6c7 scene_graph.json:14799:67b279c8";
    const UPDATE: &str = "memory.sqlite:5468160:559290ce keyframes.mcap:5984727:9d4dd6c7 scene_graph.json:15256:5e15aefe";
    let homes_dir = homes().0.path();
    let home = homes()
        .1
        .file_name()
        .and_then(|n| n.to_str())
        .expect("home name");
    let dir = tempfile::tempdir().expect("tempdir");
    let memory = dir.path().join("memory");
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_dovsg"))
            .current_dir(homes_dir)
            .args(["--log", "warn"])
            .args(args)
            .output()
            .expect("run dovsg");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let scan = format!("{home}/scan.mcap");
    run(&[
        "map",
        "build",
        "--bag",
        &scan,
        "--memory",
        s(&memory),
        "--offline",
        "--quiet",
    ]);
    assert_eq!(memory_digest(&memory), BUILD, "map build output changed");
    let obs = format!("{home}/shift/obs.mcap");
    run(&[
        "map",
        "update",
        "--bag",
        &obs,
        "--memory",
        s(&memory),
        "--offline",
        "--quiet",
    ]);
    assert_eq!(memory_digest(&memory), UPDATE, "map update output changed");
}

#[test]
fn update_diff_and_rollback() {
    let (_, base) = built();
    let dir = tempfile::tempdir().expect("tempdir");
    let memory = dir.path().join("memory");
    copy_dir(base, &memory);
    let bag = homes().1.join("shift/obs.mcap");
    let out = dovsg(&[
        "map",
        "update",
        "--bag",
        s(&bag),
        "--memory",
        s(&memory),
        "--offline",
        "--quiet",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(
        (
            summary["from_version"].as_u64(),
            summary["version"].as_u64()
        ),
        (Some(1), Some(2))
    );
    let out = dovsg(&["graph", "--memory", s(&memory), "--diff", "1", "--json"]);
    assert!(out.status.success());
    let diff: serde_json::Value = serde_json::from_slice(&out.stdout).expect("diff JSON");
    let moved = diff["moved"].as_array().map(Vec::len).unwrap_or(0);
    assert!(moved >= 1, "the shifted object moved: {diff}");
    let out = dovsg(&["map", "rollback", "--memory", s(&memory), "--to", "1"]);
    assert!(out.status.success());
    let v1 = dovsg(&["graph", "--memory", s(&memory), "--version", "1", "--json"]);
    let now = dovsg(&["graph", "--memory", s(&memory), "--json"]);
    let (a, b): (serde_json::Value, serde_json::Value) = (
        serde_json::from_slice(&v1.stdout).expect("v1"),
        serde_json::from_slice(&now.stdout).expect("now"),
    );
    assert_eq!(a["objects"], b["objects"]);
    assert_eq!(a["edges"], b["edges"]);
    assert_eq!(b["version"], 3);
}

#[test]
fn a_bag_of_another_home_is_refused_unless_forced() {
    let (_, base) = built();
    let dir = tempfile::tempdir().expect("tempdir");
    let memory = dir.path().join("memory");
    copy_dir(base, &memory);
    let foreign = homes().2.join("shift/obs.mcap");
    let out = dovsg(&[
        "map",
        "update",
        "--bag",
        s(&foreign),
        "--memory",
        s(&memory),
        "--offline",
        "--quiet",
    ]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("update refused"), "{err}");
    let store = Store::open(&memory).expect("store");
    assert_eq!(store.head().expect("head"), Some(1), "nothing was written");
    drop(store);
    let out = dovsg(&[
        "map",
        "update",
        "--bag",
        s(&foreign),
        "--memory",
        s(&memory),
        "--offline",
        "--quiet",
        "--force",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("forced past"));
}

#[test]
fn bad_input_is_a_clear_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let empty = dir.path().join("empty.mcap");
    std::fs::write(&empty, b"").expect("write");
    let out = dovsg(&[
        "map",
        "build",
        "--bag",
        s(&empty),
        "--memory",
        s(&dir.path().join("m1")),
        "--offline",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("empty.mcap"));
    // A bag without detection topics: nothing can be built.
    let bag = dir.path().join("nodet.mcap");
    {
        use dovsg::bag::BagReader;
        let reader = BagReader::open(homes().1.join("minor/obs.mcap")).expect("read");
        let mut w = dovsg::bag::BagWriter::create(&bag, Compression::Lz4).expect("write");
        let topics = [
            "/camera/camera/color/image_raw",
            "/camera/camera/aligned_depth_to_color/image_raw",
            "/camera/camera/color/camera_info",
            "/tf",
            "/tf_static",
        ];
        use dovsg::msg::sensor_msgs::{CameraInfo, Image};
        use dovsg::msg::tf2_msgs::TFMessage;
        for m in reader.messages(&topics).expect("messages") {
            let m = m.expect("message");
            let topic = m.channel.topic.as_str();
            match topic {
                "/camera/camera/color/camera_info" => {
                    w.write(topic, &m.decode::<CameraInfo>().expect("info"), m.log_time)
                }
                "/tf" | "/tf_static" => {
                    w.write(topic, &m.decode::<TFMessage>().expect("tf"), m.log_time)
                }
                _ => w.write(topic, &m.decode::<Image>().expect("image"), m.log_time),
            }
            .expect("copy");
        }
        w.finish().expect("finish");
    }
    let out = dovsg(&[
        "map",
        "build",
        "--bag",
        s(&bag),
        "--memory",
        s(&dir.path().join("m2")),
        "--offline",
        "--quiet",
    ]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("no detections"));
    // A memory folder that is not a store.
    let junk = dir.path().join("junk");
    std::fs::create_dir_all(&junk).expect("mkdir");
    std::fs::write(
        junk.join("memory.sqlite"),
        b"not a database at all, honestly",
    )
    .expect("write");
    let out = dovsg(&["graph", "--memory", s(&junk)]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("corrupt"));
}

#[test]
fn an_update_killed_at_any_moment_leaves_the_previous_version() {
    let (_, base) = built();
    let bag = homes().1.join("minor/obs.mcap");
    let dir = tempfile::tempdir().expect("tempdir");
    // How long a whole update takes here, to spread the kills over it.
    let probe = dir.path().join("probe");
    copy_dir(base, &probe);
    let start = std::time::Instant::now();
    let out = dovsg(&[
        "map",
        "update",
        "--bag",
        s(&bag),
        "--memory",
        s(&probe),
        "--offline",
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let full_ms = start.elapsed().as_millis().max(50) as u64;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20);
    let (mut before_commit, mut after_commit) = (0, 0);
    // 40 of the 100 kills of issue 18 (builds and rollbacks: `memory_writers`).
    for run in 0..40 {
        let memory = dir.path().join(format!("run-{run}"));
        copy_dir(base, &memory);
        let mut child = Command::new(env!("CARGO_BIN_EXE_dovsg"))
            .args([
                "--log",
                "error",
                "map",
                "update",
                "--bag",
                s(&bag),
                "--memory",
                s(&memory),
                "--offline",
                "--quiet",
            ])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("spawn");
        std::thread::sleep(std::time::Duration::from_millis(
            rng.random_range(0..full_ms + full_ms / 4),
        ));
        let _ = child.kill();
        let _ = child.wait();
        let store = Store::open(&memory).expect("the store opens after a kill");
        store.check_integrity().expect("no half-written page");
        let head = store.head().expect("head");
        match head {
            Some(1) => before_commit += 1,
            Some(2) => after_commit += 1,
            other => panic!("run {run}: head {other:?}"),
        }
        let (map, _) = store.load(None).expect("the head loads completely");
        assert!(!map.objects.is_empty());
        if let Ok(text) = std::fs::read_to_string(memory.join("scene_graph.json")) {
            let doc: serde_json::Value =
                serde_json::from_str(&text).expect("scene_graph.json is whole");
            assert!(doc["version"].as_u64().is_some_and(|v| v == 1 || v == 2));
        }
    }
    assert!(before_commit > 0, "some kills must land before the commit");
    assert_eq!(before_commit + after_commit, 40);
}
