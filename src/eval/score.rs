//! Scoring a memory against the ground truth of a synthetic home: object precision and
//! recall (match by class and centroid distance), duplicates, centroid error, and the
//! scene-graph metrics of the paper (SGA: the graph exactly right; edge precision/recall).

use crate::config::SimConfig;
use crate::geometry::math::Iso3;
use crate::geometry::math::Real;
use crate::memory::graph_json::SceneGraphJson;
use crate::memory::scene_graph::Relation;
use crate::sim::SimError;
use crate::sim::change::{Change, ChangeWhat};
use crate::sim::generate::{VIS_FACTOR, VIS_MIN_FRAMES, views_visibility};
use crate::sim::render::{RenderBuffers, RenderMode, Renderer};
use crate::sim::scene::{ObjectKind, ObjectTruth, Relation as TrueRelation, Scene};
use crate::sim::trajectory::{camera_link_from_optical, d455_camera, downscaled};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};

/// Default match distance between a mapped and a true centroid, metres (issue: 0.15 m).
pub const MATCH_DISTANCE_M: Real = 0.15;

/// Resolution divisor of the renders that find the observed surfaces.
const OBSERVED_FACTOR: u32 = 2;
/// Voxel edge of the ideal observed surface, metres (the map's default).
const OBSERVED_VOXEL_M: Real = 0.01;
/// Fewer observed voxels than this (a 4 x 5 cm patch) are a sliver no detector reports: a
/// perfect map knows such an object only from before (a handle carried by its opened door),
/// and its reference is the volumetric centroid ([`Truth::centroid`]'s fallback).
const MIN_OBSERVED_VOXELS: usize = 20;

/// The centroid of the surface of each object that the camera poses `map_from_camera_link`
/// can see, voxelised at 1 cm: the centroid a perfect voxel map would have (objects seen as
/// less than [`MIN_OBSERVED_VOXELS`] are left out). The volumetric
/// centroid of a cabinet lies inside it, where no camera sees anything; comparing a mapped
/// centroid with it would fault the map for the laws of optics.
pub fn observed_centroids(
    scene: &Scene,
    cfg: &SimConfig,
    poses: &[Iso3],
) -> Result<BTreeMap<u32, [Real; 3]>, SimError> {
    let renderer = Renderer::new(scene)?;
    let cam = downscaled(
        &d455_camera(cfg.image_width, cfg.image_height, cfg.fx_px, cfg.fy_px),
        OBSERVED_FACTOR,
    );
    let optical = camera_link_from_optical();
    let mut buf = RenderBuffers::new();
    let mut voxels: BTreeMap<u32, BTreeSet<[i32; 3]>> = BTreeMap::new();
    for pose in poses {
        let map_from_optical = pose * optical;
        renderer.render(&cam, &map_from_optical, RenderMode::IdsOnly, &mut buf);
        for v in 0..cam.height {
            for u in 0..cam.width {
                let i = (v * cam.width + u) as usize;
                let id = buf.ids[i];
                let Some(z) = buf.depth.get(u, v).filter(|_| id != 0) else {
                    continue;
                };
                let p =
                    map_from_optical.transform_point(&cam.back_project(u as Real, v as Real, z));
                let key = [
                    (p.x / OBSERVED_VOXEL_M).round() as i32,
                    (p.y / OBSERVED_VOXEL_M).round() as i32,
                    (p.z / OBSERVED_VOXEL_M).round() as i32,
                ];
                voxels.entry(id).or_default().insert(key);
            }
        }
    }
    Ok(voxels
        .into_iter()
        .filter(|(_, keys)| keys.len() >= MIN_OBSERVED_VOXELS)
        .map(|(id, keys)| {
            let n = keys.len() as f64;
            let mut sum = [0.0f64; 3];
            for k in &keys {
                for a in 0..3 {
                    sum[a] += k[a] as f64;
                }
            }
            let c = [0, 1, 2].map(|a| (sum[a] / n * OBSERVED_VOXEL_M as f64) as Real);
            (id, c)
        })
        .collect())
}

/// The objects seen from `poses` by the rule that makes an object visible to the scan
/// (at least [`VIS_MIN_FRAMES`] frames with [`VIS_MIN_SAMPLES`](crate::sim::generate::VIS_MIN_SAMPLES) samples at
/// 1/[`VIS_FACTOR`] resolution): the objects a map built from those views is expected to hold.
pub fn seen_by_views(
    scene: &Scene,
    cfg: &SimConfig,
    poses: &[Iso3],
) -> Result<BTreeSet<u32>, SimError> {
    if poses.is_empty() {
        return Ok(BTreeSet::new());
    }
    let cam = downscaled(
        &d455_camera(cfg.image_width, cfg.image_height, cfg.fx_px, cfg.fy_px),
        VIS_FACTOR,
    );
    Ok(views_visibility(scene, &cam, poses)?
        .into_iter()
        .filter(|&(_, frames)| frames >= VIS_MIN_FRAMES)
        .map(|(id, _)| id)
        .collect())
}

/// The truth a map is scored against: the scene, and where each object's observed surface
/// lies (from [`observed_centroids`]).
#[derive(Clone, Debug)]
pub struct Truth<'a> {
    pub scene: &'a Scene,
    pub observed: BTreeMap<u32, [Real; 3]>,
}

impl<'a> Truth<'a> {
    /// A truth whose observed centroids are the volumetric ones (exact for tests that build
    /// the map from the true shapes).
    pub fn volumetric(scene: &'a Scene) -> Self {
        Self {
            scene,
            observed: BTreeMap::new(),
        }
    }

    /// The centroid matching uses for a true object.
    pub fn centroid(&self, t: &ObjectTruth) -> [Real; 3] {
        self.observed.get(&t.id).copied().unwrap_or(t.centroid)
    }

    /// A true object the map is expected to hold: visible, and not structure (floor, walls).
    pub fn expected(&self) -> Vec<ObjectTruth> {
        self.scene
            .truth()
            .into_iter()
            .filter(|t| t.visible && !t.hidden && t.kind != ObjectKind::Structure)
            .collect()
    }
}

/// The one-to-one matching of mapped objects to true objects.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Matching {
    /// map id -> true id.
    pub map_to_true: BTreeMap<u32, u32>,
    /// Mapped objects matching no true object although one of their class lies within the
    /// distance (a second copy of an object already matched).
    pub duplicates: Vec<u32>,
    /// Mapped objects matching nothing at all.
    pub false_positives: Vec<u32>,
    /// True objects nobody matched.
    pub missed: Vec<u32>,
    /// Distance of each matched pair, metres, by map id.
    pub distances: BTreeMap<u32, Real>,
}

/// Euclidean distance of two centroids, metres.
pub(crate) fn dist(a: &[Real; 3], b: &[Real; 3]) -> Real {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Greedy one-to-one matching by class and centroid distance, nearest pairs first (ties by
/// ids, so the result is deterministic).
pub fn match_objects(map: &SceneGraphJson, truth: &Truth<'_>, max_distance_m: Real) -> Matching {
    let expected = truth.expected();
    let mut pairs: Vec<(Real, u32, u32)> = Vec::new();
    for m in &map.objects {
        for t in expected.iter().filter(|t| t.class == m.class) {
            let d = dist(&m.centroid, &truth.centroid(t));
            if d <= max_distance_m {
                pairs.push((d, m.id, t.id));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut out = Matching::default();
    let mut used_true = BTreeSet::new();
    for (d, m, t) in pairs {
        if out.map_to_true.contains_key(&m) || used_true.contains(&t) {
            continue;
        }
        out.map_to_true.insert(m, t);
        out.distances.insert(m, d);
        used_true.insert(t);
    }
    for m in &map.objects {
        if out.map_to_true.contains_key(&m.id) {
            continue;
        }
        let near_same_class = expected
            .iter()
            .any(|t| t.class == m.class && dist(&m.centroid, &truth.centroid(t)) <= max_distance_m);
        if near_same_class {
            out.duplicates.push(m.id);
        } else {
            out.false_positives.push(m.id);
        }
    }
    out.missed = expected
        .iter()
        .map(|t| t.id)
        .filter(|id| !used_true.contains(id))
        .collect();
    out
}

/// Object-level scores of one map.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ObjectScores {
    pub expected: usize,
    pub mapped: usize,
    pub matched: usize,
    pub recall: Real,
    pub precision: Real,
    pub duplicates: usize,
    pub mean_centroid_error_m: Real,
    pub max_centroid_error_m: Real,
    pub missed_classes: Vec<String>,
    pub false_positive_classes: Vec<String>,
}

/// Scores a map's objects.
pub fn score_objects(map: &SceneGraphJson, truth: &Truth<'_>, matching: &Matching) -> ObjectScores {
    let expected = truth.expected();
    let matched = matching.map_to_true.len();
    let errors: Vec<Real> = matching.distances.values().copied().collect();
    let class_of_true: BTreeMap<u32, &str> =
        expected.iter().map(|t| (t.id, t.class.as_str())).collect();
    let class_of_map: BTreeMap<u32, &str> = map
        .objects
        .iter()
        .map(|o| (o.id, o.class.as_str()))
        .collect();
    ObjectScores {
        expected: expected.len(),
        mapped: map.objects.len(),
        matched,
        recall: ratio(matched, expected.len()),
        precision: ratio(matched, map.objects.len()),
        duplicates: matching.duplicates.len(),
        mean_centroid_error_m: if errors.is_empty() {
            0.0
        } else {
            errors.iter().sum::<Real>() / errors.len() as Real
        },
        max_centroid_error_m: errors.iter().copied().fold(0.0, Real::max),
        missed_classes: matching
            .missed
            .iter()
            .filter_map(|id| class_of_true.get(id).map(|c| c.to_string()))
            .collect(),
        false_positive_classes: matching
            .false_positives
            .iter()
            .chain(&matching.duplicates)
            .filter_map(|id| class_of_map.get(id).map(|c| c.to_string()))
            .collect(),
    }
}

/// `a / b`, 1 when both are 0 (nothing expected, nothing found).
pub fn ratio(a: usize, b: usize) -> Real {
    if b == 0 {
        if a == 0 { 1.0 } else { 0.0 }
    } else {
        a as Real / b as Real
    }
}

/// A node of an edge as the scorer sees it: a true object, or a mapped object that matches
/// none (its edges can only be wrong).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Node {
    True(u32),
    Unmatched(u32),
}

/// An edge as (child, parent, relation); parent `None` is the floor.
pub type TrueEdge = (Node, Option<Node>, Relation);

fn relation_of(r: TrueRelation) -> Relation {
    match r {
        TrueRelation::On => Relation::On,
        TrueRelation::Belong => Relation::Belong,
        TrueRelation::Inside => Relation::Inside,
    }
}

/// The true edges among the expected objects (an edge to an unexpected parent is dropped:
/// the map cannot hold it).
pub fn true_edges(truth: &Truth<'_>) -> BTreeSet<TrueEdge> {
    let expected = truth.expected();
    let ids: BTreeSet<u32> = expected.iter().map(|t| t.id).collect();
    expected
        .iter()
        .filter_map(|t| {
            let rel = relation_of(t.relation?);
            match t.parent {
                Some(p) if !ids.contains(&p) => None,
                p => Some((Node::True(t.id), p.map(Node::True), rel)),
            }
        })
        .collect()
}

/// The map's edges translated to true ids through the matching; edges touching an
/// unmatched object stay, naming it, so they count as wrong.
pub fn mapped_edges(map: &SceneGraphJson, matching: &Matching) -> BTreeSet<TrueEdge> {
    let tr = |id: u32| {
        matching
            .map_to_true
            .get(&id)
            .map_or(Node::Unmatched(id), |t| Node::True(*t))
    };
    map.edges
        .iter()
        .map(|e| (tr(e.child), e.parent.map(tr), e.relation))
        .collect()
}

/// Names of the nodes of one scored map: true objects by class and true id, unmatched mapped
/// objects by class and map id.
struct Names<'a> {
    true_class: BTreeMap<u32, &'a str>,
    map_class: BTreeMap<u32, &'a str>,
}

impl<'a> Names<'a> {
    fn new(map: &'a SceneGraphJson, expected: &'a [ObjectTruth]) -> Self {
        Self {
            true_class: expected.iter().map(|t| (t.id, t.class.as_str())).collect(),
            map_class: map
                .objects
                .iter()
                .map(|o| (o.id, o.class.as_str()))
                .collect(),
        }
    }

    fn node(&self, n: Option<Node>) -> String {
        match n {
            None => "the floor".to_string(),
            Some(Node::True(id)) => {
                format!("{} #{id}", self.true_class.get(&id).unwrap_or(&"?"))
            }
            Some(Node::Unmatched(id)) => format!(
                "unmatched {} (map #{id})",
                self.map_class.get(&id).unwrap_or(&"?")
            ),
        }
    }

    fn edge(&self, e: &TrueEdge) -> String {
        let rel = match e.2 {
            Relation::On => "on",
            Relation::Belong => "belongs to",
            Relation::Inside => "inside",
        };
        format!("{} {rel} {}", self.node(Some(e.0)), self.node(e.1))
    }
}

/// Scene-graph scores.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GraphScores {
    pub true_edges: usize,
    pub mapped_edges: usize,
    pub correct_edges: usize,
    pub edge_precision: Real,
    pub edge_recall: Real,
    /// SGA of the paper: 1 only when the mapped graph equals the true graph exactly.
    pub sga: bool,
    /// Mapped edges the truth lacks, in words ("pen #12 on table #3").
    pub wrong_edges: Vec<String>,
    /// True edges the map lacks, in words.
    pub missing_edges: Vec<String>,
}

/// Scores the graph of a map.
pub fn score_graph(map: &SceneGraphJson, truth: &Truth<'_>, matching: &Matching) -> GraphScores {
    let expected = truth.expected();
    let names = Names::new(map, &expected);
    let truth = true_edges(truth);
    let mapped = mapped_edges(map, matching);
    let correct = mapped.intersection(&truth).count();
    GraphScores {
        true_edges: truth.len(),
        mapped_edges: mapped.len(),
        correct_edges: correct,
        edge_precision: ratio(correct, mapped.len()),
        edge_recall: ratio(correct, truth.len()),
        sga: mapped == truth,
        wrong_edges: mapped.difference(&truth).map(|e| names.edge(e)).collect(),
        missing_edges: truth.difference(&mapped).map(|e| names.edge(e)).collect(),
    }
}

/// How many changes of one kind the updated map got right.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ChangeTally {
    pub total: usize,
    pub correct: usize,
}

/// How strictly a change is judged (issue 11). Distances between a mapped centroid and the
/// true one are to the truth's *observed* centroid (see [`observed_centroids`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ChangeRules {
    /// Radius around an old place inside which no mapped object of the class may remain,
    /// metres (the matching radius).
    pub match_distance_m: Real,
    /// The farthest a changed object's mapped centroid may lie from its true new place,
    /// metres.
    pub place_tolerance_m: Real,
    /// ... and, for a move, at most this share of the move distance: a 6 cm move is right
    /// only within 2 cm, so an object that never moved in the map cannot pass.
    pub move_fraction: Real,
}

impl Default for ChangeRules {
    fn default() -> Self {
        Self {
            match_distance_m: MATCH_DISTANCE_M,
            place_tolerance_m: 0.05,
            move_fraction: 1.0 / 3.0,
        }
    }
}

/// Why a change was judged wrong (the first rule it broke, in the order listed).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "fault", rename_all = "snake_case")]
pub enum ChangeFault {
    /// The update was refused, so the memory still holds the old state.
    Refused,
    /// No mapped object matches the changed object.
    NotMapped,
    /// A mapped object of the class (not the match of another true object) remains within
    /// the match radius of the old place: a stale copy, or a removed object still mapped.
    StaleCopy { map_id: u32, distance_m: Real },
    /// The match lies too far from the new place.
    OffPlace { error_m: Real, tolerance_m: Real },
    /// The match's edges differ from the true ones.
    WrongRelation {
        mapped: Vec<String>,
        truth: Vec<String>,
    },
    /// An opened cabinet whose riding parts or revealed contents are not all right.
    PartWrong { object_id: u32 },
}

/// One change the updated map got wrong.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WrongChange {
    pub object_id: u32,
    pub class: String,
    pub what: String,
    #[serde(flatten)]
    pub fault: ChangeFault,
}

impl std::fmt::Display for WrongChange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} #{} {}: ", self.class, self.object_id, self.what)?;
        match &self.fault {
            ChangeFault::Refused => write!(f, "update refused"),
            ChangeFault::NotMapped => write!(f, "not mapped"),
            ChangeFault::StaleCopy { map_id, distance_m } => write!(
                f,
                "map #{map_id} remains {:.2} m from the old place",
                distance_m
            ),
            ChangeFault::OffPlace {
                error_m,
                tolerance_m,
            } => write!(
                f,
                "mapped {:.3} m from the new place (tolerance {:.3} m)",
                error_m, tolerance_m
            ),
            ChangeFault::WrongRelation { mapped, truth } => write!(
                f,
                "edges [{}], true [{}]",
                mapped.join("; "),
                truth.join("; ")
            ),
            ChangeFault::PartWrong { object_id } => {
                write!(f, "its part or content #{object_id} is wrong")
            }
        }
    }
}

/// SCDA of the paper, strictly: the share of changes whose new state is right in the updated
/// map, where every object the update invented counts as one more change, and wrong.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ChangeScores {
    /// correct / (changes + invented).
    pub scda: Real,
    pub by_kind: BTreeMap<String, ChangeTally>,
    /// The changes the map got wrong, with why.
    pub wrong: Vec<WrongChange>,
    /// Mapped objects the update created (ids absent before it) that match no true object.
    pub invented: Vec<u32>,
    /// Moved or removed objects of which a mapped copy stayed at the old place.
    pub stale_copies: usize,
}

/// What one update is judged on.
pub struct ChangeInput<'a> {
    /// The head version after the update, the truth after the change, and their matching.
    pub map: &'a SceneGraphJson,
    pub truth: &'a Truth<'a>,
    pub matching: &'a Matching,
    pub changes: &'a [Change],
    /// Object ids of the memory before the update (to tell the objects it created).
    pub ids_before: &'a BTreeSet<u32>,
    /// The update was refused by a guard.
    pub refused: bool,
}

fn kind_name(what: ChangeWhat) -> String {
    format!("{what:?}").to_lowercase()
}

/// A mapped object of `class` within `radius` of `at`, other than `except` and other than
/// the match of another true object: the nearest, with its distance.
fn remains_near(
    input: &ChangeInput<'_>,
    class: &str,
    at: &[Real; 3],
    true_id: u32,
    except: Option<u32>,
    radius: Real,
) -> Option<(u32, Real)> {
    input
        .map
        .objects
        .iter()
        .filter(|m| m.class == class && Some(m.id) != except)
        .filter(|m| {
            input
                .matching
                .map_to_true
                .get(&m.id)
                .is_none_or(|t| *t == true_id)
        })
        .map(|m| (m.id, dist(&m.centroid, at)))
        .filter(|(_, d)| *d <= radius)
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// Judges one change on its own (an `Opened` one without what rides on it; see
/// [`score_changes`]).
fn judge(
    input: &ChangeInput<'_>,
    c: &Change,
    rules: &ChangeRules,
    expected: &[ObjectTruth],
    true_set: &BTreeSet<TrueEdge>,
    mapped_set: &BTreeSet<TrueEdge>,
    names: &Names<'_>,
) -> (Option<ChangeFault>, bool) {
    let matched = input
        .matching
        .map_to_true
        .iter()
        .find(|(_, t)| **t == c.object_id)
        .map(|(m, _)| *m);
    let stale = match c.what {
        ChangeWhat::Moved | ChangeWhat::Removed => c.centroid_before.and_then(|at| {
            remains_near(
                input,
                &c.class,
                &at,
                c.object_id,
                matched,
                rules.match_distance_m,
            )
        }),
        _ => None,
    };
    if input.refused {
        return (Some(ChangeFault::Refused), stale.is_some());
    }
    if let Some((map_id, distance_m)) = stale {
        return (Some(ChangeFault::StaleCopy { map_id, distance_m }), true);
    }
    if c.what == ChangeWhat::Removed {
        return (None, false);
    }
    let (Some(m), Some(t)) = (matched, expected.iter().find(|t| t.id == c.object_id)) else {
        return (Some(ChangeFault::NotMapped), false);
    };
    let tolerance_m = match (c.what, c.centroid_before, c.centroid_after) {
        (ChangeWhat::Moved, Some(a), Some(b)) => rules
            .place_tolerance_m
            .min(rules.move_fraction * dist(&a, &b)),
        // An opened cabinet stands where it stood; its front is judged through the parts
        // that ride on it.
        (ChangeWhat::Opened, ..) => Real::INFINITY,
        _ => rules.place_tolerance_m,
    };
    let error_m = input
        .map
        .objects
        .iter()
        .find(|o| o.id == m)
        .map_or(Real::INFINITY, |o| {
            dist(&o.centroid, &input.truth.centroid(t))
        });
    if error_m > tolerance_m {
        return (
            Some(ChangeFault::OffPlace {
                error_m,
                tolerance_m,
            }),
            false,
        );
    }
    let of = |set: &BTreeSet<TrueEdge>| -> Vec<TrueEdge> {
        set.iter()
            .filter(|e| e.0 == Node::True(c.object_id))
            .copied()
            .collect()
    };
    let (mapped, truth) = (of(mapped_set), of(true_set));
    if mapped != truth {
        let words = |v: &[TrueEdge]| v.iter().map(|e| names.edge(e)).collect();
        return (
            Some(ChangeFault::WrongRelation {
                mapped: words(&mapped),
                truth: words(&truth),
            }),
            false,
        );
    }
    (None, false)
}

/// Scores the changes of one level (issue 11, the strict rules; README "How eval scores"):
/// - `moved`: the match lies within min(`place_tolerance_m`, `move_fraction` x move) of the
///   new place, its edges are the true new ones, and no other mapped object of the class
///   (that is not another true object's match) remains within the match radius of the old
///   place;
/// - `added`, `revealed`: the match lies within `place_tolerance_m` of the true place, with
///   the true edges;
/// - `removed`: nothing of the class remains within the match radius of the old place;
/// - `opened`: the cabinet is mapped with its true edges, and every change riding on it is
///   right (its parts that moved, the objects revealed inside);
/// - a refused update gets every change wrong, and every object the update created that
///   matches no true object counts as one more change, wrong.
pub fn score_changes(input: &ChangeInput<'_>, rules: &ChangeRules) -> ChangeScores {
    let expected = input.truth.expected();
    let names = Names::new(input.map, &expected);
    let true_set = true_edges(input.truth);
    let mapped_set = mapped_edges(input.map, input.matching);
    let mut verdicts: Vec<(Option<ChangeFault>, bool)> = input
        .changes
        .iter()
        .map(|c| match c.what {
            ChangeWhat::Opened => (None, false),
            _ => judge(input, c, rules, &expected, &true_set, &mapped_set, &names),
        })
        .collect();
    for (i, c) in input.changes.iter().enumerate() {
        if c.what != ChangeWhat::Opened {
            continue;
        }
        let mut fault = judge(input, c, rules, &expected, &true_set, &mapped_set, &names).0;
        if fault.is_none() {
            fault = input
                .changes
                .iter()
                .zip(&verdicts)
                .find(|(o, v)| o.parent_after == Some(c.object_id) && v.0.is_some())
                .map(|(o, _)| ChangeFault::PartWrong {
                    object_id: o.object_id,
                });
        }
        verdicts[i].0 = fault;
    }
    let mut out = ChangeScores::default();
    for (c, (fault, stale)) in input.changes.iter().zip(verdicts) {
        let tally = out.by_kind.entry(kind_name(c.what)).or_default();
        tally.total += 1;
        out.stale_copies += usize::from(stale);
        match fault {
            None => tally.correct += 1,
            Some(fault) => out.wrong.push(WrongChange {
                object_id: c.object_id,
                class: c.class.clone(),
                what: kind_name(c.what),
                fault,
            }),
        }
    }
    out.invented = input
        .matching
        .duplicates
        .iter()
        .chain(&input.matching.false_positives)
        .copied()
        .filter(|id| !input.ids_before.contains(id))
        .collect();
    out.invented.sort_unstable();
    let total: usize = out.by_kind.values().map(|t| t.total).sum();
    let correct: usize = out.by_kind.values().map(|t| t.correct).sum();
    out.scda = ratio(correct, total + out.invented.len());
    out
}

/// SGA restricted to the changed part of the graph: the edges of every changed object, of its
/// support before and after, and of everything standing on those, are exactly right. The
/// whole-graph SGA also fails for a pen missed in a far corner at scan time; this one says
/// whether the update itself was right.
pub fn local_sga(
    map: &SceneGraphJson,
    truth: &Truth<'_>,
    matching: &Matching,
    changes: &[Change],
) -> bool {
    let true_set = true_edges(truth);
    let mapped = mapped_edges(map, matching);
    let mut children: BTreeSet<Node> = BTreeSet::new();
    for c in changes {
        children.insert(Node::True(c.object_id));
        for p in [c.parent_before, c.parent_after].into_iter().flatten() {
            children.insert(Node::True(p));
            children.extend(
                true_set
                    .iter()
                    .filter(|e| e.1 == Some(Node::True(p)))
                    .map(|e| e.0),
            );
        }
        children.extend(
            true_set
                .iter()
                .filter(|e| e.1 == Some(Node::True(c.object_id)))
                .map(|e| e.0),
        );
    }
    let expected: BTreeSet<Node> = truth.expected().iter().map(|t| Node::True(t.id)).collect();
    children.retain(|c| expected.contains(c));
    let of = |set: &BTreeSet<TrueEdge>, c: Node| -> Vec<TrueEdge> {
        set.iter().filter(|e| e.0 == c).copied().collect()
    };
    children.iter().all(|&c| of(&true_set, c) == of(&mapped, c))
}

#[cfg(test)]
mod tests {
    //! Each change rule on a real generated home: a hand-made prediction that must score
    //! right, and one that must score wrong.
    use super::*;
    use crate::geometry::math::Vec3;
    use crate::memory::graph_json::{EdgeJson, ObjectJson};
    use crate::sim::generate::generate_layout;
    use crate::sim::scene::Scene;

    /// Map ids are true ids plus this (so a test cannot confuse the two).
    const MAP: u32 = 1000;

    fn home() -> Scene {
        let mut scene = generate_layout(4, &SimConfig::default()).expect("layout");
        for o in &mut scene.objects {
            o.visible = !o.hidden;
        }
        scene
    }

    /// A small object on a piece of furniture, and its support.
    fn small_on_furniture(scene: &Scene) -> (u32, u32) {
        scene
            .objects
            .iter()
            .find(|o| {
                o.kind == ObjectKind::Small
                    && o.relation == Some(TrueRelation::On)
                    && o.parent.is_some()
            })
            .map(|o| (o.id, o.parent.unwrap_or_default()))
            .expect("a small object on furniture")
    }

    fn obj(id: u32, class: &str, c: [Real; 3]) -> ObjectJson {
        ObjectJson {
            id,
            class: class.to_string(),
            centroid: c,
            bbox_min: c,
            bbox_max: c,
            n_voxels: 100,
            n_detections: 3,
            confidence: 0.9,
        }
    }

    /// The map a perfect memory would hold of `truth`: every expected object at its place,
    /// with the true edges.
    fn perfect(truth: &Truth<'_>) -> SceneGraphJson {
        let objects = truth
            .expected()
            .iter()
            .map(|t| obj(t.id + MAP, &t.class, truth.centroid(t)))
            .collect();
        let id = |n: Node| match n {
            Node::True(i) | Node::Unmatched(i) => i + MAP,
        };
        let edges = true_edges(truth)
            .into_iter()
            .map(|(c, p, relation)| EdgeJson {
                child: id(c),
                parent: p.map(id),
                relation,
            })
            .collect();
        SceneGraphJson {
            version: 1,
            stamp_ns: 0,
            objects,
            edges,
        }
    }

    fn ids(doc: &SceneGraphJson) -> BTreeSet<u32> {
        doc.objects.iter().map(|o| o.id).collect()
    }

    fn score(
        doc: &SceneGraphJson,
        truth: &Truth<'_>,
        changes: &[Change],
        before: &BTreeSet<u32>,
        refused: bool,
    ) -> ChangeScores {
        let matching = match_objects(doc, truth, MATCH_DISTANCE_M);
        score_changes(
            &ChangeInput {
                map: doc,
                truth,
                matching: &matching,
                changes,
                ids_before: before,
                refused,
            },
            &ChangeRules::default(),
        )
    }

    fn centroid(scene: &Scene, id: u32) -> [Real; 3] {
        scene
            .object(id)
            .map(|o| o.centroid().coords.into())
            .expect("object")
    }

    /// The home with object `id` moved by `by` (same support), and the change record.
    fn moved(scene: &Scene, id: u32, by: Vec3) -> (Scene, Change) {
        let mut after = scene.clone();
        for o in after.objects.iter_mut().filter(|o| o.id == id) {
            o.pose.translation.vector += by;
        }
        let o = scene.object(id).expect("object");
        let change = Change {
            object_id: id,
            class: o.class.clone(),
            what: ChangeWhat::Moved,
            parent_before: o.parent,
            parent_after: o.parent,
            relation_after: o.relation,
            centroid_before: Some(centroid(scene, id)),
            centroid_after: Some(centroid(&after, id)),
        };
        (after, change)
    }

    fn fault(s: &ChangeScores) -> Option<&ChangeFault> {
        s.wrong.first().map(|w| &w.fault)
    }

    #[test]
    fn a_move_is_right_only_at_the_new_place_with_nothing_left_behind() {
        let scene = home();
        let (id, _) = small_on_furniture(&scene);
        let (after, change) = moved(&scene, id, Vec3::new(0.06, 0.0, 0.0));
        let (t_before, t_after) = (Truth::volumetric(&scene), Truth::volumetric(&after));
        let old = perfect(&t_before);
        let before = ids(&old);
        let changes = [change.clone()];

        // Right: the memory followed the move.
        let good = perfect(&t_after);
        let s = score(&good, &t_after, &changes, &before, false);
        assert_eq!((s.scda, s.wrong.len(), s.stale_copies), (1.0, 0, 0));

        // Wrong: the memory never moved it (6 cm is inside the 0.15 m match radius, so the
        // old scorer called this right).
        let s = score(&old, &t_after, &changes, &before, false);
        assert!(
            matches!(fault(&s), Some(ChangeFault::OffPlace { tolerance_m, .. }) if (*tolerance_m - 0.02).abs() < 1e-4),
            "{:?}",
            s.wrong
        );
        assert_eq!(s.scda, 0.0);

        // Wrong: a stale copy remains at the old place beside the right new one.
        let mut stale = good.clone();
        stale
            .objects
            .push(obj(id + MAP + 500, &change.class, centroid(&scene, id)));
        let mut before_stale = before.clone();
        before_stale.insert(id + MAP + 500);
        let s = score(&stale, &t_after, &changes, &before_stale, false);
        assert!(
            matches!(fault(&s), Some(ChangeFault::StaleCopy { map_id, .. }) if *map_id == id + MAP + 500),
            "{:?}",
            s.wrong
        );
        assert_eq!((s.stale_copies, s.invented.len()), (1, 0));

        // Wrong: at the new place, but on the wrong support.
        let mut rel = good.clone();
        let other = t_after
            .expected()
            .iter()
            .find(|t| t.kind == ObjectKind::Furniture && Some(t.id) != change.parent_after)
            .map(|t| t.id + MAP)
            .expect("another piece of furniture");
        for e in rel.edges.iter_mut().filter(|e| e.child == id + MAP) {
            e.parent = Some(other);
        }
        let s = score(&rel, &t_after, &changes, &before, false);
        assert!(
            matches!(fault(&s), Some(ChangeFault::WrongRelation { .. })),
            "{:?}",
            s.wrong
        );
    }

    #[test]
    fn a_refused_update_scores_nothing_and_an_invented_object_counts_against_the_level() {
        let scene = home();
        let (id, _) = small_on_furniture(&scene);
        let (after, change) = moved(&scene, id, Vec3::new(0.0, 0.08, 0.0));
        let t_after = Truth::volumetric(&after);
        let good = perfect(&t_after);
        let before = ids(&perfect(&Truth::volumetric(&scene)));
        let changes = [change];
        let s = score(&good, &t_after, &changes, &before, true);
        assert_eq!(s.scda, 0.0);
        assert_eq!(fault(&s), Some(&ChangeFault::Refused));

        // A right update that also made up an object nowhere near anything of its class.
        let mut extra = good.clone();
        let far = [100.0, 100.0, 0.5];
        extra.objects.push(obj(9999, "mug", far));
        let s = score(&extra, &t_after, &changes, &before, false);
        assert_eq!(s.invented, vec![9999]);
        assert_eq!(s.scda, 0.5);
        // The same extra object held before the update is not the update's invention.
        let mut held = before.clone();
        held.insert(9999);
        let s = score(&extra, &t_after, &changes, &held, false);
        assert_eq!((s.invented.len(), s.scda), (0, 1.0));
    }

    #[test]
    fn removed_and_added_objects_are_judged_at_their_places() {
        let scene = home();
        let (id, parent) = small_on_furniture(&scene);
        let class = scene.object(id).map(|o| o.class.clone()).expect("object");
        let mut after = scene.clone();
        after.objects.retain(|o| o.id != id);
        let t_after = Truth::volumetric(&after);
        let before_doc = perfect(&Truth::volumetric(&scene));
        let before = ids(&before_doc);
        let removed = [Change {
            object_id: id,
            class: class.clone(),
            what: ChangeWhat::Removed,
            parent_before: Some(parent),
            parent_after: None,
            relation_after: None,
            centroid_before: Some(centroid(&scene, id)),
            centroid_after: None,
        }];
        let s = score(&perfect(&t_after), &t_after, &removed, &before, false);
        assert_eq!(s.scda, 1.0);
        let s = score(&before_doc, &t_after, &removed, &before, false);
        assert!(matches!(fault(&s), Some(ChangeFault::StaleCopy { .. })));

        // Added: the object is new in `scene` relative to `after`.
        let t_scene = Truth::volumetric(&scene);
        let added = [Change {
            what: ChangeWhat::Added,
            parent_before: None,
            parent_after: Some(parent),
            relation_after: Some(TrueRelation::On),
            centroid_before: None,
            centroid_after: Some(centroid(&scene, id)),
            ..removed[0].clone()
        }];
        let old_ids = ids(&perfect(&t_after));
        let s = score(&before_doc, &t_scene, &added, &old_ids, false);
        assert_eq!(s.scda, 1.0);
        // 8 cm off its true place (still inside the match radius): wrong.
        let mut off = before_doc.clone();
        for o in off.objects.iter_mut().filter(|o| o.id == id + MAP) {
            o.centroid[0] += 0.08;
        }
        let s = score(&off, &t_scene, &added, &old_ids, false);
        assert!(
            matches!(fault(&s), Some(ChangeFault::OffPlace { .. })),
            "{:?}",
            s.wrong
        );
        // Missing altogether.
        let mut gone = before_doc.clone();
        gone.objects.retain(|o| o.id != id + MAP);
        let s = score(&gone, &t_scene, &added, &old_ids, false);
        assert_eq!(fault(&s), Some(&ChangeFault::NotMapped));
    }

    #[test]
    fn an_opened_cabinet_is_right_only_with_what_rides_on_it() {
        let scene = home();
        let cabinet = scene
            .objects
            .iter()
            .find(|o| o.kind == ObjectKind::Furniture)
            .map(|o| o.id)
            .expect("furniture");
        let (id, _) = small_on_furniture(&scene);
        let truth = Truth::volumetric(&scene);
        let doc = perfect(&truth);
        let before = ids(&doc);
        let c = |object_id: u32, what: ChangeWhat, parent_after: Option<u32>| Change {
            object_id,
            class: scene
                .object(object_id)
                .map(|o| o.class.clone())
                .unwrap_or_default(),
            what,
            parent_before: parent_after,
            parent_after,
            relation_after: None,
            centroid_before: Some(centroid(&scene, object_id)),
            centroid_after: Some(centroid(&scene, object_id)),
        };
        let changes = [
            c(cabinet, ChangeWhat::Opened, None),
            c(id, ChangeWhat::Revealed, Some(cabinet)),
        ];
        let s = score(&doc, &truth, &changes, &before, false);
        assert_eq!(s.scda, 1.0, "{:?}", s.wrong);
        // The revealed object is not mapped: both the reveal and the opening are wrong.
        let mut missing = doc.clone();
        missing.objects.retain(|o| o.id != id + MAP);
        let s = score(&missing, &truth, &changes, &before, false);
        assert_eq!(s.scda, 0.0);
        assert!(
            s.wrong
                .iter()
                .any(|w| w.fault == ChangeFault::PartWrong { object_id: id }),
            "{:?}",
            s.wrong
        );
    }

    #[test]
    fn edges_name_unmatched_objects_by_their_map_id() {
        let scene = home();
        let truth = Truth::volumetric(&scene);
        let mut doc = perfect(&truth);
        doc.objects.push(obj(77, "mug", [100.0, 100.0, 0.5]));
        doc.edges.push(EdgeJson {
            child: 77,
            parent: None,
            relation: Relation::On,
        });
        let matching = match_objects(&doc, &truth, MATCH_DISTANCE_M);
        let g = score_graph(&doc, &truth, &matching);
        assert_eq!(
            g.wrong_edges,
            vec!["unmatched mug (map #77) on the floor".to_string()]
        );
        assert!(!g.sga);
    }
}
