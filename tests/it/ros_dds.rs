//! ROS 2 over real DDS: two nodes, each with its own participant, exchange messages inside a
//! private network namespace so that nothing leaves loopback (DESIGN §8). Each DDS test runs
//! itself again inside `unshare -n` and does its work there. Also checks, without DDS, that
//! ros2-client's (RustDDS's) CDR serializer writes exactly the bytes `msg` writes.

use crate::common;

use common::*;
use dovsg::msg::builtin_interfaces::Time;
use dovsg::msg::nav_msgs::{MapMetaData, OccupancyGrid};
use dovsg::msg::sensor_msgs::Image;
use dovsg::msg::std_msgs::{Header, StringMsg};
use dovsg::msg::{self, RosMessage};
use dovsg::ros::{self, DdsMessage, Node, Publisher, Subscriber};
use proptest::prelude::*;
use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::fmt::Debug;
use std::time::{Duration, Instant};

type TestResult = Result<(), Box<dyn std::error::Error>>;

/// Bound on every wait (discovery, delivery); nothing asserts on time otherwise.
const TIMEOUT: Duration = Duration::from_secs(10);
/// Sleep between polls of a subscriber.
const POLL: Duration = Duration::from_millis(2);
/// Publish again after this long without delivery (a sample sent before the reader matched
/// is not resent to it, even on a reliable topic with volatile durability).
const REPUBLISH: Duration = Duration::from_millis(500);

/// Runs `body` inside a private network namespace (`common::netns::in_netns`), this module's
/// test `test_name` re-run there.
fn in_netns(test_name: &str, body: impl FnOnce() -> TestResult) -> TestResult {
    common::netns::in_netns(module_path!(), test_name, &[], body)
}

/// Polls `done` until it holds or [`TIMEOUT`] passes.
fn wait_until(what: &str, mut done: impl FnMut() -> Result<bool, ros::RosError>) -> TestResult {
    let deadline = Instant::now() + TIMEOUT;
    while !done()? {
        if Instant::now() >= deadline {
            return Err(format!("timed out after {TIMEOUT:?} waiting for {what}").into());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(())
}

/// The first message `subscriber` gets before `until`.
fn receive<M: DdsMessage>(
    subscriber: &Subscriber<M>,
    until: Instant,
) -> Result<Option<M>, ros::RosError> {
    loop {
        if let Some(msg) = subscriber.take()? {
            return Ok(Some(msg));
        }
        if Instant::now() >= until {
            return Ok(None);
        }
        std::thread::sleep(POLL);
    }
}

/// Publishes `msg` until `subscriber` receives a message (at most [`TIMEOUT`]) and returns it.
fn publish_until_received<M: DdsMessage + Clone>(
    publisher: &Publisher<M>,
    subscriber: &Subscriber<M>,
    msg: &M,
) -> Result<M, Box<dyn std::error::Error>> {
    let deadline = Instant::now() + TIMEOUT;
    while Instant::now() < deadline {
        publisher.publish(msg.clone())?;
        if let Some(got) = receive(subscriber, (Instant::now() + REPUBLISH).min(deadline))? {
            return Ok(got);
        }
    }
    Err(format!(
        "nothing received on {} within {TIMEOUT:?}",
        subscriber.topic()
    )
    .into())
}

/// Checks that `got` equals `sent`, field by field and byte for byte in our CDR encoding.
fn assert_identical<M: RosMessage + PartialEq + Debug>(sent: &M, got: &M) -> TestResult {
    assert_eq!(msg::encode(got)?, msg::encode(sent)?, "{}", M::TYPE_NAME);
    assert!(got == sent, "{}", M::TYPE_NAME);
    Ok(())
}

fn stamped(frame_id: &str) -> Header {
    Header {
        stamp: Time {
            sec: 1_700_000_000,
            nanosec: 123_456_789,
        },
        frame_id: frame_id.to_string(),
    }
}

/// A 640x480 `rgb8` frame of seeded noise (every byte matters, no run a codec could hide).
fn seeded_image(seed: u64) -> Image {
    let (width, height) = (640u32, 480u32);
    let mut data = vec![0u8; (width * height * 3) as usize];
    ChaCha8Rng::seed_from_u64(seed).fill_bytes(&mut data);
    Image {
        header: stamped("camera_color_optical_frame"),
        height,
        width,
        encoding: "rgb8".to_string(),
        is_bigendian: 0,
        step: width * 3,
        data,
    }
}

#[test]
fn string_and_image_cross_between_nodes() -> TestResult {
    in_netns("string_and_image_cross_between_nodes", || {
        const DOMAIN: u16 = 71;
        let mut node_a = Node::new("/dovsg_test", "talker", DOMAIN)?;
        let mut node_b = Node::new("/dovsg_test", "listener", DOMAIN)?;
        assert_eq!((node_a.domain_id(), node_b.domain_id()), (DOMAIN, DOMAIN));

        let qos = ros::reliable_qos();
        let string_pub = node_a.publisher::<StringMsg>("/dovsg/status", &qos)?;
        let string_sub = node_b.subscriber::<StringMsg>("/dovsg/status", &qos)?;
        // Reliable keep-last here: in the test a best-effort frame could be dropped.
        let image_pub = node_a.publisher::<Image>("/camera/color/image_raw", &qos)?;
        let image_sub = node_b.subscriber::<Image>("/camera/color/image_raw", &qos)?;

        for topic in ["/dovsg/status", "/camera/color/image_raw"] {
            wait_until(&format!("a reader on {topic}"), || {
                Ok(node_a.discovered_subscriptions(topic)? > 0)
            })?;
            wait_until(&format!("a writer on {topic}"), || {
                Ok(node_b.discovered_publishers(topic)? > 0)
            })?;
        }

        let text = StringMsg {
            data: "{\"task\":\"put the apple in the bowl\",\"ok\":true} ünïcödé".to_string(),
        };
        let got = publish_until_received(&string_pub, &string_sub, &text)?;
        assert_identical(&text, &got)?;

        let image = seeded_image(71);
        let got = publish_until_received(&image_pub, &image_sub, &image)?;
        assert_eq!(got.data.len(), 640 * 480 * 3);
        assert_identical(&image, &got)?;
        Ok(())
    })
}

#[test]
fn transient_local_map_reaches_a_late_joiner() -> TestResult {
    in_netns("transient_local_map_reaches_a_late_joiner", || {
        const DOMAIN: u16 = 72;
        let mut rng = ChaCha8Rng::seed_from_u64(72);
        let (width, height) = (200u32, 100u32);
        let map = OccupancyGrid {
            header: stamped("map"),
            info: MapMetaData {
                map_load_time: stamped("map").stamp,
                resolution: 0.05,
                width,
                height,
                ..MapMetaData::default()
            },
            data: (0..width * height)
                .map(|_| [-1i8, 0, 100][rng.random_range(0..3)])
                .collect(),
        };
        let mut node_a = Node::new("/", "map_server", DOMAIN)?;
        let map_pub = node_a.publisher::<OccupancyGrid>("/map", &ros::transient_local_qos(1))?;
        // Published once, before the reader exists: only durability can deliver it.
        map_pub.publish(map.clone())?;

        let mut node_b = Node::new("/", "planner", DOMAIN)?;
        let map_sub = node_b.subscriber::<OccupancyGrid>("/map", &ros::transient_local_qos(1))?;
        let got = receive(&map_sub, Instant::now() + TIMEOUT)?
            .ok_or("the latched map never reached the late subscriber")?;
        assert_identical(&map, &got)?;
        Ok(())
    })
}

/// The payload a ros2-client publisher puts on the wire for `m`: RustDDS's encapsulation
/// header (representation id, zero options) and its CDR serialisation.
fn rustdds_payload<M: DdsMessage>(m: &M) -> Result<Vec<u8>, TestCaseError> {
    use ros2_client::dds::rustdds::CDRSerializerAdapter;
    use ros2_client::dds::rustdds::no_key::SerializerAdapter;
    let id = <CDRSerializerAdapter<M> as SerializerAdapter<M>>::output_encoding().to_bytes();
    let body = <CDRSerializerAdapter<M> as SerializerAdapter<M>>::to_bytes(m)
        .map_err(|e| TestCaseError::fail(e.to_string()))?;
    Ok([&id[..], &[0, 0], &body[..]].concat())
}

/// RustDDS writes exactly our bytes for `m`, and reads our bytes back to `m`.
fn same_cdr_as_rustdds<M: DdsMessage + PartialEq + Debug>(m: &M) -> Result<(), TestCaseError> {
    use ros2_client::dds::rustdds::CDRDeserializerAdapter;
    use ros2_client::dds::rustdds::RepresentationIdentifier;
    use ros2_client::dds::rustdds::no_key::DeserializerAdapter;
    let ours = msg::encode(m).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(&rustdds_payload(m)?, &ours, "{}", M::TYPE_NAME);
    let back: M =
        CDRDeserializerAdapter::<M>::from_bytes(&ours[4..], RepresentationIdentifier::CDR_LE)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(&back, m);
    Ok(())
}

macro_rules! rustdds_cdr_tests {
    ($($name:ident: $strategy:expr;)*) => {
        proptest! {
            #![proptest_config(ProptestConfig::with_cases(32))]
            $(
                #[test]
                fn $name(m in $strategy) { same_cdr_as_rustdds(&m)?; }
            )*
        }
    };
}

rustdds_cdr_tests! {
    rustdds_cdr_time: time();
    rustdds_cdr_duration: duration();
    rustdds_cdr_header: common::header();
    rustdds_cdr_string: string_msg();
    rustdds_cdr_color: color();
    rustdds_cdr_point: point();
    rustdds_cdr_vector3: vector3();
    rustdds_cdr_quaternion: quaternion();
    rustdds_cdr_pose: pose();
    rustdds_cdr_pose_stamped: pose_stamped();
    rustdds_cdr_pose_with_covariance: pose_cov();
    rustdds_cdr_transform: transform();
    rustdds_cdr_transform_stamped: transform_stamped();
    rustdds_cdr_twist: twist();
    rustdds_cdr_twist_with_covariance: twist_cov();
    rustdds_cdr_image: image();
    rustdds_cdr_compressed_image: compressed_image();
    rustdds_cdr_region_of_interest: roi();
    rustdds_cdr_camera_info: camera_info();
    rustdds_cdr_joint_state: joint_state();
    rustdds_cdr_tf_message: tf_message();
    rustdds_cdr_odometry: odometry();
    rustdds_cdr_map_meta_data: map_meta();
    rustdds_cdr_occupancy_grid: occupancy_grid();
    rustdds_cdr_path: path();
    rustdds_cdr_point2d: point2d();
    rustdds_cdr_pose2d: pose2d();
    rustdds_cdr_bounding_box2d: bbox2d();
    rustdds_cdr_object_hypothesis: hypothesis();
    rustdds_cdr_object_hypothesis_with_pose: hypothesis_pose();
    rustdds_cdr_detection2d: detection2d();
    rustdds_cdr_detection2d_array: detection2d_array();
    rustdds_cdr_uv_coordinate: uv();
    rustdds_cdr_mesh_file: mesh_file();
    rustdds_cdr_marker: marker();
    rustdds_cdr_marker_array: marker_array();
}

#[test]
fn rustdds_writes_our_bytes_for_a_full_frame() -> TestResult {
    let image = seeded_image(7);
    assert_eq!(
        rustdds_payload(&image).map_err(|e| e.to_string())?,
        msg::encode(&image)?
    );
    Ok(())
}

/// The same frames come out of a live replay over real DDS as out of the bag: a publisher node
/// sends every message the bag source reads, in bag order, and the subscriber node's
/// `FrameSubscribers` push them into the same pure assembler the bag source uses. One message
/// is in flight at a time (the next is sent once the previous one is in), so arrival order is
/// the bag's and the comparison can be byte for byte.
#[test]
fn a_live_replay_assembles_the_bag_frames_byte_for_byte() -> TestResult {
    use dovsg::bag::{BagFrames, BagReader, Compression, FrameTopics, decode_input};
    use dovsg::config::Config;
    use dovsg::input::{AssemblerConfig, FrameAssembler, InputMessage, RgbdFrame};
    use dovsg::jobs::synth::{SynthOptions, synth};
    use dovsg::msg::sensor_msgs::CameraInfo;
    use dovsg::msg::tf2_msgs::TFMessage;
    use dovsg::msg::vision_msgs::Detection2DArray;
    in_netns(
        "a_live_replay_assembles_the_bag_frames_byte_for_byte",
        || {
            const DOMAIN: u16 = 73;
            let config = Config::default();
            let dir = tempfile::tempdir()?;
            synth(
                &config,
                &SynthOptions {
                    seed: 5,
                    out: dir.path().to_path_buf(),
                    frames: Some(12),
                    noise: dovsg::sim::NoiseSelection::none(),
                    compression: Compression::Lz4,
                    quiet: true,
                    png_frames: Vec::new(),
                },
            )?;
            let reader = BagReader::open(dir.path().join("scan.mcap"))?;
            let mut from_bag = BagFrames::new(&reader, &config)?;
            let expected: Vec<RgbdFrame> = from_bag.by_ref().collect::<Result<_, _>>()?;
            let expected_stats = *from_bag.stats();
            assert!(expected.len() >= 10, "{} frames", expected.len());

            let topics = FrameTopics::resolve(&reader, &config)?;
            let mut player = Node::new("/", "bag_player", DOMAIN)?;
            let mut robot = Node::new("/", "dovsg", DOMAIN)?;
            let reliable = ros::reliable_qos();
            let latched = ros::transient_local_qos(100);
            let t = &config.topics;
            let color = player.publisher::<Image>(&t.color, &reliable)?;
            let depth = player.publisher::<Image>(&t.depth, &reliable)?;
            let info = player.publisher::<CameraInfo>(&t.camera_info, &reliable)?;
            let tf = player.publisher::<TFMessage>(&t.tf, &reliable)?;
            let tf_static = player.publisher::<TFMessage>(&t.tf_static, &latched)?;
            let detections = player.publisher::<Detection2DArray>(&t.detections, &reliable)?;
            let masks = player.publisher::<Image>(&t.detection_masks, &reliable)?;
            let qos = ros::FrameQos {
                camera: reliable.clone(),
                tf: reliable.clone(),
            };
            let subscribers = ros::FrameSubscribers::new(&mut robot, &config, &qos)?;
            for topic in topics.wanted() {
                wait_until(&format!("a reader on {topic}"), || {
                    Ok(player.discovered_subscriptions(topic)? > 0)
                })?;
                wait_until(&format!("a writer on {topic}"), || {
                    Ok(robot.discovered_publishers(topic)? > 0)
                })?;
            }

            let mut assembler = FrameAssembler::new(AssemblerConfig::from_config(
                &config,
                subscribers.has_detections(),
            ));
            let mut live = Vec::new();
            let mut sent = 0u64;
            for m in reader.messages(&topics.wanted())? {
                let m = m?;
                let Some(stream) = topics.stream_of(&m.channel.topic) else {
                    continue;
                };
                match decode_input(&m, stream)? {
                    InputMessage::Color(x) => color.publish(x)?,
                    InputMessage::Depth(x) => depth.publish(x)?,
                    InputMessage::CameraInfo(x) => info.publish(*x)?,
                    InputMessage::Tf(x) => tf.publish(x)?,
                    InputMessage::TfStatic(x) => tf_static.publish(x)?,
                    InputMessage::Detections(x) => detections.publish(x)?,
                    InputMessage::Mask(x) => masks.publish(x)?,
                }
                sent += 1;
                let deadline = Instant::now() + TIMEOUT;
                while assembler.pushed() < sent {
                    if subscribers.pump(&mut assembler) == 0 {
                        if Instant::now() >= deadline {
                            return Err(format!("message {sent} ({stream:?}) never arrived").into());
                        }
                        std::thread::sleep(POLL);
                    }
                }
                while let Some(frame) = assembler.pop() {
                    live.push(frame);
                }
            }
            assembler.finish();
            while let Some(frame) = assembler.pop() {
                live.push(frame);
            }
            assert_eq!(assembler.pushed(), sent);
            assert_eq!(*assembler.stats(), expected_stats);
            assert_eq!(live.len(), expected.len());
            for (a, b) in live.iter().zip(&expected) {
                let bits = |f: &RgbdFrame| {
                    f.depth_m
                        .data
                        .iter()
                        .map(|d| d.to_bits())
                        .collect::<Vec<_>>()
                };
                assert_eq!(a.stamp_ns, b.stamp_ns);
                assert_eq!(a.rgb.data, b.rgb.data, "colour at {}", a.stamp_ns);
                assert_eq!(bits(a), bits(b), "depth at {}", a.stamp_ns);
                assert!(a == b, "frame at {} differs", a.stamp_ns);
            }
            Ok(())
        },
    )
}
