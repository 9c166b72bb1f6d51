//! Convex polyhedra as face lists, clipped by half-spaces: the exact intersection volume of two
//! oriented boxes (clip one box by the six face planes of the other, then sum pyramids).

use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// A convex polyhedron: each face a convex planar polygon (any winding).
#[derive(Clone, Debug, Default)]
pub(crate) struct Polyhedron {
    faces: Vec<Vec<V3>>,
}

impl Polyhedron {
    /// The box `centre + sum_i t_i * half[i] * axes[i]`, `t_i` in [-1, 1].
    pub(crate) fn from_box(centre: V3, axes: [V3; 3], half: [f64; 3]) -> Self {
        let corner = |sx: f64, sy: f64, sz: f64| {
            centre + axes[0] * (sx * half[0]) + axes[1] * (sy * half[1]) + axes[2] * (sz * half[2])
        };
        let mut faces = Vec::with_capacity(6);
        for s in [-1.0, 1.0] {
            faces.push(vec![
                corner(s, -1.0, -1.0),
                corner(s, 1.0, -1.0),
                corner(s, 1.0, 1.0),
                corner(s, -1.0, 1.0),
            ]);
            faces.push(vec![
                corner(-1.0, s, -1.0),
                corner(1.0, s, -1.0),
                corner(1.0, s, 1.0),
                corner(-1.0, s, 1.0),
            ]);
            faces.push(vec![
                corner(-1.0, -1.0, s),
                corner(1.0, -1.0, s),
                corner(1.0, 1.0, s),
                corner(-1.0, 1.0, s),
            ]);
        }
        Self { faces }
    }

    pub(crate) fn is_empty(&self) -> bool {
        self.faces.is_empty()
    }

    /// Keeps the part where `normal . x <= offset`. `eps` is the distance below which a vertex
    /// counts as on the plane.
    pub(crate) fn clip(&self, normal: &V3, offset: f64, eps: f64) -> Self {
        let dists = self.faces.iter().flatten().map(|v| normal.dot(v) - offset);
        let (lo, hi) = dists.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), d| {
            (lo.min(d), hi.max(d))
        });
        if hi <= eps {
            // Nothing outside (a face may lie on the plane): unchanged.
            return self.clone();
        }
        if lo >= -eps {
            // Nothing strictly inside: at most a flat piece of zero volume.
            return Self::default();
        }
        let mut faces = Vec::with_capacity(self.faces.len() + 1);
        let mut cap: Vec<V3> = Vec::new();
        for face in &self.faces {
            let m = face.len();
            let mut out = Vec::with_capacity(m + 1);
            for i in 0..m {
                let cur = face[i];
                let nxt = face[(i + 1) % m];
                let dc = normal.dot(&cur) - offset;
                let dn = normal.dot(&nxt) - offset;
                if dc <= eps {
                    out.push(cur);
                    if dc >= -eps {
                        cap.push(cur);
                    }
                }
                if (dc < -eps && dn > eps) || (dc > eps && dn < -eps) {
                    let p = cur + (nxt - cur) * (dc / (dc - dn));
                    out.push(p);
                    cap.push(p);
                }
            }
            if out.len() >= 3 {
                faces.push(out);
            }
        }
        if faces.is_empty() {
            return Self::default();
        }
        if let Some(cap_face) = convex_polygon(cap, normal, eps) {
            faces.push(cap_face);
        }
        Self { faces }
    }

    /// Volume by pyramids from the vertex mean (inside a convex body, so every pyramid counts
    /// positive whatever the face winding).
    pub(crate) fn volume(&self) -> f64 {
        let (sum, n) = self
            .faces
            .iter()
            .flatten()
            .fold((V3::zeros(), 0usize), |(s, n), v| (s + v, n + 1));
        if n == 0 {
            return 0.0;
        }
        let r = sum / n as f64;
        let mut vol = 0.0;
        for f in &self.faces {
            for i in 1..f.len().saturating_sub(1) {
                let a = f[0] - r;
                let b = f[i] - r;
                let c = f[i + 1] - r;
                vol += a.dot(&b.cross(&c)).abs();
            }
        }
        vol / 6.0
    }
}

/// Orders points lying on a plane of normal `normal` into a convex polygon (duplicates
/// removed); `None` when fewer than three distinct points remain.
fn convex_polygon(mut pts: Vec<V3>, normal: &V3, eps: f64) -> Option<Vec<V3>> {
    let mut uniq: Vec<V3> = Vec::with_capacity(pts.len());
    for p in pts.drain(..) {
        if !uniq.iter().any(|q| (q - p).norm() <= eps * 10.0) {
            uniq.push(p);
        }
    }
    if uniq.len() < 3 {
        return None;
    }
    let centre = uniq.iter().fold(V3::zeros(), |s, p| s + p) / uniq.len() as f64;
    let n = normal.normalize();
    let helper = if n.x.abs() < 0.9 { V3::x() } else { V3::y() };
    let u = n.cross(&helper).normalize();
    let v = n.cross(&u);
    uniq.sort_by(|a, b| {
        let da = a - centre;
        let db = b - centre;
        da.dot(&v)
            .atan2(da.dot(&u))
            .total_cmp(&db.dot(&v).atan2(db.dot(&u)))
    });
    Some(uniq)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_cube() -> Polyhedron {
        Polyhedron::from_box(V3::zeros(), [V3::x(), V3::y(), V3::z()], [0.5; 3])
    }

    #[test]
    fn cube_volume_and_clips() {
        let c = unit_cube();
        assert!((c.volume() - 1.0).abs() < 1e-12);
        // Half-space x <= 0 keeps half.
        let h = c.clip(&V3::x(), 0.0, 1e-12);
        assert!((h.volume() - 0.5).abs() < 1e-12);
        // Corner cut x + y + z <= -0.5 + 1 (through three neighbours of a corner) keeps 1/6.
        let n = V3::new(1.0, 1.0, 1.0);
        let t = c.clip(&n, -0.5, 1e-12);
        assert!((t.volume() - 1.0 / 6.0).abs() < 1e-12, "{}", t.volume());
        // A plane missing the cube keeps all or nothing.
        assert!((c.clip(&V3::x(), 2.0, 1e-12).volume() - 1.0).abs() < 1e-12);
        assert!(c.clip(&V3::x(), -2.0, 1e-12).is_empty());
        // Clipping exactly at a face keeps the cube.
        assert!((c.clip(&V3::x(), 0.5, 1e-12).volume() - 1.0).abs() < 1e-12);
    }
}
