//! Where small objects can go: support sites (furniture tops, shelf boards, cabinet interiors,
//! floor strips along the walls) and a seeded search for a pose that rests on a site without
//! touching anything else. Shared by the home generator and the scene changes.

use super::scene::{Object, ObjectKind, Part, Relation, Room, Scene, parts_aabb};
use crate::geometry::math::{Iso3, Point3, Real, Vec3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Gap kept between a placed object and everything else, metres.
pub const GAP_M: Real = 0.01;

/// A support rectangle in the map frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Site {
    /// The supporting object; `None` = the floor.
    pub parent: Option<u32>,
    /// `map_from_surface` (centre of the rectangle, z up).
    pub map_from_surface: Iso3,
    pub half_x: Real,
    pub half_y: Real,
    pub clearance_m: Real,
    pub relation: Relation,
}

impl Site {
    /// Area in square metres (sites are drawn in proportion to it).
    pub fn area(&self) -> Real {
        4.0 * self.half_x * self.half_y
    }

    /// Centre of the rectangle in the map frame.
    pub fn centre(&self) -> Point3 {
        Point3::from(self.map_from_surface.translation.vector)
    }
}

/// Every furniture surface of the scene (tops, boards, interiors), in id order.
pub fn furniture_sites(scene: &Scene) -> Vec<Site> {
    scene
        .objects
        .iter()
        .flat_map(|o| {
            o.surfaces.iter().map(move |s| Site {
                parent: Some(o.id),
                map_from_surface: o.pose * s.pose,
                half_x: s.half_x,
                half_y: s.half_y,
                clearance_m: s.clearance_m,
                relation: s.relation,
            })
        })
        .collect()
}

/// Floor strips along the four walls, from 0.08 m off the wall to `depth_m` into the room.
pub fn floor_sites(room: &Room, depth_m: Real) -> Vec<Site> {
    let (hx, hy) = (room.size_x / 2.0, room.size_y / 2.0);
    let band = (depth_m - 0.08).max(0.05);
    let mid = 0.08 + band / 2.0;
    let strip = |x: Real, y: Real, half_x: Real, half_y: Real| Site {
        parent: None,
        map_from_surface: Iso3::translation(x, y, 0.0),
        half_x,
        half_y,
        clearance_m: 1.0,
        relation: Relation::On,
    };
    vec![
        strip(0.0, -hy + mid, hx - 0.3, band / 2.0),
        strip(0.0, hy - mid, hx - 0.3, band / 2.0),
        strip(-hx + mid, 0.0, band / 2.0, hy - 0.3),
        strip(hx - mid, 0.0, band / 2.0, hy - 0.3),
    ]
}

/// A 2D rectangle (map x, y) kept free of small objects, e.g. where a door swings.
pub type Keepout = ([Real; 2], [Real; 2]);

fn overlaps(a: &(Point3, Point3), b: &(Point3, Point3), gap: Real) -> bool {
    (0..3).all(|k| a.0[k] < b.1[k] + gap && b.0[k] < a.1[k] + gap)
}

/// Searches `tries` random poses for `parts` on `site`: inside the rectangle (with `GAP_M`
/// margin), below the clearance, and clear of every other non-structure object except the
/// site's parent and `ignore`, and of the keepouts. Returns `map_from_object`.
pub fn find_pose(
    scene: &Scene,
    site: &Site,
    parts: &[Part],
    ignore: &[u32],
    keepouts: &[Keepout],
    tries: usize,
    rng: &mut ChaCha8Rng,
) -> Option<Iso3> {
    let others: Vec<(Point3, Point3)> = scene
        .objects
        .iter()
        .filter(|o| {
            o.kind != ObjectKind::Structure && Some(o.id) != site.parent && !ignore.contains(&o.id)
        })
        .map(Object::aabb)
        .collect();
    (0..tries).find_map(|_| {
        let yaw = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
        let x = rng.random_range(-site.half_x..=site.half_x);
        let y = rng.random_range(-site.half_y..=site.half_y);
        let pose =
            site.map_from_surface * Iso3::translation(x, y, 0.0) * Iso3::rotation(Vec3::z() * yaw);
        fits(&pose, site, parts, &others, keepouts).then_some(pose)
    })
}

/// Whether `parts` at `map_from_object` satisfy the rules of [`find_pose`].
pub fn fits(
    map_from_object: &Iso3,
    site: &Site,
    parts: &[Part],
    others: &[(Point3, Point3)],
    keepouts: &[Keepout],
) -> bool {
    let aabb = parts_aabb(map_from_object, parts);
    if aabb.1.z - aabb.0.z > site.clearance_m - GAP_M {
        return false;
    }
    for cx in [aabb.0.x, aabb.1.x] {
        for cy in [aabb.0.y, aabb.1.y] {
            let p = site.map_from_surface.inverse_transform_point(&Point3::new(
                cx,
                cy,
                site.map_from_surface.translation.z,
            ));
            if p.x.abs() > site.half_x - GAP_M || p.y.abs() > site.half_y - GAP_M {
                return false;
            }
        }
    }
    if others.iter().any(|b| overlaps(&aabb, b, GAP_M)) {
        return false;
    }
    !keepouts.iter().any(|(lo, hi)| {
        aabb.0.x < hi[0] && lo[0] < aabb.1.x && aabb.0.y < hi[1] && lo[1] < aabb.1.y
    })
}

/// Picks a site at random in proportion to its area.
pub fn pick_site<'a>(sites: &'a [Site], rng: &mut ChaCha8Rng) -> Option<&'a Site> {
    let total: Real = sites.iter().map(Site::area).sum();
    if sites.is_empty() || total <= 0.0 {
        return None;
    }
    let mut r = rng.random_range(0.0..total);
    for s in sites {
        r -= s.area();
        if r <= 0.0 {
            return Some(s);
        }
    }
    sites.last()
}
