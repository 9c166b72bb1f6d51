//! The memory as RViz markers (`visualization_msgs/MarkerArray`), for the daemon to publish on
//! `/dovsg/markers` (DESIGN §3): per object a translucent box (`objects`, id = object id) and
//! a `class #id` text (`labels`), and one line list of the relations (`relations`). The first
//! marker is a DELETEALL, so objects an update removed vanish from RViz too. Pure: built from
//! the scene-graph document, like the Foxglove scene.

use super::foxglove::{FRAME, ros_time};
use super::object_colour;
use crate::memory::graph_json::SceneGraphJson;
use crate::msg::geometry_msgs::{Point, Pose, Vector3};
use crate::msg::std_msgs::{ColorRGBA, Header};
use crate::msg::visualization_msgs::{Marker, MarkerArray};

fn rgba(rgb: [u8; 3], a: f32) -> ColorRGBA {
    ColorRGBA {
        r: f32::from(rgb[0]) / 255.0,
        g: f32::from(rgb[1]) / 255.0,
        b: f32::from(rgb[2]) / 255.0,
        a,
    }
}

fn at(p: [f64; 3]) -> Pose {
    Pose {
        position: Point {
            x: p[0],
            y: p[1],
            z: p[2],
        },
        ..Pose::default()
    }
}

/// The markers of a version.
pub fn marker_array(doc: &SceneGraphJson) -> MarkerArray {
    let header = Header {
        stamp: ros_time(doc.stamp_ns),
        frame_id: FRAME.to_string(),
    };
    let base = |ns: &str, id: i32, kind: i32| Marker {
        header: header.clone(),
        ns: ns.to_string(),
        id,
        r#type: kind,
        action: Marker::ADD,
        ..Marker::default()
    };
    let mut markers = vec![Marker {
        action: Marker::DELETEALL,
        ..base("", 0, Marker::CUBE)
    }];
    for o in &doc.objects {
        let (lo, hi) = (o.bbox_min.map(f64::from), o.bbox_max.map(f64::from));
        let centre = [0, 1, 2].map(|i| 0.5 * (lo[i] + hi[i]));
        let id = i32::try_from(o.id).unwrap_or(i32::MAX);
        markers.push(Marker {
            pose: at(centre),
            scale: Vector3 {
                x: (hi[0] - lo[0]).max(0.01),
                y: (hi[1] - lo[1]).max(0.01),
                z: (hi[2] - lo[2]).max(0.01),
            },
            color: rgba(object_colour(o.id), 0.35),
            ..base("objects", id, Marker::CUBE)
        });
        markers.push(Marker {
            pose: at([centre[0], centre[1], hi[2] + 0.08]),
            // TEXT_VIEW_FACING uses only scale.z: the height of a capital letter, metres.
            scale: Vector3 {
                x: 0.0,
                y: 0.0,
                z: 0.06,
            },
            color: rgba([17, 17, 17], 1.0),
            text: format!("{} #{}", o.class, o.id),
            ..base("labels", id, Marker::TEXT_VIEW_FACING)
        });
    }
    let mut lines = Marker {
        scale: Vector3 {
            x: 0.01,
            y: 0.0,
            z: 0.0,
        },
        color: rgba([40, 40, 40], 1.0),
        pose: at([0.0; 3]),
        ..base("relations", 0, Marker::LINE_LIST)
    };
    for (_, c, p) in super::edge_segments(doc) {
        for q in [c, p] {
            lines.points.push(Point {
                x: q[0],
                y: q[1],
                z: q[2],
            });
        }
    }
    markers.push(lines);
    MarkerArray { markers }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory::graph_json::{EdgeJson, ObjectJson};
    use crate::memory::scene_graph::Relation;

    #[test]
    fn a_box_and_a_text_per_object_and_a_line_per_edge() -> Result<(), crate::msg::MsgError> {
        let o = |id, class: &str| ObjectJson {
            id,
            class: class.into(),
            centroid: [1.0, 1.0, 0.5],
            bbox_min: [0.0, 0.0, 0.0],
            bbox_max: [2.0, 2.0, 1.0],
            n_voxels: 1,
            n_detections: 1,
            confidence: 1.0,
        };
        let doc = SceneGraphJson {
            version: 1,
            stamp_ns: 0,
            objects: vec![o(4, "table"), o(9, "mug")],
            edges: vec![
                EdgeJson {
                    child: 4,
                    parent: None,
                    relation: Relation::On,
                },
                EdgeJson {
                    child: 9,
                    parent: Some(4),
                    relation: Relation::On,
                },
            ],
        };
        let m = marker_array(&doc);
        assert_eq!(m.markers.len(), 1 + 2 * 2 + 1);
        assert_eq!(m.markers[0].action, Marker::DELETEALL);
        assert_eq!(m.markers[1].r#type, Marker::CUBE);
        assert_eq!(m.markers[1].id, 4);
        assert_eq!(m.markers[1].scale.x, 2.0);
        assert_eq!(m.markers[4].text, "mug #9");
        assert_eq!(m.markers[5].points.len(), 4);
        assert!(m.markers.iter().all(|k| k.header.frame_id == "map"));
        // It is a real message: it survives CDR.
        let back: MarkerArray = crate::msg::decode(&crate::msg::encode(&m)?)?;
        assert_eq!(back, m);
        Ok(())
    }
}
