//! `dovsg report` end to end on a synthetic home: build (the shared seed-3 memory), update it
//! with the `shift` level in a copy, draw the report against the built version, and check
//! the files; then headless Chromium opens `report.html` and its screenshot must show
//! something. Without Chromium that test is skipped with a message, unless `CI` is set.

use crate::common::{dovsg, json, s, seed3_home};
use std::path::{Path, PathBuf};
use std::process::Command;

/// A copy of the shared memory folder (the other tests only read it), updated with `shift`.
fn shifted_memory(dir: &Path) -> PathBuf {
    let (_, home, memory) = seed3_home();
    let copy = dir.join("memory");
    std::fs::create_dir_all(&copy).expect("mkdir");
    for entry in std::fs::read_dir(memory).expect("read memory folder") {
        let entry = entry.expect("entry");
        if entry.file_type().expect("type").is_file() {
            std::fs::copy(entry.path(), copy.join(entry.file_name())).expect("copy");
        }
    }
    let updated = dovsg(&[
        "map",
        "update",
        "--bag",
        s(&home.join("shift/obs.mcap")),
        "--memory",
        s(&copy),
        "--offline",
        "--quiet",
    ]);
    assert!(
        updated.status.success(),
        "{}",
        String::from_utf8_lossy(&updated.stderr)
    );
    copy
}

/// Width, height and RGB bytes of a PNG.
fn read_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::io::BufReader::new(std::fs::File::open(path).expect("open png"));
    let mut reader = png::Decoder::new(file).read_info().expect("png header");
    let mut buf = vec![0; reader.output_buffer_size().expect("size")];
    let info = reader.next_frame(&mut buf).expect("png frame");
    let channels = info.color_type.samples();
    let rgb = buf[..info.buffer_size()]
        .chunks_exact(channels)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    (info.width, info.height, rgb)
}

/// How many distinct colours a picture uses (a blank one uses one).
fn colours(rgb: &[u8]) -> usize {
    let mut c: Vec<[u8; 3]> = rgb.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
    c.sort_unstable();
    c.dedup();
    c.len()
}

/// The report of the shifted home, made once for both tests.
fn report() -> &'static (tempfile::TempDir, PathBuf, serde_json::Value) {
    static REPORT: std::sync::OnceLock<(tempfile::TempDir, PathBuf, serde_json::Value)> =
        std::sync::OnceLock::new();
    REPORT.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let memory = shifted_memory(dir.path());
        let out = dir.path().join("report");
        let summary = json(&dovsg(&[
            "report",
            "--memory",
            s(&memory),
            "--out",
            s(&out),
            "--diff",
            "1",
            "--json",
        ]));
        (dir, out, summary)
    })
}

#[test]
fn report_writes_the_map_the_graph_and_one_self_contained_page() {
    let (_dir, out, summary) = report();
    assert_eq!(summary["version"], 2, "{summary}");
    assert_eq!(summary["diff_from"], 1, "{summary}");
    let objects = summary["objects"].as_u64().expect("objects");
    assert!(objects >= 3, "{summary}");
    for f in ["map.png", "graph.png", "graph.svg", "report.html"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let (w, h, rgb) = read_png(&out.join("map.png"));
    assert!(w > 300 && h > 300, "{w} x {h}");
    assert!(colours(&rgb) > 8, "map.png looks blank");
    let (w, h, rgb) = read_png(&out.join("graph.png"));
    assert!(w > 100 && h > 100, "{w} x {h}");
    assert!(colours(&rgb) > 4, "graph.png looks blank");

    let svg = std::fs::read_to_string(out.join("graph.svg")).expect("svg");
    assert!(svg.contains(">floor<"), "the graph has its root");
    let graph = json(&dovsg(&[
        "graph",
        "--memory",
        s(&out.parent().expect("parent").join("memory")),
        "--json",
    ]));
    let html = std::fs::read_to_string(out.join("report.html")).expect("html");
    for o in graph["objects"].as_array().expect("objects") {
        let label = format!("{} #{}", o["class"].as_str().expect("class"), o["id"]);
        assert!(svg.contains(&label), "{label} not in the graph");
        assert!(
            html.contains(&format!("#{}", o["id"])),
            "{label} not on the page"
        );
    }
    assert_eq!(html.matches("src=\"data:image/png;base64,").count(), 2);
    for remote in ["http://", "https://", "<script", "<link", "src=\"/", "url("] {
        assert!(!html.contains(remote), "the page refers to {remote}");
    }
    assert!(html.contains("What changed since version 1"));
}

/// Chromium, where it is installed (`apt-get install -y chromium`).
fn chromium() -> Option<PathBuf> {
    ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.is_file())
}

#[test]
fn chromium_renders_the_report_page() {
    let Some(browser) = chromium() else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI is set but chromium is missing (.ci/run installs it with apt-get)"
        );
        println!("skipped: chromium is not installed (apt-get install -y chromium)");
        return;
    };
    let (dir, out, _) = report();
    let shot = dir.path().join("report-screenshot.png");
    let profile = tempfile::tempdir().expect("profile dir");
    let page = std::fs::canonicalize(out.join("report.html")).expect("page path");
    let run = Command::new(&browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--hide-scrollbars",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg(format!("--screenshot={}", shot.display()))
        .arg("--window-size=1400,1000")
        .arg(format!("file://{}", page.display()))
        .output()
        .expect("run chromium");
    assert!(
        shot.is_file(),
        "no screenshot (exit {:?}): {}",
        run.status.code(),
        String::from_utf8_lossy(&run.stderr)
    );
    let (w, h, rgb) = read_png(&shot);
    assert_eq!((w, h), (1400, 1000));
    // The page background is #fafafa; the map, graph and text add many more colours.
    assert!(colours(&rgb) > 50, "the screenshot looks blank");
    let non_background = rgb
        .chunks_exact(3)
        .filter(|p| p != &[0xfa, 0xfa, 0xfa])
        .count();
    assert!(
        non_background > (w * h / 10) as usize,
        "{non_background} pixels differ from the page background"
    );
    if let Some(keep) = std::env::var_os("DOVSG_KEEP_SCREENSHOT") {
        std::fs::copy(&shot, keep).expect("keep the screenshot");
    }
}

/// `export --foxglove`, read back by Foxglove's Python `mcap` with the schemas the file carries.
#[test]
fn foxglove_export_is_read_by_an_independent_reader() {
    crate::common::ensure_reader();
    let (_, _, memory) = seed3_home();
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("memory.mcap");
    let summary = json(&dovsg(&[
        "export",
        "--memory",
        s(memory),
        "--foxglove",
        s(&file),
        "--json",
    ]));
    let graph = json(&dovsg(&["graph", "--memory", s(memory), "--json"]));
    let objects = graph["objects"].as_array().expect("objects");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/foxglove_check.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(&file)
        .output()
        .expect("python3");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(
        read["channels"]["/dovsg/scene"]["schema"],
        "foxglove.SceneUpdate"
    );
    assert_eq!(
        read["channels"]["/dovsg/scene"]["schema_encoding"],
        "jsonschema"
    );
    assert_eq!(read["channels"]["/dovsg/scene"]["message_encoding"], "json");
    assert_eq!(
        read["channels"]["/dovsg/voxels"]["schema"],
        "sensor_msgs/msg/PointCloud2"
    );
    assert_eq!(read["scene_valid"], true, "the scene breaks its own schema");
    let scene = read["scene"].as_array().expect("scene");
    // One entity per object, then the relation lines.
    assert_eq!(scene.len(), objects.len() + 1);
    for (e, o) in scene.iter().zip(objects) {
        assert_eq!(e["id"], format!("object-{}", o["id"]));
        assert_eq!(e["frame_id"], "map");
        assert_eq!(e["cubes"], 1);
        let label = format!("{} #{}", o["class"].as_str().expect("class"), o["id"]);
        assert_eq!(e["texts"], serde_json::json!([label]));
    }
    let edges = graph["edges"].as_array().expect("edges").len();
    assert_eq!(scene[objects.len()]["lines"], edges as u64);
    let voxels: u64 = objects.iter().filter_map(|o| o["n_voxels"].as_u64()).sum();
    assert_eq!(read["cloud"]["width"], voxels);
    assert_eq!(summary["points"], voxels);
    assert_eq!(read["cloud"]["frame_id"], "map");
    assert_eq!(
        read["cloud"]["fields"],
        serde_json::json!([
            ["x", 0, 7, 1],
            ["y", 4, 7, 1],
            ["z", 8, 7, 1],
            ["rgb", 12, 7, 1]
        ])
    );
}
