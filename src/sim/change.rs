//! Scene changes at the paper's three levels (DESIGN.md §7) plus removal: minor adjustment
//! (move < 0.2 m on the same support), appearance (a closed front opens and reveals what is
//! inside; a new object is put down), positional shift (to a support far away), removal.
//! Each change keeps the home physically consistent and is visible from its wrist views.

use super::SimError;
use super::catalog::{SMALL_CLASSES, build_small};
use super::generate::{VIS_FACTOR, VIS_MIN_FRAMES, mark_visible, views_visibility};
use super::placement::{Site, find_pose, fits, floor_sites, furniture_sites};
use super::scene::{Object, ObjectKind, Relation, Scene};
use super::trajectory::{d455_camera, downscaled, scan_inset, wrist_views};
use crate::config::SimConfig;
use crate::geometry::math::{Iso3, Point3, Real, Vec3};
use rand::Rng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The level of a change (the paper's three, plus removal).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ChangeLevel {
    Minor,
    Appearance,
    Shift,
    Removal,
    /// Issue 11's variant of `minor`: a small (preferably flat) object moved 5-15 cm on its
    /// support.
    Nudge,
}

impl ChangeLevel {
    /// The levels in the order a recording applies them (each on top of the previous).
    pub const ALL: [ChangeLevel; 5] = [
        ChangeLevel::Minor,
        ChangeLevel::Appearance,
        ChangeLevel::Shift,
        ChangeLevel::Removal,
        ChangeLevel::Nudge,
    ];

    /// Directory and display name (`DIR/<name>/obs.mcap`).
    pub fn name(&self) -> &'static str {
        match self {
            ChangeLevel::Minor => "minor",
            ChangeLevel::Appearance => "appearance",
            ChangeLevel::Shift => "shift",
            ChangeLevel::Removal => "removal",
            ChangeLevel::Nudge => "nudge",
        }
    }
}

/// What happened to one object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ChangeWhat {
    /// Moved (on the same support for `minor`, to another for `shift`).
    Moved,
    /// A cabinet front opened.
    Opened,
    /// An object inside an opened cabinet became visible.
    Revealed,
    /// A new object was put down (new id).
    Added,
    Removed,
}

/// One changed object, with its state before and after.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Change {
    pub object_id: u32,
    pub class: String,
    pub what: ChangeWhat,
    pub parent_before: Option<u32>,
    pub parent_after: Option<u32>,
    pub relation_after: Option<Relation>,
    pub centroid_before: Option<[Real; 3]>,
    pub centroid_after: Option<[Real; 3]>,
}

/// The result of one level: the changes, the true scene after them, and the map points the
/// robot should look at to observe them.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelChange {
    pub level: ChangeLevel,
    pub changes: Vec<Change>,
    pub scene: Scene,
    pub regions: Vec<Point3>,
}

fn change(o: &Object, what: ChangeWhat, before: Option<&Object>, after: Option<&Object>) -> Change {
    Change {
        object_id: o.id,
        class: o.class.clone(),
        what,
        parent_before: before.and_then(|b| b.parent),
        parent_after: after.and_then(|a| a.parent),
        relation_after: after.and_then(|a| a.relation),
        centroid_before: before.map(|b| b.centroid().coords.into()),
        centroid_after: after.map(|a| a.centroid().coords.into()),
    }
}

/// Whether `id` is seen in at least [`VIS_MIN_FRAMES`] of the wrist views around `target`.
fn seen_from_wrist(
    scene: &Scene,
    cfg: &SimConfig,
    target: &Point3,
    id: u32,
) -> Result<bool, SimError> {
    let cam = downscaled(
        &d455_camera(cfg.image_width, cfg.image_height, cfg.fx_px, cfg.fy_px),
        VIS_FACTOR,
    );
    let views = wrist_views(&scene.room, target, cfg.wrist_distance_m);
    let seen = views_visibility(scene, &cam, &views)?;
    Ok(seen.get(&id).copied().unwrap_or(0) >= VIS_MIN_FRAMES)
}

/// Small objects that may be moved or removed: visible, not hidden, standing `on` something.
fn movable(scene: &Scene, rng: &mut ChaCha8Rng) -> Vec<u32> {
    let mut ids: Vec<u32> = scene
        .objects
        .iter()
        .filter(|o| {
            o.kind == ObjectKind::Small
                && o.visible
                && !o.hidden
                && o.relation == Some(Relation::On)
        })
        .map(|o| o.id)
        .collect();
    ids.shuffle(rng);
    ids
}

/// The site an object stands on (its parent's surface under its centroid, or a floor strip).
fn site_of(scene: &Scene, o: &Object) -> Option<Site> {
    let c = o.centroid();
    let sites = match o.parent {
        Some(p) => furniture_sites(scene)
            .into_iter()
            .filter(|s| s.parent == Some(p))
            .collect::<Vec<_>>(),
        None => floor_sites(&scene.room, scan_inset(&scene.room) - 0.5),
    };
    let (lo, _) = o.aabb();
    sites.into_iter().find(|s| {
        let p = s.map_from_surface.inverse_transform_point(&c);
        p.x.abs() <= s.half_x
            && p.y.abs() <= s.half_y
            && (lo.z - s.map_from_surface.translation.z).abs() < 0.01
    })
}

fn others_aabbs(scene: &Scene, site: &Site, skip: u32) -> Vec<(Point3, Point3)> {
    scene
        .objects
        .iter()
        .filter(|o| o.kind != ObjectKind::Structure && Some(o.id) != site.parent && o.id != skip)
        .map(Object::aabb)
        .collect()
}

fn minor(scene: &Scene, cfg: &SimConfig, rng: &mut ChaCha8Rng) -> Result<LevelChange, SimError> {
    let ids = movable(scene, rng);
    let moves = SmallMove {
        level: ChangeLevel::Minor,
        step_m: 0.05..0.18,
        shift_m: 0.03..0.2,
    };
    move_on_support(scene, cfg, rng, &ids, &moves).ok_or_else(|| SimError::NoChange {
        level: "minor",
        reason: "no visible object can move < 0.2 m on its support".to_string(),
    })?
}

/// Objects this flat or flatter (metres, top to bottom) are the ones `nudge` prefers: a
/// phone, keys, a book, whose old place Eq. 12 cannot see through.
const FLAT_M: Real = 0.04;

/// The `nudge` level (issue 11): a small object, a flat one where there is one, moved by 5 to
/// 15 cm on the same support, the move that leaves stale copies behind.
fn nudge(scene: &Scene, cfg: &SimConfig, rng: &mut ChaCha8Rng) -> Result<LevelChange, SimError> {
    let mut ids = movable(scene, rng);
    let flat = |id: &u32| {
        scene.object(*id).is_some_and(|o| {
            let (lo, hi) = o.aabb();
            hi.z - lo.z <= FLAT_M
        })
    };
    // Flat ones first, each group in its shuffled order.
    ids.sort_by_key(|id| !flat(id));
    let moves = SmallMove {
        level: ChangeLevel::Nudge,
        step_m: 0.05..0.15,
        shift_m: 0.05..0.15,
    };
    move_on_support(scene, cfg, rng, &ids, &moves).ok_or_else(|| SimError::NoChange {
        level: "nudge",
        reason: "no visible object can move 5-15 cm on its support".to_string(),
    })?
}

/// How a small object moves on its own support.
struct SmallMove {
    level: ChangeLevel,
    /// Length of the translation tried, metres.
    step_m: std::ops::Range<Real>,
    /// The centroid's shift that is accepted, metres.
    shift_m: std::ops::Range<Real>,
}

/// Moves the first of `ids` that can move as `moves` says on its support and stays in view of
/// the wrist camera. `None` when none can.
fn move_on_support(
    scene: &Scene,
    cfg: &SimConfig,
    rng: &mut ChaCha8Rng,
    ids: &[u32],
    moves: &SmallMove,
) -> Option<Result<LevelChange, SimError>> {
    for &id in ids {
        let Some(o) = scene.object(id).cloned() else {
            continue;
        };
        let Some(site) = site_of(scene, &o) else {
            continue;
        };
        let others = others_aabbs(scene, &site, id);
        let c0 = o.centroid();
        for _ in 0..40 {
            let (d, a) = (
                rng.random_range(moves.step_m.clone()),
                rng.random_range(0.0..std::f32::consts::TAU),
            );
            let turn = rng.random_range(-0.6..0.6);
            let mut pose = o.pose * Iso3::rotation(Vec3::z() * turn);
            pose.translation.vector += Vec3::new(d * a.cos(), d * a.sin(), 0.0);
            if !fits(&pose, &site, &o.parts, &others, &[]) {
                continue;
            }
            let mut after = scene.clone();
            let Some(moved) = after.object_mut(id) else {
                continue;
            };
            moved.pose = pose;
            let moved = moved.clone();
            let shift = (moved.centroid() - c0).norm();
            if !moves.shift_m.contains(&shift) || !after.physical_problems().is_empty() {
                continue;
            }
            match seen_from_wrist(&after, cfg, &moved.centroid(), id) {
                Ok(true) => {}
                Ok(false) => continue,
                Err(e) => return Some(Err(e)),
            }
            return Some(Ok(LevelChange {
                level: moves.level,
                changes: vec![change(&o, ChangeWhat::Moved, Some(&o), Some(&moved))],
                regions: vec![moved.centroid()],
                scene: after,
            }));
        }
    }
    None
}

/// Opens a cabinet front: turns or slides the front parts, the handle and (for a drawer) the
/// drawer's contents. Returns the ids whose `hidden` flag cleared.
pub fn open_front(scene: &mut Scene, cabinet: u32) -> Option<Vec<u32>> {
    let cab = scene.object(cabinet)?.clone();
    let front = cab.front.filter(|f| !f.open)?;
    let motion = front.opening_motion();
    let map_motion = cab.pose * motion * cab.pose.inverse();
    let on_drawer: Vec<bool> = cab.surfaces.iter().map(|s| s.front).collect();
    let drawer_sites: Vec<Site> = furniture_sites(scene)
        .into_iter()
        .filter(|s| s.parent == Some(cabinet))
        .zip(on_drawer)
        .filter_map(|(s, f)| f.then_some(s))
        .collect();
    let mut revealed = Vec::new();
    for o in &mut scene.objects {
        if o.id == cabinet {
            for p in o.parts.iter_mut().filter(|p| p.front) {
                p.pose = motion * p.pose;
            }
            for s in o.surfaces.iter_mut().filter(|s| s.front) {
                s.pose = motion * s.pose;
            }
            if let Some(f) = o.front.as_mut() {
                f.open = true;
            }
        } else if o.parent == Some(cabinet) {
            let rides = o.relation == Some(Relation::Belong)
                || drawer_sites.iter().any(|s| {
                    let p = s.map_from_surface.inverse_transform_point(&o.centroid());
                    p.x.abs() <= s.half_x && p.y.abs() <= s.half_y
                });
            if rides {
                o.pose = map_motion * o.pose;
            }
            if o.hidden {
                o.hidden = false;
                revealed.push(o.id);
            }
        }
    }
    Some(revealed)
}

fn appearance(
    scene: &Scene,
    cfg: &SimConfig,
    rng: &mut ChaCha8Rng,
) -> Result<LevelChange, SimError> {
    let mut after = scene.clone();
    let mut changes = Vec::new();
    let mut regions = Vec::new();
    let mut cabinets: Vec<u32> = scene
        .objects
        .iter()
        .filter(|o| o.front.is_some_and(|f| !f.open))
        .filter(|o| {
            scene
                .objects
                .iter()
                .any(|c| c.parent == Some(o.id) && c.hidden)
        })
        .map(|o| o.id)
        .collect();
    cabinets.shuffle(rng);
    for cab in cabinets {
        let mut trial = after.clone();
        let Some(revealed) = open_front(&mut trial, cab) else {
            continue;
        };
        if !trial.physical_problems().is_empty() {
            continue;
        }
        let Some(first) = revealed.first().and_then(|&id| trial.object(id)) else {
            continue;
        };
        let target = first.centroid();
        if !seen_from_wrist(&trial, cfg, &target, first.id)? {
            continue;
        }
        if let Some(c) = trial.object(cab) {
            changes.push(change(c, ChangeWhat::Opened, scene.object(cab), Some(c)));
        }
        for id in revealed {
            if let (Some(b), Some(a)) = (scene.object(id), trial.object(id)) {
                changes.push(change(a, ChangeWhat::Revealed, Some(b), Some(a)));
            }
        }
        regions.push(target);
        // The parts riding on the front (the handle) moved with it: they are changes too,
        // and the robot looks at where they went.
        for part in trial
            .objects
            .iter()
            .filter(|o| o.parent == Some(cab) && o.relation == Some(Relation::Belong))
        {
            if let Some(before) = scene.object(part.id)
                && before.pose != part.pose
            {
                changes.push(change(part, ChangeWhat::Moved, Some(before), Some(part)));
                regions.push(part.centroid());
            }
        }
        after = trial;
        break;
    }
    let mut sites: Vec<Site> = furniture_sites(&after)
        .into_iter()
        .filter(|s| s.relation == Relation::On)
        .collect();
    sites.shuffle(rng);
    'sites: for site in sites.iter().take(12) {
        let class = SMALL_CLASSES[rng.random_range(0..SMALL_CLASSES.len())];
        let Some(parts) = build_small(class, rng) else {
            continue;
        };
        let Some(pose) = find_pose(&after, site, &parts, &[], &[], 30, rng) else {
            continue;
        };
        let id = after.next_id();
        let o = Object {
            id,
            class: class.to_string(),
            kind: ObjectKind::Small,
            pose,
            parts,
            parent: site.parent,
            relation: Some(Relation::On),
            hidden: false,
            visible: true,
            front: None,
            surfaces: vec![],
        };
        let mut trial = after.clone();
        trial.objects.push(o.clone());
        if !trial.physical_problems().is_empty()
            || !seen_from_wrist(&trial, cfg, &o.centroid(), id)?
        {
            continue 'sites;
        }
        changes.push(change(&o, ChangeWhat::Added, None, Some(&o)));
        regions.push(o.centroid());
        after = trial;
        break;
    }
    if changes.is_empty() {
        return Err(SimError::NoChange {
            level: "appearance",
            reason: "no cabinet can open and no object can be put down".to_string(),
        });
    }
    Ok(LevelChange {
        level: ChangeLevel::Appearance,
        changes,
        scene: after,
        regions,
    })
}

fn shift(scene: &Scene, cfg: &SimConfig, rng: &mut ChaCha8Rng) -> Result<LevelChange, SimError> {
    let sites: Vec<Site> = furniture_sites(scene)
        .into_iter()
        .filter(|s| s.relation == Relation::On)
        .collect();
    for id in movable(scene, rng).into_iter().take(8) {
        let Some(o) = scene.object(id).cloned() else {
            continue;
        };
        let c0 = o.centroid();
        let mut far: Vec<(Real, &Site)> = sites
            .iter()
            .filter(|s| s.parent != o.parent)
            .map(|s| ((s.centre() - c0).xy().norm(), s))
            .collect();
        far.sort_by(|a, b| b.0.total_cmp(&a.0));
        let keep = far.iter().filter(|(d, _)| *d >= 1.5).count().max(3);
        for (_, site) in far.into_iter().take(keep.min(6)) {
            let Some(pose) = find_pose(scene, site, &o.parts, &[id], &[], 30, rng) else {
                continue;
            };
            let mut after = scene.clone();
            let Some(moved) = after.object_mut(id) else {
                continue;
            };
            moved.pose = pose;
            moved.parent = site.parent;
            moved.relation = Some(Relation::On);
            let moved = moved.clone();
            if !after.physical_problems().is_empty()
                || !seen_from_wrist(&after, cfg, &moved.centroid(), id)?
            {
                continue;
            }
            return Ok(LevelChange {
                level: ChangeLevel::Shift,
                changes: vec![change(&o, ChangeWhat::Moved, Some(&o), Some(&moved))],
                regions: vec![c0, moved.centroid()],
                scene: after,
            });
        }
    }
    Err(SimError::NoChange {
        level: "shift",
        reason: "no visible object fits on a far support".to_string(),
    })
}

fn removal(scene: &Scene, rng: &mut ChaCha8Rng) -> Result<LevelChange, SimError> {
    let Some(id) = movable(scene, rng).first().copied() else {
        return Err(SimError::NoChange {
            level: "removal",
            reason: "no visible small object".to_string(),
        });
    };
    let mut after = scene.clone();
    let o = after.object(id).cloned();
    after.objects.retain(|x| x.id != id);
    let Some(o) = o else {
        return Err(SimError::NoChange {
            level: "removal",
            reason: "object vanished".to_string(),
        });
    };
    Ok(LevelChange {
        level: ChangeLevel::Removal,
        changes: vec![change(&o, ChangeWhat::Removed, Some(&o), None)],
        regions: vec![o.centroid()],
        scene: after,
    })
}

/// Applies one level of change to `scene` and re-marks visibility (from the scan loop) in
/// the scene after it. Seeded by `rng`.
pub fn apply_level(
    scene: &Scene,
    level: ChangeLevel,
    cfg: &SimConfig,
    rng: &mut ChaCha8Rng,
) -> Result<LevelChange, SimError> {
    let mut out = match level {
        ChangeLevel::Minor => minor(scene, cfg, rng)?,
        ChangeLevel::Appearance => appearance(scene, cfg, rng)?,
        ChangeLevel::Shift => shift(scene, cfg, rng)?,
        ChangeLevel::Removal => removal(scene, rng)?,
        ChangeLevel::Nudge => nudge(scene, cfg, rng)?,
    };
    mark_visible(&mut out.scene, cfg)?;
    Ok(out)
}
