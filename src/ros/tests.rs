use super::message::{DDS_TYPE_NAMES, split_type_name};
use super::*;
use crate::msg::{sensor_msgs, std_msgs};
use ros2_client::qos::{Durability, History, Reliability};
use std::collections::BTreeSet;

/// The sources of `msg`, to find every type given `RosMessage` by `ros_message!`.
const MSG_SOURCES: &[&str] = &[
    include_str!("../msg/builtin_interfaces.rs"),
    include_str!("../msg/geometry_msgs.rs"),
    include_str!("../msg/nav_msgs.rs"),
    include_str!("../msg/sensor_msgs.rs"),
    include_str!("../msg/std_msgs.rs"),
    include_str!("../msg/tf2_msgs.rs"),
    include_str!("../msg/vision_msgs.rs"),
    include_str!("../msg/visualization_msgs.rs"),
    include_str!("../msg/xarm_msgs.rs"),
];

/// The type-name literal of each `ros_message!(Type, "pkg/msg/Type", ...)` in `source`. Service
/// request and response types (`pkg/srv/...`) travel through ros2-client's service API, not
/// as topic messages, so they are not listed here.
fn declared_type_names(source: &str) -> Vec<String> {
    source
        .split("ros_message!(")
        .skip(1)
        .filter_map(|rest| rest.split('"').nth(1).map(str::to_string))
        .filter(|name| name.contains("/msg/"))
        .collect()
}

#[test]
fn every_msg_type_is_a_dds_message() {
    let declared: BTreeSet<String> = MSG_SOURCES
        .iter()
        .flat_map(|s| declared_type_names(s))
        .collect();
    let listed: BTreeSet<String> = DDS_TYPE_NAMES.iter().map(|s| s.to_string()).collect();
    assert_eq!(listed.len(), DDS_TYPE_NAMES.len(), "a type is listed twice");
    assert_eq!(declared, listed);
    // A new package file in `msg` must be added to MSG_SOURCES for this test to see it.
    let packages = include_str!("../msg/mod.rs")
        .lines()
        .filter(|l| l.starts_with("pub mod "))
        .count();
    assert_eq!(packages, MSG_SOURCES.len());
}

#[test]
fn every_listed_type_name_splits() -> Result<(), RosError> {
    for name in DDS_TYPE_NAMES {
        let (package, type_name) = split_type_name(name)?;
        assert_eq!(format!("{package}/msg/{type_name}"), *name);
    }
    Ok(())
}

#[test]
fn dds_type_names_follow_ros_conventions() -> Result<(), RosError> {
    let image = message_type_name::<sensor_msgs::Image>()?;
    assert_eq!(image.package_name(), "sensor_msgs");
    assert_eq!(image.type_name(), "Image");
    assert_eq!(image.dds_msg_type(), "sensor_msgs::msg::dds_::Image_");
    // Our struct is `StringMsg`; the ROS type is `String`.
    let string = message_type_name::<std_msgs::StringMsg>()?;
    assert_eq!(string.dds_msg_type(), "std_msgs::msg::dds_::String_");
    Ok(())
}

#[test]
fn non_message_type_names_are_refused() {
    for bad in [
        "std_srvs/srv/Empty",
        "Image",
        "sensor_msgs/Image",
        "a/msg/b/c",
        "/msg/Image",
        "sensor_msgs/msg/",
    ] {
        assert!(
            matches!(split_type_name(bad), Err(RosError::TypeName { .. })),
            "{bad}"
        );
    }
}

#[test]
fn domain_id_from_env_value() -> Result<(), RosError> {
    assert_eq!(parse_domain_id("", 7)?, 7);
    assert_eq!(parse_domain_id("  ", 7)?, 7);
    assert_eq!(parse_domain_id("42", 7)?, 42);
    assert_eq!(parse_domain_id(" 0\n", 7)?, 0);
    assert_eq!(parse_domain_id("232", 7)?, 232);
    for bad in ["233", "-1", "x", "4 2", "70000"] {
        assert!(
            matches!(parse_domain_id(bad, 7), Err(RosError::DomainIdEnv { .. })),
            "{bad}"
        );
    }
    assert!(matches!(
        parse_domain_id("", 233),
        Err(RosError::DomainIdRange { domain_id: 233 })
    ));
    Ok(())
}

#[test]
fn node_refuses_out_of_range_domain_before_any_dds() {
    assert!(matches!(
        Node::new("/", "n", MAX_DOMAIN_ID + 1),
        Err(RosError::DomainIdRange { .. })
    ));
}

#[test]
fn node_refuses_bad_names_before_any_dds() {
    assert!(matches!(
        Node::new("/", "bad name", 0),
        Err(RosError::Name { .. })
    ));
}

#[test]
fn rustdds_filter_directive() {
    let quiet = quiet_rustdds(EnvFilter::new("info")).to_string();
    assert!(quiet.contains(QUIET_RUSTDDS_DIRECTIVE), "{quiet}");
    assert!(quiet.contains(QUIET_ROS2_CLIENT_DIRECTIVE), "{quiet}");
    assert!(quiet.contains("info"), "{quiet}");
    // A filter that names RustDDS on purpose is kept as it is.
    let chosen = quiet_rustdds(EnvFilter::new("info,rustdds=debug")).to_string();
    assert!(!chosen.contains(QUIET_RUSTDDS_DIRECTIVE), "{chosen}");
    assert!(chosen.contains("rustdds=debug"), "{chosen}");
}

#[test]
fn qos_presets() {
    let sensor = sensor_qos();
    assert_eq!(sensor.reliability, Reliability::BestEffort);
    assert_eq!(sensor.durability, Durability::Volatile);
    assert_eq!(sensor.history, History::KeepLast { depth: 2 });

    let reliable = reliable_qos();
    assert!(matches!(reliable.reliability, Reliability::Reliable { .. }));
    assert_eq!(reliable.durability, Durability::Volatile);
    assert_eq!(reliable.history, History::KeepLast { depth: 64 });

    let latched = transient_local_qos(100);
    assert!(matches!(latched.reliability, Reliability::Reliable { .. }));
    assert_eq!(latched.durability, Durability::TransientLocal);
    assert_eq!(latched.history, History::KeepLast { depth: 100 });
    assert_eq!(
        transient_local_qos(0).history,
        History::KeepLast { depth: 1 }
    );
}
