//! `dovsg perceive`: the binary's exit codes on bad bags and models, and the live node over
//! real DDS inside a private network namespace (DESIGN §9): a camera participant publishes
//! frames, the node perceives them with a test chain, a third participant checks what comes
//! out. The bag copy itself is tested beside the code (`jobs::perceive`).

use crate::common::netns::{self, TestResult};
use crate::common::{dovsg, s};
use dovsg::bag::{BagWriter, Compression};
use dovsg::config::Config;
use dovsg::geometry::image::RgbImage;
use dovsg::input::image::mask_from_msg;
use dovsg::jobs::perceive::{PerceiveTopics, run_live};
use dovsg::msg::builtin_interfaces::Time;
use dovsg::msg::sensor_msgs::Image;
use dovsg::msg::std_msgs::Header;
use dovsg::msg::vision_msgs::Detection2DArray;
use dovsg::perception::{BoxPx, Detection, FramePerception, Mask, PerceptionError, StageTime};
use dovsg::ros::{Node, sensor_qos};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Bound on every wait; nothing asserts on time.
const TIMEOUT: Duration = Duration::from_secs(20);
const FRAME: &str = "camera_color_optical_frame";
const T0: u64 = 1_700_000_000_000_000_000;

fn in_netns(test_name: &str, body: impl FnOnce() -> TestResult) -> TestResult {
    netns::in_netns(module_path!(), test_name, &[], body)
}

/// A 16x12 `rgb8` frame, every byte `k`, stamped `T0 + k ms`.
fn frame(k: u8) -> Image {
    Image {
        header: Header {
            stamp: Time::from_nanos(T0 + u64::from(k) * 1_000_000),
            frame_id: FRAME.into(),
        },
        height: 12,
        width: 16,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: 48,
        data: vec![k; 16 * 12 * 3],
    }
}

/// One `cup` whose 4x3 box starts at column `k % 8` of frame `k`.
struct Corner;

impl Corner {
    fn rect(image: &RgbImage) -> [u32; 4] {
        let k = u32::from(image.data.first().copied().unwrap_or(0) % 8);
        [k, 0, k + 4, 3]
    }
}

impl FramePerception for Corner {
    fn perceive(&mut self, image: &RgbImage) -> Result<Vec<Detection>, PerceptionError> {
        let [u0, v0, u1, v1] = Self::rect(image);
        let mask = Mask::from_fn(u0, v0, u1 - u0, v1 - v0, |_, _| true);
        Ok(BoxPx::new(u0 as f32, v0 as f32, u1 as f32, v1 as f32)
            .map(|b| Detection::new("cup", 0.5, b, mask))
            .into_iter()
            .collect())
    }

    fn stage_times(&self) -> Vec<StageTime> {
        Vec::new()
    }
}

/// A bag of `frames` colour images and, with `labels`, a detections message.
fn colour_bag(path: &Path, frames: u8, labels: bool) -> TestResult {
    let config = Config::default();
    let mut w = BagWriter::create(path, Compression::None)?;
    for k in 0..frames {
        let img = frame(k);
        let t = T0 + u64::from(k) * 1_000_000;
        w.write(&config.topics.color, &img, t)?;
        if labels {
            w.write(&config.topics.detections, &Detection2DArray::default(), t)?;
        }
    }
    w.finish()?;
    Ok(())
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_bag_without_the_colour_topic_exits_2_naming_it() -> TestResult {
    let dir = tempfile::tempdir()?;
    let (input, out) = (dir.path().join("in.mcap"), dir.path().join("out.mcap"));
    let mut w = BagWriter::create(&input, Compression::None)?;
    w.write("/other", &frame(1), T0)?;
    w.finish()?;
    let run = dovsg(&["perceive", "--bag", s(&input), "--out", s(&out)]);
    assert_eq!(run.status.code(), Some(2), "{}", stderr(&run));
    assert!(
        stderr(&run).contains(&Config::default().topics.color),
        "{}",
        stderr(&run)
    );
    assert!(!out.exists());
    Ok(())
}

#[test]
fn a_bag_that_has_detections_exits_2_naming_them() -> TestResult {
    let dir = tempfile::tempdir()?;
    let (input, out) = (dir.path().join("in.mcap"), dir.path().join("out.mcap"));
    colour_bag(&input, 2, true)?;
    let run = dovsg(&["perceive", "--bag", s(&input), "--out", s(&out)]);
    assert_eq!(run.status.code(), Some(2), "{}", stderr(&run));
    assert!(
        stderr(&run).contains("/dovsg/detections"),
        "{}",
        stderr(&run)
    );
    assert!(stderr(&run).contains("--replace"), "{}", stderr(&run));
    Ok(())
}

#[test]
fn a_model_that_does_not_load_exits_2_with_its_message() -> TestResult {
    let dir = tempfile::tempdir()?;
    let (input, out) = (dir.path().join("in.mcap"), dir.path().join("out.mcap"));
    colour_bag(&input, 2, false)?;
    let missing = dir.path().join("no-such-models.toml");
    let config = dir.path().join("config.toml");
    std::fs::write(
        &config,
        format!("[perception]\nmodels = \"{}\"\n", missing.display()),
    )?;
    let run = dovsg(&[
        "--config",
        s(&config),
        "perceive",
        "--bag",
        s(&input),
        "--out",
        s(&out),
    ]);
    assert_eq!(run.status.code(), Some(2), "{}", stderr(&run));
    assert!(
        stderr(&run).contains("no-such-models.toml"),
        "{}",
        stderr(&run)
    );
    assert!(!out.exists());
    Ok(())
}

#[test]
fn perceive_needs_a_bag_and_an_output_or_live() {
    let run = dovsg(&["perceive"]);
    assert_eq!(run.status.code(), Some(2));
    let run = dovsg(&["perceive", "--live", "--bag", "x.mcap"]);
    assert_eq!(run.status.code(), Some(2));
}

/// Publishes frames 1, 2, ... on the colour topic until a detection array and a mask of one
/// frame have both arrived; returns that frame's number, array and mask.
fn first_labelled_frame(
    domain: u16,
    topics: &PerceiveTopics,
) -> Result<(u8, Detection2DArray, Image), Box<dyn std::error::Error>> {
    let mut camera = Node::new("/camera", "camera", domain)?;
    let color = camera.publisher::<Image>(&topics.color, &sensor_qos())?;
    let mut listener = Node::new("/dovsg_test", "listener", domain)?;
    // Best-effort readers, as `ros::FrameSubscribers` reads detections and masks.
    let arrays = listener.subscriber::<Detection2DArray>(&topics.detections, &sensor_qos())?;
    let masks = listener.subscriber::<Image>(&topics.masks, &sensor_qos())?;
    let (mut got_arrays, mut got_masks) = (BTreeMap::new(), BTreeMap::new());
    let deadline = Instant::now() + TIMEOUT;
    let mut k = 0u8;
    while Instant::now() < deadline {
        k = k % 200 + 1;
        color.publish(frame(k))?;
        std::thread::sleep(Duration::from_millis(50));
        while let Some(a) = arrays.take()? {
            got_arrays.insert(a.header.stamp.to_nanos().unwrap_or(0), a);
        }
        while let Some(m) = masks.take()? {
            got_masks.insert(m.header.stamp.to_nanos().unwrap_or(0), m);
        }
        if let Some((stamp, array)) = got_arrays
            .iter()
            .find(|(stamp, _)| got_masks.contains_key(stamp))
        {
            let n = u8::try_from((stamp - T0) / 1_000_000)?;
            let mask = got_masks.remove(stamp).ok_or("mask")?;
            return Ok((n, array.clone(), mask));
        }
    }
    Err(format!("no detections and mask of one frame within {TIMEOUT:?}").into())
}

#[test]
fn the_live_node_publishes_detections_stamped_like_each_frame() -> TestResult {
    in_netns(
        "the_live_node_publishes_detections_stamped_like_each_frame",
        || {
            const DOMAIN: u16 = 91;
            let topics = PerceiveTopics::from_config(&Config::default());
            let stop = Arc::new(AtomicBool::new(false));
            let node = {
                let (stop, topics) = (stop.clone(), topics.clone());
                std::thread::spawn(move || {
                    let mut node =
                        Node::new("/dovsg", "perceive", DOMAIN).map_err(|e| e.to_string())?;
                    run_live(&mut node, &mut Corner, &topics, &stop).map_err(|e| e.to_string())
                })
            };
            let result = first_labelled_frame(DOMAIN, &topics);
            stop.store(true, Ordering::Relaxed);
            let counts = node.join().map_err(|_| "the node panicked")??;
            let (k, array, mask) = result?;
            assert_eq!(array.header, frame(k).header);
            assert_eq!(mask.header, frame(k).header);
            assert_eq!(array.detections.len(), 1);
            let d = &array.detections[0];
            assert_eq!(
                (d.id.as_str(), d.results[0].hypothesis.class_id.as_str()),
                ("1", "cup")
            );
            assert_eq!(d.results[0].hypothesis.score, 0.5);
            let ids = mask_from_msg(&mask)?;
            let u0 = u32::from(k % 8);
            for v in 0..12 {
                for u in 0..16 {
                    let inside = u >= u0 && u < u0 + 4 && v < 3;
                    assert_eq!(
                        ids.get(u, v),
                        u16::from(inside),
                        "pixel ({u}, {v}) of frame {k}"
                    );
                }
            }
            assert!(counts.perceived >= 1 && counts.detections >= counts.perceived);
            assert_eq!(counts.skipped_encoding + counts.skipped_layout, 0);
            Ok(())
        },
    )
}

#[test]
fn the_live_binary_publishes_and_stops_on_sigint() -> TestResult {
    crate::common::onnx::ensure_onnx();
    in_netns("the_live_binary_publishes_and_stops_on_sigint", || {
        const DOMAIN: u16 = 92;
        let dir = tempfile::tempdir()?;
        let config = dir.path().join("config.toml");
        let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/tiny/models.toml");
        std::fs::write(
            &config,
            format!("[perception]\nmodels = \"{}\"\n", models.display()),
        )?;
        let child = Command::new(env!("CARGO_BIN_EXE_dovsg"))
            .args([
                "--log",
                "warn",
                "--config",
                s(&config),
                "perceive",
                "--live",
            ])
            .env("ROS_DOMAIN_ID", DOMAIN.to_string())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()?;
        let topics = PerceiveTopics::from_config(&Config::default());
        let result = first_labelled_frame(DOMAIN, &topics);
        let pid = child.id().to_string();
        Command::new("kill").args(["-INT", &pid]).status()?;
        let out = child.wait_with_output()?;
        let (k, array, mask) = result?;
        assert_eq!(
            (array.header.clone(), mask.header),
            (frame(k).header, frame(k).header)
        );
        assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
        assert!(String::from_utf8_lossy(&out.stdout).contains("perceived"));
        Ok(())
    })
}
