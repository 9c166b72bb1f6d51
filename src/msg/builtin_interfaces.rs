//! `builtin_interfaces`: the time types every stamped message carries.

use super::ros_message;
use serde::{Deserialize, Serialize};

/// A point in time: seconds and nanoseconds since the epoch (`builtin_interfaces/msg/Time`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// From nanoseconds since the epoch (the project's time unit). Times past 2038 saturate.
    pub fn from_nanos(ns: u64) -> Self {
        let sec = (ns / 1_000_000_000).min(i32::MAX as u64) as i32;
        Self {
            sec,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since the epoch; `None` before the epoch (negative seconds).
    pub fn to_nanos(&self) -> Option<u64> {
        u64::try_from(self.sec)
            .ok()
            .map(|s| s * 1_000_000_000 + self.nanosec as u64)
    }
}

ros_message!(
    Time,
    "builtin_interfaces/msg/Time",
    "# Time since the epoch: seconds and nanoseconds in [0, 1e9).\nint32 sec\nuint32 nanosec\n",
    []
);

/// A span of time (`builtin_interfaces/msg/Duration`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Duration {
    pub sec: i32,
    pub nanosec: u32,
}

ros_message!(
    Duration,
    "builtin_interfaces/msg/Duration",
    "# Duration: seconds and nanoseconds in [0, 1e9).\nint32 sec\nuint32 nanosec\n",
    []
);
