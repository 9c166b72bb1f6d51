//! Camera trajectories in a synthetic home: the scan loop around the room (camera at wrist
//! height looking outward and slightly down, swaying), the nine wrist views a robot takes of a
//! region before a subtask, and the fixed `camera_link -> camera_color_optical_frame` mount.

use super::scene::Room;
use crate::geometry::camera::Pinhole;
use crate::geometry::math::{Iso3, Point3, Real, Translation3, UnitQuat, Vec3};
use std::f32::consts::{FRAC_PI_2, PI, TAU};

/// `camera_link_from_optical`: REP-103 camera_link (x forward, y left, z up) to the colour
/// optical frame (x right, y down, z forward), with a D455-like colour-sensor offset of
/// 5.9 cm to the left of camera_link. The bag carries it on /tf_static.
pub fn camera_link_from_optical() -> Iso3 {
    let rot = UnitQuat::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(
        nalgebra::Matrix3::new(
            0.0, 0.0, 1.0, //
            -1.0, 0.0, 0.0, //
            0.0, -1.0, 0.0,
        ),
    ));
    Iso3::from_parts(Translation3::new(0.0, 0.059, 0.0), rot)
}

/// D455-like intrinsics (principal point at the image centre).
pub fn d455_camera(width: u32, height: u32, fx: Real, fy: Real) -> Pinhole {
    Pinhole {
        fx,
        fy,
        cx: width as Real / 2.0 - 0.5,
        cy: height as Real / 2.0 - 0.5,
        width,
        height,
    }
}

/// The same camera with its resolution divided by `factor` (for cheap visibility checks);
/// pixel centres keep their meaning (full-res pixel u <-> (u + 0.5) / factor - 0.5).
pub fn downscaled(cam: &Pinhole, factor: u32) -> Pinhole {
    let f = factor.max(1) as Real;
    Pinhole {
        fx: cam.fx / f,
        fy: cam.fy / f,
        cx: (cam.cx + 0.5) / f - 0.5,
        cy: (cam.cy + 0.5) / f - 0.5,
        width: (cam.width / factor.max(1)).max(1),
        height: (cam.height / factor.max(1)).max(1),
    }
}

/// `map_from_camera_link` of a camera at `position` with heading `yaw` (about z) and
/// `pitch_down` (positive tilts the view down).
pub fn camera_link_pose(position: Point3, yaw: Real, pitch_down: Real) -> Iso3 {
    let rot = UnitQuat::from_axis_angle(&Vec3::z_axis(), yaw)
        * UnitQuat::from_axis_angle(&Vec3::y_axis(), pitch_down);
    Iso3::from_parts(Translation3::from(position.coords), rot)
}

/// Distance of the scan loop from the walls, metres: far enough to clear furniture and chairs
/// (at most about 1.05 m deep), near enough that a small room still has a loop.
pub fn scan_inset(room: &Room) -> Real {
    let half_min = room.size_x.min(room.size_y) / 2.0;
    (0.3 * 2.0 * half_min).clamp(1.15, 1.5).min(half_min - 0.25)
}

/// Arc length of the scan loop, metres.
fn loop_geometry(room: &Room) -> (Real, Real, Real, Real) {
    let inset = scan_inset(room);
    let (ax, ay) = (room.size_x / 2.0 - inset, room.size_y / 2.0 - inset);
    let r = 0.5 * ax.min(ay);
    let (sx, sy) = (ax - r, ay - r);
    let perimeter = 4.0 * (sx + sy) + TAU * r;
    (sx, sy, r, perimeter)
}

/// Point and outward heading on the loop at arc length `s` (a rounded rectangle, counter-
/// clockwise, starting at the middle of the -y side).
fn loop_point(room: &Room, s: Real) -> (Real, Real, Real) {
    let (sx, sy, r, perimeter) = loop_geometry(room);
    let mut s = s.rem_euclid(perimeter);
    // Segments: half bottom side, corner, right side, corner, top, corner, left, corner, half bottom.
    let sides = [sx, 2.0 * sy, 2.0 * sx, 2.0 * sy, sx];
    let centres = [(sx, -sy), (sx, sy), (-sx, sy), (-sx, -sy)];
    let arc = FRAC_PI_2 * r;
    for (k, len) in sides.iter().enumerate() {
        if s <= *len {
            let heading = -FRAC_PI_2 + FRAC_PI_2 * k as Real;
            let (cx, cy) = match k {
                0 => (s, -sy - r),
                1 => (sx + r, -sy + s),
                2 => (sx - s, sy + r),
                3 => (-sx - r, sy - s),
                _ => (-sx + s, -sy - r),
            };
            return (cx, cy, heading);
        }
        s -= len;
        if k == 4 {
            break;
        }
        if s <= arc {
            let a = -FRAC_PI_2 + FRAC_PI_2 * k as Real + s / r.max(1e-6);
            let (ccx, ccy) = centres[k];
            return (ccx + r * a.cos(), ccy + r * a.sin(), a);
        }
        s -= arc;
    }
    (0.0, -sy - r, -FRAC_PI_2)
}

/// The scan loop: `frames` poses (`map_from_camera_link`) evenly spaced along a closed loop
/// `scan_inset` from the walls. The camera looks outward at the furniture, swaying in yaw
/// (+-26 deg about every 2 m), pitch (13-30 deg down, every 3.1 m) and height (1.1-1.4 m,
/// every 4.3 m), so every surface is seen from several views. The sway follows arc length,
/// so a shorter scan samples the same path.
pub fn scan_loop(room: &Room, frames: usize) -> Vec<Iso3> {
    let (_, _, _, perimeter) = loop_geometry(room);
    // Whole numbers of sway cycles per loop keep the loop closed.
    let cycles = |metres: Real| (perimeter / metres).round().max(1.0);
    let (c_yaw, c_pitch, c_z) = (cycles(2.0), cycles(3.1), cycles(4.3));
    (0..frames)
        .map(|i| {
            let f = i as Real / frames.max(1) as Real;
            let (x, y, heading) = loop_point(room, perimeter * f);
            let yaw = heading + 0.45 * (TAU * c_yaw * f).sin();
            let pitch = 0.38 + 0.15 * (TAU * c_pitch * f + 1.0).sin();
            let z = 1.25 + 0.15 * (TAU * c_z * f).sin();
            camera_link_pose(Point3::new(x, y, z), yaw, pitch)
        })
        .collect()
}

/// Nine wrist views (3 yaw x 3 pitch) of the region around `target`, taken from about
/// `distance` metres away on the room-centre side at 1.3 m height, as the robot looks before
/// a subtask. Yaw orbits the target by -17/0/+17 deg; pitch aims 7 deg above, at and below
/// it. Camera positions stay at least 0.6 m from the walls.
pub fn wrist_views(room: &Room, target: &Point3, distance: Real) -> Vec<Iso3> {
    let to_centre = Vec3::new(-target.x, -target.y, 0.0);
    let dir = if to_centre.norm() > 1e-3 {
        to_centre.normalize()
    } else {
        Vec3::y()
    };
    let (lim_x, lim_y) = (room.size_x / 2.0 - 0.6, room.size_y / 2.0 - 0.6);
    let height = 1.3;
    let mut poses = Vec::with_capacity(9);
    for orbit in [-0.3, 0.0, 0.3] {
        let d = UnitQuat::from_axis_angle(&Vec3::z_axis(), orbit) * dir;
        let p = Point3::new(
            (target.x + d.x * distance).clamp(-lim_x.max(0.0), lim_x.max(0.0)),
            (target.y + d.y * distance).clamp(-lim_y.max(0.0), lim_y.max(0.0)),
            height,
        );
        let delta = target - p;
        let horizontal = (delta.x * delta.x + delta.y * delta.y).sqrt().max(1e-3);
        let yaw = delta.y.atan2(delta.x);
        let look_pitch = (-delta.z).atan2(horizontal);
        for offset in [-0.12, 0.0, 0.12] {
            poses.push(camera_link_pose(
                p,
                yaw,
                (look_pitch + offset).clamp(-1.4, 1.4),
            ));
        }
    }
    poses
}

/// Heading difference wrapped to (-pi, pi].
pub fn wrap_angle(a: Real) -> Real {
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI { w + TAU } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn room() -> Room {
        Room {
            size_x: 6.0,
            size_y: 4.0,
            height: 2.6,
        }
    }

    #[test]
    fn optical_frame_axes() {
        let m = camera_link_from_optical();
        // Optical z (forward) is camera_link x; optical y (down) is -z; optical x (right) is -y.
        assert_relative_eq!(m.rotation * Vec3::z(), Vec3::x(), epsilon = 1e-6);
        assert_relative_eq!(m.rotation * Vec3::y(), -Vec3::z(), epsilon = 1e-6);
        assert_relative_eq!(m.rotation * Vec3::x(), -Vec3::y(), epsilon = 1e-6);
    }

    #[test]
    fn scan_loop_is_closed_inside_and_looks_down_and_out() {
        let r = room();
        let poses = scan_loop(&r, 300);
        assert_eq!(poses.len(), 300);
        let inset = scan_inset(&r);
        let mut max_step: Real = 0.0;
        for (i, p) in poses.iter().enumerate() {
            let t = p.translation.vector;
            assert!(t.x.abs() <= r.size_x / 2.0 - inset + 1e-3, "{t:?}");
            assert!(t.y.abs() <= r.size_y / 2.0 - inset + 1e-3, "{t:?}");
            assert!((1.0..=1.5).contains(&t.z));
            let fwd = p.rotation * Vec3::x();
            assert!(
                fwd.z < -0.2 && fwd.z > -0.55,
                "looks slightly down: {fwd:?}"
            );
            // Outward: the view points away from the room centre (within the sway).
            let out = Vec3::new(t.x, t.y, 0.0);
            if out.norm() > 0.3 {
                assert!(fwd.dot(&out.normalize()) > 0.0, "frame {i} looks inward");
            }
            let next = &poses[(i + 1) % poses.len()];
            max_step = max_step.max((next.translation.vector - t).norm());
        }
        assert!(max_step < 0.08, "consecutive frames {max_step} m apart");
    }

    #[test]
    fn wrist_views_look_at_target() {
        let r = room();
        let target = Point3::new(2.5, 1.5, 0.8);
        let views = wrist_views(&r, &target, 1.35);
        assert_eq!(views.len(), 9);
        let cam = d455_camera(640, 480, 385.0, 385.0);
        let optical = camera_link_from_optical();
        for v in &views {
            let p_cam = (v * optical).inverse_transform_point(&target);
            let uv = cam.project(&p_cam).expect("in front");
            assert!(
                uv.x > 100.0 && uv.x < 540.0 && uv.y > 60.0 && uv.y < 420.0,
                "{uv:?}"
            );
            let dist = (v.translation.vector - target.coords).norm();
            assert!((0.9..=1.6).contains(&dist), "distance {dist}");
            let t = v.translation.vector;
            assert!(t.x.abs() <= r.size_x / 2.0 - 0.6 + 1e-4);
        }
        assert_relative_eq!(wrap_angle(3.0 * PI), PI, epsilon = 1e-5);
    }
}
