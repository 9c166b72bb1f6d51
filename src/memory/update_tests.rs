//! Tests of the local update on an analytic scene: a camera at the origin looks along +x at a
//! wall; objects are boxes of voxels whose front faces the depth images show (or not).

use super::*;
use crate::config::UpdateConfig;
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

/// Detections of one class merged into one (a cabinet's body and its door are one object to
/// the detector).
fn merged_by_class(dets: Vec<Detection>) -> Vec<Detection> {
    let mut by_class: BTreeMap<String, Vec<Detection>> = BTreeMap::new();
    for d in dets {
        by_class.entry(d.class_name.clone()).or_default().push(d);
    }
    by_class
        .into_values()
        .filter_map(|ds| {
            let first = ds.first()?.clone();
            let pixels: Vec<(u32, u32)> = ds.iter().flat_map(|d| d.mask.pixels()).collect();
            let mut d =
                Detection::from_mask(first.class_name.clone(), 0.9, Mask::from_pixels(&pixels))?;
            d.image_feature = first.image_feature;
            d.text_feature = first.text_feature;
            Some(d)
        })
        .collect()
}

const WOOD: [u8; 3] = [140, 90, 50];

fn cabinet_body() -> Block {
    Block {
        class: "cabinet",
        lo: [200, -40, 0],
        hi: [240, 40, 80],
        rgb: WOOD,
    }
}

#[test]
fn a_handle_rides_its_opened_door_to_where_the_camera_cannot_see_it() -> Result<(), UpdateError> {
    // A cabinet faces the camera; its 3 cm door is hinged at (1.97, 0.40) and has a handle
    // 20 cm from its free end. The door then turns by -90 degrees towards the camera: it sticks
    // out along -x at y = 0.37..0.40, and the handle, on its outer face, is at x = 1.35..1.37,
    // y = 0.40..0.43, hidden from the camera behind the door.
    let door = Block {
        class: "cabinet",
        lo: [197, -40, 0],
        hi: [200, 40, 80],
        rgb: WOOD,
    };
    let handle = Block {
        class: "handle",
        lo: [194, -22, 35],
        hi: [197, -20, 47],
        rgb: [200, 200, 210],
    };
    let mut map = ObjectMap::new(S);
    let mut cabinet = cabinet_body().object(1);
    cabinet.voxels.extend(door.voxels());
    map.objects.insert(1, cabinet);
    map.objects.insert(2, handle.object(2));
    map.next_id = 3;
    let keys = map.sorted_keys();
    let graph = SceneGraph::build(&map.graph_input(&keys), S, &Config::default().scene_graph);
    assert_eq!(
        graph.edges.get(&2).map(|e| (e.parent, e.relation)),
        Some((Some(1), Relation::Belong)),
        "the handle belongs to the cabinet before"
    );

    let open_door = Block {
        lo: [117, 37, 0],
        hi: [197, 40, 80],
        ..door.clone()
    };
    let moved_handle = Block {
        lo: [135, 40, 35],
        hi: [137, 43, 47],
        ..handle.clone()
    };
    let now = [cabinet_body(), open_door, moved_handle];
    let cam = camera();
    let images: Vec<_> = (0..2)
        .map(|_| {
            let (d, c, dets) = render(&now, 0.0);
            (d, c, merged_by_class(dets))
        })
        .collect();
    assert!(
        images[0].2.iter().all(|d| d.class_name != "handle"),
        "the camera must not see the handle at its new place"
    );
    let frames = frames_of(&images, &cam, 0.0);
    let (next, next_graph, report) = update_map(&map, &graph, &frames, &Config::default(), false)?;
    assert_eq!(report.followed, vec![2], "{report:?}");
    assert_eq!(report.opened, vec![1], "{report:?}");
    assert!(!report.removed.contains(&2), "{report:?}");
    let c = next
        .objects
        .get(&2)
        .and_then(|o| o.centroid(S))
        .expect("the handle is still mapped");
    // The true handle's centre, in voxel centres.
    let truth = Point3::new(1.355, 0.41, 0.405);
    assert!(
        (c - truth).norm() < 0.03,
        "handle at {c:?}, truly at {truth:?}"
    );
    assert_eq!(
        next_graph.edges.get(&2).map(|e| (e.parent, e.relation)),
        Some((Some(1), Relation::Belong)),
        "the carried handle still belongs to its cabinet"
    );
    Ok(())
}

/// The camera turned 29 degrees to its right for [`door_open_in_view`].
const YAW: Real = -0.5;

/// A cabinet to the camera's right (y = -1.40..-0.60) whose door, hinged at (1.97, -0.60), has
/// turned by -90 degrees: its outer face, towards the camera, now lies at y = -0.60, and where
/// the door carried the handle (x = 1.35..1.37, y = -0.60..-0.57) is in plain view. With the
/// handle there or not, as `handle_there` says: the map, the graph and two views.
fn door_open_in_view(handle_there: bool) -> (ObjectMap, SceneGraph, Vec<Rendered>) {
    let body = Block {
        lo: [200, -140, 0],
        hi: [240, -60, 80],
        ..cabinet_body()
    };
    let door = Block {
        lo: [197, -140, 0],
        hi: [200, -60, 80],
        ..cabinet_body()
    };
    let handle = Block {
        class: "handle",
        lo: [194, -122, 35],
        hi: [197, -120, 47],
        rgb: [200, 200, 210],
    };
    let mut map = ObjectMap::new(S);
    let mut cabinet = body.object(1);
    cabinet.voxels.extend(door.voxels());
    map.objects.insert(1, cabinet);
    map.objects.insert(2, handle.object(2));
    map.next_id = 3;
    let keys = map.sorted_keys();
    let graph = SceneGraph::build(&map.graph_input(&keys), S, &Config::default().scene_graph);
    let mut now = vec![
        body,
        Block {
            lo: [117, -63, 0],
            hi: [197, -60, 80],
            ..door
        },
    ];
    if handle_there {
        now.push(Block {
            lo: [135, -60, 35],
            hi: [137, -57, 47],
            ..handle
        });
    }
    let images = (0..2)
        .map(|_| {
            let (d, c, dets) = render(&now, YAW);
            (d, c, merged_by_class(dets))
        })
        .collect();
    (map, graph, images)
}

#[test]
fn a_handle_seen_where_its_door_carried_it_keeps_its_id() -> Result<(), UpdateError> {
    let (map, graph, images) = door_open_in_view(true);
    let cam = camera();
    let frames = frames_of(&images, &cam, YAW);
    let (next, _, report) = update_map(&map, &graph, &frames, &Config::default(), false)?;
    assert_eq!(report.followed, vec![2], "{report:?}");
    assert_eq!(
        next.objects
            .values()
            .filter(|o| o.class == "handle")
            .count(),
        1,
        "one handle: {report:?}"
    );
    let c = next
        .objects
        .get(&2)
        .and_then(|o| o.centroid(S))
        .expect("the handle keeps its id");
    assert!(
        (c.x - 1.355).abs() < 0.03 && (c.y + 0.59).abs() < 0.03,
        "handle at {c:?}"
    );
    Ok(())
}

#[test]
fn a_handle_is_not_carried_where_the_views_show_the_door_bare() -> Result<(), UpdateError> {
    // The same opened door, but the handle came off: the views show the door's outer face bare
    // where the door would have carried it, so the handle is gone.
    let (map, graph, images) = door_open_in_view(false);
    let cam = camera();
    let frames = frames_of(&images, &cam, YAW);
    let (next, _, report) = update_map(&map, &graph, &frames, &Config::default(), false)?;
    assert_eq!(
        report.opened,
        vec![1],
        "the door's turn is found: {report:?}"
    );
    assert!(report.followed.is_empty(), "{report:?}");
    assert!(report.removed.contains(&2), "{report:?}");
    assert!(
        !next.objects.values().any(|o| o.class == "handle"),
        "{report:?}"
    );
    Ok(())
}

/// A phone: 15 x 7 cm and one voxel thick, lying on the table with its corner at (x, y) cm.
fn phone_at(x: i32, y: i32) -> Block {
    Block {
        class: "phone",
        lo: [x, y, 64],
        hi: [x + 15, y + 7, 65],
        rgb: [25, 25, 30],
    }
}

/// Adds zero-mean depth noise (uniform, +-`amp_m`), seeded: a D455 at 1.5-2.5 m.
/// One rendered view: depth, colour and detections.
type Rendered = (DepthImage, RgbImage, Vec<Detection>);

fn noisy(mut image: Rendered, seed: u64, amp_m: Real) -> Rendered {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    for d in &mut image.0.data {
        if d.is_finite() && *d > 0.0 {
            *d += rng.random_range(-amp_m..amp_m);
        }
    }
    image
}

#[test]
fn a_flat_object_moved_a_few_centimetres_leaves_no_copy_behind() -> Result<(), UpdateError> {
    // A phone is thinner than delta_z: where it lay, the table top is a centimetre behind its
    // voxels, which Eq. 12 cannot tell from the phone. Moved by 5, 10 and 15 cm along the table under
    // +-4 mm depth noise, the map must hold one phone, at its new place.
    for (shift_cm, seed) in [(5, 1u64), (10, 2), (15, 3)] {
        let (map, graph) = map_of(&[table(), phone_at(170, -20)]);
        let now = [table(), phone_at(170, -20 + shift_cm)];
        let cam = camera();
        let images: Vec<_> = (0..3)
            .map(|i| noisy(render(&now, 0.0), seed * 10 + i, 0.004))
            .collect();
        let frames = frames_of(&images, &cam, 0.0);
        let (next, _, report) = update_map(&map, &graph, &frames, &Config::default(), false)?;
        let phones: Vec<&MapObject> = next
            .objects
            .values()
            .filter(|o| o.class == "phone")
            .collect();
        assert_eq!(phones.len(), 1, "moved {shift_cm} cm: {report:?}");
        let c = phones[0].centroid(S).expect("voxels");
        // The true phone's centre, in voxel centres: y = (-20 + shift) + 3 cm.
        let y = (-20 + shift_cm + 3) as Real * S;
        assert!(
            (c.y - y).abs() < 0.02,
            "moved {shift_cm} cm: phone at y = {}, truly {y}: {report:?}",
            c.y
        );
        assert_eq!(phones[0].id, 2, "the phone keeps its id: {report:?}");
        let behind = phones[0]
            .voxels
            .keys()
            .filter(|k| k[1] < -20 + shift_cm - 2)
            .count();
        assert_eq!(
            behind, 0,
            "moved {shift_cm} cm: voxels left at the old place: {report:?}"
        );
    }
    // The paper's 50 % rule alone, too, leaves nothing here: absence reads the whole bare
    // strip (the window's mean depth puts it in plain view under the noise; the nearest pixel
    // of the oblique table, which Eq. 12 uses, hid part of it and left a strip behind).
    let mut fifty = Config::default();
    fifty.update.remove_min_extent_share = 0.0;
    let (map, graph) = map_of(&[table(), phone_at(170, -20)]);
    let now = [table(), phone_at(170, -15)];
    let cam = camera();
    let images: Vec<_> = (0..3)
        .map(|i| noisy(render(&now, 0.0), 10 + i, 0.004))
        .collect();
    let (next, _, report) =
        update_map(&map, &graph, &frames_of(&images, &cam, 0.0), &fifty, false)?;
    let stale = next
        .objects
        .get(&2)
        .map_or(0, |o| o.voxels.keys().filter(|k| k[1] < -17).count());
    assert_eq!(stale, 0, "voxels left at the old place: {report:?}");
    Ok(())
}

#[test]
fn absence_needs_views_with_detections() -> Result<(), UpdateError> {
    // The phone left the table; two views show the bare table, but their detections are lost
    // (a detector that failed): nothing says the phone is gone but Eq. 12, which cannot.
    let (map, graph) = map_of(&[table(), phone_at(170, -20)]);
    let now = [table()];
    let cam = camera();
    let blind: Vec<_> = (0..2)
        .map(|_| {
            let (d, c, _) = render(&now, 0.0);
            (d, c, Vec::new())
        })
        .collect();
    let (next, _, report) = update_map(
        &map,
        &graph,
        &frames_of(&blind, &cam, 0.0),
        &Config::default(),
        false,
    )?;
    assert!(next.objects.contains_key(&2), "{report:?}");
    // With the detections the views had, the phone goes.
    let seeing: Vec<_> = (0..2).map(|_| render(&now, 0.0)).collect();
    let (next, _, report) = update_map(
        &map,
        &graph,
        &frames_of(&seeing, &cam, 0.0),
        &Config::default(),
        false,
    )?;
    assert!(!next.objects.contains_key(&2), "{report:?}");
    assert_eq!(report.removed, vec![2]);
    // And with the rule off, it stays: Eq. 12 alone cannot see a phone leave.
    let mut config = Config::default();
    config.update.absence_min_views = 0;
    let (next, _, report) =
        update_map(&map, &graph, &frames_of(&seeing, &cam, 0.0), &config, false)?;
    assert!(next.objects.contains_key(&2), "{report:?}");
    Ok(())
}

/// The views of `images` as [`find_absent`] reads them.
fn views_of<'a>(images: &'a [Rendered], cam: &'a Pinhole, yaw: Real) -> Vec<View<'a>> {
    images
        .iter()
        .map(|(d, c, _)| View {
            camera: cam,
            map_from_camera: map_from_camera(yaw),
            depth: d,
            rgb: c,
        })
        .collect()
}

#[test]
fn a_part_behind_its_thin_door_is_hidden_not_absent() {
    // A 1 cm board stands in front of a handle that touches its back: the board's face lies
    // 1.4 and 2.3 cm (in depth) in front of the handle's two voxel layers. Eq. 12's 2 cm lets
    // the nearer layer pass for "in plain view", and no view has a handle mask there.
    let board = Block {
        class: "door",
        lo: [196, -20, 60],
        hi: [197, 20, 100],
        rgb: [60, 65, 80],
    };
    let handle = Block {
        class: "handle",
        lo: [197, -2, 70],
        hi: [199, 1, 82],
        rgb: [170, 170, 175],
    };
    let now = [board.clone(), handle.clone()];
    let cam = camera();
    let images: Vec<Rendered> = (0..3).map(|_| render(&now, 0.0)).collect();
    assert!(
        images[0].2.iter().all(|d| d.class_name != "handle"),
        "the board hides the handle"
    );
    let views = views_of(&images, &cam, 0.0);
    let dets: Vec<&[Detection]> = images.iter().map(|i| i.2.as_slice()).collect();
    let part = handle.object(2);
    let cfg = UpdateConfig::default();
    let absent = find_absent([&part], &views, &dets, S, 25, &cfg);
    assert!(absent.is_empty(), "hidden, not absent: {absent:?}");
    // Read with Eq. 12's tolerance, the nearer layer is in plain view and absent.
    let loose = UpdateConfig {
        absence_occlusion_m: cfg.delta_z_m,
        ..cfg.clone()
    };
    let absent = find_absent([&part], &views, &dets, S, 25, &loose);
    let layer = absent.get(&2).map_or(0, |k| k.len());
    assert!(layer > 0, "{absent:?}");
    assert!(absent[&2].iter().all(|k| k[0] == 197), "{absent:?}");
}

#[test]
fn an_object_too_small_to_detect_in_a_view_is_not_absent_there() {
    // A 2 cm die lay on the far end of the table; the views show the bare table. At 2.2 m
    // (fx = 300) it would cover a few pixels, fewer than the 25 under which a mask is dropped
    // (detection.min_mask_area_px), so the missing detection says nothing.
    let die = Block {
        class: "die",
        lo: [220, 0, 64],
        hi: [222, 2, 66],
        rgb: [240, 240, 240],
    };
    let cam = camera();
    let images: Vec<Rendered> = (0..3).map(|_| render(&[table()], 0.0)).collect();
    let views = views_of(&images, &cam, 0.0);
    let dets: Vec<&[Detection]> = images.iter().map(|i| i.2.as_slice()).collect();
    let part = die.object(2);
    let cfg = UpdateConfig::default();
    assert!(find_absent([&part], &views, &dets, S, 25, &cfg).is_empty());
    // A detector that finds 1-pixel masks would have seen it: then it is absent.
    let absent = find_absent([&part], &views, &dets, S, 1, &cfg);
    assert!(!absent.is_empty(), "{absent:?}");
}

#[test]
fn a_layer_at_a_face_is_quantisation_not_a_shrink() {
    // A handle 4 voxels deep that lost the 2 layers it shares with its door keeps its whole
    // share; a phone 15 voxels long that lost 5 along its length is shrunk.
    let handle = Block {
        class: "handle",
        lo: [0, 0, 0],
        hi: [4, 3, 12],
        rgb: [170, 170, 175],
    }
    .object(1);
    let inner: BTreeSet<VoxelKey> = handle.voxels.keys().filter(|k| k[0] < 2).copied().collect();
    assert_eq!(extent_kept(&handle, &inner, 2), 1.0);
    assert_eq!(extent_kept(&handle, &inner, 0), 0.5);
    let phone = phone_at(0, 0).object(1);
    let strip: BTreeSet<VoxelKey> = phone.voxels.keys().filter(|k| k[0] < 5).copied().collect();
    let kept = extent_kept(&phone, &strip, 2);
    assert!((kept - 10.0 / 15.0).abs() < 1e-6, "{kept}");
}

#[test]
fn an_item_moved_by_its_own_width_leaves_no_hidden_back_behind() -> Result<(), UpdateError> {
    // The mug moves 8 cm towards the camera and 6 cm sideways: at its new place it hides the
    // back of its old place from the views, which see through the old front only. The 50 %
    // rule keeps the hidden back, and the new detection joins it: one mug, stretched.
    let (map, graph) = map_of(&[table(), mug_at(-30)]);
    let mut moved = mug_at(-24);
    moved.lo[0] -= 8;
    moved.hi[0] -= 8;
    let now = [table(), moved.clone()];
    let cam = camera();
    let images: Vec<Rendered> = (0..3).map(|_| render(&now, 0.0)).collect();
    let old_back = |o: &MapObject| o.voxels.keys().filter(|k| k[0] >= 162).count();
    let mut config = Config::default();
    let (next, _, report) =
        update_map(&map, &graph, &frames_of(&images, &cam, 0.0), &config, false)?;
    let mugs: Vec<&MapObject> = next.objects.values().filter(|o| o.class == "mug").collect();
    assert_eq!(mugs.len(), 1, "{report:?}");
    assert_eq!(mugs[0].id, 2, "{report:?}");
    assert_eq!(old_back(mugs[0]), 0, "{report:?}");
    // Without the rule (no object is ever seen enough), the hidden back stays, unless the
    // footprint rule sees through the part of it that borders the new place in the image.
    config.update.remove_seen_min_share = 1.0;
    config.update.footprint_see_through = false;
    let (next, _, report) =
        update_map(&map, &graph, &frames_of(&images, &cam, 0.0), &config, false)?;
    let stale: usize = next
        .objects
        .values()
        .filter(|o| o.class == "mug")
        .map(old_back)
        .sum();
    assert!(stale > 0, "{report:?}");
    Ok(())
}

#[test]
fn an_item_moved_by_less_than_its_depth_leaves_no_rim_behind() -> Result<(), UpdateError> {
    // A low box on the floor moves 8 cm towards the camera, less than its 24 cm depth. Its
    // old far rim now lies just beyond its new top in the image: the windows of the rim's
    // voxels hold the new top, whose nearest pixel passes for them, while each voxel's own
    // footprint sees the floor behind it. Seeds 17 and 104 of `dovsg eval` (a bowl moved
    // 8 cm, a box 5 cm, each kept a crescent of its old place). Absence in plain view is off
    // here and the footprint rule on (it is off by default), to read Eq. 12 alone.
    let bowl = |x: i32| Block {
        class: "bowl",
        lo: [x, -8, 0],
        hi: [x + 24, 8, 6],
        rgb: [200, 60, 40],
    };
    let (map, graph) = map_of(&[bowl(170)]);
    let now = [bowl(162)];
    let cam = camera();
    let images: Vec<Rendered> = (0..3).map(|_| render(&now, 0.0)).collect();
    // The old top beyond the new far edge (x 185), away from the side faces (where the top
    // meets a side, the stored voxels give no one surface and the rule does not read them).
    let rim = |next: &ObjectMap, from: i32| -> usize {
        next.objects
            .values()
            .filter(|o| o.class == "bowl")
            .map(|o| {
                o.voxels
                    .keys()
                    .filter(|k| k[0] >= from && k[2] == 5 && k[1].abs() <= 4)
                    .count()
            })
            .sum()
    };
    let mut config = Config::default();
    config.update.absence_min_views = 0;
    config.update.footprint_see_through = true;
    let (with, _, report) =
        update_map(&map, &graph, &frames_of(&images, &cam, 0.0), &config, false)?;
    config.update.footprint_see_through = false;
    let (without, _, report_off) =
        update_map(&map, &graph, &frames_of(&images, &cam, 0.0), &config, false)?;
    // Three voxels beyond the new far edge and more, the footprint rule clears the old top;
    // nearer, a voxel's footprint holds the new top too, and nothing can tell.
    assert_eq!(rim(&with, 189), 0, "{report:?}");
    assert!(rim(&without, 189) > 0, "{report_off:?}");
    for from in 186..189 {
        assert!(rim(&with, from) < rim(&without, from), "x >= {from}");
    }
    // The new place is mapped: its near face (x = 162) is in the bowl, which keeps its id.
    let bowls: Vec<&MapObject> = with
        .objects
        .values()
        .filter(|o| o.class == "bowl")
        .collect();
    assert_eq!(bowls.len(), 1, "{report:?}");
    assert_eq!(bowls[0].id, 1, "{report:?}");
    assert!(bowls[0].voxels.keys().any(|k| k[0] == 162), "{report:?}");
    Ok(())
}

#[test]
fn a_mask_seen_through_a_voxel_does_not_cover_it() {
    // A pen lying along the view moved 6 cm away from the camera, seen at 15 degrees: the
    // pixels of its old near end show the pen's new place behind it, so
    // they are inside a pen mask. What that mask shows lies beyond the voxels, not at them:
    // the old end is absent. Seed 9 of `dovsg eval`, nudge level.
    // A fat pen: 4 cm wide, so that 1.8 m away it covers the pixels a detector keeps.
    let pen = |x: i32| Block {
        class: "pen",
        lo: [x, -2, 64],
        hi: [x + 14, 2, 66],
        rgb: [240, 150, 170],
    };
    let old = pen(170).object(2);
    let now = [table(), pen(176)];
    let cam = camera();
    let images: Vec<Rendered> = (0..3).map(|_| render(&now, 0.0)).collect();
    let views = views_of(&images, &cam, 0.0);
    let dets: Vec<&[Detection]> = images.iter().map(|i| i.2.as_slice()).collect();
    assert!(
        dets[0].iter().any(|d| d.class_name == "pen"),
        "the pen is seen"
    );
    let cfg = UpdateConfig::default();
    let absent = find_absent([&old], &views, &dets, S, 25, &cfg);
    let gone = absent.get(&2).cloned().unwrap_or_default();
    // The old near end's top layer (x 170-173, two voxels clear of the new place) is absent.
    let near_end: Vec<VoxelKey> = old
        .voxels
        .keys()
        .filter(|k| k[0] <= 173 && k[2] == 65)
        .copied()
        .collect();
    assert!(!near_end.is_empty());
    let kept: Vec<&VoxelKey> = near_end.iter().filter(|k| !gone.contains(*k)).collect();
    assert!(kept.is_empty(), "still covered: {kept:?}");
    // Where the pen lies now, its voxels are covered.
    assert!(
        gone.iter().all(|k| k[0] < 176),
        "the new place is not absent: {gone:?}"
    );
}
