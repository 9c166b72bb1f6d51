//! Sensor noise of synthetic frames: RealSense-like depth (sigma = k z^2, dropouts, flying
//! pixels at depth edges) and noise on the reported camera pose; plus the per-frame seeded
//! random streams that keep every frame reproducible on its own.

use super::SimError;
use crate::geometry::image::DepthImage;
use crate::geometry::math::{Iso3, Real, UnitQuat, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Which noise kinds a recording applies (`--noise depth,labels,pose`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NoiseSelection {
    pub depth: bool,
    pub labels: bool,
    pub pose: bool,
}

impl NoiseSelection {
    /// No noise at all (exact ground truth).
    pub fn none() -> Self {
        Self::default()
    }

    /// Every noise kind.
    pub fn all() -> Self {
        Self {
            depth: true,
            labels: true,
            pose: true,
        }
    }

    /// Parses a comma list of `depth`, `labels`, `pose`, `all`, `none` (empty = none).
    pub fn parse(spec: &str) -> Result<Self, SimError> {
        let mut s = Self::none();
        for item in spec.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            match item {
                "depth" => s.depth = true,
                "labels" => s.labels = true,
                "pose" => s.pose = true,
                "all" => s = Self::all(),
                "none" => {}
                other => {
                    return Err(SimError::NoiseSpec {
                        item: other.to_string(),
                    });
                }
            }
        }
        Ok(s)
    }
}

/// A random stream for one purpose and frame, independent of every other stream, so frames
/// can be rendered in any order (or alone) and still come out the same.
pub fn stream_rng(seed: u64, stream: u64, index: u64) -> ChaCha8Rng {
    let mut z = seed
        ^ stream.wrapping_mul(0x9e37_79b9_7f4a_7c15)
        ^ index.wrapping_mul(0xd1b5_4a32_d192_ed03);
    // splitmix64 finaliser
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    ChaCha8Rng::seed_from_u64(z ^ (z >> 31))
}

/// A standard normal sample (Box-Muller; `rand_distr` is not a dependency for one function).
pub fn gaussian(rng: &mut ChaCha8Rng) -> Real {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as Real
}

/// Depth-noise parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthNoise {
    /// sigma = k z^2, k in 1/m.
    pub k_per_m: Real,
    pub dropout_rate: Real,
    pub flying_pixel_rate: Real,
}

/// Applies RealSense-like noise in place: flying pixels first (on the far side of a depth
/// edge, a pixel takes a depth between the two sides, as the sensor's window straddles the
/// edge), then Gaussian noise of sigma k z^2, then dropouts to 0.
pub fn apply_depth_noise(depth: &mut DepthImage, noise: &DepthNoise, rng: &mut ChaCha8Rng) {
    let (w, h) = (depth.width as usize, depth.height as usize);
    if depth.data.len() != w * h {
        return;
    }
    if noise.flying_pixel_rate > 0.0 {
        let clean = depth.data.clone();
        for v in 0..h {
            for u in 0..w {
                let i = v * w + u;
                let z = clean[i];
                if z <= 0.0 {
                    continue;
                }
                let mut near = z;
                for (du, dv) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                    let (nu, nv) = (u as i64 + du, v as i64 + dv);
                    if nu < 0 || nv < 0 || nu >= w as i64 || nv >= h as i64 {
                        continue;
                    }
                    let zn = clean[nv as usize * w + nu as usize];
                    if zn > 0.0 && zn < near {
                        near = zn;
                    }
                }
                if z - near > 0.05 + 0.02 * z && rng.random_bool(noise.flying_pixel_rate as f64) {
                    let t: Real = rng.random_range(0.15..0.85);
                    depth.data[i] = near + (z - near) * t;
                }
            }
        }
    }
    for d in depth.data.iter_mut() {
        if *d <= 0.0 {
            continue;
        }
        if noise.k_per_m > 0.0 {
            *d = (*d + noise.k_per_m * *d * *d * gaussian(rng)).max(0.0);
        }
        if noise.dropout_rate > 0.0 && rng.random_bool(noise.dropout_rate as f64) {
            *d = 0.0;
        }
    }
}

/// The reported pose: the true one moved by Gaussian noise, `trans_m` per axis of position
/// and `rot_rad` per axis of a small rotation applied in the body frame.
pub fn perturb_pose(pose: &Iso3, trans_m: Real, rot_rad: Real, rng: &mut ChaCha8Rng) -> Iso3 {
    let dt = Vec3::new(gaussian(rng), gaussian(rng), gaussian(rng)) * trans_m;
    let dr = Vec3::new(gaussian(rng), gaussian(rng), gaussian(rng)) * rot_rad;
    let mut out = *pose * Iso3::from_parts(Default::default(), UnitQuat::from_scaled_axis(dr));
    out.translation.vector += dt;
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_noise_lists() -> Result<(), SimError> {
        assert_eq!(NoiseSelection::parse("")?, NoiseSelection::none());
        assert_eq!(NoiseSelection::parse("all")?, NoiseSelection::all());
        let s = NoiseSelection::parse("depth, pose")?;
        assert!(s.depth && s.pose && !s.labels);
        assert!(matches!(
            NoiseSelection::parse("depth,colour"),
            Err(SimError::NoiseSpec { item }) if item == "colour"
        ));
        Ok(())
    }

    #[test]
    fn depth_noise_has_the_stated_statistics() {
        let mut rng = stream_rng(1, 2, 3);
        let n = 200 * 200;
        let mut d = DepthImage::from_raw(200, 200, vec![2.0; n]).expect("size");
        let noise = DepthNoise {
            k_per_m: 0.0012,
            dropout_rate: 0.01,
            flying_pixel_rate: 0.0,
        };
        apply_depth_noise(&mut d, &noise, &mut rng);
        let valid: Vec<Real> = d.data.iter().copied().filter(|&z| z > 0.0).collect();
        let dropped = n - valid.len();
        assert!((250..550).contains(&dropped), "{dropped} dropouts of {n}");
        let mean = valid.iter().sum::<Real>() / valid.len() as Real;
        let sd =
            (valid.iter().map(|z| (z - mean).powi(2)).sum::<Real>() / valid.len() as Real).sqrt();
        assert!((mean - 2.0).abs() < 1e-3, "{mean}");
        assert!(
            (sd - 0.0048).abs() < 0.0003,
            "sigma {sd} (expected 0.0012 * 4)"
        );
    }

    #[test]
    fn flying_pixels_sit_between_the_sides_of_an_edge() {
        let mut rng = stream_rng(5, 0, 0);
        // Left half at 1 m, right half at 3 m.
        let data: Vec<Real> = (0..100)
            .map(|i| if i % 10 < 5 { 1.0 } else { 3.0 })
            .collect();
        let mut d = DepthImage::from_raw(10, 10, data).expect("size");
        let noise = DepthNoise {
            k_per_m: 0.0,
            dropout_rate: 0.0,
            flying_pixel_rate: 1.0,
        };
        apply_depth_noise(&mut d, &noise, &mut rng);
        for v in 0..10 {
            assert_eq!(d.data[v * 10 + 4], 1.0, "the near side stays");
            let z = d.data[v * 10 + 5];
            assert!(z > 1.2 && z < 2.8, "flying pixel at {z}");
            assert_eq!(d.data[v * 10 + 6], 3.0);
        }
    }

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: u64 = stream_rng(1, 2, 3).random();
        assert_eq!(a, stream_rng(1, 2, 3).random::<u64>());
        assert_ne!(a, stream_rng(1, 2, 4).random::<u64>());
        assert_ne!(a, stream_rng(1, 3, 3).random::<u64>());
        let p = Iso3::translation(1.0, 2.0, 3.0);
        let q = perturb_pose(&p, 0.01, 0.01, &mut stream_rng(0, 0, 0));
        let dist = (q.translation.vector - p.translation.vector).norm();
        assert!(dist > 0.0 && dist < 0.08, "{dist}");
        assert_eq!(perturb_pose(&p, 0.0, 0.0, &mut stream_rng(0, 0, 0)), p);
    }
}
