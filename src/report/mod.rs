//! Pictures of a memory for people: a top-down map (`map`), the scene graph laid out as a tree
//! (`graph`) and one self-contained HTML page holding both (`html`). Pure: callers hand in the
//! object maps, the navigation grid and the diff; `jobs::report` reads the store and writes files.
//! `foxglove` and `markers` are the same memory for Foxglove (`dovsg export`) and RViz.
//!
//! Text is drawn with DejaVu Sans compiled into the binary (`fonts/`, Bitstream Vera licence
//! beside it), so pictures look the same on a headless CI machine with no fonts installed.

pub mod foxglove;
pub mod graph;
pub mod html;
pub mod map;
pub mod markers;
pub mod raster;

pub use graph::{GraphLayout, GraphStyle, layout_graph};
pub use html::{HtmlPage, base64};
pub use map::{ColourBy, MapDiff, MapInput, MapPicture, render_map};
pub use raster::{encode_png, svg_to_pixmap};

use crate::memory::graph_json::{EdgeJson, SceneGraphJson};

/// Why a picture could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("the {what} SVG does not parse: {source}")]
    Svg {
        what: &'static str,
        source: resvg::usvg::Error,
    },
    #[error("a {width} x {height} px picture cannot be allocated")]
    Canvas { width: u32, height: u32 },
    #[error("cannot encode the {what} PNG: {source}")]
    Png {
        what: &'static str,
        source: png::EncodingError,
    },
}

/// Each scene-graph edge as a 3D segment, child centroid first: to the parent's centroid, or
/// straight down to the floor for a root. Edges naming an object the document lacks are
/// skipped. The Foxglove scene and the RViz markers draw relations from this one list.
pub fn edge_segments(doc: &SceneGraphJson) -> Vec<(&EdgeJson, [f64; 3], [f64; 3])> {
    let centroids: std::collections::BTreeMap<u32, [f64; 3]> = doc
        .objects
        .iter()
        .map(|o| (o.id, o.centroid.map(f64::from)))
        .collect();
    doc.edges
        .iter()
        .filter_map(|e| {
            let c = *centroids.get(&e.child)?;
            let p = match e.parent {
                Some(p) => *centroids.get(&p)?,
                None => [c[0], c[1], 0.0],
            };
            Some((e, c, p))
        })
        .collect()
}

/// Distinct colours for objects (Sasha Trubetskoy's list, the darker half first so labels on
/// white stay readable), indexed by object id.
pub const PALETTE: [[u8; 3]; 12] = [
    [230, 25, 75],
    [60, 180, 75],
    [0, 130, 200],
    [245, 130, 48],
    [145, 30, 180],
    [70, 190, 190],
    [240, 50, 230],
    [128, 128, 0],
    [170, 110, 40],
    [0, 128, 128],
    [128, 0, 0],
    [0, 0, 128],
];

/// The palette colour of an object id.
pub fn object_colour(id: u32) -> [u8; 3] {
    PALETTE[id as usize % PALETTE.len()]
}

/// `#rrggbb` for SVG and HTML.
pub fn hex(c: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

/// Escapes text for XML and HTML (class names come from a detector's vocabulary).
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_markup() {
        assert_eq!(escape("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
        assert_eq!(hex([255, 0, 16]), "#ff0010");
    }
}
