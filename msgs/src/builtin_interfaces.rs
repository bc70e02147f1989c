//! builtin_interfaces: Time and Duration.

use serde::{Deserialize, Serialize};

/// ROS time: seconds and nanoseconds since the epoch (or since start, in sim time).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

/// A signed period: `sec` may be negative, `nanosec` is in [0, 1e9).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Duration {
    pub sec: i32,
    pub nanosec: u32,
}

const NS: i64 = 1_000_000_000;

fn split_nanos(nanos: i64) -> (i32, u32) {
    let sec = nanos.div_euclid(NS);
    let nsec = nanos.rem_euclid(NS);
    (sec.clamp(i32::MIN as i64, i32::MAX as i64) as i32, nsec as u32)
}

impl Time {
    pub const ZERO: Time = Time { sec: 0, nanosec: 0 };

    /// From nanoseconds; saturates outside the i32 seconds range.
    pub fn from_nanos(nanos: i64) -> Self {
        let (sec, nanosec) = split_nanos(nanos);
        Time { sec, nanosec }
    }

    pub fn to_nanos(self) -> i64 {
        self.sec as i64 * NS + self.nanosec as i64
    }

    pub fn from_secs_f64(secs: f64) -> Self {
        Self::from_nanos((secs * 1e9).round() as i64)
    }

    pub fn as_secs_f64(self) -> f64 {
        self.to_nanos() as f64 * 1e-9
    }

    /// Wall-clock now (system time).
    pub fn now() -> Self {
        let d = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
        Self::from_nanos(d.as_nanos() as i64)
    }
}

impl Duration {
    pub fn from_nanos(nanos: i64) -> Self {
        let (sec, nanosec) = split_nanos(nanos);
        Duration { sec, nanosec }
    }

    pub fn to_nanos(self) -> i64 {
        self.sec as i64 * NS + self.nanosec as i64
    }
}

crate::ros_message!(Time, "builtin_interfaces", "Time");
crate::ros_message!(Duration, "builtin_interfaces", "Duration");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nanos_round_trip_including_negative() {
        for n in [0i64, 1, 999_999_999, 1_000_000_000, -1, -1_500_000_000, 1_700_000_000_123_456_789] {
            assert_eq!(Time::from_nanos(n).to_nanos(), n);
            assert_eq!(Duration::from_nanos(n).to_nanos(), n);
        }
        assert_eq!(Duration::from_nanos(-1), Duration { sec: -1, nanosec: 999_999_999 });
    }
}

/// rosgraph_msgs/Clock: the `/clock` topic that drives sim time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Clock {
    pub clock: Time,
}

crate::ros_message!(Clock, "rosgraph_msgs", "Clock");
