//! Tests of the local update on an analytic scene: a camera at the origin looks along +x at a
//! wall; objects are boxes of voxels whose front faces the depth images show (or not).

use super::*;
use crate::geometry::camera::Pinhole;
use crate::geometry::image::{DepthImage, RgbImage};
use crate::geometry::math::{Iso3, UnitQuat, Vec3};
use crate::memory::object::{Voxel, VoxelKey};
use crate::memory::scene_graph::Relation;
use crate::perception::{Detection, Mask};

const S: Real = 0.01;

fn camera() -> Pinhole {
    Pinhole {
        fx: 300.0,
        fy: 300.0,
        cx: 159.5,
        cy: 119.5,
        width: 320,
        height: 240,
    }
}

/// A camera 1.1 m above the origin looking along +x (turned by `yaw`), pitched 25 degrees
/// down. optical (x right, y down, z forward) -> map (x forward, y left, z up).
fn map_from_camera(yaw: Real) -> Iso3 {
    let r = nalgebra::Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    let rot = UnitQuat::from_axis_angle(&Vec3::z_axis(), yaw)
        * UnitQuat::from_axis_angle(&Vec3::y_axis(), 25f32.to_radians())
        * UnitQuat::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(r));
    Iso3::from_parts(Vec3::new(0.0, 0.0, 1.1).into(), rot)
}

/// An axis-aligned box of map space, [lo, hi) in centimetres, and its class.
#[derive(Clone)]
struct Block {
    class: &'static str,
    lo: [i32; 3],
    hi: [i32; 3],
    rgb: [u8; 3],
}

impl Block {
    /// Surface voxels of the box (what a camera would have mapped).
    fn voxels(&self) -> BTreeMap<VoxelKey, Voxel> {
        let mut v = BTreeMap::new();
        for x in self.lo[0]..self.hi[0] {
            for y in self.lo[1]..self.hi[1] {
                for z in self.lo[2]..self.hi[2] {
                    let k = [x, y, z];
                    if (0..3).any(|a| k[a] == self.lo[a] || k[a] == self.hi[a] - 1) {
                        v.insert(
                            k,
                            Voxel {
                                rgb: self.rgb,
                                count: 3,
                            },
                        );
                    }
                }
            }
        }
        v
    }

    fn object(&self, id: u32) -> MapObject {
        let f = feature(self.rgb);
        MapObject {
            id,
            class: self.class.to_string(),
            class_votes: BTreeMap::from([(self.class.to_string(), 5)]),
            voxels: self.voxels(),
            image_feature: f.clone(),
            text_feature: text(self.class),
            n_detections: 5,
            score_sum: 4.5,
        }
    }
}

fn feature(rgb: [u8; 3]) -> Vec<f32> {
    let mut f = vec![
        rgb[0] as f32 + 1.0,
        rgb[1] as f32 + 1.0,
        rgb[2] as f32 + 1.0,
    ];
    crate::memory::object::normalize(&mut f);
    f
}

fn text(class: &str) -> Vec<f32> {
    match class {
        "mug" => vec![1.0, 0.0, 0.0],
        "table" => vec![0.0, 1.0, 0.0],
        _ => vec![0.0, 0.0, 1.0],
    }
}

/// Renders the camera's view of `blocks` in front of a wall at x = 4 m by ray casting each
/// pixel against the boxes: depth, colour and one detection per visible block.
fn render(blocks: &[Block], yaw: Real) -> (DepthImage, RgbImage, Vec<Detection>) {
    let cam = camera();
    let pose = map_from_camera(yaw);
    let mut depth = DepthImage::new(cam.width, cam.height);
    let mut rgb = RgbImage::new(cam.width, cam.height);
    let mut owner = vec![usize::MAX; (cam.width * cam.height) as usize];
    for v in 0..cam.height {
        for u in 0..cam.width {
            let dir = pose.rotation * cam.ray(u as Real, v as Real);
            let o = pose.translation.vector;
            // The floor (z = 0) or a wall 4 m ahead, whichever the ray meets first.
            let floor_t = if dir.z < -1e-6 {
                -o.z / dir.z
            } else {
                Real::INFINITY
            };
            let wall_t = if dir.x.abs() > 1e-6 {
                ((4.0 * dir.x.signum()) - o.x) / dir.x
            } else {
                Real::INFINITY
            };
            let mut best = (floor_t.min(wall_t).min(20.0), usize::MAX);
            for (i, b) in blocks.iter().enumerate() {
                let lo = Vec3::new(
                    b.lo[0] as Real - 0.5,
                    b.lo[1] as Real - 0.5,
                    b.lo[2] as Real - 0.5,
                ) * S;
                let hi = Vec3::new(
                    b.hi[0] as Real - 0.5,
                    b.hi[1] as Real - 0.5,
                    b.hi[2] as Real - 0.5,
                ) * S;
                let (mut t0, mut t1) = (0.0 as Real, Real::INFINITY);
                for a in 0..3 {
                    if dir[a].abs() < 1e-9 {
                        if o[a] < lo[a] || o[a] > hi[a] {
                            t0 = Real::INFINITY;
                        }
                        continue;
                    }
                    let (ta, tb) = ((lo[a] - o[a]) / dir[a], (hi[a] - o[a]) / dir[a]);
                    t0 = t0.max(ta.min(tb));
                    t1 = t1.min(ta.max(tb));
                }
                if t0 <= t1 && t0 < best.0 {
                    best = (t0, i);
                }
            }
            let idx = (v * cam.width + u) as usize;
            let p_cam = pose.inverse_transform_vector(&(dir * best.0));
            depth.data[idx] = p_cam.z;
            owner[idx] = best.1;
            let c = if best.1 == usize::MAX {
                [90, 90, 90]
            } else {
                blocks[best.1].rgb
            };
            rgb.put(u, v, c);
        }
    }
    let mut detections = Vec::new();
    for (i, b) in blocks.iter().enumerate() {
        let pixels: Vec<(u32, u32)> = (0..cam.height)
            .flat_map(|v| (0..cam.width).map(move |u| (u, v)))
            .filter(|(u, v)| owner[(v * cam.width + u) as usize] == i)
            .collect();
        if pixels.len() < 30 {
            continue;
        }
        if let Some(mut d) = Detection::from_mask(b.class, 0.9, Mask::from_pixels(&pixels)) {
            d.image_feature = Some(feature(b.rgb));
            d.text_feature = Some(text(b.class));
            detections.push(d);
        }
    }
    (depth, rgb, detections)
}

/// A map holding `blocks` as objects 1, 2, ... with their ground-truth graph.
fn map_of(blocks: &[Block]) -> (ObjectMap, SceneGraph) {
    let mut m = ObjectMap::new(S);
    for b in blocks {
        let id = m.next_id;
        m.next_id += 1;
        m.objects.insert(id, b.object(id));
    }
    let keys = m.sorted_keys();
    let g = SceneGraph::build(&m.graph_input(&keys), S, &Config::default().scene_graph);
    (m, g)
}

fn table() -> Block {
    Block {
        class: "table",
        lo: [150, -60, 60],
        hi: [230, 60, 64],
        rgb: [150, 100, 40],
    }
}

fn mug_at(y: i32) -> Block {
    Block {
        class: "mug",
        lo: [160, y, 64],
        hi: [168, y + 8, 74],
        rgb: [20, 60, 220],
    }
}

fn frames_of<'a>(
    images: &'a [(DepthImage, RgbImage, Vec<Detection>)],
    cam: &'a Pinhole,
    yaw: Real,
) -> Vec<KeyframeInput<'a>> {
    images
        .iter()
        .map(|(d, c, dets)| KeyframeInput {
            stamp_ns: 1,
            camera: cam,
            map_from_camera: map_from_camera(yaw),
            rgb: c,
            depth: d,
            detections: dets,
        })
        .collect()
}

#[test]
fn a_moved_object_keeps_its_id_and_its_old_place_is_cleared() -> Result<(), UpdateError> {
    let (map, graph) = map_of(&[table(), mug_at(-30)]);
    let mug_id = 2;
    // The mug now stands 40 cm to the left on the same table; two views show it there.
    let now = [table(), mug_at(10)];
    let cam = camera();
    let images = vec![render(&now, 0.0), render(&now, 0.0)];
    let frames = frames_of(&images, &cam, 0.0);
    let (next, next_graph, report) = update_map(&map, &graph, &frames, &Config::default(), false)?;
    let mug = next.objects.get(&mug_id).expect("the mug keeps its id");
    let c = mug.centroid(S).expect("voxels");
    assert!(
        (c.y - 0.135).abs() < 0.03,
        "the mug is at its new place: {c:?}"
    );
    assert!(
        next.objects.values().filter(|o| o.class == "mug").count() == 1,
        "{report:?}"
    );
    assert_eq!(report.reidentified, vec![mug_id]);
    assert!(report.removed.is_empty());
    assert_eq!(
        next_graph
            .edges
            .get(&mug_id)
            .map(|e| (e.parent, e.relation)),
        Some((Some(1), Relation::On))
    );
    Ok(())
}

#[test]
fn an_occluded_object_survives_the_update() -> Result<(), UpdateError> {
    // A box behind a tall panel: the new view sees the panel, not the box.
    let panel = Block {
        class: "cabinet",
        lo: [120, -40, -20],
        hi: [124, 40, 60],
        rgb: [200, 200, 200],
    };
    let hidden = Block {
        class: "box",
        lo: [200, -10, 0],
        hi: [210, 10, 20],
        rgb: [10, 200, 10],
    };
    let (map, graph) = map_of(&[panel.clone(), hidden]);
    let cam = camera();
    let images = vec![render(&[panel], 0.0)];
    let (next, _, report) = update_map(
        &map,
        &graph,
        &frames_of(&images, &cam, 0.0),
        &Config::default(),
        false,
    )?;
    assert!(next.objects.contains_key(&2), "{report:?}");
    assert_eq!(next.objects[&2].voxels, map.objects[&2].voxels);
    assert!(report.removed.is_empty() && report.trimmed.is_empty());
    Ok(())
}

#[test]
fn a_removed_object_goes_and_unaffected_edges_are_untouched() -> Result<(), UpdateError> {
    let far_table = Block {
        class: "table",
        lo: [150, 200, 60],
        hi: [230, 320, 64],
        rgb: [150, 100, 40],
    };
    let far_mug = Block {
        class: "mug",
        lo: [160, 250, 64],
        hi: [168, 258, 74],
        rgb: [200, 10, 10],
    };
    let (map, mut graph) = map_of(&[table(), mug_at(-30), far_table, far_mug]);
    // Mark the edge of the far mug: a recomputation would reset its confidence.
    if let Some(e) = graph.edges.get_mut(&4) {
        e.confidence = 0.111;
    }
    // The near mug was taken away; the camera does not look at the far table.
    let cam = camera();
    let images = vec![render(&[table()], 0.0)];
    let (next, next_graph, report) = update_map(
        &map,
        &graph,
        &frames_of(&images, &cam, 0.0),
        &Config::default(),
        false,
    )?;
    assert_eq!(report.removed, vec![2]);
    assert!(!next.objects.contains_key(&2));
    assert!(!next_graph.edges.contains_key(&2));
    assert_eq!(
        next_graph.edges.get(&4),
        graph.edges.get(&4),
        "far edge untouched"
    );
    assert!(
        !report.affected.contains(&4) && !report.affected.contains(&3),
        "{:?}",
        report.affected
    );
    Ok(())
}

#[test]
fn guards_refuse_foreign_views_unless_forced() -> Result<(), UpdateError> {
    let (map, graph) = map_of(&[table(), mug_at(-30)]);
    let cam = camera();
    // Looking the other way: nothing mapped is in view.
    let away = vec![render(&[], std::f32::consts::PI)];
    let frames = frames_of(&away, &cam, std::f32::consts::PI);
    match update_map(&map, &graph, &frames, &Config::default(), false) {
        Err(UpdateError::Refused(UpdateRefusal::SeesNothing)) => {}
        other => panic!("expected SeesNothing, got {:?}", other.map(|r| r.2)),
    }
    // A view of an empty room where the map has a table and a mug: everything contradicted.
    let empty = vec![render(&[], 0.0)];
    let frames = frames_of(&empty, &cam, 0.0);
    match update_map(&map, &graph, &frames, &Config::default(), false) {
        Err(UpdateError::Refused(UpdateRefusal::Contradicts { .. })) => {}
        other => panic!("expected Contradicts, got {:?}", other.map(|r| r.2)),
    }
    // Forced, it applies and says so.
    let (next, _, report) = update_map(&map, &graph, &frames, &Config::default(), true)?;
    assert!(report.forced.is_some());
    assert!(next.objects.is_empty());
    // A removal limit below what the change removes refuses too.
    let mut cfg = Config::default();
    cfg.update.max_removed_fraction = 0.01;
    let images = vec![render(&[table()], 0.0)];
    match update_map(&map, &graph, &frames_of(&images, &cam, 0.0), &cfg, false) {
        Err(UpdateError::Refused(UpdateRefusal::RemovesTooMuch { .. })) => {}
        other => panic!("expected RemovesTooMuch, got {:?}", other.map(|r| r.2)),
    }
    Ok(())
}

#[test]
fn an_unchanged_scene_changes_nothing() -> Result<(), UpdateError> {
    let blocks = [table(), mug_at(-30)];
    let (map, graph) = map_of(&blocks);
    let cam = camera();
    let images = vec![render(&blocks, 0.0)];
    let (next, next_graph, report) = update_map(
        &map,
        &graph,
        &frames_of(&images, &cam, 0.0),
        &Config::default(),
        false,
    )?;
    assert!(
        report.removed.is_empty() && report.added.is_empty(),
        "{report:?}"
    );
    assert_eq!(
        next.objects.keys().collect::<Vec<_>>(),
        map.objects.keys().collect::<Vec<_>>()
    );
    for (id, e) in &graph.edges {
        assert_eq!(
            next_graph.edges.get(id).map(|x| (x.parent, x.relation)),
            Some((e.parent, e.relation))
        );
    }
    Ok(())
}
