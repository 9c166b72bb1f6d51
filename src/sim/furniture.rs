//! Builders for the structure (floor, walls with posters, ceiling) and the furniture of a home
//! (tables, cabinets with a door or a drawer and a handle, shelves, chairs), each in its own
//! frame: origin at the floor under the carcass centre, +y facing the room, z up.

use super::scene::{Front, FrontKind, Part, Relation, Surface};
use super::shape::{Material, Pattern, Shape};
use crate::geometry::math::{Iso3, Real};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Panel thickness of cabinets and shelves, metres.
pub const PANEL_M: Real = 0.02;
/// Height of a cabinet's plinth (the interior floor sits above it), metres. Chosen so that
/// objects inside a cabinet are above DESIGN.md's 0.15 m "on the floor" line.
pub const PLINTH_M: Real = 0.15;

/// A piece of furniture in its own frame, before it is posed in the room.
#[derive(Clone, Debug)]
pub struct Built {
    pub class: &'static str,
    pub parts: Vec<Part>,
    pub surfaces: Vec<Surface>,
    pub front: Option<Front>,
    /// Footprint in the object frame: x in [-half_w, half_w], y in [y_back, y_front].
    pub half_w: Real,
    pub y_back: Real,
    pub y_front: Real,
    /// Extra depth kept free in front (a door's swing, a drawer's travel).
    pub keep_free_front: Real,
    /// A handle: `object_from_handle` and its parts (in the handle frame).
    pub handle: Option<(Iso3, Vec<Part>)>,
}

/// A box part from its size and centre.
pub fn boxed(size: [Real; 3], centre: [Real; 3], material: Material) -> Part {
    Part {
        shape: Shape::Box {
            half_extents: [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0],
        },
        pose: Iso3::translation(centre[0], centre[1], centre[2]),
        material,
        front: false,
    }
}

fn front_part(mut p: Part) -> Part {
    p.front = true;
    p
}

fn surface(x: Real, y: Real, z: Real, half_x: Real, half_y: Real, clearance_m: Real) -> Surface {
    Surface {
        pose: Iso3::translation(x, y, z),
        half_x,
        half_y,
        clearance_m,
        relation: Relation::On,
        front: false,
    }
}

const WOODS: [[u8; 3]; 5] = [
    [150, 105, 65],
    [190, 150, 100],
    [110, 75, 45],
    [205, 185, 150],
    [90, 60, 40],
];
const PAINTS: [[u8; 3]; 6] = [
    [235, 235, 228],
    [120, 140, 160],
    [80, 110, 90],
    [200, 190, 170],
    [60, 65, 80],
    [170, 80, 60],
];

fn darker(c: [u8; 3], f: Real) -> [u8; 3] {
    [
        (c[0] as Real * f) as u8,
        (c[1] as Real * f) as u8,
        (c[2] as Real * f) as u8,
    ]
}

/// A wooden material with grain.
pub fn wood(rng: &mut ChaCha8Rng) -> Material {
    let base = WOODS[rng.random_range(0..WOODS.len())];
    Material {
        base,
        accent: darker(base, 0.7),
        pattern: Pattern::Wood,
        scale_m: rng.random_range(0.02..0.05),
        salt: rng.random(),
    }
}

/// A painted panel with faint blotches.
pub fn paint(rng: &mut ChaCha8Rng) -> Material {
    let base = PAINTS[rng.random_range(0..PAINTS.len())];
    Material {
        base,
        accent: darker(base, 0.8),
        pattern: Pattern::Noise,
        scale_m: rng.random_range(0.04..0.1),
        salt: rng.random(),
    }
}

fn metal(rng: &mut ChaCha8Rng) -> Material {
    Material {
        base: [170, 170, 175],
        accent: [110, 110, 115],
        pattern: Pattern::Stripes,
        scale_m: 0.01,
        salt: rng.random(),
    }
}

/// A table: top and four legs; its top is a surface.
pub fn table(rng: &mut ChaCha8Rng) -> Built {
    let (w, d, h) = (
        rng.random_range(0.8..1.4),
        rng.random_range(0.6..0.75),
        rng.random_range(0.72..0.77),
    );
    let top_m = wood(rng);
    let leg_m = if rng.random_bool(0.5) {
        top_m
    } else {
        paint(rng)
    };
    let t = 0.03;
    let mut parts = vec![boxed([w, d, t], [0.0, 0.0, h - t / 2.0], top_m)];
    for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
        parts.push(boxed(
            [0.05, 0.05, h - t],
            [
                sx * (w / 2.0 - 0.065),
                sy * (d / 2.0 - 0.065),
                (h - t) / 2.0,
            ],
            leg_m,
        ));
    }
    Built {
        class: "table",
        parts,
        surfaces: vec![surface(0.0, 0.0, h, w / 2.0, d / 2.0, 0.5)],
        front: None,
        half_w: w / 2.0,
        y_back: -d / 2.0,
        y_front: d / 2.0,
        keep_free_front: 0.0,
        handle: None,
    }
}

/// A chair facing +y (seat, four legs, a back at -y).
pub fn chair(rng: &mut ChaCha8Rng) -> Built {
    let m = if rng.random_bool(0.5) {
        wood(rng)
    } else {
        paint(rng)
    };
    let (s, seat_z, t) = (0.42, 0.45, 0.04);
    let mut parts = vec![boxed([s, s, t], [0.0, 0.0, seat_z + t / 2.0], m)];
    for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
        parts.push(boxed(
            [0.035, 0.035, seat_z],
            [sx * (s / 2.0 - 0.03), sy * (s / 2.0 - 0.03), seat_z / 2.0],
            m,
        ));
    }
    parts.push(boxed(
        [s, 0.03, 0.42],
        [0.0, -s / 2.0 + 0.015, seat_z + t + 0.21],
        m,
    ));
    Built {
        class: "chair",
        parts,
        surfaces: vec![],
        front: None,
        half_w: s / 2.0,
        y_back: -s / 2.0,
        y_front: s / 2.0,
        keep_free_front: 0.0,
        handle: None,
    }
}

/// The carcass shared by both cabinet kinds: sides, top, back, interior floor, kick board.
fn carcass(w: Real, d: Real, h: Real, m: Material) -> Vec<Part> {
    let (t, p) = (PANEL_M, PLINTH_M);
    vec![
        boxed([t, d, h], [-w / 2.0 + t / 2.0, 0.0, h / 2.0], m),
        boxed([t, d, h], [w / 2.0 - t / 2.0, 0.0, h / 2.0], m),
        boxed([w - 2.0 * t, d, t], [0.0, 0.0, h - t / 2.0], m),
        boxed(
            [w - 2.0 * t, t, h - t],
            [0.0, -d / 2.0 + t / 2.0, (h - t) / 2.0],
            m,
        ),
        boxed([w - 2.0 * t, d - t, t], [0.0, t / 2.0, p + t / 2.0], m),
        boxed([w - 2.0 * t, t, p], [0.0, d / 2.0 - t / 2.0, p / 2.0], m),
    ]
}

/// A cabinet closed by a hinged door (hinge on the left front edge) with a vertical handle.
/// Surfaces: the top (`on`) and the interior floor (`inside`).
pub fn door_cabinet(rng: &mut ChaCha8Rng) -> Built {
    let (w, d, h) = (
        rng.random_range(0.5..0.85),
        rng.random_range(0.4..0.5),
        rng.random_range(0.65..0.9),
    );
    let (t, p) = (PANEL_M, PLINTH_M);
    let m = if rng.random_bool(0.5) {
        wood(rng)
    } else {
        paint(rng)
    };
    let door_m = if rng.random_bool(0.6) { m } else { paint(rng) };
    let mut parts = carcass(w, d, h, m);
    parts.push(front_part(boxed(
        [w, t, h - p],
        [0.0, d / 2.0 + t / 2.0, p + (h - p) / 2.0],
        door_m,
    )));
    let interior = Surface {
        pose: Iso3::translation(0.0, t / 2.0, p + t),
        half_x: w / 2.0 - t,
        half_y: (d - t) / 2.0,
        clearance_m: h - p - 2.0 * t,
        relation: Relation::Inside,
        front: false,
    };
    let handle_size = [0.02, 0.025, 0.12];
    let handle = (
        Iso3::translation(w / 2.0 - 0.06, d / 2.0 + t + 0.0125, p + (h - p) * 0.6),
        vec![boxed(handle_size, [0.0, 0.0, 0.0], metal(rng))],
    );
    Built {
        class: "cabinet",
        parts,
        surfaces: vec![surface(0.0, 0.0, h, w / 2.0, d / 2.0, 0.4), interior],
        front: Some(Front {
            kind: FrontKind::Door {
                hinge: [-w / 2.0, d / 2.0],
                open_angle_rad: std::f32::consts::FRAC_PI_2,
            },
            open: false,
        }),
        half_w: w / 2.0,
        y_back: -d / 2.0,
        y_front: d / 2.0 + t + 0.03,
        keep_free_front: w + 0.1,
        handle: Some(handle),
    }
}

/// A cabinet with one drawer behind its whole front, a horizontal handle, and the drawer's
/// floor as an `inside` surface that slides out with the drawer.
pub fn drawer_cabinet(rng: &mut ChaCha8Rng) -> Built {
    let (w, d, h) = (
        rng.random_range(0.5..0.85),
        rng.random_range(0.4..0.5),
        rng.random_range(0.55..0.8),
    );
    let (t, p) = (PANEL_M, PLINTH_M);
    let m = if rng.random_bool(0.5) {
        wood(rng)
    } else {
        paint(rng)
    };
    let front_m = if rng.random_bool(0.6) { m } else { paint(rng) };
    let mut parts = carcass(w, d, h, m);
    // The drawer: front panel, bottom resting on the interior floor, two sides and a back,
    // 5 mm clear of the carcass sides.
    let dd = d - t - 0.02;
    let inner = w / 2.0 - t - 0.005;
    let side_h = 0.6 * (h - p - 3.0 * t);
    let y_mid = d / 2.0 - dd / 2.0;
    parts.push(front_part(boxed(
        [w, t, h - p],
        [0.0, d / 2.0 + t / 2.0, p + (h - p) / 2.0],
        front_m,
    )));
    parts.push(front_part(boxed(
        [2.0 * inner, dd, t],
        [0.0, y_mid, p + 1.5 * t],
        front_m,
    )));
    for sx in [-1.0, 1.0] {
        parts.push(front_part(boxed(
            [t, dd, side_h],
            [sx * (inner - t / 2.0), y_mid, p + 2.0 * t + side_h / 2.0],
            front_m,
        )));
    }
    parts.push(front_part(boxed(
        [2.0 * inner - 2.0 * t, t, side_h],
        [0.0, d / 2.0 - dd + t / 2.0, p + 2.0 * t + side_h / 2.0],
        front_m,
    )));
    let interior = Surface {
        pose: Iso3::translation(0.0, y_mid + t / 2.0, p + 2.0 * t),
        half_x: inner - t,
        half_y: (dd - t) / 2.0,
        clearance_m: h - t - (p + 2.0 * t) - 0.01,
        relation: Relation::Inside,
        front: true,
    };
    let travel = 0.7 * dd;
    let handle = (
        Iso3::translation(0.0, d / 2.0 + t + 0.0125, h - 0.08),
        vec![boxed([0.14, 0.025, 0.02], [0.0, 0.0, 0.0], metal(rng))],
    );
    Built {
        class: "cabinet",
        parts,
        surfaces: vec![surface(0.0, 0.0, h, w / 2.0, d / 2.0, 0.4), interior],
        front: Some(Front {
            kind: FrontKind::Drawer { travel_m: travel },
            open: false,
        }),
        half_w: w / 2.0,
        y_back: -d / 2.0,
        y_front: d / 2.0 + t + 0.03,
        keep_free_front: travel + 0.1,
        handle: Some(handle),
    }
}

/// An open shelf: two sides, a back and 3-4 boards; every board top is a surface.
pub fn shelf(rng: &mut ChaCha8Rng) -> Built {
    let (w, d, h) = (
        rng.random_range(0.6..1.0),
        rng.random_range(0.3..0.36),
        rng.random_range(1.15..1.45),
    );
    let t = PANEL_M;
    let m = if rng.random_bool(0.5) {
        wood(rng)
    } else {
        paint(rng)
    };
    let mut parts = vec![
        boxed([t, d, h], [-w / 2.0 + t / 2.0, 0.0, h / 2.0], m),
        boxed([t, d, h], [w / 2.0 - t / 2.0, 0.0, h / 2.0], m),
        boxed([w - 2.0 * t, t, h], [0.0, -d / 2.0 + t / 2.0, h / 2.0], m),
    ];
    let n: usize = if h > 1.3 { 4 } else { 3 };
    let lowest = 0.22;
    let step = (h - lowest) / (n - 1) as Real;
    let tops: Vec<Real> = (0..n).map(|k| lowest + step * k as Real).collect();
    let mut surfaces = Vec::new();
    for (k, &z) in tops.iter().enumerate() {
        parts.push(boxed(
            [w - 2.0 * t, d - t, t],
            [0.0, t / 2.0, z - t / 2.0],
            m,
        ));
        let clearance = match tops.get(k + 1) {
            Some(next) => next - t - z,
            None => 0.3,
        };
        surfaces.push(surface(
            0.0,
            t / 2.0,
            z,
            w / 2.0 - t,
            (d - t) / 2.0,
            clearance,
        ));
    }
    Built {
        class: "shelf",
        parts,
        surfaces,
        front: None,
        half_w: w / 2.0,
        y_back: -d / 2.0,
        y_front: d / 2.0,
        keep_free_front: 0.0,
        handle: None,
    }
}

/// The floor slab (top at z = 0), wood planks or tiles.
pub fn floor(size_x: Real, size_y: Real, rng: &mut ChaCha8Rng) -> Vec<Part> {
    let m = if rng.random_bool(0.5) {
        Material {
            scale_m: rng.random_range(0.12..0.2),
            ..wood(rng)
        }
    } else {
        let base = PAINTS[rng.random_range(0..PAINTS.len())];
        Material {
            base,
            accent: darker(base, 0.55),
            pattern: Pattern::Tiles,
            scale_m: rng.random_range(0.25..0.45),
            salt: rng.random(),
        }
    };
    vec![boxed(
        [size_x + 0.4, size_y + 0.4, 0.05],
        [0.0, 0.0, -0.025],
        m,
    )]
}

/// A wall slab of `length` along its local x, interior face at local y = 0 facing +y, with
/// 1-2 posters (busy textures, so walls carry image features).
pub fn wall(length: Real, height: Real, rng: &mut ChaCha8Rng, m: Material) -> Vec<Part> {
    let mut parts = vec![boxed([length, 0.1, height], [0.0, -0.05, height / 2.0], m)];
    let n = if length > 4.0 { 2 } else { 1 };
    for k in 0..n {
        let (pw, ph) = (rng.random_range(0.4..0.9), rng.random_range(0.3..0.7));
        let slot = length / n as Real;
        let x = -length / 2.0 + slot * (k as Real + 0.5) + rng.random_range(-0.2..0.2) * slot;
        let z = rng.random_range(1.5..1.9);
        let (base, accent) = super::catalog::palette_pair(rng);
        let poster = Material {
            base,
            accent,
            pattern: if rng.random_bool(0.5) {
                Pattern::Noise
            } else {
                Pattern::Dots
            },
            scale_m: rng.random_range(0.03..0.08),
            salt: rng.random(),
        };
        parts.push(boxed([pw, 0.01, ph], [x, 0.005, z], poster));
    }
    parts
}

/// The wall material of a room (one per home).
pub fn wall_material(rng: &mut ChaCha8Rng) -> Material {
    let base = [
        rng.random_range(200..240),
        rng.random_range(195..235),
        rng.random_range(185..225),
    ];
    Material {
        base,
        accent: darker(base, 0.9),
        pattern: Pattern::Noise,
        scale_m: 0.15,
        salt: rng.random(),
    }
}

/// The ceiling slab (bottom at `height`).
pub fn ceiling(size_x: Real, size_y: Real, height: Real) -> Vec<Part> {
    let m = Material {
        base: [245, 245, 240],
        accent: [225, 225, 220],
        pattern: Pattern::Plain,
        scale_m: 0.3,
        salt: 11,
    };
    vec![boxed(
        [size_x + 0.4, size_y + 0.4, 0.05],
        [0.0, 0.0, height + 0.025],
        m,
    )]
}
