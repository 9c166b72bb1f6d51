//! The catalogue of small-object classes (shapes and sizes), the classes a detector confuses,
//! and random materials whose colours say nothing about the class.

use super::scene::Part;
use super::shape::{Material, Pattern, Shape};
use crate::geometry::math::{Iso3, Real, Vec3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Small-object classes the generator places (at least 15, as the issue asks).
pub const SMALL_CLASSES: [&str; 16] = [
    "mug", "cup", "apple", "orange", "banana", "book", "keys", "bottle", "can", "bowl", "plate",
    "pen", "box", "phone", "remote", "toy",
];

/// Classes a detector mixes up; label noise swaps a class only within its group.
pub const SIMILAR_CLASSES: [&[&str]; 8] = [
    &["mug", "cup"],
    &["apple", "orange"],
    &["bowl", "plate"],
    &["phone", "remote"],
    &["bottle", "can"],
    &["book", "box"],
    &["pen", "keys"],
    &["table", "cabinet"],
];

/// Another class of the same similarity group, if the class has one.
pub fn confusable(class: &str, rng: &mut ChaCha8Rng) -> Option<&'static str> {
    let group = SIMILAR_CLASSES.iter().find(|g| g.contains(&class))?;
    let others: Vec<&'static str> = group.iter().copied().filter(|c| *c != class).collect();
    (!others.is_empty()).then(|| others[rng.random_range(0..others.len())])
}

/// A palette shared by all classes, so colour does not identify a class.
const PALETTE: [[u8; 3]; 14] = [
    [200, 40, 40],
    [40, 150, 60],
    [40, 70, 190],
    [230, 200, 40],
    [230, 120, 30],
    [140, 60, 170],
    [30, 170, 170],
    [220, 220, 215],
    [60, 60, 65],
    [170, 120, 80],
    [240, 150, 170],
    [120, 180, 60],
    [90, 140, 220],
    [180, 30, 110],
];

/// Two different palette colours.
pub fn palette_pair(rng: &mut ChaCha8Rng) -> ([u8; 3], [u8; 3]) {
    let i = rng.random_range(0..PALETTE.len());
    let j = (i + rng.random_range(1..PALETTE.len())) % PALETTE.len();
    (PALETTE[i], PALETTE[j])
}

/// A random small-object material: two palette colours and a busy pattern.
pub fn random_material(rng: &mut ChaCha8Rng) -> Material {
    let (base, accent) = palette_pair(rng);
    let pattern = match rng.random_range(0..5) {
        0 => Pattern::Checker,
        1 => Pattern::Stripes,
        2 => Pattern::Dots,
        3 => Pattern::Noise,
        _ => Pattern::Tiles,
    };
    Material {
        base,
        accent,
        pattern,
        scale_m: rng.random_range(0.012..0.03),
        salt: rng.random(),
    }
}

fn part(shape: Shape, x: Real, y: Real, z: Real, material: Material) -> Part {
    Part {
        shape,
        pose: Iso3::translation(x, y, z),
        material,
        front: false,
    }
}

fn turned(mut p: Part, axis: Vec3, angle: Real) -> Part {
    p.pose *= Iso3::rotation(axis * angle);
    p
}

fn bx(x: Real, y: Real, z: Real) -> Shape {
    Shape::Box {
        half_extents: [x / 2.0, y / 2.0, z / 2.0],
    }
}

fn cyl(radius: Real, height: Real) -> Shape {
    Shape::Cylinder {
        half_height: height / 2.0,
        radius,
    }
}

/// The parts of a small object of `class` in its frame (origin at the bottom centre, z up),
/// with slightly randomised sizes. Unknown classes get `None`.
pub fn build_small(class: &str, rng: &mut ChaCha8Rng) -> Option<Vec<Part>> {
    let s: Real = rng.random_range(0.9..1.12);
    let m = random_material(rng);
    let m2 = random_material(rng);
    let lying = Vec3::y();
    let half_pi = std::f32::consts::FRAC_PI_2;
    let parts = match class {
        "mug" => {
            let (r, h) = (0.042 * s, 0.095 * s);
            vec![
                part(cyl(r, h), 0.0, 0.0, h / 2.0, m),
                part(bx(0.025, 0.012, 0.06 * s), r + 0.0125, 0.0, h / 2.0, m2),
            ]
        }
        "cup" => {
            let (r, h) = (0.036 * s, 0.11 * s);
            vec![part(cyl(r, h), 0.0, 0.0, h / 2.0, m)]
        }
        "apple" | "orange" => {
            let r = if class == "apple" { 0.042 } else { 0.038 } * s;
            vec![
                part(Shape::Sphere { radius: r }, 0.0, 0.0, r, m),
                part(cyl(0.004, 0.02), 0.0, 0.0, 2.0 * r + 0.008, m2),
            ]
        }
        "banana" => {
            let (r, hh) = (0.02 * s, 0.06 * s);
            let a = turned(
                part(
                    Shape::Capsule {
                        half_height: hh,
                        radius: r,
                    },
                    -0.035,
                    0.0,
                    r,
                    m,
                ),
                lying,
                half_pi,
            );
            let b = turned(
                part(
                    Shape::Capsule {
                        half_height: hh,
                        radius: r,
                    },
                    0.035,
                    0.0,
                    r,
                    m,
                ),
                lying,
                half_pi,
            );
            // A shallow V: the two halves turned about z in opposite directions.
            let mut a = a;
            let mut b = b;
            a.pose = Iso3::rotation(Vec3::z() * 0.35) * a.pose;
            b.pose =
                Iso3::translation(0.0, 0.025, 0.0) * Iso3::rotation(Vec3::z() * -0.35) * b.pose;
            vec![a, b]
        }
        "book" => {
            let h = 0.03 * s;
            vec![part(bx(0.16 * s, 0.23 * s, h), 0.0, 0.0, h / 2.0, m)]
        }
        "keys" => vec![
            part(bx(0.085, 0.035, 0.012), 0.0, 0.0, 0.006, m),
            part(cyl(0.02, 0.008), 0.055, 0.0, 0.004, m2),
        ],
        "bottle" => {
            let (r, h) = (0.036 * s, 0.2 * s);
            vec![
                part(cyl(r, h), 0.0, 0.0, h / 2.0, m),
                part(cyl(0.014, 0.07), 0.0, 0.0, h + 0.035, m2),
            ]
        }
        "can" => {
            let h = 0.12 * s;
            vec![part(cyl(0.033 * s, h), 0.0, 0.0, h / 2.0, m)]
        }
        "bowl" => {
            let h = 0.06 * s;
            vec![part(cyl(0.08 * s, h), 0.0, 0.0, h / 2.0, m)]
        }
        "plate" => vec![part(cyl(0.12 * s, 0.02), 0.0, 0.0, 0.01, m)],
        "pen" => {
            let r = 0.007;
            vec![turned(
                part(
                    Shape::Capsule {
                        half_height: 0.07 * s,
                        radius: r,
                    },
                    0.0,
                    0.0,
                    r,
                    m,
                ),
                lying,
                half_pi,
            )]
        }
        "box" => {
            let h = 0.1 * s;
            vec![part(bx(0.16 * s, 0.12 * s, h), 0.0, 0.0, h / 2.0, m)]
        }
        "phone" => vec![part(bx(0.075, 0.155, 0.01), 0.0, 0.0, 0.005, m)],
        "remote" => vec![part(bx(0.05, 0.19, 0.025), 0.0, 0.0, 0.0125, m)],
        "toy" => {
            let h = 0.08 * s;
            vec![
                part(bx(0.07 * s, 0.05 * s, h), 0.0, 0.0, h / 2.0, m),
                part(
                    Shape::Sphere { radius: 0.032 * s },
                    0.0,
                    0.0,
                    h + 0.03 * s,
                    m2,
                ),
            ]
        }
        _ => return None,
    };
    Some(parts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scene::{Object, ObjectKind, Relation};
    use rand::SeedableRng;

    #[test]
    fn every_class_builds_and_rests_on_z0() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for class in SMALL_CLASSES {
            let parts = build_small(class, &mut rng).expect("known class");
            let o = Object {
                id: 1,
                class: class.into(),
                kind: ObjectKind::Small,
                pose: Iso3::identity(),
                parts,
                parent: None,
                relation: Some(Relation::On),
                hidden: false,
                visible: true,
                front: None,
                surfaces: vec![],
            };
            let (lo, hi) = o.aabb();
            assert!(lo.z.abs() < 1e-4, "{class} bottom at {}", lo.z);
            assert!(hi.z > 0.005 && hi.z < 0.35, "{class} top at {}", hi.z);
            assert!(
                (hi.x - lo.x) < 0.3 && (hi.y - lo.y) < 0.3,
                "{class} too wide"
            );
        }
        assert!(build_small("sofa", &mut rng).is_none());
    }

    #[test]
    fn confusion_stays_in_group() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        assert_eq!(confusable("mug", &mut rng), Some("cup"));
        assert_eq!(confusable("banana", &mut rng), None);
    }
}
