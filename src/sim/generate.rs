//! The seeded home generator: a room with walls and floor, furniture along the walls (tables
//! with chairs, cabinets with a door or drawer and a handle, shelves), small objects on tops,
//! boards, the floor and inside cabinets, and the visibility of everything from the scan loop.

use super::SimError;
use super::catalog::{SMALL_CLASSES, build_small};
use super::furniture::{self, Built};
use super::placement::{Keepout, Site, find_pose, floor_sites, furniture_sites, pick_site};
use super::render::{RenderBuffers, RenderMode, Renderer};
use super::scene::{Object, ObjectKind, Problem, Relation, Room, SCENE_VERSION, Scene};
use super::trajectory::{camera_link_from_optical, d455_camera, downscaled, scan_inset, scan_loop};
use crate::config::SimConfig;
use crate::geometry::math::{Iso3, Real, Vec3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::f32::consts::{FRAC_PI_2, PI};

/// Free length kept at both ends of a wall, metres (clears the furniture of the next wall).
const CORNER_MARGIN_M: Real = 0.85;
/// Gap between furniture and the wall behind it, metres.
const WALL_GAP_M: Real = 0.02;
/// Visibility is checked at 1/4 resolution; an object counts as seen in a frame when it
/// covers this many samples (about 64 full-resolution pixels).
pub const VIS_FACTOR: u32 = 4;
pub const VIS_MIN_SAMPLES: u32 = 4;
/// Frames an object must be seen in to be `visible`.
pub const VIS_MIN_FRAMES: u32 = 3;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Table,
    DoorCabinet,
    DrawerCabinet,
    Shelf,
}

struct WallFrame {
    origin: Vec3,
    tangent: Vec3,
    normal: Vec3,
    length: Real,
    yaw: Real,
}

fn walls(room: &Room) -> [WallFrame; 4] {
    let (hx, hy) = (room.size_x / 2.0, room.size_y / 2.0);
    let w = |x, y, tx, ty, length, yaw| WallFrame {
        origin: Vec3::new(x, y, 0.0),
        tangent: Vec3::new(tx, ty, 0.0),
        normal: Vec3::new(-ty, tx, 0.0),
        length,
        yaw,
    };
    [
        w(0.0, -hy, 1.0, 0.0, room.size_x, 0.0),
        w(hx, 0.0, 0.0, 1.0, room.size_y, FRAC_PI_2),
        w(0.0, hy, -1.0, 0.0, room.size_x, PI),
        w(-hx, 0.0, 0.0, -1.0, room.size_y, -FRAC_PI_2),
    ]
}

/// 2D footprint (map x, y) of a local rectangle under a pose whose yaw is a multiple of 90 deg.
fn footprint(pose: &Iso3, x0: Real, x1: Real, y0: Real, y1: Real) -> Keepout {
    let mut lo = [Real::MAX; 2];
    let mut hi = [Real::MIN; 2];
    for (x, y) in [(x0, y0), (x1, y0), (x0, y1), (x1, y1)] {
        let p = pose.transform_point(&crate::geometry::math::Point3::new(x, y, 0.0));
        lo = [lo[0].min(p.x), lo[1].min(p.y)];
        hi = [hi[0].max(p.x), hi[1].max(p.y)];
    }
    (lo, hi)
}

fn rects_overlap(a: &Keepout, b: &Keepout, gap: Real) -> bool {
    a.0[0] < b.1[0] + gap && b.0[0] < a.1[0] + gap && a.0[1] < b.1[1] + gap && b.0[1] < a.1[1] + gap
}

struct Builder {
    objects: Vec<Object>,
}

impl Builder {
    fn next_id(&self) -> u32 {
        self.objects.last().map_or(1, |o| o.id + 1)
    }

    fn push(
        &mut self,
        class: &str,
        kind: ObjectKind,
        pose: Iso3,
        parts: Vec<super::scene::Part>,
    ) -> u32 {
        let id = self.next_id();
        let relation = (kind != ObjectKind::Structure).then_some(Relation::On);
        self.objects.push(Object {
            id,
            class: class.to_string(),
            kind,
            pose,
            parts,
            parent: None,
            relation,
            hidden: false,
            visible: false,
            front: None,
            surfaces: vec![],
        });
        id
    }

    fn push_furniture(&mut self, b: Built, pose: Iso3) -> u32 {
        let id = self.push(b.class, ObjectKind::Furniture, pose, b.parts);
        if let Some(o) = self.objects.last_mut() {
            o.surfaces = b.surfaces;
            o.front = b.front;
        }
        if let Some((cab_from_handle, parts)) = b.handle {
            let hid = self.push("handle", ObjectKind::Part, pose * cab_from_handle, parts);
            if let Some(h) = self.objects.last_mut() {
                h.parent = Some(id);
                h.relation = Some(Relation::Belong);
                debug_assert_eq!(h.id, hid);
            }
        }
        id
    }
}

/// Lays out a home for `seed` without checking what the scan sees (see [`generate_home`]).
pub fn generate_layout(seed: u64, cfg: &SimConfig) -> Result<Scene, SimError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let room = Room {
        size_x: rng.random_range(cfg.room_min_m..=cfg.room_max_m),
        size_y: rng.random_range(cfg.room_min_m..=cfg.room_max_m),
        height: rng.random_range(2.5..2.8),
    };
    let mut b = Builder { objects: vec![] };
    b.push(
        "floor",
        ObjectKind::Structure,
        Iso3::identity(),
        furniture::floor(room.size_x, room.size_y, &mut rng),
    );
    let wall_m = furniture::wall_material(&mut rng);
    let frames = walls(&room);
    for (k, w) in frames.iter().enumerate() {
        // The -y and +y walls run past the corners so the four slabs close the room.
        let length = if k % 2 == 0 { w.length + 0.2 } else { w.length };
        let parts = furniture::wall(length, room.height, &mut rng, wall_m);
        b.push(
            "wall",
            ObjectKind::Structure,
            Iso3::new(w.origin, Vec3::z() * w.yaw),
            parts,
        );
    }
    b.push(
        "ceiling",
        ObjectKind::Structure,
        Iso3::identity(),
        furniture::ceiling(room.size_x, room.size_y, room.height),
    );

    let keepouts = place_furniture(&room, &frames, &mut b, &mut rng);
    let mut scene = Scene {
        version: SCENE_VERSION,
        seed,
        room,
        objects: b.objects,
    };
    place_small_objects(&mut scene, &keepouts, cfg.small_objects as usize, &mut rng);
    remove_inconsistent(&mut scene, seed)?;
    Ok(scene)
}

/// Furniture along the walls; returns the floor keepouts (footprints plus door swings).
fn place_furniture(
    room: &Room,
    frames: &[WallFrame; 4],
    b: &mut Builder,
    rng: &mut ChaCha8Rng,
) -> Vec<Keepout> {
    let perimeter = 2.0 * (room.size_x + room.size_y);
    let total = ((perimeter / 2.2).round() as usize).clamp(4, 12);
    let mut kinds = vec![
        Kind::Table,
        Kind::DoorCabinet,
        Kind::Shelf,
        Kind::DrawerCabinet,
    ];
    while kinds.len() < total {
        kinds.push(match rng.random_range(0..10) {
            0..=2 => Kind::Table,
            3..=5 => Kind::DoorCabinet,
            6..=7 => Kind::DrawerCabinet,
            _ => Kind::Shelf,
        });
    }
    let mut cursors: Vec<Real> = frames
        .iter()
        .map(|w| -w.length / 2.0 + CORNER_MARGIN_M + rng.random_range(0.0..0.4))
        .collect();
    let mut placed: Vec<Keepout> = Vec::new();
    let mut keepouts: Vec<Keepout> = Vec::new();
    for kind in kinds {
        let built = match kind {
            Kind::Table => furniture::table(rng),
            Kind::DoorCabinet => furniture::door_cabinet(rng),
            Kind::DrawerCabinet => furniture::drawer_cabinet(rng),
            Kind::Shelf => furniture::shelf(rng),
        };
        let width = 2.0 * built.half_w;
        let mut order: Vec<usize> = (0..4).collect();
        order.sort_by(|&i, &j| {
            let free = |k: usize| frames[k].length / 2.0 - CORNER_MARGIN_M - cursors[k];
            free(j).total_cmp(&free(i)).then(i.cmp(&j))
        });
        for k in order {
            let w = &frames[k];
            if cursors[k] + width > w.length / 2.0 - CORNER_MARGIN_M {
                continue;
            }
            let s = cursors[k] + built.half_w;
            let dist = WALL_GAP_M - built.y_back;
            let pos = w.origin + w.tangent * s + w.normal * dist;
            let pose = Iso3::new(pos, Vec3::z() * w.yaw);
            let fp = footprint(
                &pose,
                -built.half_w,
                built.half_w,
                built.y_back,
                built.y_front,
            );
            // A table gets a chair in front of it (most of the time), seat half under the top.
            let chair = (kind == Kind::Table && rng.random_bool(0.7)).then(|| {
                let c = furniture::chair(rng);
                let depth = built.y_front - built.y_back;
                // The seat passes between the table's front legs (inner edges at half_w - 0.09).
                let along =
                    rng.random_range(-1.0..=1.0) * (built.half_w - 0.09 - c.half_w - 0.02).max(0.0);
                let cpos =
                    w.origin + w.tangent * (s + along) + w.normal * (WALL_GAP_M + depth + 0.05);
                let cpose = Iso3::new(cpos, Vec3::z() * (w.yaw + PI));
                let cfp = footprint(&cpose, -c.half_w, c.half_w, c.y_back, c.y_front);
                (c, cpose, cfp)
            });
            let clash = |r: &Keepout| placed.iter().any(|p| rects_overlap(p, r, 0.05));
            if clash(&fp) || chair.as_ref().is_some_and(|(_, _, cfp)| clash(cfp)) {
                continue;
            }
            placed.push(fp);
            keepouts.push(footprint(
                &pose,
                -built.half_w - 0.05,
                built.half_w + 0.05,
                built.y_back,
                built.y_front + built.keep_free_front + 0.05,
            ));
            cursors[k] = s + built.half_w + rng.random_range(0.15..0.5);
            b.push_furniture(built, pose);
            if let Some((c, cpose, cfp)) = chair {
                placed.push(cfp);
                keepouts.push((
                    [cfp.0[0] - 0.05, cfp.0[1] - 0.05],
                    [cfp.1[0] + 0.05, cfp.1[1] + 0.05],
                ));
                b.push_furniture(c, cpose);
            }
            break;
        }
    }
    keepouts
}

/// Small objects: about one inside each cabinet (hidden), the rest on furniture tops and
/// boards (80 %) and the floor strips along the walls (20 %). Classes cycle through the
/// catalogue so a home holds a variety.
fn place_small_objects(
    scene: &mut Scene,
    keepouts: &[Keepout],
    count: usize,
    rng: &mut ChaCha8Rng,
) {
    let sites = furniture_sites(scene);
    let (inside, on): (Vec<Site>, Vec<Site>) = sites
        .into_iter()
        .partition(|s| s.relation == Relation::Inside);
    let floor = floor_sites(&scene.room, scan_inset(&scene.room) - 0.5);
    let mut classes: Vec<&str> = SMALL_CLASSES.to_vec();
    classes.shuffle(rng);
    let mut next_class = 0usize;
    let mut placed = 0usize;
    let mut try_site = |scene: &mut Scene, site: &Site, keep: &[Keepout], rng: &mut ChaCha8Rng| {
        let class = classes[next_class % classes.len()];
        next_class += 1;
        let Some(parts) = build_small(class, rng) else {
            return false;
        };
        let Some(pose) = find_pose(scene, site, &parts, &[], keep, 30, rng) else {
            return false;
        };
        let id = scene.next_id();
        scene.objects.push(Object {
            id,
            class: class.to_string(),
            kind: ObjectKind::Small,
            pose,
            parts,
            parent: site.parent,
            relation: Some(site.relation),
            hidden: site.relation == Relation::Inside,
            visible: false,
            front: None,
            surfaces: vec![],
        });
        true
    };
    for site in &inside {
        if placed < count && rng.random_bool(0.75) && try_site(scene, site, &[], rng) {
            placed += 1;
        }
    }
    let mut attempts = 0;
    while placed < count && attempts < count * 4 {
        attempts += 1;
        let (site, keep) = if rng.random_bool(0.2) {
            (pick_site(&floor, rng), keepouts)
        } else {
            (pick_site(&on, rng), &[][..])
        };
        let Some(site) = site.cloned() else { break };
        if try_site(scene, &site, keep, rng) {
            placed += 1;
        }
    }
}

/// Drops small objects that overlap something or float; a problem among furniture is a bug
/// of the layout and fails the seed.
fn remove_inconsistent(scene: &mut Scene, seed: u64) -> Result<(), SimError> {
    let problems = scene.physical_problems();
    let is_small = |scene: &Scene, id: u32| {
        scene
            .object(id)
            .is_some_and(|o| o.kind == ObjectKind::Small)
    };
    let mut drop = Vec::new();
    for p in &problems {
        match *p {
            Problem::Intersect { a, b, depth_m } => {
                if is_small(scene, b) {
                    drop.push(b);
                } else if is_small(scene, a) {
                    drop.push(a);
                } else {
                    return Err(SimError::Generation {
                        seed,
                        reason: format!(
                            "objects {a} ({}) and {b} ({}) overlap by {depth_m:.4} m",
                            scene.object(a).map_or("?", |o| o.class.as_str()),
                            scene.object(b).map_or("?", |o| o.class.as_str())
                        ),
                    });
                }
            }
            Problem::Unsupported { id, gap_m } => {
                if is_small(scene, id) {
                    drop.push(id);
                } else {
                    return Err(SimError::Generation {
                        seed,
                        reason: format!("object {id} floats {gap_m:.4} m above its support"),
                    });
                }
            }
        }
    }
    scene.objects.retain(|o| !drop.contains(&o.id));
    Ok(())
}

/// For every object id, the number of scan frames (of the loop with `frames` poses) in which
/// it covers at least [`VIS_MIN_SAMPLES`] samples at 1/[`VIS_FACTOR`] resolution. Sorted by id.
pub fn scan_visibility(
    scene: &Scene,
    cfg: &SimConfig,
    frames: usize,
) -> Result<BTreeMap<u32, u32>, SimError> {
    let poses = scan_loop(&scene.room, frames);
    let cam = downscaled(
        &d455_camera(cfg.image_width, cfg.image_height, cfg.fx_px, cfg.fy_px),
        VIS_FACTOR,
    );
    views_visibility(scene, &cam, &poses)
}

/// Like [`scan_visibility`] for arbitrary `map_from_camera_link` poses and a camera.
pub fn views_visibility(
    scene: &Scene,
    cam: &crate::geometry::camera::Pinhole,
    poses: &[Iso3],
) -> Result<BTreeMap<u32, u32>, SimError> {
    let renderer = Renderer::new(scene)?;
    let optical = camera_link_from_optical();
    let mut buf = RenderBuffers::new();
    let mut frames_seen: BTreeMap<u32, u32> = BTreeMap::new();
    let mut counts: BTreeMap<u32, u32> = BTreeMap::new();
    for pose in poses {
        renderer.render(cam, &(pose * optical), RenderMode::IdsOnly, &mut buf);
        counts.clear();
        for &id in &buf.ids {
            if id != 0 {
                *counts.entry(id).or_insert(0) += 1;
            }
        }
        for (&id, &n) in &counts {
            if n >= VIS_MIN_SAMPLES {
                *frames_seen.entry(id).or_insert(0) += 1;
            }
        }
    }
    Ok(frames_seen)
}

/// Sets every object's `visible` flag from the scan loop of `cfg.scan_frames` frames.
pub fn mark_visible(scene: &mut Scene, cfg: &SimConfig) -> Result<(), SimError> {
    let seen = scan_visibility(scene, cfg, cfg.scan_frames as usize)?;
    for o in &mut scene.objects {
        o.visible = !o.hidden && seen.get(&o.id).copied().unwrap_or(0) >= VIS_MIN_FRAMES;
    }
    Ok(())
}

/// A complete home for `seed`: the layout, with small objects the scan loop would not see
/// (outside closed cabinets) removed, and `visible` set for everything.
pub fn generate_home(seed: u64, cfg: &SimConfig) -> Result<Scene, SimError> {
    cfg.validate()?;
    let mut scene = generate_layout(seed, cfg)?;
    mark_visible(&mut scene, cfg)?;
    // Removing an object never hides another, so one pass suffices.
    scene
        .objects
        .retain(|o| o.kind != ObjectKind::Small || o.hidden || o.visible);
    Ok(scene)
}
