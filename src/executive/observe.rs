//! Observation before and after acting (DovSG's `observe`): the wrist camera's views from the
//! configured postures, with the robot's own gripper and what it holds cut out of each frame.

use crate::config::{Config, ExecutiveConfig};
use crate::geometry::math::{Iso3d, Point3d, Real};
use crate::input::RgbdFrame;
use crate::manipulation::Joints;

/// The observation postures: the ready pose with joint 1 and joint 5 set to each pair of the
/// configured angles (j1 outer, j5 inner: DovSG's order).
pub fn postures(ready: &Joints, c: &ExecutiveConfig) -> Vec<Joints> {
    let mut out = Vec::with_capacity(c.observe_j1_deg.len() * c.observe_j5_deg.len());
    for j1 in &c.observe_j1_deg {
        for j5 in &c.observe_j5_deg {
            let mut q = *ready;
            q[0] = j1.to_radians();
            q[4] = j5.to_radians();
            out.push(q);
        }
    }
    out
}

/// Cuts the robot out of a frame: pixels whose depth puts them within `radius_m` of the tool
/// point lose their depth and their detection label, so the gripper and a held object are
/// never mapped (a self filter, as robot perception stacks run on their own body).
/// Returns how many pixels were cut.
pub fn cut_out_tool(frame: &mut RgbdFrame, map_from_tcp: &Iso3d, radius_m: f64) -> usize {
    let tcp = Point3d::from(map_from_tcp.translation.vector);
    let map_from_camera = crate::geometry::math::iso_to_f64(&frame.map_from_camera);
    let (w, h) = (frame.depth_m.width, frame.depth_m.height);
    let mut cut = 0;
    for v in 0..h {
        for u in 0..w {
            let i = (v * w + u) as usize;
            let Some(&z) = frame.depth_m.data.get(i) else {
                continue;
            };
            if !(z.is_finite() && z > 0.0) {
                continue;
            }
            let p = frame.camera.back_project(u as Real, v as Real, z);
            let p = map_from_camera.transform_point(&Point3d::new(
                f64::from(p.x),
                f64::from(p.y),
                f64::from(p.z),
            ));
            if nalgebra::distance(&p, &tcp) > radius_m {
                continue;
            }
            frame.depth_m.data[i] = 0.0;
            if let Some(d) = frame.detections.as_mut()
                && let Some(m) = d.mask.data.get_mut(i)
            {
                *m = 0;
            }
            cut += 1;
        }
    }
    cut
}

/// Radius of the self filter around the tool point, metres: the open gripper's fingers reach
/// 0.1 m from it, and a held small object (0.25 m at most) hangs below.
pub fn self_filter_radius_m(config: &Config) -> f64 {
    0.1 + config.manipulation.grasp.max_opening_m.max(0.15)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nine_postures_vary_joint_one_and_five_only() {
        let c = ExecutiveConfig::default();
        let ready = crate::config::DOVSG_READY_JOINTS_RAD;
        let p = postures(&ready, &c);
        assert_eq!(p.len(), 9);
        for q in &p {
            for j in [1, 2, 3, 5] {
                assert_eq!(q[j], ready[j]);
            }
        }
        assert!(
            (p[0][4] - ready[4]).abs() < 1e-12,
            "j5 = 135 deg is the ready pose's"
        );
        assert!((p[4][0] - 15f64.to_radians()).abs() < 1e-12);
        assert!((p[8][4] - 155f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn the_self_filter_cuts_only_what_lies_near_the_tool() {
        use crate::geometry::camera::Pinhole;
        use crate::geometry::image::{DepthImage, MaskImage, RgbImage};
        use crate::geometry::math::Iso3;
        let (w, h) = (64, 48);
        let camera = Pinhole {
            fx: 40.0,
            fy: 40.0,
            cx: 32.0,
            cy: 24.0,
            width: w,
            height: h,
        };
        let mut depth = DepthImage::new(w, h);
        depth.data.iter_mut().for_each(|d| *d = 1.0);
        depth.data[0] = 0.0;
        let mut mask = MaskImage::new(w, h);
        mask.data.iter_mut().for_each(|m| *m = 3);
        let mut frame = RgbdFrame {
            stamp_ns: 0,
            frame_id: "cam".to_string(),
            rgb: RgbImage::new(w, h),
            depth_m: depth,
            camera,
            map_from_camera: Iso3::translation(0.5, 0.0, 0.0),
            detections: Some(crate::input::FrameDetections {
                array: Default::default(),
                mask,
            }),
        };
        // The tool point 1 m ahead of the camera, on the depth plane.
        let tcp = Iso3d::translation(0.5, 0.0, 1.0);
        let cut = cut_out_tool(&mut frame, &tcp, 0.1);
        // A disc of radius 0.1 m at 1 m: about pi * (0.1 * 40)^2 = 50 pixels.
        assert!((40..=62).contains(&cut), "{cut}");
        let centre = (24 * w + 32) as usize;
        assert_eq!(frame.depth_m.data[centre], 0.0);
        let mask = &frame.detections.as_ref().expect("mask").mask;
        assert_eq!(mask.data[centre], 0);
        // Far from the tool: kept.
        let edge = (24 * w + 2) as usize;
        assert_eq!(frame.depth_m.data[edge], 1.0);
        assert_eq!(mask.data[edge], 3);
        // A tool far away cuts nothing.
        assert_eq!(
            cut_out_tool(&mut frame, &Iso3d::translation(5.0, 5.0, 5.0), 0.1),
            0
        );
    }
}
