//! Unit tests of the message layer: schema text as rosbag2 builds it, and CDR bytes checked
//! against hand-computed payloads.

use super::builtin_interfaces::Time;
use super::geometry_msgs::{Quaternion, TransformStamped};
use super::sensor_msgs::Image;
use super::std_msgs::{Header, StringMsg};
use super::tf2_msgs::TFMessage;
use super::*;

#[test]
fn schema_text_lists_dependencies_once_depth_first_in_name_order() {
    let text = schema_text::<TFMessage>();
    let sep = format!("{DEFINITION_SEPARATOR}\nMSG: ");
    let names: Vec<&str> = text
        .split(&sep)
        .skip(1)
        .map(|s| s.lines().next().unwrap_or(""))
        .collect();
    // TFMessage -> TransformStamped -> {Transform -> {Quaternion, Vector3}, Header -> Time};
    // at each level in name order (`geometry_msgs/Transform` < `std_msgs/Header`).
    assert_eq!(
        names,
        vec![
            "geometry_msgs/TransformStamped",
            "geometry_msgs/Transform",
            "geometry_msgs/Quaternion",
            "geometry_msgs/Vector3",
            "std_msgs/Header",
            "builtin_interfaces/Time",
        ]
    );
    assert!(text.starts_with("geometry_msgs/TransformStamped[] transforms\n"));
    assert_eq!(DEFINITION_SEPARATOR.len(), 80);
    assert!(DEFINITION_SEPARATOR.chars().all(|c| c == '='));
    assert_eq!(
        short_type_name("sensor_msgs/msg/Image"),
        "sensor_msgs/Image"
    );
}

#[test]
fn string_and_header_bytes_match_hand_computed_cdr() -> Result<(), MsgError> {
    let s = StringMsg {
        data: "hi".to_string(),
    };
    let bytes = encode(&s)?;
    assert_eq!(bytes, vec![0, 1, 0, 0, 3, 0, 0, 0, b'h', b'i', 0]);
    // ROS pads payloads to 4 bytes; the padding is accepted.
    let mut padded = bytes.clone();
    padded.push(0);
    assert_eq!(decode::<StringMsg>(&padded)?, s);
    let h = Header {
        stamp: Time { sec: 1, nanosec: 2 },
        frame_id: "map".to_string(),
    };
    assert_eq!(
        encode(&h)?,
        vec![
            0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 4, 0, 0, 0, b'm', b'a', b'p', 0
        ]
    );
    // The same header, big-endian.
    let be = [
        0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 4, b'm', b'a', b'p', 0,
    ];
    assert_eq!(decode::<Header>(&be)?, h);
    Ok(())
}

#[test]
fn doubles_align_to_eight_after_the_encapsulation_header() -> Result<(), MsgError> {
    // TransformStamped: header (stamp 8 bytes, "a" = 4 + 2 bytes) -> offset 14; child "b"
    // (align 4 -> 16, 4 + 2 bytes) -> 22; translation.x (align 8) -> 24.
    let mut t = TransformStamped::default();
    t.header.frame_id = "a".into();
    t.child_frame_id = "b".into();
    t.transform.translation.x = 1.5;
    t.transform.rotation = Quaternion::default();
    let b = encode(&t)?;
    assert_eq!(b.len(), 4 + 24 + 7 * 8);
    assert_eq!(&b[4 + 24..4 + 32], &1.5f64.to_le_bytes());
    assert_eq!(&b[4 + 24 + 48..], &1.0f64.to_le_bytes());
    assert_eq!(decode::<TransformStamped>(&b)?, t);
    Ok(())
}

#[test]
fn bad_payloads_are_errors() -> Result<(), MsgError> {
    assert!(matches!(
        decode::<StringMsg>(&[0, 1]),
        Err(MsgError::ShortPayload { len: 2, .. })
    ));
    assert!(matches!(
        decode::<StringMsg>(&[0, 7, 0, 0, 1, 0, 0, 0, 0]),
        Err(MsgError::Encapsulation { .. })
    ));
    // A length running past the end.
    assert!(matches!(
        decode::<StringMsg>(&[0, 1, 0, 0, 200, 0, 0, 0, b'x']),
        Err(MsgError::Decode { .. })
    ));
    // An image payload read as a string leaves bytes over.
    let img = Image {
        width: 2,
        height: 1,
        step: 6,
        encoding: "rgb8".into(),
        data: vec![1; 6],
        ..Image::default()
    };
    let e = decode::<StringMsg>(&encode(&img)?).expect_err("wrong type");
    assert!(
        matches!(e, MsgError::TrailingBytes { .. } | MsgError::Decode { .. }),
        "{e}"
    );
    Ok(())
}
