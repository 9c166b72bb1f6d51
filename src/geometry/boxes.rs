//! Axis-aligned and oriented bounding boxes and their 3D IoU: association only scores objects
//! whose boxes overlap, and the scene graph reasons on footprints and containment.
//!
//! AABB IoU is exact in closed form; OBB IoU is exact too, by clipping one box with the six
//! face planes of the other and summing the pyramids of the resulting convex polyhedron.

use super::clip::Polyhedron;
use super::eigen::Moments;
use super::is_finite_point;
use super::math::{Iso3, Point3, Real, Translation3, UnitQuat, Vec3};
use nalgebra::{Matrix3, Rotation3, Vector3};

/// An axis-aligned box. Invariant: `min <= max` on every axis (a box of one point has zero
/// extent).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: Point3,
    pub max: Point3,
}

impl Aabb {
    /// The box spanned by two corners given in any order.
    pub fn new(a: Point3, b: Point3) -> Self {
        Self {
            min: a.inf(&b),
            max: a.sup(&b),
        }
    }

    /// The smallest box holding every finite point; `None` when there is none.
    pub fn from_points(points: &[Point3]) -> Option<Self> {
        let mut it = points.iter().filter(|p| is_finite_point(p));
        let first = *it.next()?;
        Some(it.fold(Self::new(first, first), |b, p| Self {
            min: b.min.inf(p),
            max: b.max.sup(p),
        }))
    }

    pub fn centre(&self) -> Point3 {
        nalgebra::center(&self.min, &self.max)
    }

    /// Edge lengths along x, y, z.
    pub fn extent(&self) -> Vec3 {
        self.max - self.min
    }

    /// Volume, cubic metres (in `f64`: boxes of 1 cm voxels are small).
    pub fn volume(&self) -> f64 {
        let e = self.extent();
        e.x.max(0.0) as f64 * e.y.max(0.0) as f64 * e.z.max(0.0) as f64
    }

    /// True when `p` is inside or on the boundary.
    pub fn contains(&self, p: &Point3) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }

    /// True when the boxes share at least a boundary point.
    pub fn overlaps(&self, other: &Aabb) -> bool {
        (0..3).all(|i| self.min[i] <= other.max[i] && other.min[i] <= self.max[i])
    }

    /// The common box; `None` when the boxes do not touch.
    pub fn intersection(&self, other: &Aabb) -> Option<Aabb> {
        self.overlaps(other).then(|| Aabb {
            min: self.min.sup(&other.min),
            max: self.max.inf(&other.max),
        })
    }

    /// The smallest box holding both.
    pub fn union(&self, other: &Aabb) -> Aabb {
        Aabb {
            min: self.min.inf(&other.min),
            max: self.max.sup(&other.max),
        }
    }

    /// The box grown by `margin` metres on every side (shrunk for a negative margin, never
    /// past its centre).
    pub fn expanded(&self, margin: Real) -> Aabb {
        let m = Vec3::repeat(margin);
        let c = self.centre();
        Aabb {
            min: (self.min - m).inf(&c),
            max: (self.max + m).sup(&c),
        }
    }

    /// Volume of the intersection, cubic metres.
    pub fn intersection_volume(&self, other: &Aabb) -> f64 {
        self.intersection(other).map_or(0.0, |b| b.volume())
    }

    /// Intersection over union of the volumes; 0 when the union has no volume.
    pub fn iou(&self, other: &Aabb) -> f64 {
        let inter = self.intersection_volume(other);
        let union = self.volume() + other.volume() - inter;
        if union > 0.0 { inter / union } else { 0.0 }
    }

    /// The eight corners (x varies fastest).
    pub fn corners(&self) -> [Point3; 8] {
        let (a, b) = (self.min, self.max);
        std::array::from_fn(|i| {
            Point3::new(
                if i & 1 == 0 { a.x } else { b.x },
                if i & 2 == 0 { a.y } else { b.y },
                if i & 4 == 0 { a.z } else { b.z },
            )
        })
    }
}

/// An oriented box: `world_from_box` places the box frame (origin at the centre, axes along the
/// edges), `half_extents` are the half edge lengths along the box's x, y, z.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obb {
    pub world_from_box: Iso3,
    pub half_extents: Vec3,
}

impl Obb {
    /// The same box as `aabb`, identity-oriented.
    pub fn from_aabb(aabb: &Aabb) -> Self {
        Self {
            world_from_box: Iso3::from_parts(
                Translation3::from(aabb.centre().coords),
                UnitQuat::identity(),
            ),
            half_extents: aabb.extent() * 0.5,
        }
    }

    /// A box aligned with the principal axes of the finite points (largest spread first),
    /// tight along each axis. `None` when there is no finite point.
    pub fn from_points(points: &[Point3]) -> Option<Self> {
        let first = points.iter().find(|p| is_finite_point(p))?;
        let mut m = Moments::new(first);
        for p in points.iter().filter(|p| is_finite_point(p)) {
            m.add(p);
        }
        let axes = principal_axes(&m.covariance());
        let mean = m.mean();
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for p in points.iter().filter(|p| is_finite_point(p)) {
            let local = axes.transpose() * (p.coords.cast::<f64>() - mean);
            lo = lo.inf(&local);
            hi = hi.sup(&local);
        }
        let centre = mean + axes * ((lo + hi) * 0.5);
        let rot =
            UnitQuat::from_rotation_matrix(&Rotation3::from_matrix_unchecked(axes.cast::<Real>()));
        Some(Self {
            world_from_box: Iso3::from_parts(Translation3::from(centre.cast::<Real>()), rot),
            half_extents: ((hi - lo) * 0.5).cast::<Real>(),
        })
    }

    pub fn centre(&self) -> Point3 {
        Point3::from(self.world_from_box.translation.vector)
    }

    /// Volume, cubic metres.
    pub fn volume(&self) -> f64 {
        let h = self.half_extents.map(|v| v.max(0.0) as f64);
        8.0 * h.x * h.y * h.z
    }

    /// True when `p` is inside or on the boundary.
    pub fn contains(&self, p: &Point3) -> bool {
        let local = self.world_from_box.inverse_transform_point(p);
        (0..3).all(|i| local[i].abs() <= self.half_extents[i])
    }

    /// The eight corners (box x varies fastest).
    pub fn corners(&self) -> [Point3; 8] {
        let h = self.half_extents;
        std::array::from_fn(|i| {
            let local = Point3::new(
                if i & 1 == 0 { -h.x } else { h.x },
                if i & 2 == 0 { -h.y } else { h.y },
                if i & 4 == 0 { -h.z } else { h.z },
            );
            self.world_from_box.transform_point(&local)
        })
    }

    /// The axis-aligned box holding this one.
    pub fn aabb(&self) -> Aabb {
        let c = self.corners();
        let first = Aabb::new(c[0], c[0]);
        c[1..].iter().fold(first, |b, p| Aabb {
            min: b.min.inf(p),
            max: b.max.sup(p),
        })
    }

    /// The box moved by `target_from_world`.
    pub fn transformed(&self, target_from_world: &Iso3) -> Self {
        Self {
            world_from_box: target_from_world * self.world_from_box,
            half_extents: self.half_extents,
        }
    }

    fn polyhedron(&self) -> (Polyhedron, [Vector3<f64>; 3], Vector3<f64>, [f64; 3]) {
        // Rotation in f64 from the (renormalised) quaternion, so both boxes' axes are
        // orthonormal to f64 precision and the volume is symmetric in its arguments.
        let q = self.world_from_box.rotation.cast::<f64>();
        let q = nalgebra::UnitQuaternion::new_normalize(*q.quaternion());
        let r = q.to_rotation_matrix();
        let m = r.matrix();
        let axes = [
            m.column(0).into_owned(),
            m.column(1).into_owned(),
            m.column(2).into_owned(),
        ];
        let c = self.world_from_box.translation.vector.cast::<f64>();
        let h = [
            self.half_extents.x.max(0.0) as f64,
            self.half_extents.y.max(0.0) as f64,
            self.half_extents.z.max(0.0) as f64,
        ];
        (Polyhedron::from_box(c, axes, h), axes, c, h)
    }

    /// Exact volume of the intersection, cubic metres.
    pub fn intersection_volume(&self, other: &Obb) -> f64 {
        if self.volume() <= 0.0 || other.volume() <= 0.0 {
            return 0.0;
        }
        // Quick reject: bounding spheres apart.
        let r1 = self.half_extents.norm() as f64;
        let r2 = other.half_extents.norm() as f64;
        if (self.centre() - other.centre()).norm() as f64 > r1 + r2 {
            return 0.0;
        }
        let (mut poly, _, _, _) = self.polyhedron();
        let (_, axes, c, h) = other.polyhedron();
        let scale = r1.max(r2).max(1e-30);
        let eps = scale * 1e-12;
        for (a, hh) in axes.iter().zip(h) {
            let d = a.dot(&c);
            poly = poly.clip(a, d + hh, eps);
            poly = poly.clip(&-a, -d + hh, eps);
            if poly.is_empty() {
                return 0.0;
            }
        }
        poly.volume()
    }

    /// Intersection over union of the volumes; 0 when the union has no volume.
    pub fn iou(&self, other: &Obb) -> f64 {
        let inter = self.intersection_volume(other);
        let union = self.volume() + other.volume() - inter;
        if union > 0.0 {
            (inter / union).clamp(0.0, 1.0)
        } else {
            0.0
        }
    }
}

/// Eigenvectors of a covariance as a right-handed rotation, columns by decreasing eigenvalue,
/// each signed so its largest component is positive (deterministic for the same input).
fn principal_axes(cov: &Matrix3<f64>) -> Matrix3<f64> {
    let e = nalgebra::SymmetricEigen::new(*cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| e.eigenvalues[b].total_cmp(&e.eigenvalues[a]));
    let mut cols: Vec<Vector3<f64>> = order
        .iter()
        .map(|&i| {
            let v = e.eigenvectors.column(i).into_owned();
            let imax = v.iamax();
            if v[imax] < 0.0 { -v } else { v }
        })
        .collect();
    if cols.iter().any(|c| !c.iter().all(|x| x.is_finite())) {
        return Matrix3::identity();
    }
    cols[2] = cols[0].cross(&cols[1]);
    Matrix3::from_columns(&cols)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn cube(c: [Real; 3], side: Real) -> Aabb {
        let h = Vec3::repeat(side / 2.0);
        let c = Point3::from(c);
        Aabb::new(c - h, c + h)
    }

    #[test]
    fn aabb_known_answers() {
        let a = cube([0.0, 0.0, 0.0], 1.0);
        assert!((a.iou(&a) - 1.0).abs() < 1e-12);
        let b = cube([0.5, 0.0, 0.0], 1.0);
        assert!((a.iou(&b) - 1.0 / 3.0).abs() < 1e-7);
        let inner = cube([0.0, 0.0, 0.0], 0.5);
        assert!((a.iou(&inner) - 0.125).abs() < 1e-12);
        let far = cube([3.0, 0.0, 0.0], 1.0);
        assert_eq!(a.iou(&far), 0.0);
        assert!(a.intersection(&far).is_none());
        // Touching faces overlap with zero volume.
        let touching = cube([1.0, 0.0, 0.0], 1.0);
        assert!(a.overlaps(&touching));
        assert_eq!(a.iou(&touching), 0.0);
        // Degenerate boxes: a point box has no volume, IoU 0, no NaN.
        let p = Aabb::new(Point3::origin(), Point3::origin());
        assert_eq!(p.iou(&p), 0.0);
        assert_eq!(a.union(&far).extent(), Vec3::new(4.0, 1.0, 1.0));
        assert!(a.contains(&Point3::new(0.5, 0.5, -0.5)));
        assert!(!a.contains(&Point3::new(0.51, 0.0, 0.0)));
        assert_eq!(a.expanded(0.25).extent(), Vec3::repeat(1.5));
        assert_eq!(a.expanded(-5.0).volume(), 0.0);
        assert_eq!(a.corners()[7], Point3::new(0.5, 0.5, 0.5));
    }

    #[test]
    fn aabb_from_points_skips_nan() {
        let pts = [
            Point3::new(1.0, -1.0, 0.0),
            Point3::new(f32::NAN, 5.0, 5.0),
            Point3::new(-1.0, 2.0, 3.0),
        ];
        let b = Aabb::from_points(&pts).expect("finite points");
        assert_eq!(b.min, Point3::new(-1.0, -1.0, 0.0));
        assert_eq!(b.max, Point3::new(1.0, 2.0, 3.0));
        assert!(Aabb::from_points(&[]).is_none());
        assert!(Aabb::from_points(&[Point3::new(f32::NAN, 0.0, 0.0)]).is_none());
    }

    #[test]
    fn obb_iou_known_answers() {
        let a = Obb::from_aabb(&cube([0.0, 0.0, 0.0], 1.0));
        assert!((a.iou(&a) - 1.0).abs() < 1e-9);
        // Axis-aligned OBBs agree with the AABB formula.
        let b = Obb::from_aabb(&cube([0.5, 0.2, 0.0], 1.0));
        let exact = cube([0.0, 0.0, 0.0], 1.0).iou(&cube([0.5, 0.2, 0.0], 1.0));
        assert!((a.iou(&b) - exact).abs() < 1e-7);
        // A unit cube and itself turned 45 degrees about z meet in a regular octagon prism of
        // area 2 (sqrt 2 - 1): IoU = sqrt(2) / 2.
        let mut r = a;
        r.world_from_box.rotation =
            UnitQuat::from_axis_angle(&Vec3::z_axis(), 0.25 * std::f32::consts::PI);
        assert!(
            (a.iou(&r) - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-6,
            "{}",
            a.iou(&r)
        );
        assert!((a.intersection_volume(&r) - 2.0 * (2f64.sqrt() - 1.0)).abs() < 1e-6);
        // Disjoint, contained, and degenerate.
        let far = Obb::from_aabb(&cube([5.0, 0.0, 0.0], 1.0));
        assert_eq!(a.iou(&far), 0.0);
        let inner = Obb::from_aabb(&cube([0.0, 0.0, 0.0], 0.5))
            .transformed(&Iso3::rotation(Vec3::new(0.3, 0.2, 0.1)));
        assert!((a.iou(&inner) - 0.125).abs() < 1e-6);
        let flat = Obb {
            half_extents: Vec3::new(0.5, 0.5, 0.0),
            ..a
        };
        assert_eq!(a.iou(&flat), 0.0);
    }

    #[test]
    fn obb_iou_matches_monte_carlo() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..5 {
            let mk = |rng: &mut ChaCha8Rng| Obb {
                world_from_box: Iso3::new(
                    Vec3::new(
                        rng.random_range(-0.3..0.3),
                        rng.random_range(-0.3..0.3),
                        0.0,
                    ),
                    Vec3::new(
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                    ),
                ),
                half_extents: Vec3::new(
                    rng.random_range(0.2..0.6),
                    rng.random_range(0.2..0.6),
                    rng.random_range(0.2..0.6),
                ),
            };
            let (a, b) = (mk(&mut rng), mk(&mut rng));
            let exact = a.intersection_volume(&b);
            assert!(
                (exact - b.intersection_volume(&a)).abs() < 1e-9,
                "{exact} {} {a:?} {b:?}",
                b.intersection_volume(&a)
            );
            let hull = a.aabb().union(&b.aabb());
            let n = 200_000;
            let mut hits = 0;
            for _ in 0..n {
                let p = Point3::new(
                    rng.random_range(hull.min.x..hull.max.x),
                    rng.random_range(hull.min.y..hull.max.y),
                    rng.random_range(hull.min.z..hull.max.z),
                );
                if a.contains(&p) && b.contains(&p) {
                    hits += 1;
                }
            }
            let mc = hits as f64 / n as f64 * hull.volume();
            let sigma = (hull.volume() * exact).sqrt() / (n as f64).sqrt();
            assert!(
                (mc - exact).abs() < 5.0 * sigma + 1e-4,
                "mc {mc} exact {exact}"
            );
        }
    }

    #[test]
    fn obb_from_points_recovers_a_rotated_box() {
        // Points on a grid filling a 0.4 x 0.2 x 0.1 box, rotated and moved.
        let pose = Iso3::new(Vec3::new(1.0, 2.0, 0.5), Vec3::new(0.0, 0.0, 0.6));
        let mut pts = Vec::new();
        for i in 0..=20 {
            for j in 0..=10 {
                for k in 0..=5 {
                    let local = Point3::new(
                        i as Real * 0.02 - 0.2,
                        j as Real * 0.02 - 0.1,
                        k as Real * 0.02 - 0.05,
                    );
                    pts.push(pose.transform_point(&local));
                }
            }
        }
        let obb = Obb::from_points(&pts).expect("points");
        let h = obb.half_extents;
        assert!((h - Vec3::new(0.2, 0.1, 0.05)).norm() < 1e-4, "{h}");
        assert!((obb.centre() - Point3::new(1.0, 2.0, 0.5)).norm() < 1e-4);
        assert!(pts.iter().all(|p| obb.expanded_contains(p, 1e-4)));
        let truth = Obb {
            world_from_box: pose,
            half_extents: Vec3::new(0.2, 0.1, 0.05),
        };
        assert!(obb.iou(&truth) > 0.999);
        // One point: a zero box at the point; no point: none.
        let one = Obb::from_points(&[Point3::new(1.0, 1.0, 1.0)]).expect("one");
        assert_eq!(one.volume(), 0.0);
        assert!(Obb::from_points(&[]).is_none());
    }

    impl Obb {
        fn expanded_contains(&self, p: &Point3, margin: Real) -> bool {
            let local = self.world_from_box.inverse_transform_point(p);
            (0..3).all(|i| local[i].abs() <= self.half_extents[i] + margin)
        }
    }
}
