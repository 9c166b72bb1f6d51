//! Where the keyframes of a build saw through space: a coarse copy of each keyframe's depth,
//! kept while the builder runs, so the merge pass can tell a gap between two pieces that
//! nobody could see into (one object, partly hidden) from a gap the views looked through
//! (two objects with air between them).
//!
//! Each keyframe keeps its depth pooled to blocks of `pool` x `pool` pixels, taking the
//! *nearest* depth of each block and marking a block with any invalid pixel unknown: a point
//! counts as seen free only when every ray of its block passed beyond it, so pooling can
//! only make the test more cautious. A 640 x 480 keyframe pooled by 4 keeps 77 KB.

use crate::geometry::camera::Pinhole;
use crate::geometry::image::DepthImage;
use crate::geometry::math::{Iso3, Point3, Real};

/// One keyframe's pooled depth and where it looked from.
#[derive(Clone, Debug)]
struct PooledView {
    camera: Pinhole,
    camera_from_map: Iso3,
    /// Blocks per row and column.
    cols: u32,
    rows: u32,
    /// Nearest valid depth of each block, metres; NaN where any pixel of the block was
    /// invalid or outside the depth range (nothing known there).
    nearest: Vec<Real>,
}

/// The pooled depth of every keyframe integrated so far.
#[derive(Clone, Debug, Default)]
pub struct FreeSpace {
    pool: u32,
    depth_min_m: Real,
    depth_max_m: Real,
    views: Vec<PooledView>,
}

impl FreeSpace {
    /// Keeps depth pooled by `pool` pixels (at least 1), trusting depth in
    /// `[depth_min_m, depth_max_m]` only.
    pub fn new(pool: u32, depth_min_m: Real, depth_max_m: Real) -> Self {
        Self {
            pool: pool.max(1),
            depth_min_m,
            depth_max_m,
            views: Vec::new(),
        }
    }

    /// Number of keyframes kept.
    pub fn len(&self) -> usize {
        self.views.len()
    }

    /// True before the first keyframe.
    pub fn is_empty(&self) -> bool {
        self.views.is_empty()
    }

    /// Keeps one keyframe. A depth image whose size is not the camera's is skipped: its pixels
    /// cannot be placed (the input layer rejects such frames before mapping).
    pub fn add(&mut self, camera: &Pinhole, map_from_camera: &Iso3, depth: &DepthImage) {
        if depth.width != camera.width || depth.height != camera.height || self.pool == 0 {
            return;
        }
        let p = self.pool;
        let (cols, rows) = (depth.width.div_ceil(p), depth.height.div_ceil(p));
        let mut nearest = vec![Real::INFINITY; (cols * rows) as usize];
        for v in 0..depth.height {
            let row = (v / p) * cols;
            for u in 0..depth.width {
                let cell = &mut nearest[(row + u / p) as usize];
                if cell.is_nan() {
                    continue;
                }
                match depth.get(u, v) {
                    Some(z) if z >= self.depth_min_m && z <= self.depth_max_m => {
                        *cell = cell.min(z);
                    }
                    // Too near (something right in front of the lens), too far or missing:
                    // what lies behind this pixel is unknown.
                    _ => *cell = Real::NAN,
                }
            }
        }
        self.views.push(PooledView {
            camera: *camera,
            camera_from_map: map_from_camera.inverse(),
            cols,
            rows,
            nearest,
        });
    }

    /// Whether some keyframe saw through `p`: `p` lies in its image and depth range, and the
    /// nearest surface of its block lies more than `margin_m` beyond it along the axis.
    pub fn seen_free(&self, p: &Point3, margin_m: Real) -> bool {
        self.views.iter().any(|view| {
            let q = view.camera_from_map.transform_point(p);
            if q.z < self.depth_min_m || q.z > self.depth_max_m {
                return false;
            }
            let Some((u, v)) = view.camera.project_to_pixel(&q) else {
                return false;
            };
            let (c, r) = (u / self.pool, v / self.pool);
            if c >= view.cols || r >= view.rows {
                return false;
            }
            let d = view.nearest[(r * view.cols + c) as usize];
            d.is_finite() && d > q.z + margin_m
        })
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::geometry::math::Vec3;

    /// An 80 x 60 camera with a 100 px focal length (the column rule's tests use it too).
    pub(crate) fn camera() -> Pinhole {
        Pinhole {
            fx: 100.0,
            fy: 100.0,
            cx: 39.5,
            cy: 29.5,
            width: 80,
            height: 60,
        }
    }

    /// A camera at the origin looking along +z at a wall `wall_m` away, with a post 1 m away
    /// over the pixel columns `post` (all rows).
    fn wall_view(wall_m: Real, post: std::ops::Range<u32>) -> DepthImage {
        let mut d = DepthImage::new(80, 60);
        for v in 0..60 {
            for u in 0..80 {
                d.data[(v * 80 + u) as usize] = if post.contains(&u) { 1.0 } else { wall_m };
            }
        }
        d
    }

    #[test]
    fn a_point_in_front_of_the_seen_surface_is_free_and_one_behind_it_is_not() {
        let mut fs = FreeSpace::new(4, 0.3, 6.0);
        fs.add(&camera(), &Iso3::identity(), &wall_view(3.0, 0..0));
        assert!(fs.seen_free(&Point3::new(0.0, 0.0, 2.0), 0.03));
        assert!(
            !fs.seen_free(&Point3::new(0.0, 0.0, 2.99), 0.03),
            "within the margin"
        );
        assert!(
            !fs.seen_free(&Point3::new(0.0, 0.0, 3.5), 0.03),
            "behind the wall"
        );
        assert!(
            !fs.seen_free(&Point3::new(5.0, 0.0, 2.0), 0.03),
            "outside the image"
        );
        assert!(
            !fs.seen_free(&Point3::new(0.0, 0.0, 0.1), 0.03),
            "nearer than the range"
        );
    }

    #[test]
    fn pooling_keeps_the_nearest_surface_and_invalid_pixels_know_nothing() {
        // A post 1 m away over pixel columns 40..42: a point 2 m away right beside it (pixel
        // column 43, same 4-pixel block) is hidden by the pooled post, although its own ray
        // saw the wall at 3 m.
        let mut fs = FreeSpace::new(4, 0.3, 6.0);
        fs.add(&camera(), &Iso3::identity(), &wall_view(3.0, 40..42));
        let beside = Point3::new((43.0 - 39.5) / 100.0 * 2.0, 0.0, 2.0);
        assert!(!fs.seen_free(&beside, 0.03));
        let unpooled = {
            let mut f = FreeSpace::new(1, 0.3, 6.0);
            f.add(&camera(), &Iso3::identity(), &wall_view(3.0, 40..42));
            f
        };
        assert!(unpooled.seen_free(&beside, 0.03));
        // A pixel with no depth makes its block unknown.
        let mut holes = wall_view(3.0, 0..0);
        holes.data[30 * 80 + 40] = Real::NAN;
        let mut f = FreeSpace::new(4, 0.3, 6.0);
        f.add(&camera(), &Iso3::identity(), &holes);
        let centre = Point3::new(
            (40.0 - 39.5) / 100.0 * 2.0,
            (30.0 - 29.5) / 100.0 * 2.0,
            2.0,
        );
        assert!(!f.seen_free(&centre, 0.03));
        assert!(f.seen_free(&Point3::new(-0.5, 0.0, 2.0), 0.03));
    }

    #[test]
    fn any_view_that_saw_through_the_point_is_enough() {
        let mut fs = FreeSpace::new(2, 0.3, 6.0);
        // The first view sees a post in front of the point, the second, moved 0.5 m to the
        // side and looking the same way, sees the wall behind it.
        fs.add(&camera(), &Iso3::identity(), &wall_view(3.0, 0..80));
        let p = Point3::new(0.0, 0.0, 2.0);
        assert!(!fs.seen_free(&p, 0.03));
        let shifted = Iso3::translation(-0.5, 0.0, 0.0);
        fs.add(&camera(), &shifted, &wall_view(3.0, 0..0));
        assert_eq!(fs.len(), 2);
        assert!(fs.seen_free(&p, 0.03));
        // The point seen from the shifted camera lies 0.5 m to its right, inside its image.
        let q = shifted.inverse().transform_point(&p);
        assert!((q.coords - Vec3::new(0.5, 0.0, 2.0)).norm() < 1e-5);
    }
}
