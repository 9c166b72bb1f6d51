//! Covariance of a point neighbourhood and the eigenvector of its smallest eigenvalue (the
//! surface normal), in closed form: the robust symmetric 3x3 solver of D. Eberly ("A Robust
//! Eigensolver for 3x3 Symmetric Matrices", Geometric Tools), which is also Open3D's fast path.

use super::math::Point3;
use nalgebra::{Matrix3, Vector3};

/// Accumulates first and second moments about a reference point (the query point), so the
/// covariance suffers no cancellation even far from the origin.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Moments {
    origin: Vector3<f64>,
    n: f64,
    s: [f64; 3],
    ss: [f64; 6],
}

impl Moments {
    pub(crate) fn new(origin: &Point3) -> Self {
        Self {
            origin: origin.coords.cast::<f64>(),
            n: 0.0,
            s: [0.0; 3],
            ss: [0.0; 6],
        }
    }

    #[inline]
    pub(crate) fn add(&mut self, p: &Point3) {
        let x = p.x as f64 - self.origin.x;
        let y = p.y as f64 - self.origin.y;
        let z = p.z as f64 - self.origin.z;
        self.n += 1.0;
        self.s[0] += x;
        self.s[1] += y;
        self.s[2] += z;
        self.ss[0] += x * x;
        self.ss[1] += x * y;
        self.ss[2] += x * z;
        self.ss[3] += y * y;
        self.ss[4] += y * z;
        self.ss[5] += z * z;
    }

    pub(crate) fn count(&self) -> usize {
        self.n as usize
    }

    /// Mean of the added points (the origin when none was added).
    pub(crate) fn mean(&self) -> Vector3<f64> {
        if self.n == 0.0 {
            return self.origin;
        }
        self.origin + Vector3::new(self.s[0], self.s[1], self.s[2]) / self.n
    }

    /// Population covariance (divided by n, as Open3D); zero when no point was added.
    pub(crate) fn covariance(&self) -> Matrix3<f64> {
        if self.n == 0.0 {
            return Matrix3::zeros();
        }
        let n = self.n;
        let m = [self.s[0] / n, self.s[1] / n, self.s[2] / n];
        let c00 = self.ss[0] / n - m[0] * m[0];
        let c01 = self.ss[1] / n - m[0] * m[1];
        let c02 = self.ss[2] / n - m[0] * m[2];
        let c11 = self.ss[3] / n - m[1] * m[1];
        let c12 = self.ss[4] / n - m[1] * m[2];
        let c22 = self.ss[5] / n - m[2] * m[2];
        Matrix3::new(c00, c01, c02, c01, c11, c12, c02, c12, c22)
    }
}

/// Unit eigenvector of the smallest eigenvalue of a symmetric positive semi-definite matrix.
/// `None` for the zero matrix or non-finite input (no direction is preferred).
pub(crate) fn smallest_eigenvector(cov: &Matrix3<f64>) -> Option<Vector3<f64>> {
    if cov.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let max_coeff = cov.max();
    if max_coeff <= 0.0 {
        return None;
    }
    // Scale to avoid overflow/underflow in the cubic's coefficients.
    let a = cov / max_coeff;
    let off = a[(0, 1)] * a[(0, 1)] + a[(0, 2)] * a[(0, 2)] + a[(1, 2)] * a[(1, 2)];
    if off <= 0.0 {
        // Diagonal: the axis of the smallest diagonal entry, the first one on ties. (Open3D
        // falls back to z on any tie, which for a line along z is its largest direction.)
        let d = [a[(0, 0)], a[(1, 1)], a[(2, 2)]];
        let v = if d[0] <= d[1] && d[0] <= d[2] {
            Vector3::x()
        } else if d[1] <= d[2] {
            Vector3::y()
        } else {
            Vector3::z()
        };
        return Some(v);
    }
    let q = (a[(0, 0)] + a[(1, 1)] + a[(2, 2)]) / 3.0;
    let b00 = a[(0, 0)] - q;
    let b11 = a[(1, 1)] - q;
    let b22 = a[(2, 2)] - q;
    let p = ((b00 * b00 + b11 * b11 + b22 * b22 + off * 2.0) / 6.0).sqrt();
    let c00 = b11 * b22 - a[(1, 2)] * a[(1, 2)];
    let c01 = a[(0, 1)] * b22 - a[(1, 2)] * a[(0, 2)];
    let c02 = a[(0, 1)] * a[(1, 2)] - b11 * a[(0, 2)];
    let det = (b00 * c00 - a[(0, 1)] * c01 + a[(0, 2)] * c02) / (p * p * p);
    let half_det = (det * 0.5).clamp(-1.0, 1.0);
    let angle = half_det.acos() / 3.0;
    const TWO_THIRDS_PI: f64 = 2.094_395_102_393_195_5;
    let beta2 = angle.cos() * 2.0;
    let beta0 = (angle + TWO_THIRDS_PI).cos() * 2.0;
    let beta1 = -(beta0 + beta2);
    let eval = [q + p * beta0, q + p * beta1, q + p * beta2];
    // eval[0] <= eval[1] <= eval[2]. Compute first the eigenvector of the best separated
    // eigenvalue, then the next by an orthogonal-complement solve, then the third by a cross.
    let v = if half_det >= 0.0 {
        let v2 = eigenvector0(&a, eval[2]);
        let v1 = eigenvector1(&a, &v2, eval[1]);
        v1.cross(&v2)
    } else {
        eigenvector0(&a, eval[0])
    };
    let n = v.norm();
    if n.is_finite() && n > 0.0 {
        Some(v / n)
    } else {
        None
    }
}

/// Eigenvector of `eval` when it has multiplicity one: the largest cross product of two rows
/// of `A - eval I`.
fn eigenvector0(a: &Matrix3<f64>, eval: f64) -> Vector3<f64> {
    let r0 = Vector3::new(a[(0, 0)] - eval, a[(0, 1)], a[(0, 2)]);
    let r1 = Vector3::new(a[(0, 1)], a[(1, 1)] - eval, a[(1, 2)]);
    let r2 = Vector3::new(a[(0, 2)], a[(1, 2)], a[(2, 2)] - eval);
    let r0xr1 = r0.cross(&r1);
    let r0xr2 = r0.cross(&r2);
    let r1xr2 = r1.cross(&r2);
    let d0 = r0xr1.norm_squared();
    let d1 = r0xr2.norm_squared();
    let d2 = r1xr2.norm_squared();
    let (best, d) = if d0 >= d1 && d0 >= d2 {
        (r0xr1, d0)
    } else if d1 >= d2 {
        (r0xr2, d1)
    } else {
        (r1xr2, d2)
    };
    if d > 0.0 { best / d.sqrt() } else { best }
}

/// Eigenvector of `eval1` orthogonal to the known unit eigenvector `v0`: solves the 2x2 problem
/// in the plane orthogonal to `v0`.
fn eigenvector1(a: &Matrix3<f64>, v0: &Vector3<f64>, eval1: f64) -> Vector3<f64> {
    let (u, v) = orthogonal_complement(v0);
    let au = a * u;
    let av = a * v;
    let mut m00 = u.dot(&au) - eval1;
    let mut m01 = u.dot(&av);
    let mut m11 = v.dot(&av) - eval1;
    let (abs00, abs01, abs11) = (m00.abs(), m01.abs(), m11.abs());
    if abs00 >= abs11 {
        if abs00.max(abs01) > 0.0 {
            if abs00 >= abs01 {
                m01 /= m00;
                m00 = 1.0 / (1.0 + m01 * m01).sqrt();
                m01 *= m00;
            } else {
                m00 /= m01;
                m01 = 1.0 / (1.0 + m00 * m00).sqrt();
                m00 *= m01;
            }
            u * m01 - v * m00
        } else {
            u
        }
    } else if abs11.max(abs01) > 0.0 {
        if abs11 >= abs01 {
            m01 /= m11;
            m11 = 1.0 / (1.0 + m01 * m01).sqrt();
            m01 *= m11;
        } else {
            m11 /= m01;
            m01 = 1.0 / (1.0 + m11 * m11).sqrt();
            m11 *= m01;
        }
        u * m11 - v * m01
    } else {
        u
    }
}

/// Two unit vectors completing unit `w` to a right-handed orthonormal basis.
fn orthogonal_complement(w: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let u = if w.x.abs() > w.y.abs() {
        let inv = 1.0 / (w.x * w.x + w.z * w.z).sqrt();
        Vector3::new(-w.z * inv, 0.0, w.x * inv)
    } else {
        let inv = 1.0 / (w.y * w.y + w.z * w.z).sqrt();
        Vector3::new(0.0, w.z * inv, -w.y * inv)
    };
    (u, w.cross(&u))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn reference(cov: &Matrix3<f64>) -> (Vector3<f64>, f64) {
        let e = nalgebra::SymmetricEigen::new(*cov);
        let i = e.eigenvalues.imin();
        (e.eigenvectors.column(i).into_owned(), e.eigenvalues[i])
    }

    #[test]
    fn agrees_with_iterative_solver_on_random_matrices() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..2000 {
            let m = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0));
            // A well separated smallest eigenvalue: shift a random SPD matrix.
            let cov = m * m.transpose();
            let (v_ref, l_ref) = reference(&cov);
            let e = nalgebra::SymmetricEigen::new(cov);
            let mut ev: Vec<f64> = e.eigenvalues.iter().copied().collect();
            ev.sort_by(f64::total_cmp);
            if ev[1] - ev[0] < 1e-3 * ev[2] {
                continue;
            }
            let v = smallest_eigenvector(&cov).expect("non-zero");
            assert!((v.norm() - 1.0).abs() < 1e-9);
            assert!(
                v.dot(&v_ref).abs() > 1.0 - 1e-6,
                "{cov} {v} {v_ref} {l_ref}"
            );
        }
    }

    #[test]
    fn planes_and_degenerate_matrices() {
        // Points on the plane z = 0: normal is z.
        let mut m = Moments::new(&Point3::new(10.0, 10.0, 0.0));
        for (x, y) in [(10.0, 10.0), (11.0, 10.0), (10.0, 11.5), (11.0, 11.0)] {
            m.add(&Point3::new(x, y, 0.0));
        }
        let v = smallest_eigenvector(&m.covariance()).expect("plane");
        assert!(v.z.abs() > 1.0 - 1e-12, "{v}");
        assert_eq!(m.count(), 4);
        assert!((m.mean() - Vector3::new(10.5, 10.625, 0.0)).norm() < 1e-12);
        // Tilted plane x + y + z = 0.
        let mut m = Moments::new(&Point3::origin());
        for (x, y) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 2.0), (-1.0, 0.5)] {
            m.add(&Point3::new(x, y, -x - y));
        }
        let v = smallest_eigenvector(&m.covariance()).expect("plane");
        assert!(v.dot(&Vector3::new(1.0, 1.0, 1.0).normalize()).abs() > 1.0 - 1e-9);
        // Zero and NaN matrices prefer no direction; a diagonal one picks its smallest axis.
        assert!(smallest_eigenvector(&Matrix3::zeros()).is_none());
        assert!(smallest_eigenvector(&Matrix3::from_element(f64::NAN)).is_none());
        let d = Matrix3::from_diagonal(&Vector3::new(2.0, 0.5, 1.0));
        assert_eq!(smallest_eigenvector(&d), Some(Vector3::y()));
        // Ties pick the first axis: isotropic gives x, a line along z gives x (not z).
        assert_eq!(
            smallest_eigenvector(&Matrix3::identity()),
            Some(Vector3::x())
        );
        let line = Matrix3::from_diagonal(&Vector3::new(0.0, 0.0, 1.0));
        assert_eq!(smallest_eigenvector(&line), Some(Vector3::x()));
        // Empty moments: zero covariance.
        assert_eq!(
            Moments::new(&Point3::origin()).covariance(),
            Matrix3::zeros()
        );
    }
}
