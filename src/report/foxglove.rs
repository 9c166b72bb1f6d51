//! The memory for Foxglove: a `foxglove.SceneUpdate` (one entity per object: its box as a
//! translucent cube and its `class #id` label; one entity of relation lines) as JSON with the
//! JSON Schema it is checked against, and the voxels as a `sensor_msgs/PointCloud2` (x, y, z
//! and the packed `rgb` float of PCL, which RViz and Foxglove both colour by).

use super::object_colour;
use crate::memory::graph_json::SceneGraphJson;
use crate::memory::map::ObjectMap;
use crate::memory::scene_graph::Relation;
use crate::msg::builtin_interfaces::Time;
use crate::msg::sensor_msgs::{PointCloud2, PointField};
use crate::msg::std_msgs::Header;
use serde_json::{Value, json};

/// The frame everything is drawn in.
pub const FRAME: &str = "map";
/// The schema name Foxglove recognises the message by.
pub const SCENE_SCHEMA_NAME: &str = "foxglove.SceneUpdate";

/// A stamp in nanoseconds as ROS time.
pub fn ros_time(stamp_ns: u64) -> Time {
    Time {
        sec: i32::try_from(stamp_ns / 1_000_000_000).unwrap_or(i32::MAX),
        nanosec: (stamp_ns % 1_000_000_000) as u32,
    }
}

fn colour(rgb: [u8; 3], a: f64) -> Value {
    json!({
        "r": f64::from(rgb[0]) / 255.0,
        "g": f64::from(rgb[1]) / 255.0,
        "b": f64::from(rgb[2]) / 255.0,
        "a": a,
    })
}

fn pose(p: [f64; 3]) -> Value {
    json!({
        "position": {"x": p[0], "y": p[1], "z": p[2]},
        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
    })
}

fn entity(id: &str, stamp: &Value, metadata: Value) -> serde_json::Map<String, Value> {
    let mut e = serde_json::Map::new();
    e.insert("timestamp".into(), stamp.clone());
    e.insert("frame_id".into(), json!(FRAME));
    e.insert("id".into(), json!(id));
    e.insert("lifetime".into(), json!({"sec": 0, "nsec": 0}));
    e.insert("frame_locked".into(), json!(false));
    e.insert("metadata".into(), metadata);
    for k in [
        "arrows",
        "cubes",
        "spheres",
        "cylinders",
        "lines",
        "triangles",
        "texts",
        "models",
    ] {
        e.insert(k.into(), json!([]));
    }
    e
}

/// The line colour of a relation (RGB).
fn relation_colour(r: Relation) -> [u8; 3] {
    match r {
        Relation::On => [40, 40, 40],
        Relation::Inside => [31, 95, 191],
        Relation::Belong => [142, 36, 170],
    }
}

/// The scene of a version: an entity per object and one of relation lines.
pub fn scene_update(doc: &SceneGraphJson) -> Value {
    let t = ros_time(doc.stamp_ns);
    let stamp = json!({"sec": t.sec, "nsec": t.nanosec});
    let mut entities = Vec::new();
    for o in &doc.objects {
        let (lo, hi) = (o.bbox_min.map(f64::from), o.bbox_max.map(f64::from));
        let centre = [0, 1, 2].map(|i| 0.5 * (lo[i] + hi[i]));
        let size = [0, 1, 2].map(|i| (hi[i] - lo[i]).max(0.01));
        let rgb = object_colour(o.id);
        let mut e = entity(
            &format!("object-{}", o.id),
            &stamp,
            json!([
                {"key": "class", "value": o.class},
                {"key": "voxels", "value": o.n_voxels.to_string()},
            ]),
        );
        e.insert(
            "cubes".into(),
            json!([{
                "pose": pose(centre),
                "size": {"x": size[0], "y": size[1], "z": size[2]},
                "color": colour(rgb, 0.35),
            }]),
        );
        e.insert(
            "texts".into(),
            json!([{
                "pose": pose([centre[0], centre[1], hi[2] + 0.08]),
                "billboard": true,
                "font_size": 14.0,
                "scale_invariant": true,
                "color": colour([17, 17, 17], 1.0),
                "text": format!("{} #{}", o.class, o.id),
            }]),
        );
        entities.push(Value::Object(e));
    }
    let mut lines = Vec::new();
    for (e, c, p) in super::edge_segments(doc) {
        lines.push(json!({
            "type": 2,
            "pose": pose([0.0; 3]),
            "thickness": 2.0,
            "scale_invariant": true,
            "points": [
                {"x": c[0], "y": c[1], "z": c[2]},
                {"x": p[0], "y": p[1], "z": p[2]},
            ],
            "color": colour(relation_colour(e.relation), 1.0),
            "colors": [],
            "indices": [],
        }));
    }
    let mut rel = entity(
        "relations",
        &stamp,
        json!([{"key": "edges", "value": doc.edges.len().to_string()}]),
    );
    rel.insert("lines".into(), Value::Array(lines));
    entities.push(Value::Object(rel));
    json!({"deletions": [], "entities": entities})
}

fn number() -> Value {
    json!({"type": "number"})
}

fn object(props: &[(&str, Value)]) -> Value {
    let required: Vec<&str> = props.iter().map(|(k, _)| *k).collect();
    let properties: serde_json::Map<String, Value> = props
        .iter()
        .map(|(k, v)| ((*k).to_string(), v.clone()))
        .collect();
    json!({"type": "object", "properties": properties, "required": required})
}

fn array(items: Value) -> Value {
    json!({"type": "array", "items": items})
}

/// The JSON Schema of [`scene_update`]'s messages: the fields of Foxglove's SceneUpdate that
/// dovsg writes (cubes, texts, lines; the other primitive arrays are written empty).
pub fn scene_update_schema() -> Value {
    let vec3 = object(&[("x", number()), ("y", number()), ("z", number())]);
    let quat = object(&[
        ("x", number()),
        ("y", number()),
        ("z", number()),
        ("w", number()),
    ]);
    let pose = object(&[("position", vec3.clone()), ("orientation", quat)]);
    let color = object(&[
        ("r", number()),
        ("g", number()),
        ("b", number()),
        ("a", number()),
    ]);
    let int = json!({"type": "integer", "minimum": 0});
    let time = object(&[("sec", int.clone()), ("nsec", int.clone())]);
    let cube = object(&[
        ("pose", pose.clone()),
        ("size", vec3.clone()),
        ("color", color.clone()),
    ]);
    let text = object(&[
        ("pose", pose.clone()),
        ("billboard", json!({"type": "boolean"})),
        ("font_size", number()),
        ("scale_invariant", json!({"type": "boolean"})),
        ("color", color.clone()),
        ("text", json!({"type": "string"})),
    ]);
    let line = object(&[
        ("type", json!({"type": "integer", "enum": [0, 1, 2]})),
        ("pose", pose),
        ("thickness", number()),
        ("scale_invariant", json!({"type": "boolean"})),
        ("points", array(vec3)),
        ("color", color.clone()),
        ("colors", array(color)),
        ("indices", array(int)),
    ]);
    let kv = object(&[
        ("key", json!({"type": "string"})),
        ("value", json!({"type": "string"})),
    ]);
    let any = json!({"type": "object"});
    let entity = object(&[
        ("timestamp", time.clone()),
        ("frame_id", json!({"type": "string"})),
        ("id", json!({"type": "string"})),
        ("lifetime", time.clone()),
        ("frame_locked", json!({"type": "boolean"})),
        ("metadata", array(kv)),
        ("arrows", array(any.clone())),
        ("cubes", array(cube)),
        ("spheres", array(any.clone())),
        ("cylinders", array(any.clone())),
        ("lines", array(line)),
        ("triangles", array(any.clone())),
        ("texts", array(text)),
        ("models", array(any)),
    ]);
    let deletion = object(&[
        ("timestamp", time),
        ("type", json!({"type": "integer", "enum": [0, 1]})),
        ("id", json!({"type": "string"})),
    ]);
    let mut schema = object(&[("deletions", array(deletion)), ("entities", array(entity))]);
    if let Some(m) = schema.as_object_mut() {
        m.insert("title".into(), json!(SCENE_SCHEMA_NAME));
    }
    schema
}

/// The voxel centres of every object (in id order) with their fused colours.
pub fn voxel_cloud(map: &ObjectMap, stamp_ns: u64) -> PointCloud2 {
    let v = map.voxel_size;
    let mut data = Vec::with_capacity(16 * map.voxel_count());
    let mut n = 0u32;
    for o in map.objects.values() {
        for (k, vox) in &o.voxels {
            let p = crate::memory::object::key_centre(k, v);
            let rgb = (u32::from(vox.rgb[0]) << 16)
                | (u32::from(vox.rgb[1]) << 8)
                | u32::from(vox.rgb[2]);
            for f in [p.x, p.y, p.z, f32::from_bits(rgb)] {
                data.extend_from_slice(&f.to_le_bytes());
            }
            n += 1;
        }
    }
    let field = |name: &str, offset| PointField {
        name: name.to_string(),
        offset,
        datatype: PointField::FLOAT32,
        count: 1,
    };
    PointCloud2 {
        header: Header {
            stamp: ros_time(stamp_ns),
            frame_id: FRAME.to_string(),
        },
        height: 1,
        width: n,
        fields: vec![
            field("x", 0),
            field("y", 4),
            field("z", 8),
            field("rgb", 12),
        ],
        is_bigendian: false,
        point_step: 16,
        row_step: 16 * n,
        data,
        is_dense: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory::graph_json::{EdgeJson, ObjectJson};

    fn doc() -> SceneGraphJson {
        let o = |id, class: &str, z| ObjectJson {
            id,
            class: class.into(),
            centroid: [1.0, 2.0, z],
            bbox_min: [0.5, 1.5, z - 0.1],
            bbox_max: [1.5, 2.5, z + 0.1],
            n_voxels: 10,
            n_detections: 1,
            confidence: 1.0,
        };
        SceneGraphJson {
            version: 2,
            stamp_ns: 3_500_000_000,
            objects: vec![o(1, "table", 0.7), o(2, "mug", 0.8)],
            edges: vec![
                EdgeJson {
                    child: 1,
                    parent: None,
                    relation: Relation::On,
                },
                EdgeJson {
                    child: 2,
                    parent: Some(1),
                    relation: Relation::On,
                },
            ],
        }
    }

    /// A tiny validator for the keywords the schema uses (type, properties, required, items).
    fn valid(schema: &Value, v: &Value) -> bool {
        let ok_type = match schema["type"].as_str() {
            Some("object") => v.is_object(),
            Some("array") => v.is_array(),
            Some("number") => v.is_number(),
            Some("integer") => v.is_i64() || v.is_u64(),
            Some("string") => v.is_string(),
            Some("boolean") => v.is_boolean(),
            _ => true,
        };
        let required = schema["required"].as_array().is_none_or(|r| {
            r.iter()
                .all(|k| k.as_str().is_some_and(|k| v.get(k).is_some()))
        });
        let props = schema["properties"]
            .as_object()
            .is_none_or(|p| p.iter().all(|(k, s)| v.get(k).is_none_or(|x| valid(s, x))));
        let items = v.as_array().is_none_or(|a| {
            a.iter()
                .all(|x| schema.get("items").is_none_or(|s| valid(s, x)))
        });
        ok_type && required && props && items
    }

    #[test]
    fn scene_has_a_cube_and_label_per_object_and_a_line_per_edge() {
        let s = scene_update(&doc());
        let e = s["entities"].as_array().map_or(&[][..], |v| v);
        assert_eq!(e.len(), 3);
        assert_eq!(e[0]["texts"][0]["text"], "table #1");
        assert_eq!(e[1]["cubes"][0]["size"]["x"], 1.0);
        assert_eq!(e[2]["lines"].as_array().map(Vec::len), Some(2));
        assert_eq!(e[0]["timestamp"], json!({"sec": 3, "nsec": 500_000_000}));
        assert!(valid(&scene_update_schema(), &s));
        let mut broken = s.clone();
        broken["entities"][0]["cubes"][0]["size"] = json!("big");
        assert!(!valid(&scene_update_schema(), &broken));
    }

    #[test]
    fn cloud_packs_xyz_and_rgb() {
        let mut map = ObjectMap::new(0.5);
        let mut voxels = crate::geometry::voxel::VoxelSet::new();
        voxels.insert(
            [1, 2, 3],
            crate::geometry::voxel::Voxel {
                rgb: [1, 2, 3],
                count: 1,
            },
        );
        map.insert_new(crate::memory::object::MapObject {
            id: 0,
            class: "mug".into(),
            class_votes: Default::default(),
            voxels,
            image_feature: vec![],
            text_feature: vec![],
            n_detections: 1,
            score_sum: 1.0,
        });
        let c = voxel_cloud(&map, 0);
        assert_eq!((c.width, c.row_step, c.data.len()), (1, 16, 16));
        let f =
            |i: usize| f32::from_le_bytes([c.data[i], c.data[i + 1], c.data[i + 2], c.data[i + 3]]);
        assert_eq!((f(0), f(4), f(8)), (0.5, 1.0, 1.5));
        assert_eq!(f(12).to_bits(), 0x010203);
    }
}
