//! The grid and a path as ROS messages for the daemon's `/map` (nav_msgs/OccupancyGrid,
//! transient-local) and `/dovsg/path` (nav_msgs/Path) publishers, in the REP-105 `map` frame.
//! Pure conversions: the message structs of `msg` are plain data.

use super::{NavGrid, Pose2, Twist};
use crate::msg::builtin_interfaces::Time;
use crate::msg::geometry_msgs::{self, Point, Pose, PoseStamped, Quaternion, Vector3};
use crate::msg::nav_msgs::{MapMetaData, OccupancyGrid, Path};
use crate::msg::std_msgs::Header;

/// The frame both messages are in (REP-105).
pub const MAP_FRAME: &str = "map";

/// A floor pose as `geometry_msgs/Pose` (z = 0, yaw about +z).
pub fn pose_msg(p: &Pose2) -> Pose {
    let h = 0.5 * p.yaw;
    Pose {
        position: Point {
            x: p.x,
            y: p.y,
            z: 0.0,
        },
        orientation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: h.sin(),
            w: h.cos(),
        },
    }
}

/// A base-frame velocity as `geometry_msgs/Twist` (linear x, y; angular z; the rest 0).
pub fn twist_msg(v: &Twist) -> geometry_msgs::Twist {
    geometry_msgs::Twist {
        linear: Vector3 {
            x: v.vx,
            y: v.vy,
            z: 0.0,
        },
        angular: Vector3 {
            x: 0.0,
            y: 0.0,
            z: v.wz,
        },
    }
}

/// The wall clock as a header stamp, nanoseconds since the epoch (0 before it).
pub fn wall_stamp_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// The floor pose of a `geometry_msgs/Pose`: x, y and the yaw of its orientation (the heading
/// of the rotated x axis, so a small roll or pitch does not disturb it). `None` when a value is
/// not finite or the quaternion is (near) zero: such a pose says nothing.
pub fn pose2_of_msg(p: &Pose) -> Option<Pose2> {
    let q = &p.orientation;
    let n2 = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w;
    if !(p.position.x.is_finite() && p.position.y.is_finite() && n2.is_finite() && n2 > 1e-12) {
        return None;
    }
    // Rotated x axis of the (unnormalised) quaternion, divided by its squared norm.
    let fx = q.w * q.w + q.x * q.x - q.y * q.y - q.z * q.z;
    let fy = 2.0 * (q.x * q.y + q.w * q.z);
    Some(Pose2::new(p.position.x, p.position.y, fy.atan2(fx)))
}

/// `nav_msgs/OccupancyGrid` of the grid (0 free, 100 obstacle or, with `inflated`, blocked,
/// -1 unknown), stamped `stamp_ns`; the origin is cell (0, 0)'s outer corner, unrotated.
pub fn occupancy_grid_msg(grid: &NavGrid, inflated: bool, stamp_ns: u64) -> OccupancyGrid {
    let occ = grid.to_occupancy(inflated);
    let stamp = Time::from_nanos(stamp_ns);
    OccupancyGrid {
        header: Header {
            stamp,
            frame_id: MAP_FRAME.to_string(),
        },
        info: MapMetaData {
            map_load_time: stamp,
            resolution: occ.resolution_m,
            width: occ.width,
            height: occ.height,
            origin: pose_msg(&Pose2::new(occ.origin_x, occ.origin_y, 0.0)),
        },
        data: occ.data,
    }
}

/// `nav_msgs/Path` of waypoints, every pose stamped `stamp_ns` in the `map` frame.
pub fn path_msg(waypoints: &[Pose2], stamp_ns: u64) -> Path {
    let header = Header {
        stamp: Time::from_nanos(stamp_ns),
        frame_id: MAP_FRAME.to_string(),
    };
    Path {
        poses: waypoints
            .iter()
            .map(|p| PoseStamped {
                header: header.clone(),
                pose: pose_msg(p),
            })
            .collect(),
        header,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NavigationConfig;
    use crate::navigation::{GridInput, NavError};
    use crate::sim::box_world::{Box3, BoxWorld};

    #[test]
    fn a_pose_message_gives_back_its_floor_pose() {
        for yaw in [-3.1, -1.0, 0.0, 0.5, 2.0, 3.0] {
            let p = Pose2::new(1.5, -0.25, yaw);
            let back = pose2_of_msg(&pose_msg(&p));
            assert!(back.is_some_and(|b| b.distance(&p) < 1e-12
                && crate::navigation::wrap_angle(b.yaw - yaw).abs() < 1e-12));
        }
        let mut bad = pose_msg(&Pose2::new(0.0, 0.0, 0.0));
        bad.orientation = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
        assert_eq!(pose2_of_msg(&bad), None);
        bad = pose_msg(&Pose2::new(f64::NAN, 0.0, 0.0));
        assert_eq!(pose2_of_msg(&bad), None);
    }

    #[test]
    fn grid_and_path_messages_keep_geometry_and_frame() -> Result<(), NavError> {
        let w = BoxWorld {
            size: [2.0, 1.0],
            boxes: vec![Box3 {
                min: [0.5, 0.2, 0.0],
                max: [0.8, 0.5, 0.8],
            }],
        };
        let voxels = w.object_voxels(0.02);
        let floor = w.floor_points(0.04);
        let grid = NavGrid::build(
            &GridInput {
                object_voxels: &voxels,
                voxel_size_m: 0.02,
                observed_points: &floor,
            },
            &NavigationConfig::default(),
        )?;
        let m = occupancy_grid_msg(&grid, false, 1_500_000_000);
        assert_eq!(m.header.frame_id, "map");
        assert_eq!(
            (m.header.stamp.sec, m.header.stamp.nanosec),
            (1, 500_000_000)
        );
        assert_eq!(m.info.width as usize, grid.width());
        assert_eq!(m.info.height as usize, grid.height());
        assert_eq!(m.data.len(), grid.width() * grid.height());
        assert!((f64::from(m.info.resolution) - 0.05).abs() < 1e-7);
        assert_eq!(m.info.origin.position.x, grid.origin()[0]);
        assert_eq!(m.info.origin.orientation.w, 1.0);
        // Row-major from the origin: the box's cell is 100, the floor 0, the margin -1.
        let at = |x: f64, y: f64| -> Option<i8> {
            let c = grid.cell_at(x, y)?;
            Some(m.data[c.y * m.info.width as usize + c.x])
        };
        // A cell on the box's x = 0.5 face (the top alone is too few voxels, by design).
        assert_eq!(at(0.52, 0.35), Some(100));
        assert_eq!(at(1.5, 0.8), Some(0));
        assert_eq!(
            at(grid.origin()[0] + 0.01, grid.origin()[1] + 0.01),
            Some(-1)
        );
        // The same data the planner's `to_occupancy` gives, which round-trips.
        let back =
            NavGrid::from_occupancy(&grid.to_occupancy(false), &NavigationConfig::default())?;
        assert_eq!((back.width(), back.height()), (grid.width(), grid.height()));

        let path = [
            Pose2::new(0.1, 0.2, 0.0),
            Pose2::new(1.0, 0.2, std::f64::consts::FRAC_PI_2),
        ];
        let p = path_msg(&path, 7);
        assert_eq!(p.header.frame_id, "map");
        assert_eq!(p.poses.len(), 2);
        assert!(
            p.poses
                .iter()
                .all(|q| q.header.frame_id == "map" && q.header.stamp.nanosec == 7)
        );
        let q = p.poses[1].pose.orientation;
        assert!((q.z - (0.5f64).sqrt()).abs() < 1e-12 && (q.w - (0.5f64).sqrt()).abs() < 1e-12);
        assert_eq!(p.poses[1].pose.position.x, 1.0);
        assert!(path_msg(&[], 0).poses.is_empty());
        Ok(())
    }
}
