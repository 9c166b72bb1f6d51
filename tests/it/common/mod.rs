//! Shared test helpers: proptest strategies for every message type, and a synthetic RGB-D
//! bag whose frames, poses and intrinsics are known exactly.
#![allow(dead_code)]

use dovsg::msg::builtin_interfaces::{Duration, Time};
use dovsg::msg::geometry_msgs::*;
use dovsg::msg::nav_msgs::*;
use dovsg::msg::sensor_msgs::*;
use dovsg::msg::std_msgs::*;
use dovsg::msg::tf2_msgs::TFMessage;
use dovsg::msg::vision_msgs::*;
use dovsg::msg::visualization_msgs::*;
use proptest::collection::vec;
use proptest::prelude::*;

pub mod netns;
pub mod onnx;

pub fn f64s() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e6f64..1e6,
        Just(0.0),
        Just(-0.0),
        Just(1e-300),
        Just(f64::MAX)
    ]
}

pub fn f32s() -> impl Strategy<Value = f32> {
    prop_oneof![-1e3f32..1e3, Just(0.0), Just(f32::MIN_POSITIVE)]
}

pub fn text() -> impl Strategy<Value = String> {
    "\\PC{0,10}"
}

pub fn bytes(max: usize) -> impl Strategy<Value = Vec<u8>> {
    vec(any::<u8>(), 0..max)
}

prop_compose! {
    pub fn time()(sec in any::<i32>(), nanosec in 0u32..1_000_000_000) -> Time { Time { sec, nanosec } }
}
prop_compose! {
    pub fn duration()(sec in any::<i32>(), nanosec in any::<u32>()) -> Duration { Duration { sec, nanosec } }
}
prop_compose! {
    pub fn header()(stamp in time(), frame_id in text()) -> Header { Header { stamp, frame_id } }
}
prop_compose! {
    pub fn string_msg()(data in text()) -> StringMsg { StringMsg { data } }
}
prop_compose! {
    pub fn color()(r in f32s(), g in f32s(), b in f32s(), a in f32s()) -> ColorRGBA { ColorRGBA { r, g, b, a } }
}
prop_compose! {
    pub fn point()(x in f64s(), y in f64s(), z in f64s()) -> Point { Point { x, y, z } }
}
prop_compose! {
    pub fn vector3()(x in f64s(), y in f64s(), z in f64s()) -> Vector3 { Vector3 { x, y, z } }
}
prop_compose! {
    pub fn quaternion()(x in f64s(), y in f64s(), z in f64s(), w in f64s()) -> Quaternion { Quaternion { x, y, z, w } }
}
prop_compose! {
    pub fn pose()(position in point(), orientation in quaternion()) -> Pose { Pose { position, orientation } }
}
prop_compose! {
    pub fn pose_stamped()(header in header(), pose in pose()) -> PoseStamped { PoseStamped { header, pose } }
}
prop_compose! {
    pub fn cov()(v in vec(f64s(), 36)) -> [f64; 36] {
        let mut a = [0.0; 36];
        a.copy_from_slice(&v);
        a
    }
}
prop_compose! {
    pub fn pose_cov()(pose in pose(), covariance in cov()) -> PoseWithCovariance { PoseWithCovariance { pose, covariance } }
}
prop_compose! {
    pub fn transform()(translation in vector3(), rotation in quaternion()) -> Transform { Transform { translation, rotation } }
}
prop_compose! {
    pub fn transform_stamped()(header in header(), child_frame_id in text(), transform in transform()) -> TransformStamped {
        TransformStamped { header, child_frame_id, transform }
    }
}
prop_compose! {
    pub fn twist()(linear in vector3(), angular in vector3()) -> Twist { Twist { linear, angular } }
}
prop_compose! {
    pub fn twist_cov()(twist in twist(), covariance in cov()) -> TwistWithCovariance { TwistWithCovariance { twist, covariance } }
}
prop_compose! {
    pub fn image()(header in header(), height in 0u32..5, width in 0u32..5, encoding in text(),
                   is_bigendian in 0u8..2, step in any::<u32>(), data in bytes(64)) -> Image {
        Image { header, height, width, encoding, is_bigendian, step, data }
    }
}
prop_compose! {
    pub fn compressed_image()(header in header(), format in text(), data in bytes(32)) -> CompressedImage {
        CompressedImage { header, format, data }
    }
}
prop_compose! {
    pub fn roi()(x_offset in any::<u32>(), y_offset in any::<u32>(), height in any::<u32>(),
                 width in any::<u32>(), do_rectify in any::<bool>()) -> RegionOfInterest {
        RegionOfInterest { x_offset, y_offset, height, width, do_rectify }
    }
}
prop_compose! {
    pub fn camera_info()(header in header(), height in any::<u32>(), width in any::<u32>(),
                         distortion_model in text(), d in vec(f64s(), 0..6),
                         k in prop::array::uniform9(f64s()), r in prop::array::uniform9(f64s()),
                         p in prop::array::uniform12(f64s()), binning_x in any::<u32>(),
                         binning_y in any::<u32>(), roi in roi()) -> CameraInfo {
        CameraInfo { header, height, width, distortion_model, d, k, r, p, binning_x, binning_y, roi }
    }
}
prop_compose! {
    pub fn joint_state()(header in header(), name in vec(text(), 0..4), position in vec(f64s(), 0..4),
                         velocity in vec(f64s(), 0..4), effort in vec(f64s(), 0..4)) -> JointState {
        JointState { header, name, position, velocity, effort }
    }
}
prop_compose! {
    pub fn tf_message()(transforms in vec(transform_stamped(), 0..4)) -> TFMessage { TFMessage { transforms } }
}
prop_compose! {
    pub fn odometry()(header in header(), child_frame_id in text(), pose in pose_cov(), twist in twist_cov()) -> Odometry {
        Odometry { header, child_frame_id, pose, twist }
    }
}
prop_compose! {
    pub fn map_meta()(map_load_time in time(), resolution in f32s(), width in any::<u32>(),
                      height in any::<u32>(), origin in pose()) -> MapMetaData {
        MapMetaData { map_load_time, resolution, width, height, origin }
    }
}
prop_compose! {
    pub fn occupancy_grid()(header in header(), info in map_meta(), data in vec(any::<i8>(), 0..50)) -> OccupancyGrid {
        OccupancyGrid { header, info, data }
    }
}
prop_compose! {
    pub fn path()(header in header(), poses in vec(pose_stamped(), 0..4)) -> Path { Path { header, poses } }
}
prop_compose! {
    pub fn point2d()(x in f64s(), y in f64s()) -> Point2D { Point2D { x, y } }
}
prop_compose! {
    pub fn pose2d()(position in point2d(), theta in f64s()) -> Pose2D { Pose2D { position, theta } }
}
prop_compose! {
    pub fn bbox2d()(center in pose2d(), size_x in f64s(), size_y in f64s()) -> BoundingBox2D { BoundingBox2D { center, size_x, size_y } }
}
prop_compose! {
    pub fn hypothesis()(class_id in text(), score in f64s()) -> ObjectHypothesis { ObjectHypothesis { class_id, score } }
}
prop_compose! {
    pub fn hypothesis_pose()(hypothesis in hypothesis(), pose in pose_cov()) -> ObjectHypothesisWithPose {
        ObjectHypothesisWithPose { hypothesis, pose }
    }
}
prop_compose! {
    pub fn detection2d()(header in header(), results in vec(hypothesis_pose(), 0..3), bbox in bbox2d(), id in text()) -> Detection2D {
        Detection2D { header, results, bbox, id }
    }
}
prop_compose! {
    pub fn detection2d_array()(header in header(), detections in vec(detection2d(), 0..3)) -> Detection2DArray {
        Detection2DArray { header, detections }
    }
}
prop_compose! {
    pub fn uv()(u in f32s(), v in f32s()) -> UVCoordinate { UVCoordinate { u, v } }
}
prop_compose! {
    pub fn mesh_file()(filename in text(), data in bytes(16)) -> MeshFile { MeshFile { filename, data } }
}
prop_compose! {
    pub fn marker()(
        (header, ns, id, r#type, action) in (header(), text(), any::<i32>(), any::<i32>(), any::<i32>()),
        (pose, scale, color, lifetime, frame_locked) in (pose(), vector3(), color(), duration(), any::<bool>()),
        (points, colors, texture_resource, texture) in (vec(point(), 0..3), vec(color(), 0..3), text(), compressed_image()),
        (uv_coordinates, text, mesh_resource, mesh_file, mesh_use_embedded_materials) in
            (vec(uv(), 0..3), text(), text(), mesh_file(), any::<bool>()),
    ) -> Marker {
        Marker { header, ns, id, r#type, action, pose, scale, color, lifetime, frame_locked, points,
                 colors, texture_resource, texture, uv_coordinates, text, mesh_resource, mesh_file,
                 mesh_use_embedded_materials }
    }
}
prop_compose! {
    pub fn marker_array()(markers in vec(marker(), 0..3)) -> MarkerArray { MarkerArray { markers } }
}

/// What the synthetic RGB-D bag holds.
pub struct SceneOptions {
    pub frames: u64,
    pub camera_info: bool,
    pub tf: bool,
    pub detections: bool,
    /// Depth stamp offset from colour, ns.
    pub depth_offset_ns: i64,
    /// Every `drop_depth_every`-th frame has no depth (0 = never).
    pub drop_depth_every: u64,
    /// Bytes of padding at the end of each colour row.
    pub row_padding: u32,
}

impl Default for SceneOptions {
    fn default() -> Self {
        Self {
            frames: 10,
            camera_info: true,
            tf: true,
            detections: true,
            depth_offset_ns: 0,
            drop_depth_every: 0,
            row_padding: 0,
        }
    }
}

pub const W: u32 = 8;
pub const H: u32 = 6;
pub const T0: u64 = 1_700_000_000_000_000_000;
pub const PERIOD: u64 = 33_333_333;

pub fn stamp(t: u64) -> Header {
    Header {
        stamp: Time::from_nanos(t),
        frame_id: "camera_color_optical_frame".into(),
    }
}

/// The base moves along x at 0.5 m/s and turns at 0.2 rad/s; its true pose at `t`.
pub fn base_pose(t: u64) -> (f64, f64) {
    let s = (t - T0) as f64 * 1e-9;
    (0.5 * s, 0.2 * s)
}

pub fn tf_at(parent: &str, child: &str, t: u64, x: f64, z: f64, yaw: f64) -> TransformStamped {
    TransformStamped {
        header: Header {
            stamp: Time::from_nanos(t),
            frame_id: parent.into(),
        },
        child_frame_id: child.into(),
        transform: Transform {
            translation: Vector3 { x, y: 0.0, z },
            rotation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: (yaw / 2.0).sin(),
                w: (yaw / 2.0).cos(),
            },
        },
    }
}

/// Writes the scene; frame i is colour pixel value (i, u, v), depth (1000 + i) mm, mask with
/// id 1 on the left half.
pub fn write_scene(path: &std::path::Path, o: &SceneOptions) -> Result<(), dovsg::bag::BagError> {
    use dovsg::bag::{BagWriter, Compression};
    let mut w = BagWriter::create(path, Compression::Zstd)?;
    let cfg = dovsg::config::TopicsConfig::default();
    if o.tf {
        let st = TFMessage {
            transforms: vec![
                tf_at("map", "odom", T0, 1.0, 0.0, 0.0),
                tf_at("base_link", "camera_color_optical_frame", T0, 0.0, 1.5, 0.0),
            ],
        };
        w.write(&cfg.tf_static, &st, T0)?;
    }
    let end = T0 + o.frames * PERIOD + 200_000_000;
    let mut tf_t = T0;
    for i in 0..o.frames {
        let t = T0 + (i + 1) * PERIOD;
        // tf at 10 Hz up to the frame, so every frame is bracketed by samples.
        while o.tf && tf_t <= t + 100_000_000 && tf_t <= end {
            let (x, yaw) = base_pose(tf_t);
            let m = TFMessage {
                transforms: vec![tf_at("odom", "base_link", tf_t, x, 0.0, yaw)],
            };
            w.write(&cfg.tf, &m, tf_t)?;
            tf_t += 100_000_000;
        }
        if o.camera_info {
            let ci = CameraInfo {
                header: stamp(t),
                width: W,
                height: H,
                distortion_model: "plumb_bob".into(),
                d: vec![0.0; 5],
                k: [4.0, 0.0, 3.5, 0.0, 4.0, 2.5, 0.0, 0.0, 1.0],
                ..CameraInfo::default()
            };
            w.write(&cfg.camera_info, &ci, t)?;
        }
        let step = W * 3 + o.row_padding;
        let mut data = vec![0u8; (step * H) as usize];
        for v in 0..H {
            for u in 0..W {
                let p = (v * step + u * 3) as usize;
                data[p..p + 3].copy_from_slice(&[i as u8, u as u8, v as u8]);
            }
        }
        let rgb = Image {
            header: stamp(t),
            height: H,
            width: W,
            encoding: "rgb8".into(),
            is_bigendian: 0,
            step,
            data,
        };
        w.write(&cfg.color, &rgb, t)?;
        if o.drop_depth_every == 0 || (i + 1) % o.drop_depth_every != 0 {
            let dt = (t as i64 + o.depth_offset_ns) as u64;
            let mm = (1000 + i) as u16;
            let depth = Image {
                header: stamp(dt),
                height: H,
                width: W,
                encoding: "16UC1".into(),
                is_bigendian: 0,
                step: W * 2,
                data: (0..W * H).flat_map(|_| mm.to_le_bytes()).collect(),
            };
            w.write(&cfg.depth, &depth, t + 1000)?;
        }
        if o.detections {
            let det = Detection2DArray {
                header: stamp(t),
                detections: vec![Detection2D {
                    header: stamp(t),
                    results: vec![ObjectHypothesisWithPose {
                        hypothesis: ObjectHypothesis {
                            class_id: "mug".into(),
                            score: 0.9,
                        },
                        pose: PoseWithCovariance::default(),
                    }],
                    bbox: BoundingBox2D {
                        center: Pose2D {
                            position: Point2D { x: 1.5, y: 2.5 },
                            theta: 0.0,
                        },
                        size_x: 4.0,
                        size_y: 6.0,
                    },
                    id: "1".into(),
                }],
            };
            w.write(&cfg.detections, &det, t + 2000)?;
            let mask: Vec<u8> = (0..W * H)
                .flat_map(|p| (if p % W < W / 2 { 1u16 } else { 0 }).to_le_bytes())
                .collect();
            let mimg = Image {
                header: stamp(t),
                height: H,
                width: W,
                encoding: "mono16".into(),
                is_bigendian: 0,
                step: W * 2,
                data: mask,
            };
            w.write(&cfg.detection_masks, &mimg, t + 2000)?;
        }
    }
    w.finish()
}

/// Installs the independent reader once if Python cannot import it. Test binaries run in
/// parallel, so the check and the install happen under one file lock (`flock`): the second
/// binary waits and then finds the packages there.
pub fn ensure_reader() {
    static INSTALL: std::sync::Once = std::sync::Once::new();
    INSTALL.call_once(|| {
        let lock = std::env::temp_dir().join("dovsg-test-pip.lock");
        let script = "python3 -c 'import mcap, mcap_ros2' 2>/dev/null || \
             python3 -m pip install --quiet --disable-pip-version-check \
             'mcap>=1.2' 'mcap-ros2-support>=0.5'";
        let ok = std::process::Command::new("flock")
            .arg(&lock)
            .args(["sh", "-c", script])
            .status()
            .is_ok_and(|s| s.success());
        assert!(
            ok,
            "the independent MCAP reader is missing and could not be installed; run \
             `python3 -m pip install 'mcap>=1.2' 'mcap-ros2-support>=0.5'` (needs the PyPI \
             registry), then run the tests again"
        );
    });
}

/// `dovsg ARGS` (the binary under test), logging warnings only.
pub fn dovsg(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_dovsg"))
        .args(["--log", "warn"])
        .args(args)
        .output()
        .expect("run dovsg")
}

/// The JSON document a successful command printed on stdout.
pub fn json(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON document on stdout")
}

/// A path as the `&str` a command line takes.
pub fn s(p: &std::path::Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// Home seed 3 (90 frames, no noise) and its memory built offline, made once for every CLI
/// test of the binary (they only read it): (folder, synth output, memory).
pub fn seed3_home() -> &'static (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf) {
    use dovsg::bag::Compression;
    use dovsg::config::Config;
    use dovsg::jobs::synth::{SynthOptions, synth};
    use dovsg::sim::NoiseSelection;
    static HOME: std::sync::OnceLock<(tempfile::TempDir, std::path::PathBuf, std::path::PathBuf)> =
        std::sync::OnceLock::new();
    HOME.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let out = dir.path().join("home");
        synth(
            &Config::default(),
            &SynthOptions {
                seed: 3,
                out: out.clone(),
                frames: Some(90),
                noise: NoiseSelection::none(),
                compression: Compression::Lz4,
                quiet: true,
                png_frames: Vec::new(),
            },
        )
        .expect("synth");
        let memory = dir.path().join("memory");
        let built = dovsg(&[
            "map",
            "build",
            "--bag",
            s(&out.join("scan.mcap")),
            "--memory",
            s(&memory),
            "--offline",
            "--quiet",
        ]);
        assert!(
            built.status.success(),
            "{}",
            String::from_utf8_lossy(&built.stderr)
        );
        (dir, out, memory)
    })
}
