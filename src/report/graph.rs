//! The scene graph drawn as a tree: the floor at the root, every object under what it stands
//! on, lies inside or belongs to, laid out by layout-rs (a Graphviz-style layered layout in
//! pure Rust, so no `dot` needs installing). `on` edges are solid black, `inside` dashed blue,
//! `belong` dashed purple; added objects are filled green, moved ones amber.

use super::{escape, hex, object_colour};
use crate::memory::graph_json::{GraphDiff, SceneGraphJson};
use crate::memory::scene_graph::Relation;
use layout::backends::svg::SVGWriter;
use layout::core::base::Orientation;
use layout::core::color::Color;
use layout::core::geometry::Point;
use layout::core::style::{LineStyleKind, StyleAttr};
use layout::std_shapes::shapes::{Arrow, Element, LineEndKind, ShapeKind};
use layout::topo::layout::VisualGraph;
use std::collections::{BTreeMap, BTreeSet};

/// How one relation's edges look.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GraphStyle {
    pub colour: u32,
    pub dashed: bool,
    pub width: usize,
}

impl GraphStyle {
    /// The look of a relation (also the legend of the HTML page).
    pub fn of(relation: Relation) -> Self {
        match relation {
            Relation::On => GraphStyle {
                colour: 0x222222,
                dashed: false,
                width: 2,
            },
            Relation::Inside => GraphStyle {
                colour: 0x1f5fbf,
                dashed: true,
                width: 2,
            },
            Relation::Belong => GraphStyle {
                colour: 0x8e24aa,
                dashed: true,
                width: 1,
            },
        }
    }
}

/// The laid-out graph: its SVG and the centre of each node (`None` is the floor), in SVG units.
pub struct GraphLayout {
    pub svg: String,
    pub centres: BTreeMap<Option<u32>, [f64; 2]>,
}

const FONT_PX: usize = 14;
const ADDED_FILL: u32 = 0xc8f0d0;
const MOVED_FILL: u32 = 0xffe0a0;

fn colour(rgb: u32) -> Color {
    // layout-rs colours are 0xRRGGBBAA.
    Color::new((rgb << 8) | 0xff)
}

/// Lays out `graph` (with `diff`, the changes that led to it, marked).
pub fn layout_graph(graph: &SceneGraphJson, diff: Option<&GraphDiff>) -> GraphLayout {
    let added: BTreeSet<u32> = diff
        .map(|d| d.added.iter().map(|o| o.id).collect())
        .unwrap_or_default();
    let moved: BTreeSet<u32> = diff
        .map(|d| d.moved.iter().map(|m| m.id).collect())
        .unwrap_or_default();
    let mut vg = VisualGraph::new(Orientation::TopToBottom);
    let node = |label: &str, line: u32, fill: u32, width: usize| {
        let shape = ShapeKind::new_box(label);
        let look = StyleAttr::new(colour(line), width, Some(colour(fill)), 6, FONT_PX);
        let size = Point::new(
            (0.62 * FONT_PX as f64 * label.chars().count() as f64 + 24.0).max(60.0),
            FONT_PX as f64 + 18.0,
        );
        Element::create(shape, look, Orientation::TopToBottom, size)
    };
    let mut handles = BTreeMap::new();
    handles.insert(None, vg.add_node(node("floor", 0x444444, 0xe8e8e8, 2)));
    for o in &graph.objects {
        let fill = if added.contains(&o.id) {
            ADDED_FILL
        } else if moved.contains(&o.id) {
            MOVED_FILL
        } else {
            0xffffff
        };
        let [r, g, b] = object_colour(o.id);
        let line = (u32::from(r) << 16) | (u32::from(g) << 8) | u32::from(b);
        let label = format!("{} #{}", o.class, o.id);
        handles.insert(Some(o.id), vg.add_node(node(&label, line, fill, 2)));
    }
    for e in &graph.edges {
        let (Some(&child), Some(&parent)) = (handles.get(&Some(e.child)), handles.get(&e.parent))
        else {
            continue;
        };
        let st = GraphStyle::of(e.relation);
        let look = StyleAttr::new(colour(st.colour), st.width, None, 0, FONT_PX - 2);
        let line = if st.dashed {
            LineStyleKind::Dashed
        } else {
            LineStyleKind::Normal
        };
        // Parent to child, so the layout ranks the floor first; the head points at the parent
        // ("mug on table" reads along the arrow).
        let arrow = Arrow::new(
            LineEndKind::Arrow,
            LineEndKind::None,
            line,
            e.relation.name(),
            &look,
            &None,
            &None,
        );
        vg.add_edge(arrow, parent, child);
    }
    let mut writer = SVGWriter::new();
    vg.do_it(false, false, false, &mut writer);
    let centres = handles
        .iter()
        .map(|(id, h)| {
            let c = vg.pos(*h).center();
            (*id, [c.x, c.y])
        })
        .collect();
    // layout-rs asks for Times; the pictures use the embedded sans face, and a browser
    // opening graph.svg on its own falls back to its own sans-serif.
    let svg = writer.finalize().replace(
        "font-family: Times, serif",
        "font-family: 'DejaVu Sans', sans-serif",
    );
    GraphLayout { svg, centres }
}

/// The legend of edge styles as an HTML fragment.
pub fn legend_html() -> String {
    [Relation::On, Relation::Inside, Relation::Belong]
        .iter()
        .map(|r| {
            let st = GraphStyle::of(*r);
            format!(
                r#"<span class="edge"><svg width="40" height="10"><line x1="0" y1="5" x2="40" y2="5" stroke="{}" stroke-width="{}"{}/></svg> {}</span>"#,
                hex([
                    (st.colour >> 16) as u8,
                    (st.colour >> 8) as u8,
                    st.colour as u8
                ]),
                st.width,
                if st.dashed {
                    r#" stroke-dasharray="5,5""#
                } else {
                    ""
                },
                escape(r.name())
            )
        })
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory::graph_json::{EdgeJson, ObjectJson};

    fn object(id: u32, class: &str) -> ObjectJson {
        ObjectJson {
            id,
            class: class.to_string(),
            centroid: [0.0; 3],
            bbox_min: [0.0; 3],
            bbox_max: [0.0; 3],
            n_voxels: 10,
            n_detections: 1,
            confidence: 1.0,
        }
    }

    fn edge(child: u32, parent: Option<u32>, relation: Relation) -> EdgeJson {
        EdgeJson {
            child,
            parent,
            relation,
        }
    }

    fn home() -> SceneGraphJson {
        SceneGraphJson {
            version: 1,
            stamp_ns: 0,
            objects: vec![
                object(1, "table"),
                object(2, "mug"),
                object(3, "cabinet"),
                object(4, "book"),
                object(5, "handle"),
            ],
            edges: vec![
                edge(1, None, Relation::On),
                edge(2, Some(1), Relation::On),
                edge(3, None, Relation::On),
                edge(4, Some(3), Relation::Inside),
                edge(5, Some(3), Relation::Belong),
            ],
        }
    }

    #[test]
    fn floor_is_the_root_at_the_top_and_children_sit_below_parents() {
        let g = home();
        let l = layout_graph(&g, None);
        let floor = l.centres[&None];
        for o in &g.objects {
            assert!(
                l.centres[&Some(o.id)][1] > floor[1],
                "#{} above the floor",
                o.id
            );
        }
        for e in &g.edges {
            assert!(
                l.centres[&Some(e.child)][1] > l.centres[&e.parent][1],
                "{e:?}"
            );
        }
    }

    #[test]
    fn relations_are_styled_apart_and_labelled() {
        let l = layout_graph(&home(), None);
        for r in ["on", "inside", "belong", "floor", "mug #2", "cabinet #3"] {
            assert!(l.svg.contains(r), "{r} missing");
        }
        assert!(
            l.svg.contains("stroke-dasharray"),
            "inside/belong are dashed"
        );
        assert!(l.svg.contains("#1f5fbf"), "inside is blue");
        assert!(!l.svg.contains("Times"));
    }

    #[test]
    fn an_empty_graph_is_the_floor_alone() -> Result<(), super::super::ReportError> {
        let g = SceneGraphJson {
            version: 1,
            stamp_ns: 0,
            objects: vec![],
            edges: vec![],
        };
        let l = layout_graph(&g, None);
        assert_eq!(l.centres.len(), 1);
        let p = super::super::svg_to_pixmap(&l.svg, 1.0, "graph")?;
        assert!(p.width() > 10 && p.height() > 10);
        Ok(())
    }
}
