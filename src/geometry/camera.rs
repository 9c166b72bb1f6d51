//! Pinhole camera: projection of points to pixels and back-projection of depth images to
//! coloured point clouds in the optical frame (x right, y down, z forward).

use super::cloud::PointCloud;
use super::image::{DepthImage, RgbImage};
use super::math::{Mat3, Point2, Point3, Real};

/// Pinhole intrinsics of an image of `width` x `height` pixels. Pixel centres sit at integer
/// coordinates (the ROS / OpenCV convention), so pixel (u, v) covers [u - 0.5, u + 0.5).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pinhole {
    pub fx: Real,
    pub fy: Real,
    pub cx: Real,
    pub cy: Real,
    pub width: u32,
    pub height: u32,
}

/// Why a camera could not be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CameraError {
    #[error(
        "intrinsic matrix K is not a pinhole matrix (fx = {fx}, fy = {fy}, skew = {skew}, bottom row must be 0 0 1)"
    )]
    NotPinhole { fx: Real, fy: Real, skew: Real },
    #[error("image size {width}x{height} is empty")]
    EmptyImage { width: u32, height: u32 },
}

/// Which depths back-projection keeps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthRange {
    /// Nearest depth kept, metres.
    pub min_m: Real,
    /// Farthest depth kept, metres.
    pub max_m: Real,
}

impl Default for DepthRange {
    fn default() -> Self {
        Self {
            min_m: 0.1,
            max_m: 6.0,
        }
    }
}

impl Pinhole {
    /// From a 3x3 intrinsic matrix K (row-major as in `sensor_msgs/CameraInfo.k`).
    pub fn from_k(k: &Mat3, width: u32, height: u32) -> Result<Self, CameraError> {
        let (fx, fy, skew) = (k[(0, 0)], k[(1, 1)], k[(0, 1)]);
        let bottom_ok = k[(2, 0)] == 0.0 && k[(2, 1)] == 0.0 && (k[(2, 2)] - 1.0).abs() < 1e-6;
        if !(fx.is_finite() && fy.is_finite() && fx > 0.0 && fy > 0.0)
            || skew.abs() > 1e-6
            || k[(1, 0)] != 0.0
            || !bottom_ok
            || !k[(0, 2)].is_finite()
            || !k[(1, 2)].is_finite()
        {
            return Err(CameraError::NotPinhole { fx, fy, skew });
        }
        if width == 0 || height == 0 {
            return Err(CameraError::EmptyImage { width, height });
        }
        Ok(Self {
            fx,
            fy,
            cx: k[(0, 2)],
            cy: k[(1, 2)],
            width,
            height,
        })
    }

    /// The intrinsic matrix K.
    pub fn k(&self) -> Mat3 {
        Mat3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Projects a point in the optical frame to sub-pixel coordinates; `None` behind the
    /// camera (z <= 0) or for non-finite input. The result may lie outside the image.
    pub fn project(&self, p_cam: &Point3) -> Option<Point2> {
        if !(p_cam.z > 0.0 && p_cam.coords.iter().all(|v| v.is_finite())) {
            return None;
        }
        Some(Point2::new(
            self.fx * p_cam.x / p_cam.z + self.cx,
            self.fy * p_cam.y / p_cam.z + self.cy,
        ))
    }

    /// Projects to the integer pixel containing the point, `None` outside the image.
    pub fn project_to_pixel(&self, p_cam: &Point3) -> Option<(u32, u32)> {
        let uv = self.project(p_cam)?;
        let (u, v) = ((uv.x + 0.5).floor(), (uv.y + 0.5).floor());
        (u >= 0.0 && v >= 0.0 && u < self.width as Real && v < self.height as Real)
            .then_some((u as u32, v as u32))
    }

    /// The 3D point at pixel (u, v) with depth `z` metres along the optical axis.
    pub fn back_project(&self, u: Real, v: Real, z: Real) -> Point3 {
        Point3::new((u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z)
    }

    /// Unit ray through pixel (u, v) in the optical frame.
    pub fn ray(&self, u: Real, v: Real) -> super::math::Vec3 {
        self.back_project(u, v, 1.0).coords.normalize()
    }

    /// Back-projects every valid depth pixel (finite, inside `range`, and `mask(u, v)` true)
    /// to a point in the optical frame, coloured from `rgb` when given (same size required,
    /// else grey). Returns the cloud and, for each point, its pixel index `v * width + u`.
    pub fn back_project_depth(
        &self,
        depth: &DepthImage,
        rgb: Option<&RgbImage>,
        range: DepthRange,
        mut mask: impl FnMut(u32, u32) -> bool,
    ) -> (PointCloud, Vec<u32>) {
        let mut cloud = PointCloud::new();
        let mut pixels = Vec::new();
        if depth.width != self.width || depth.height != self.height {
            return (cloud, pixels);
        }
        let rgb = rgb.filter(|im| im.width == depth.width && im.height == depth.height);
        let (inv_fx, inv_fy) = (1.0 / self.fx, 1.0 / self.fy);
        for v in 0..depth.height {
            let row = v as usize * depth.width as usize;
            for u in 0..depth.width {
                let z = depth.data[row + u as usize];
                if !(z.is_finite() && z >= range.min_m && z <= range.max_m && mask(u, v)) {
                    continue;
                }
                let p = Point3::new(
                    (u as Real - self.cx) * z * inv_fx,
                    (v as Real - self.cy) * z * inv_fy,
                    z,
                );
                let color = match rgb {
                    Some(im) => {
                        let i = (row + u as usize) * 3;
                        [
                            im.data[i] as Real / 255.0,
                            im.data[i + 1] as Real / 255.0,
                            im.data[i + 2] as Real / 255.0,
                        ]
                    }
                    None => [0.5; 3],
                };
                cloud.positions.push(p);
                cloud.colors.push(color);
                pixels.push(row as u32 + u);
            }
        }
        (cloud, pixels)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn d455() -> Pinhole {
        Pinhole {
            fx: 385.0,
            fy: 385.0,
            cx: 320.0,
            cy: 240.0,
            width: 640,
            height: 480,
        }
    }

    #[test]
    fn k_round_trip_and_rejects_bad_k() {
        let cam = d455();
        assert_eq!(Pinhole::from_k(&cam.k(), 640, 480), Ok(cam));
        let mut bad = cam.k();
        bad[(0, 0)] = 0.0;
        assert!(Pinhole::from_k(&bad, 640, 480).is_err());
        let mut nan = cam.k();
        nan[(0, 2)] = Real::NAN;
        assert!(Pinhole::from_k(&nan, 640, 480).is_err());
        assert!(Pinhole::from_k(&Mat3::zeros(), 640, 480).is_err());
        assert_eq!(
            Pinhole::from_k(&cam.k(), 0, 480),
            Err(CameraError::EmptyImage {
                width: 0,
                height: 480
            })
        );
    }

    #[test]
    fn project_back_project_round_trip() {
        let cam = d455();
        let p = Point3::new(0.3, -0.2, 1.7);
        let uv = cam.project(&p).expect("in front");
        let q = cam.back_project(uv.x, uv.y, p.z);
        assert_relative_eq!(p, q, epsilon = 1e-5);
        assert_eq!(cam.project(&Point3::new(0.0, 0.0, -1.0)), None);
        assert_eq!(cam.project(&Point3::new(Real::NAN, 0.0, 1.0)), None);
        assert_eq!(
            cam.project_to_pixel(&Point3::new(0.0, 0.0, 1.0)),
            Some((320, 240))
        );
        assert_eq!(cam.project_to_pixel(&Point3::new(100.0, 0.0, 1.0)), None);
    }

    #[test]
    fn back_projection_skips_invalid_depth_and_masked_pixels() {
        let cam = Pinhole {
            fx: 2.0,
            fy: 2.0,
            cx: 1.0,
            cy: 0.5,
            width: 3,
            height: 2,
        };
        let depth =
            DepthImage::from_raw(3, 2, vec![1.0, 0.0, Real::NAN, 2.0, 50.0, 0.05]).expect("size");
        let mut rgb = RgbImage::new(3, 2);
        rgb.put(0, 1, [255, 0, 0]);
        let (cloud, px) =
            cam.back_project_depth(&depth, Some(&rgb), DepthRange::default(), |_, _| true);
        assert_eq!(px, vec![0, 3]);
        assert_relative_eq!(cloud.positions[0], Point3::new(-0.5, -0.25, 1.0));
        assert_relative_eq!(cloud.positions[1], Point3::new(-1.0, 0.5, 2.0));
        assert_eq!(cloud.colors[1], [1.0, 0.0, 0.0]);
        let (masked, _) =
            cam.back_project_depth(&depth, None, DepthRange::default(), |u, v| (u, v) != (0, 0));
        assert_eq!(masked.len(), 1);
        assert_eq!(masked.colors[0], [0.5; 3]);
        // Wrong-size depth yields nothing rather than reading out of bounds.
        let small = DepthImage::new(1, 1);
        assert!(
            cam.back_project_depth(&small, None, DepthRange::default(), |_, _| true)
                .0
                .is_empty()
        );
    }
}
