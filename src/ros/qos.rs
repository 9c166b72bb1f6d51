//! QoS presets for our topics. ros2-client's defaults (best-effort, depth 1, unlike rclcpp)
//! suit almost nothing here, so every topic names one of these explicitly (DESIGN §9).

use ros2_client::QosProfile;
use ros2_client::qos::{Durability, History, Reliability, WhenFull};

/// History depth of [`reliable_qos`]. Large enough for a burst of control or status messages;
/// KeepAll is never used because RustDDS 0.15 acknowledges and drops unread samples beyond
/// 64 on a KeepAll reader, so they are never resent (DESIGN §9).
pub const RELIABLE_DEPTH: usize = 64;

/// History depth of [`sensor_qos`]: the newest frame and one behind it. Older frames are
/// worthless to a live consumer, and a slow one should drop them, not queue them.
pub const SENSOR_DEPTH: usize = 2;

/// Camera images and other high-rate sensor streams: best-effort, volatile, keep-last 2.
/// Reliable images fragment into thousands of pieces and back up under load (DESIGN §9).
pub fn sensor_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .durability(Durability::Volatile)
        .history(History::KeepLast {
            depth: SENSOR_DEPTH,
        })
}

/// Control, tasks and status: reliable, volatile, keep-last [`RELIABLE_DEPTH`]. A full send
/// window makes `publish` wait up to 100 ms (ros2-client's default) before it fails.
pub fn reliable_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast {
            depth: RELIABLE_DEPTH,
        })
}

/// Latched state (`/tf_static`, `/map`): reliable and transient-local, so a node that joins
/// late still gets the last `depth` samples. History is per topic, not per writer: writers
/// use 1 (their latest state, as map_server and tf2's static broadcaster do), a `/tf_static`
/// reader needs room for every broadcaster (tf2's static listener uses 100). A depth of 0
/// would keep nothing and is raised to 1.
pub fn transient_local_qos(depth: usize) -> QosProfile {
    reliable_qos()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast {
            depth: depth.max(1),
        })
}
