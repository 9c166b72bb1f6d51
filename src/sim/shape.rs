//! Primitive shapes and procedural materials of synthetic homes: the serialisable description
//! (`scene.json`) and its conversion to parry3d shapes for ray casts and contact tests.
//! Textures are pure functions of the surface point, so every view of a surface agrees.

use crate::geometry::math::{Iso3, Real, UnitQuat, Vec3};
use parry3d::shape::{Ball, Capsule, Cone, Cuboid, Cylinder, SharedShape};
use serde::{Deserialize, Serialize};

/// A primitive in its part frame. Round shapes have their axis along the part's z (parry3d's
/// are along y; [`Shape::parry_from_part`] turns one into the other).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum Shape {
    /// Box centred at the origin, half extents in metres.
    Box { half_extents: [Real; 3] },
    /// Cylinder centred at the origin, axis z.
    Cylinder { half_height: Real, radius: Real },
    /// Sphere centred at the origin.
    Sphere { radius: Real },
    /// Capsule centred at the origin, axis z; `half_height` is half the inner segment.
    Capsule { half_height: Real, radius: Real },
    /// Cone centred at the origin (apex at +z), axis z.
    Cone { half_height: Real, radius: Real },
}

impl Shape {
    /// True when every dimension is finite and positive (what the renderer accepts).
    pub fn is_valid(&self) -> bool {
        let dims: &[Real] = match self {
            Shape::Box { half_extents } => half_extents,
            Shape::Cylinder {
                half_height,
                radius,
            }
            | Shape::Capsule {
                half_height,
                radius,
            }
            | Shape::Cone {
                half_height,
                radius,
            } => &[*half_height, *radius],
            Shape::Sphere { radius } => &[*radius],
        };
        dims.iter().all(|d| d.is_finite() && *d > 0.0)
    }

    /// Volume in cubic metres (weights the true centroid of an object).
    pub fn volume(&self) -> Real {
        use std::f32::consts::PI;
        match *self {
            Shape::Box { half_extents: h } => 8.0 * h[0] * h[1] * h[2],
            Shape::Cylinder {
                half_height,
                radius,
            } => PI * radius * radius * 2.0 * half_height,
            Shape::Sphere { radius } => 4.0 / 3.0 * PI * radius.powi(3),
            Shape::Capsule {
                half_height,
                radius,
            } => PI * radius * radius * (2.0 * half_height + 4.0 / 3.0 * radius),
            Shape::Cone {
                half_height,
                radius,
            } => PI * radius * radius * 2.0 * half_height / 3.0,
        }
    }

    /// The rotation from the parry3d shape frame to the part frame (round shapes: y -> z).
    pub fn parry_from_part(&self) -> Iso3 {
        match self {
            Shape::Box { .. } | Shape::Sphere { .. } => Iso3::identity(),
            _ => Iso3::from_parts(
                Default::default(),
                UnitQuat::from_axis_angle(&Vec3::x_axis(), std::f32::consts::FRAC_PI_2),
            ),
        }
    }

    /// The parry3d shape (in the frame `part_from_parry = parry_from_part()`).
    pub fn to_parry(&self) -> ParryShape {
        match *self {
            Shape::Box { half_extents: h } => ParryShape::Cuboid(Cuboid::new(Vec3::from(h))),
            Shape::Cylinder {
                half_height,
                radius,
            } => ParryShape::Cylinder(Cylinder::new(half_height, radius)),
            Shape::Sphere { radius } => ParryShape::Ball(Ball::new(radius)),
            Shape::Capsule {
                half_height,
                radius,
            } => ParryShape::Capsule(Capsule::new_y(half_height, radius)),
            Shape::Cone {
                half_height,
                radius,
            } => ParryShape::Cone(Cone::new(half_height, radius)),
        }
    }
}

/// The concrete parry3d shapes we use, kept as an enum so the renderer's inner loop calls
/// each shape's ray cast without dynamic dispatch.
#[derive(Clone, Copy, Debug)]
pub enum ParryShape {
    Cuboid(Cuboid),
    Cylinder(Cylinder),
    Ball(Ball),
    Capsule(Capsule),
    Cone(Cone),
}

impl ParryShape {
    /// The same shape behind parry3d's shared pointer (for contact queries).
    pub fn shared(&self) -> SharedShape {
        match *self {
            ParryShape::Cuboid(s) => SharedShape::new(s),
            ParryShape::Cylinder(s) => SharedShape::new(s),
            ParryShape::Ball(s) => SharedShape::new(s),
            ParryShape::Capsule(s) => SharedShape::new(s),
            ParryShape::Cone(s) => SharedShape::new(s),
        }
    }

    /// As a parry3d shape trait object.
    pub fn as_dyn(&self) -> &dyn parry3d::shape::Shape {
        match self {
            ParryShape::Cuboid(s) => s,
            ParryShape::Cylinder(s) => s,
            ParryShape::Ball(s) => s,
            ParryShape::Capsule(s) => s,
            ParryShape::Cone(s) => s,
        }
    }
}

/// How a material's two colours are laid out on the surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pattern {
    /// One colour with faint noise.
    Plain,
    Checker,
    Stripes,
    /// Two-octave value noise (blotches).
    Noise,
    /// Wavy grain lines (wood).
    Wood,
    /// Jittered dots on a grid.
    Dots,
    /// Square tiles with grout lines, each tile slightly different.
    Tiles,
}

/// A procedural surface: `base` and `accent` mixed by `pattern` at feature size `scale_m`.
/// `salt` decorrelates the noise of objects that share a pattern.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    pub base: [u8; 3],
    pub accent: [u8; 3],
    pub pattern: Pattern,
    pub scale_m: Real,
    pub salt: u32,
}

impl Material {
    /// Colour (RGB in [0, 255] as floats) at surface coordinates (s, t) in metres.
    pub fn color_at(&self, s: Real, t: Real) -> [Real; 3] {
        let inv = 1.0 / self.scale_m.max(1e-4);
        let (x, y) = (s * inv, t * inv);
        let salt = self.salt;
        let m = match self.pattern {
            Pattern::Plain => 0.15 * value_noise(x * 4.0, y * 4.0, salt),
            Pattern::Checker => {
                let c = ((floor_i(x) + floor_i(y)) & 1) as Real;
                0.85 * c + 0.15 * value_noise(x * 3.0, y * 3.0, salt)
            }
            Pattern::Stripes => {
                let c = if fract(x) < 0.5 { 1.0 } else { 0.0 };
                0.85 * c + 0.15 * value_noise(x * 2.0, y * 2.0, salt)
            }
            Pattern::Noise => {
                let n = 0.65 * value_noise(x, y, salt)
                    + 0.35 * value_noise(x * 2.7, y * 2.7, salt ^ 0x9e37);
                ((n - 0.5) * 2.2 + 0.5).clamp(0.0, 1.0)
            }
            Pattern::Wood => {
                let w = x + 0.6 * value_noise(x * 0.5, y * 0.15, salt);
                let f = fract(w);
                (1.0 - (f * 2.0 - 1.0).abs()).powi(3)
            }
            Pattern::Dots => {
                let (ix, iy) = (floor_i(x), floor_i(y));
                let (cx, cy) = (ix as Real, iy as Real);
                let jx = 0.25 + 0.5 * hash01(ix, iy, salt);
                let jy = 0.25 + 0.5 * hash01(ix, iy, salt ^ 0x51ed);
                let (dx, dy) = (x - cx - jx, y - cy - jy);
                if dx * dx + dy * dy < 0.06 { 1.0 } else { 0.0 }
            }
            Pattern::Tiles => {
                let (fx, fy) = (fract(x), fract(y));
                if fx < 0.05 || fy < 0.05 {
                    1.0
                } else {
                    0.3 * hash01(floor_i(x), floor_i(y), salt)
                }
            }
        };
        let mut out = [0.0; 3];
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.base[k] as Real + (self.accent[k] as Real - self.base[k] as Real) * m;
        }
        out
    }
}

/// `x.floor()` without a libm call (the x86-64 baseline has no rounding instruction); exact
/// for |x| < 2^31, which texture coordinates in metres over millimetres always are.
#[inline]
fn floor_i(x: Real) -> i32 {
    let i = x as i32;
    if (i as Real) > x { i - 1 } else { i }
}

/// The fractional part `x - floor(x)`, in [0, 1).
#[inline]
fn fract(x: Real) -> Real {
    x - floor_i(x) as Real
}

/// Integer hash to [0, 1) (a murmur3-style finaliser; stateless, so textures are pure).
fn hash01(x: i32, y: i32, salt: u32) -> Real {
    let mut h = (x as u32).wrapping_mul(0x8da6_b343)
        ^ (y as u32).wrapping_mul(0xd816_3841)
        ^ salt.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 16;
    h = h.wrapping_mul(0x85eb_ca6b);
    h ^= h >> 13;
    h = h.wrapping_mul(0xc2b2_ae35);
    h ^= h >> 16;
    (h >> 8) as Real * (1.0 / (1u32 << 24) as Real)
}

/// Smoothly interpolated lattice noise in [0, 1].
fn value_noise(x: Real, y: Real, salt: u32) -> Real {
    let (ix, iy) = (floor_i(x), floor_i(y));
    let (fx, fy) = (x - ix as Real, y - iy as Real);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let a = hash01(ix, iy, salt);
    let b = hash01(ix + 1, iy, salt);
    let c = hash01(ix, iy + 1, salt);
    let d = hash01(ix + 1, iy + 1, salt);
    let top = a + (b - a) * sx;
    let bottom = c + (d - c) * sx;
    top + (bottom - top) * sy
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn volumes_and_validity() {
        let b = Shape::Box {
            half_extents: [0.5, 1.0, 0.25],
        };
        assert_relative_eq!(b.volume(), 1.0);
        assert!(b.is_valid());
        assert!(
            !Shape::Sphere { radius: 0.0 }.is_valid(),
            "zero radius must be rejected"
        );
        assert!(
            !Shape::Cylinder {
                half_height: Real::NAN,
                radius: 1.0
            }
            .is_valid()
        );
        let s = Shape::Sphere { radius: 1.0 };
        assert_relative_eq!(s.volume(), 4.18879, epsilon = 1e-4);
    }

    #[test]
    fn round_shapes_stand_on_z() {
        // A cylinder of half height 0.3 must reach z = +-0.3 in the part frame.
        let c = Shape::Cylinder {
            half_height: 0.3,
            radius: 0.1,
        };
        let aabb = c.to_parry().as_dyn().compute_aabb(&c.parry_from_part());
        assert_relative_eq!(aabb.maxs.z, 0.3, epsilon = 1e-5);
        assert_relative_eq!(aabb.maxs.x, 0.1, epsilon = 1e-5);
    }

    #[test]
    fn textures_are_deterministic_and_vary() {
        let m = Material {
            base: [10, 20, 30],
            accent: [200, 210, 220],
            pattern: Pattern::Noise,
            scale_m: 0.05,
            salt: 7,
        };
        assert_eq!(m.color_at(0.123, -0.77), m.color_at(0.123, -0.77));
        let samples: Vec<Real> = (0..50)
            .map(|i| m.color_at(i as Real * 0.013, 0.2)[0])
            .collect();
        let (lo, hi) = samples
            .iter()
            .fold((Real::MAX, Real::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(hi - lo > 60.0, "noise must have contrast, got {lo}..{hi}");
        for p in [
            Pattern::Plain,
            Pattern::Checker,
            Pattern::Stripes,
            Pattern::Wood,
            Pattern::Dots,
            Pattern::Tiles,
        ] {
            let c = Material { pattern: p, ..m }.color_at(-3.3, 1.7);
            assert!(c.iter().all(|v| (10.0..=220.0).contains(v)), "{p:?}: {c:?}");
        }
    }
}
