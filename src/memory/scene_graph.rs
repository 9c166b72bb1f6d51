//! The 3D scene graph: `on`, `belong` and `inside` relations between mapped objects, with the
//! floor as the implicit root (paper III-C). Every object gets at most one parent edge, so the
//! graph is a forest hanging from the floor; the local update recomputes only the edges of an
//! affected sub-graph.

use super::footprint::{CellHull, Footprint, SupportSurfaces};
use crate::config::SceneGraphConfig;
use crate::geometry::math::{Point3, Real};
use parry3d::query::PointQuery;
use parry3d::shape::ConvexPolyhedron;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

pub use crate::geometry::voxel::VoxelKey;

/// The kinds of relation (DESIGN §4: "on", "belong", "inside").
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Relation {
    On,
    Belong,
    Inside,
}

impl Relation {
    /// The name of the JSON documents and the store.
    pub fn name(self) -> &'static str {
        match self {
            Relation::On => "on",
            Relation::Belong => "belong",
            Relation::Inside => "inside",
        }
    }

    /// The relation of a [`Relation::name`].
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "on" => Some(Relation::On),
            "belong" => Some(Relation::Belong),
            "inside" => Some(Relation::Inside),
            _ => None,
        }
    }
}

/// A parent edge of `child`. `parent == None` means "on the floor".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Edge {
    pub child: u32,
    pub parent: Option<u32>,
    pub relation: Relation,
    /// How strongly the geometry supports the edge, in [0, 1] (overlap ratio, inside
    /// fraction, or share of nearby voxels).
    pub confidence: Real,
}

/// What the graph needs to know of one object: its id, class and voxel keys.
#[derive(Clone, Debug)]
pub struct ObjectGeometry<'a> {
    pub id: u32,
    pub class: &'a str,
    pub keys: &'a [VoxelKey],
}

/// The scene graph: one optional parent edge per child object, keyed by child id.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SceneGraph {
    pub edges: BTreeMap<u32, Edge>,
}

/// Per-object quantities computed once and shared by all relation tests.
struct Prepared<'a> {
    id: u32,
    class: &'a str,
    is_part: bool,
    keys: &'a [VoxelKey],
    /// Lowest point, metres (bottom face of the lowest voxel).
    min_z: Real,
    aabb_min: Point3,
    aabb_max: Point3,
    /// Height of the top layer that holds all but `TOP_STRAY_SHARE` of the voxels (voxel
    /// centres, metres): the top surface without the few voxels depth noise scatters above it.
    top_z: Real,
    footprint: Footprint,
}

/// The share of an object's voxels that may lie above its `top_z`.
const TOP_STRAY_SHARE: f64 = 0.01;

/// See `Prepared::top_z`.
fn robust_top_key(keys: &[VoxelKey]) -> i32 {
    let mut heights: BTreeMap<i32, usize> = BTreeMap::new();
    for k in keys {
        *heights.entry(k[2]).or_default() += 1;
    }
    let stray = (TOP_STRAY_SHARE * keys.len() as f64).floor() as usize;
    let mut above = 0;
    for (z, n) in heights.iter().rev() {
        above += n;
        if above > stray {
            return *z;
        }
    }
    heights.keys().next().copied().unwrap_or(0)
}

impl SceneGraph {
    /// Computes every edge from scratch.
    pub fn build(objects: &[ObjectGeometry<'_>], voxel_size: Real, cfg: &SceneGraphConfig) -> Self {
        let all: BTreeSet<u32> = objects.iter().map(|o| o.id).collect();
        let mut graph = SceneGraph::default();
        graph.recompute(objects, &all, voxel_size, cfg);
        graph
    }

    /// Recomputes the edges whose child is in `children` (and drops edges of objects that no
    /// longer exist); every other edge is left exactly as it was. Returns the children whose
    /// edge changed.
    pub fn recompute(
        &mut self,
        objects: &[ObjectGeometry<'_>],
        children: &BTreeSet<u32>,
        voxel_size: Real,
        cfg: &SceneGraphConfig,
    ) -> BTreeSet<u32> {
        let prepared: Vec<Prepared<'_>> = objects
            .iter()
            .filter(|o| !o.keys.is_empty())
            .map(|o| prepare(o, voxel_size, cfg))
            .collect();
        let alive: BTreeSet<u32> = prepared.iter().map(|p| p.id).collect();
        let mut changed = BTreeSet::new();
        let stale: Vec<u32> = self
            .edges
            .keys()
            .copied()
            .filter(|c| !alive.contains(c) || children.contains(c))
            .collect();
        let before: BTreeMap<u32, Edge> = stale
            .iter()
            .filter_map(|c| self.edges.remove(c).map(|e| (*c, e)))
            .collect();
        // Containers: objects owning a part (under the current or recomputed `belong` edges)
        // or of a configured container class.
        let mut belongs: BTreeMap<u32, u32> = BTreeMap::new();
        for p in prepared
            .iter()
            .filter(|p| p.is_part && children.contains(&p.id))
        {
            if let Some(edge) = belong_edge(p, &prepared, voxel_size, cfg) {
                belongs.insert(p.id, edge.parent.unwrap_or_default());
                self.edges.insert(p.id, edge);
            }
        }
        let mut container_ids: BTreeSet<u32> = self
            .edges
            .values()
            .filter(|e| e.relation == Relation::Belong)
            .filter_map(|e| e.parent)
            .collect();
        container_ids.extend(belongs.values().copied());
        container_ids.extend(
            prepared
                .iter()
                .filter(|p| cfg.container_classes.iter().any(|c| c == p.class))
                .map(|p| p.id),
        );
        let hulls: BTreeMap<u32, ConvexPolyhedron> = prepared
            .iter()
            .filter(|p| container_ids.contains(&p.id))
            .filter_map(|p| hull_of(p.keys, voxel_size).map(|h| (p.id, h)))
            .collect();
        let supports: BTreeMap<u32, SupportSurfaces> = prepared
            .iter()
            .filter(|p| !p.is_part)
            .map(|p| (p.id, SupportSurfaces::new(p.keys, voxel_size)))
            .collect();
        for p in prepared
            .iter()
            .filter(|p| !p.is_part && children.contains(&p.id))
        {
            let edge = inside_edge(p, &prepared, &hulls, voxel_size, cfg)
                .or_else(|| on_edge(p, &prepared, &supports, voxel_size, cfg));
            if let Some(edge) = edge {
                self.edges.insert(p.id, edge);
            }
        }
        self.break_cycles();
        for c in children.iter().chain(before.keys()) {
            if before.get(c) != self.edges.get(c) {
                changed.insert(*c);
            }
        }
        changed
    }

    /// Removes the weakest edge of every parent cycle. The rules make cycles impossible in
    /// exact geometry (a support is strictly lower, a container strictly larger), but noisy
    /// voxels must never be able to create one, so the invariant is enforced here too.
    fn break_cycles(&mut self) {
        loop {
            let Some(cycle) = self.find_cycle() else {
                return;
            };
            let weakest = cycle
                .iter()
                .filter_map(|c| self.edges.get(c))
                .min_by(|a, b| {
                    a.confidence
                        .total_cmp(&b.confidence)
                        .then(a.child.cmp(&b.child))
                })
                .map(|e| e.child);
            match weakest {
                Some(child) => {
                    self.edges.remove(&child);
                }
                None => return,
            }
        }
    }

    /// A list of children forming a parent cycle, if any.
    pub fn find_cycle(&self) -> Option<Vec<u32>> {
        for &start in self.edges.keys() {
            let mut path = vec![start];
            let mut seen = BTreeSet::from([start]);
            let mut node = start;
            while let Some(parent) = self.edges.get(&node).and_then(|e| e.parent) {
                if parent == start {
                    return Some(path);
                }
                if !seen.insert(parent) {
                    break;
                }
                path.push(parent);
                node = parent;
            }
        }
        None
    }

    /// The children of `parent` (None = the floor), sorted.
    pub fn children_of(&self, parent: Option<u32>) -> Vec<u32> {
        self.edges
            .values()
            .filter(|e| e.parent == parent)
            .map(|e| e.child)
            .collect()
    }
}

fn prepare<'a>(o: &ObjectGeometry<'a>, s: Real, cfg: &SceneGraphConfig) -> Prepared<'a> {
    let mut lo = [i32::MAX; 3];
    let mut hi = [i32::MIN; 3];
    for k in o.keys {
        for a in 0..3 {
            lo[a] = lo[a].min(k[a]);
            hi[a] = hi[a].max(k[a]);
        }
    }
    let h = 0.5 * s;
    Prepared {
        id: o.id,
        class: o.class,
        is_part: cfg.part_classes.iter().any(|c| c == o.class),
        keys: o.keys,
        min_z: lo[2] as Real * s - h,
        aabb_min: Point3::new(
            lo[0] as Real * s - h,
            lo[1] as Real * s - h,
            lo[2] as Real * s - h,
        ),
        aabb_max: Point3::new(
            hi[0] as Real * s + h,
            hi[1] as Real * s + h,
            hi[2] as Real * s + h,
        ),
        top_z: robust_top_key(o.keys) as Real * s,
        footprint: Footprint::of_keys(o.keys),
    }
}

fn centre(k: &VoxelKey, s: Real) -> Point3 {
    Point3::new(k[0] as Real * s, k[1] as Real * s, k[2] as Real * s)
}

fn aabb_gap(a: &Prepared<'_>, b: &Prepared<'_>) -> Real {
    let mut gap: Real = 0.0;
    for i in 0..3 {
        let d = (b.aabb_min[i] - a.aabb_max[i]).max(a.aabb_min[i] - b.aabb_max[i]);
        gap = gap.max(d);
    }
    gap
}

/// "belong": a part belongs to the non-part object with the most voxels within
/// `belong_radius_m` of the part's voxels.
fn belong_edge(
    part: &Prepared<'_>,
    all: &[Prepared<'_>],
    s: Real,
    cfg: &SceneGraphConfig,
) -> Option<Edge> {
    let r = cfg.belong_radius_m;
    let part_points: Vec<Point3> = part.keys.iter().map(|k| centre(k, s)).collect();
    let r2 = r * r;
    let mut best: Option<(usize, u32)> = None;
    let mut total = 0usize;
    for other in all.iter().filter(|o| !o.is_part && o.id != part.id) {
        if aabb_gap(part, other) > r {
            continue;
        }
        // Parts are small (tens to hundreds of voxels): a box test first, then an exact scan.
        let near = other
            .keys
            .iter()
            .map(|k| centre(k, s))
            .filter(|p| {
                (0..3).all(|i| p[i] >= part.aabb_min[i] - r && p[i] <= part.aabb_max[i] + r)
                    && part_points.iter().any(|q| (q - p).norm_squared() <= r2)
            })
            .count();
        total += near;
        if near > 0 && best.is_none_or(|(n, id)| near > n || (near == n && other.id < id)) {
            best = Some((near, other.id));
        }
    }
    best.map(|(n, id)| Edge {
        child: part.id,
        parent: Some(id),
        relation: Relation::Belong,
        confidence: n as Real / total.max(1) as Real,
    })
}

/// Convex hull of a container's voxel centres, `None` when degenerate (flat or too few).
fn hull_of(keys: &[VoxelKey], s: Real) -> Option<ConvexPolyhedron> {
    if keys.len() < 4 {
        return None;
    }
    let points: Vec<Point3> = keys.iter().map(|k| centre(k, s)).collect();
    ConvexPolyhedron::from_convex_hull(&points)
}

/// "inside": more than `inside_min_fraction` of the object's voxels lie in a container's
/// convex hull (within half a voxel, since hulls are of voxel centres), and its top lies
/// `inside_below_top_m` under the container's top surface. The smallest such
/// container wins (a box inside a cabinet inside a room-sized shelf is inside the box).
fn inside_edge(
    obj: &Prepared<'_>,
    all: &[Prepared<'_>],
    hulls: &BTreeMap<u32, ConvexPolyhedron>,
    s: Real,
    cfg: &SceneGraphConfig,
) -> Option<Edge> {
    let iso = crate::geometry::math::Iso3::identity();
    let mut best: Option<(Real, Real, u32)> = None; // (volume, fraction, id)
    for c in all.iter().filter(|c| c.id != obj.id) {
        let Some(hull) = hulls.get(&c.id) else {
            continue;
        };
        // Cheap reject: the object's box must lie within the container's box.
        let inside_box = (0..3)
            .all(|i| obj.aabb_min[i] >= c.aabb_min[i] - s && obj.aabb_max[i] <= c.aabb_max[i] + s);
        // Inside lies under the container's top surface; a flat thing lying on a noisy top
        // sinks into it and into the hull of the voxels scattered above it.
        let under_top = obj.aabb_max.z - 0.5 * s <= c.top_z - cfg.inside_below_top_m + 1e-6;
        if !inside_box || !under_top || obj.keys.len() >= c.keys.len() {
            continue;
        }
        let inside = obj
            .keys
            .iter()
            .filter(|k| hull.distance_to_point(&iso, &centre(k, s), true) <= 0.5 * s)
            .count();
        let fraction = inside as Real / obj.keys.len() as Real;
        if fraction > cfg.inside_min_fraction {
            let ext = c.aabb_max - c.aabb_min;
            let volume = ext.x * ext.y * ext.z;
            if best.is_none_or(|(v, _, id)| volume < v || (volume == v && c.id < id)) {
                best = Some((volume, fraction, c.id));
            }
        }
    }
    best.map(|(_, fraction, id)| Edge {
        child: obj.id,
        parent: Some(id),
        relation: Relation::Inside,
        confidence: fraction,
    })
}

/// The non-part objects that start lower than `obj` and overlap it in xy: its candidate
/// supports (a support is strictly lower than what it carries).
fn lower_neighbours<'a, 'p>(
    obj: &'a Prepared<'p>,
    all: &'a [Prepared<'p>],
) -> impl Iterator<Item = &'a Prepared<'p>> + 'a {
    all.iter().filter(move |b| {
        !b.is_part
            && b.id != obj.id
            && b.min_z < obj.min_z
            && b.aabb_min.x <= obj.aabb_max.x
            && b.aabb_max.x >= obj.aabb_min.x
            && b.aabb_min.y <= obj.aabb_max.y
            && b.aabb_max.y >= obj.aabb_min.y
    })
}

/// Footprint cells of `obj` with some other object's voxels just below its lowest point, within
/// `contact_m` (for the floor fallback; computed only when no support was found). Only what
/// could touch it counts: a table top mapped without its legs has a chair's seat 0.15-0.25 m
/// under it, which carries nothing of the table.
fn covered_below(obj: &Prepared<'_>, all: &[Prepared<'_>], s: Real, contact_m: Real) -> usize {
    let mut cells: BTreeSet<[i32; 2]> = BTreeSet::new();
    for b in lower_neighbours(obj, all) {
        cells.extend(
            b.keys
                .iter()
                .filter(|k| {
                    let (lo, hi) = ((k[2] as Real - 0.5) * s, (k[2] as Real + 0.5) * s);
                    lo < obj.min_z && hi >= obj.min_z - contact_m
                })
                .map(|k| [k[0], k[1]])
                .filter(|c| obj.footprint.cells.binary_search(c).is_ok()),
        );
    }
    cells.len()
}

/// The floor fallback of `on_edge` applies while other objects lie under less than this share
/// of the object's footprint (a table leg under a chair's seat is not a support).
const UNSUPPORTED_MAX_COVERED: Real = 0.1;

/// "on": on the floor when the lowest point is below `on_floor_max_z_m`; otherwise on the
/// object below whose support surface covers more than `on_min_overlap` of the object's
/// footprint, the highest such surface winning ("closest in height").
fn on_edge(
    obj: &Prepared<'_>,
    all: &[Prepared<'_>],
    supports: &BTreeMap<u32, SupportSurfaces>,
    s: Real,
    cfg: &SceneGraphConfig,
) -> Option<Edge> {
    if obj.min_z < cfg.on_floor_max_z_m {
        return Some(Edge {
            child: obj.id,
            parent: None,
            relation: Relation::On,
            confidence: 1.0,
        });
    }
    // `hidden`: the deeper band, where a surface at least as large as the object's footprint
    // also supports whatever lies within the support's whole footprint (a shelf board whose
    // back the board above hides, with an apple on that back).
    let support_in = |below: Real, hidden: bool| {
        let mut best: Option<(Real, Real, u32)> = None; // (surface height, overlap, id)
        for b in lower_neighbours(obj, all) {
            let Some(surfaces) = supports.get(&b.id) else {
                continue;
            };
            let band_lo = obj.min_z - below;
            let band_hi = obj.min_z + cfg.support_band_above_m;
            let mut found = surfaces
                .best_under(&obj.footprint, band_lo, band_hi, s)
                .filter(|&(_, overlap)| overlap > cfg.on_min_overlap);
            if found.is_none()
                && hidden
                && let Some((top, widest)) = surfaces.widest_piece(band_lo, band_hi, s)
                && widest >= obj.footprint.area_cells()
                && let Some(whole) = CellHull::of_cells(&b.footprint.cells)
            {
                let inside = obj
                    .footprint
                    .cells
                    .iter()
                    .filter(|c| whole.contains(**c))
                    .count();
                let overlap = inside as Real / obj.footprint.area_cells().max(1) as Real;
                found = (overlap > cfg.on_min_overlap).then_some((top, overlap));
            }
            if let Some((top, overlap)) = found
                && best.is_none_or(|(h, _, id)| top > h || (top == h && b.id < id))
            {
                best = Some((top, overlap, b.id));
            }
        }
        best.map(|(_, overlap, id)| (overlap, id))
    };
    // No view sees an object's underside: when nothing supports its lowest seen voxel, the
    // surface it rests on may lie deeper (the seen cap of an orange on a shelf top starts 5-6 cm
    // over it). Lower confidence: contact unseen.
    let hidden = cfg.support_band_hidden_below_m;
    let best = support_in(cfg.support_band_below_m, false).or_else(|| {
        (hidden > cfg.support_band_below_m)
            .then(|| support_in(hidden, true).map(|(overlap, id)| (0.5 * overlap, id)))
            .flatten()
    });
    match best {
        Some((overlap, id)) => Some(Edge {
            child: obj.id,
            parent: Some(id),
            relation: Relation::On,
            confidence: overlap.min(1.0),
        }),
        // Nothing in a home floats: an object with nothing under it stands on the floor on
        // parts the cameras never saw (a chair pushed under a table shows its seat and the top
        // of its back, not its legs). Something touching much of it from below (a box
        // overhanging a table edge) is a support we cannot decide on: no edge. Lower
        // confidence: contact unseen.
        None if cfg.unsupported_on_floor
            && (covered_below(obj, all, s, cfg.support_band_below_m) as Real)
                < UNSUPPORTED_MAX_COVERED * obj.footprint.area_cells() as Real =>
        {
            Some(Edge {
                child: obj.id,
                parent: None,
                relation: Relation::On,
                confidence: 0.5,
            })
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: Real = 0.01;

    /// Voxel keys of a solid box given in centimetres, [lo, hi) per axis.
    fn solid(lo: [i32; 3], hi: [i32; 3]) -> Vec<VoxelKey> {
        let mut v = Vec::new();
        for x in lo[0]..hi[0] {
            for y in lo[1]..hi[1] {
                for z in lo[2]..hi[2] {
                    v.push([x, y, z]);
                }
            }
        }
        v
    }

    /// Only the surface voxels of a box (what a depth camera sees of a closed box).
    fn shell(lo: [i32; 3], hi: [i32; 3]) -> Vec<VoxelKey> {
        solid(lo, hi)
            .into_iter()
            .filter(|k| (0..3).any(|a| k[a] == lo[a] || k[a] == hi[a] - 1))
            .collect()
    }

    fn minus(a: Vec<VoxelKey>, b: &[VoxelKey]) -> Vec<VoxelKey> {
        let b: BTreeSet<VoxelKey> = b.iter().copied().collect();
        a.into_iter().filter(|k| !b.contains(k)).collect()
    }

    struct Scene {
        objects: Vec<(u32, &'static str, Vec<VoxelKey>)>,
    }

    impl Scene {
        fn geometry(&self) -> Vec<ObjectGeometry<'_>> {
            self.objects
                .iter()
                .map(|(id, class, keys)| ObjectGeometry {
                    id: *id,
                    class,
                    keys,
                })
                .collect()
        }
    }

    /// A kitchen corner: a table with a mug (whose footprint hides the table top under it), a
    /// plate with an apple on it, a book on the floor, and a cabinet with a handle, a box
    /// inside and a bottle on top.
    fn kitchen() -> Scene {
        let mug = solid([20, 20, 76], [28, 28, 86]);
        let plate = solid([50, 50, 76], [70, 70, 78]);
        let apple = solid([56, 56, 78], [64, 64, 86]);
        // Table: 1 m x 1 m top 4 cm thick at 72-76 cm, four legs. The top voxels right under
        // the mug and the plate were never seen.
        let mut table = solid([0, 0, 72], [100, 100, 76]);
        for (x, y) in [(0, 0), (95, 0), (0, 95), (95, 95)] {
            table.extend(solid([x, y, 0], [x + 5, y + 5, 72]));
        }
        let hidden_top = [
            solid([20, 20, 75], [28, 28, 76]),
            solid([50, 50, 75], [70, 70, 76]),
        ]
        .concat();
        let table = minus(table, &hidden_top);
        let book = solid([150, 0, 0], [170, 30, 5]);
        // Cabinet: a closed shell 60 x 40 x 80 cm at x 200..260 with an internal board, the
        // handle sticking out of its front (y = 40).
        let mut cabinet = shell([200, 0, 0], [260, 40, 80]);
        cabinet.extend(solid([201, 1, 40], [259, 39, 41]));
        let handle = solid([225, 40, 50], [235, 43, 53]);
        let inner_box = solid([210, 10, 41], [230, 30, 55]);
        let bottle = solid([220, 15, 80], [226, 21, 100]);
        Scene {
            objects: vec![
                (1, "table", table),
                (2, "mug", mug),
                (3, "plate", plate),
                (4, "apple", apple),
                (5, "book", book),
                (6, "cabinet", cabinet),
                (7, "handle", handle),
                (8, "box", inner_box),
                (9, "bottle", bottle),
            ],
        }
    }

    fn parent(g: &SceneGraph, child: u32) -> Option<(Option<u32>, Relation)> {
        g.edges.get(&child).map(|e| (e.parent, e.relation))
    }

    /// Depth noise thickens a cabinet's top into two layers with a few voxels above them; a
    /// phone lying on it sinks into that skin and into the hull the stray voxels span. It lies
    /// on the cabinet, not inside (seeds 3, 7, 13, 16, 18-20 with depth noise).
    #[test]
    fn a_phone_sunk_into_a_noisy_cabinet_top_is_on_it() {
        let mut cabinet = shell([200, 0, 0], [260, 40, 80]);
        cabinet.extend(solid([200, 0, 80], [260, 40, 81]));
        cabinet.extend([[200, 0, 81], [259, 0, 81], [200, 39, 81], [259, 39, 81]]);
        let phone = solid([205, 5, 79], [215, 12, 81]);
        let inner_box = solid([210, 10, 41], [230, 30, 55]);
        let scene = Scene {
            objects: vec![
                (6, "cabinet", cabinet),
                (8, "box", inner_box),
                (10, "phone", phone),
            ],
        };
        let cfg = SceneGraphConfig::default();
        let g = SceneGraph::build(&scene.geometry(), S, &cfg);
        assert_eq!(parent(&g, 10), Some((Some(6), Relation::On)));
        assert_eq!(parent(&g, 8), Some((Some(6), Relation::Inside)));
    }

    /// No view sees an object's underside. An apple on a shelf's low board is seen from 6 cm
    /// above the board up (seed 119), an orange on a shelf top as its upper cap (seed 118): they
    /// rest on the board and the top, not on the floor. An apple 30 cm over a board (on
    /// something unmapped) is not on it.
    #[test]
    fn an_object_whose_underside_no_view_saw_rests_on_the_surface_below() {
        // A shelf: two side panels, a low board at z 20-22 cm, a top at 141-143 cm.
        let mut shelf = solid([0, 0, 20], [2, 30, 143]);
        shelf.extend(solid([78, 0, 20], [80, 30, 143]));
        shelf.extend(solid([2, 15, 20], [78, 30, 23])); // the board's front half only
        shelf.extend(solid([2, 0, 141], [78, 30, 144]));
        let apple = shell([30, 3, 28], [38, 12, 33]); // 9 cm wide, seen from 28 cm up, at the back
        let orange = solid([40, 10, 149], [45, 17, 151]); // a 7 cm cap, 6 cm over the top
        let high = shell([50, 16, 52], [58, 25, 57]); // 30 cm over the board
        let scene = Scene {
            objects: vec![
                (1, "shelf", shelf),
                (2, "apple", apple),
                (3, "orange", orange),
                (4, "apple", high),
            ],
        };
        let cfg = SceneGraphConfig::default();
        let g = SceneGraph::build(&scene.geometry(), S, &cfg);
        assert_eq!(parent(&g, 2), Some((Some(1), Relation::On)));
        assert_eq!(parent(&g, 3), Some((Some(1), Relation::On)));
        assert_ne!(parent(&g, 4).and_then(|p| p.0), Some(1));
        // DovSG's band alone: nothing under them, so the floor.
        let dovsg = SceneGraphConfig {
            support_band_hidden_below_m: 0.0,
            ..cfg
        };
        let g = SceneGraph::build(&scene.geometry(), S, &dovsg);
        assert_eq!(parent(&g, 2), Some((None, Relation::On)));
        assert_eq!(parent(&g, 3), Some((None, Relation::On)));
    }

    #[test]
    fn kitchen_relations_are_exact() {
        let scene = kitchen();
        let g = SceneGraph::build(&scene.geometry(), S, &SceneGraphConfig::default());
        assert_eq!(parent(&g, 1), Some((None, Relation::On)), "table on floor");
        assert_eq!(parent(&g, 2), Some((Some(1), Relation::On)), "mug on table");
        assert_eq!(
            parent(&g, 3),
            Some((Some(1), Relation::On)),
            "plate on table"
        );
        assert_eq!(
            parent(&g, 4),
            Some((Some(3), Relation::On)),
            "apple on plate, not table"
        );
        assert_eq!(parent(&g, 5), Some((None, Relation::On)), "book on floor");
        assert_eq!(
            parent(&g, 6),
            Some((None, Relation::On)),
            "cabinet on floor"
        );
        assert_eq!(
            parent(&g, 7),
            Some((Some(6), Relation::Belong)),
            "handle of cabinet"
        );
        assert_eq!(
            parent(&g, 8),
            Some((Some(6), Relation::Inside)),
            "box inside cabinet"
        );
        assert_eq!(
            parent(&g, 9),
            Some((Some(6), Relation::On)),
            "bottle on cabinet"
        );
        assert_eq!(g.edges.len(), 9);
        assert!(g.find_cycle().is_none());
        assert!(
            g.edges
                .values()
                .all(|e| e.confidence > 0.0 && e.confidence <= 1.0)
        );
    }

    #[test]
    fn footprint_mostly_off_the_support_is_not_on_it() {
        // A box hanging 70 % over the table edge is not "on" the table (overlap 0.3 < 0.6).
        let table = solid([0, 0, 72], [100, 100, 76]);
        let overhang = solid([90, 0, 76], [124, 20, 80]);
        let objects = [
            ObjectGeometry {
                id: 1,
                class: "table",
                keys: &table,
            },
            ObjectGeometry {
                id: 2,
                class: "box",
                keys: &overhang,
            },
        ];
        let g = SceneGraph::build(&objects, S, &SceneGraphConfig::default());
        assert_eq!(parent(&g, 2), None);
    }

    /// A chair pushed under a table, mapped without its legs (the table hid them): the table
    /// is above it, one table leg stands inside its footprint; it stands on the floor.
    #[test]
    fn chair_without_legs_under_a_table_is_on_the_floor() {
        let mut table = solid([0, 0, 72], [100, 60, 76]);
        for (x, y) in [(0, 0), (96, 0), (0, 56), (96, 56)] {
            table.extend(solid([x, y, 0], [x + 4, y + 4, 72]));
        }
        let mut chair = solid([-20, 40, 45], [22, 82, 49]); // seat, over the leg at (0, 56)
        chair.extend(solid([-20, 79, 80], [22, 82, 91])); // the back's top above the table
        let objects = [
            ObjectGeometry {
                id: 1,
                class: "table",
                keys: &table,
            },
            ObjectGeometry {
                id: 2,
                class: "chair",
                keys: &chair,
            },
        ];
        let g = SceneGraph::build(&objects, S, &SceneGraphConfig::default());
        assert_eq!(parent(&g, 2), Some((None, Relation::On)));
        assert_eq!(parent(&g, 1), Some((None, Relation::On)));
    }

    /// The other side of the same scene (seed 16): a table against a wall, mapped as its top
    /// alone (the legs never seen), with a chair pushed under it whose seat lies under a fifth
    /// of the top, 0.16 m below it. The seat carries nothing of the table: it stands on the
    /// floor. A box whose bottom touches a table it overhangs stays without an edge
    /// (`footprint_mostly_off_the_support_is_not_on_it`).
    #[test]
    fn table_top_over_a_chair_seat_is_on_the_floor() {
        let top = solid([0, 0, 65], [70, 90, 77]);
        let table_edge = |chair: &[VoxelKey]| {
            let objects = [
                ObjectGeometry {
                    id: 1,
                    class: "table",
                    keys: &top,
                },
                ObjectGeometry {
                    id: 2,
                    class: "chair",
                    keys: chair,
                },
            ];
            let g = SceneGraph::build(&objects, S, &SceneGraphConfig::default());
            (parent(&g, 1), g.edges.get(&1).map(|e| e.confidence))
        };
        let mut chair = solid([50, 20, 45], [92, 62, 49]); // seat: 20 of 70 cm under the top
        chair.extend(solid([88, 20, 49], [92, 62, 91])); // back, beside the top
        assert_eq!(
            table_edge(&chair),
            (Some((None, Relation::On)), Some(0.5)),
            "on the floor, contact unseen"
        );
        // The same seat 3 cm under the top touches it: no support can be decided.
        let mut touching = solid([50, 20, 60], [92, 62, 64]);
        touching.extend(solid([88, 20, 64], [92, 62, 91]));
        assert_eq!(table_edge(&touching), (None, None));
    }

    #[test]
    fn empty_and_single_objects() {
        let g = SceneGraph::build(&[], S, &SceneGraphConfig::default());
        assert!(g.edges.is_empty());
        let one = vec![[0, 0, 50]];
        let g = SceneGraph::build(
            &[ObjectGeometry {
                id: 4,
                class: "pen",
                keys: &one,
            }],
            S,
            &SceneGraphConfig::default(),
        );
        let e = g.edges.get(&4).expect("nothing under it: on the floor");
        assert_eq!(
            (e.parent, e.relation, e.confidence),
            (None, Relation::On, 0.5)
        );
        let strict = SceneGraphConfig {
            unsupported_on_floor: false,
            ..SceneGraphConfig::default()
        };
        let g = SceneGraph::build(
            &[ObjectGeometry {
                id: 4,
                class: "pen",
                keys: &one,
            }],
            S,
            &strict,
        );
        assert!(g.edges.is_empty(), "a floating voxel has no support");
        let empty: Vec<VoxelKey> = Vec::new();
        let g = SceneGraph::build(
            &[ObjectGeometry {
                id: 4,
                class: "pen",
                keys: &empty,
            }],
            S,
            &SceneGraphConfig::default(),
        );
        assert!(g.edges.is_empty());
    }

    #[test]
    fn interpenetrating_objects_never_form_a_cycle() {
        // Two identical boxes at the same height (a duplicate): neither is strictly lower, so
        // neither supports the other.
        let a = solid([0, 0, 50], [10, 10, 60]);
        let table = solid([-20, -20, 46], [30, 30, 50]);
        let objects = [
            ObjectGeometry {
                id: 1,
                class: "box",
                keys: &a,
            },
            ObjectGeometry {
                id: 2,
                class: "box",
                keys: &a,
            },
            ObjectGeometry {
                id: 3,
                class: "table",
                keys: &table,
            },
        ];
        let cfg = SceneGraphConfig {
            container_classes: vec!["box".into()],
            ..SceneGraphConfig::default()
        };
        let g = SceneGraph::build(&objects, S, &cfg);
        assert!(g.find_cycle().is_none());
        assert_eq!(parent(&g, 1), Some((Some(3), Relation::On)));
        assert_eq!(parent(&g, 2), Some((Some(3), Relation::On)));
    }

    #[test]
    fn cycles_are_broken_at_the_weakest_edge() {
        let mut g = SceneGraph::default();
        for (child, parent, confidence) in [(1, 2, 0.9), (2, 3, 0.4), (3, 1, 0.8), (4, 1, 0.7)] {
            g.edges.insert(
                child,
                Edge {
                    child,
                    parent: Some(parent),
                    relation: Relation::On,
                    confidence,
                },
            );
        }
        assert!(g.find_cycle().is_some());
        g.break_cycles();
        assert!(g.find_cycle().is_none());
        assert!(!g.edges.contains_key(&2), "the 0.4 edge goes");
        assert_eq!(g.edges.len(), 3);
    }

    #[test]
    fn local_recompute_touches_only_the_given_children() {
        let mut scene = kitchen();
        let cfg = SceneGraphConfig::default();
        let mut g = SceneGraph::build(&scene.geometry(), S, &cfg);
        // Mark an unaffected edge so any recomputation of it would be visible.
        if let Some(e) = g.edges.get_mut(&5) {
            e.confidence = 0.123;
        }
        // The mug moves from the table onto the floor; the apple is removed.
        scene.objects[1].2 = solid([300, 300, 0], [308, 308, 10]);
        scene.objects.retain(|o| o.0 != 4);
        let affected: BTreeSet<u32> = [2, 1, 3].into_iter().collect();
        let changed = g.recompute(&scene.geometry(), &affected, S, &cfg);
        assert_eq!(
            changed,
            [2, 4].into_iter().collect(),
            "mug moved, apple gone"
        );
        assert_eq!(parent(&g, 2), Some((None, Relation::On)));
        assert_eq!(parent(&g, 4), None);
        assert_eq!(g.edges.get(&5).map(|e| e.confidence), Some(0.123));
        // A full rebuild agrees with the local update on every edge but the marked one.
        let full = SceneGraph::build(&scene.geometry(), S, &cfg);
        for (child, e) in &full.edges {
            assert_eq!(
                g.edges.get(child).map(|x| (x.parent, x.relation)),
                Some((e.parent, e.relation))
            );
        }
    }
}
