//! `report.html`: one page with the map, the graph and the version summary. Everything is
//! inside the file (pictures as `data:` URIs, styles inline), so it opens from a mail, a CI
//! artefact or a machine without network, and loads nothing.

use super::graph::legend_html;
use super::{escape, hex, object_colour};
use crate::memory::graph_json::{EdgeJson, GraphDiff, SceneGraphJson};
use std::fmt::Write as _;

/// What the page shows.
pub struct HtmlPage<'a> {
    pub title: String,
    pub graph: &'a SceneGraphJson,
    /// The version compared with, and what changed since.
    pub diff: Option<(u32, &'a GraphDiff)>,
    pub map_png: &'a [u8],
    pub graph_png: &'a [u8],
    /// Extra lines for the summary (scores against a truth, where there is one).
    pub notes: &'a [String],
}

/// Standard base64 with padding (RFC 4648 §4).
pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(A[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

fn relation_text(e: &EdgeJson, g: &SceneGraphJson) -> String {
    match e.parent {
        None => format!("{} the floor", e.relation.name()),
        Some(p) => {
            let class = g
                .objects
                .iter()
                .find(|o| o.id == p)
                .map_or("?", |o| o.class.as_str());
            format!("{} {} #{p}", e.relation.name(), escape(class))
        }
    }
}

const STYLE: &str = "body{font-family:'DejaVu Sans',Verdana,sans-serif;margin:16px;color:#111;background:#fafafa}\
h1{font-size:22px;margin:0 0 8px}h2{font-size:17px;margin:18px 0 6px}\
.row{display:flex;flex-wrap:wrap;gap:16px;align-items:flex-start}\
.card{background:#fff;border:1px solid #ddd;border-radius:6px;padding:10px}\
img{display:block;max-width:100%;height:auto}\
.scroll{overflow-x:auto;max-width:100%}.scroll img{max-width:none}\
table{border-collapse:collapse;font-size:13px}td,th{border-bottom:1px solid #eee;padding:3px 8px;text-align:left}\
.sw{display:inline-block;width:12px;height:12px;margin-right:6px;vertical-align:middle}\
.added{color:#00a651}.removed{color:#555;text-decoration:line-through}.moved{color:#d00000}\
.edge{margin-right:14px;font-size:13px}.summary td:first-child{color:#555}";

impl HtmlPage<'_> {
    /// The page.
    pub fn render(&self) -> String {
        let g = self.graph;
        let mut h = String::new();
        let _ = write!(
            h,
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
             <title>{}</title><style>{STYLE}</style></head><body>\n<h1>{}</h1>\n",
            escape(&self.title),
            escape(&self.title)
        );
        let count = |r: &str| g.edges.iter().filter(|e| e.relation.name() == r).count();
        let _ = write!(
            h,
            "<table class=\"summary\"><tr><td>version</td><td>{}</td></tr>\
             <tr><td>objects</td><td>{}</td></tr>\
             <tr><td>edges</td><td>{} (on {}, inside {}, belong {})</td></tr>",
            g.version,
            g.objects.len(),
            g.edges.len(),
            count("on"),
            count("inside"),
            count("belong")
        );
        if let Some((from, d)) = self.diff {
            let _ = write!(
                h,
                "<tr><td>changes since version {from}</td><td>{} added, {} removed, {} moved, {} edges changed</td></tr>",
                d.added.len(),
                d.removed.len(),
                d.moved.len(),
                d.changed_edges.len()
            );
        }
        for n in self.notes {
            let _ = write!(h, "<tr><td>score</td><td>{}</td></tr>", escape(n));
        }
        h.push_str("</table>\n");
        if let Some((from, d)) = self.diff {
            let _ = write!(h, "<h2>What changed since version {from}</h2>\n<ul>");
            for o in &d.added {
                let _ = write!(
                    h,
                    "<li class=\"added\">added {} #{} at ({:.2}, {:.2}, {:.2})</li>",
                    escape(&o.class),
                    o.id,
                    o.centroid[0],
                    o.centroid[1],
                    o.centroid[2]
                );
            }
            for o in &d.removed {
                let _ = write!(
                    h,
                    "<li class=\"removed\">removed {} #{} from ({:.2}, {:.2}, {:.2})</li>",
                    escape(&o.class),
                    o.id,
                    o.centroid[0],
                    o.centroid[1],
                    o.centroid[2]
                );
            }
            for m in &d.moved {
                let _ = write!(
                    h,
                    "<li class=\"moved\">moved {} #{} by {:.2} m, ({:.2}, {:.2}) to ({:.2}, {:.2})</li>",
                    escape(&m.class),
                    m.id,
                    m.distance_m,
                    m.from[0],
                    m.from[1],
                    m.to[0],
                    m.to[1]
                );
            }
            for e in &d.changed_edges {
                let show = |e: &Option<EdgeJson>| {
                    e.as_ref()
                        .map_or("no relation".to_string(), |e| relation_text(e, g))
                };
                let _ = write!(
                    h,
                    "<li>#{}: {} &rarr; {}</li>",
                    e.child,
                    show(&e.before),
                    show(&e.after)
                );
            }
            if d.is_empty() {
                h.push_str("<li>no change</li>");
            }
            h.push_str("</ul>\n");
        }
        let _ = write!(
            h,
            "<div class=\"row\"><div class=\"card\"><h2>Map (top-down)</h2>\
             <img alt=\"top-down map\" src=\"data:image/png;base64,{}\"></div>\n\
             <div class=\"card scroll\"><h2>Scene graph</h2><p>{}</p>\
             <img alt=\"scene graph\" src=\"data:image/png;base64,{}\"></div></div>\n",
            base64(self.map_png),
            legend_html(),
            base64(self.graph_png)
        );
        h.push_str(
            "<h2>Objects</h2><table><tr><th>id</th><th>class</th><th>centroid (m)</th>\
             <th>voxels</th><th>relation</th></tr>\n",
        );
        for o in &g.objects {
            let rel = g
                .edges
                .iter()
                .find(|e| e.child == o.id)
                .map_or("(no relation)".to_string(), |e| relation_text(e, g));
            let _ = writeln!(
                h,
                "<tr><td>#{}</td><td><span class=\"sw\" style=\"background:{}\"></span>{}</td>\
                 <td>({:.2}, {:.2}, {:.2})</td><td>{}</td><td>{}</td></tr>",
                o.id,
                hex(object_colour(o.id)),
                escape(&o.class),
                o.centroid[0],
                o.centroid[1],
                o.centroid[2],
                o.n_voxels,
                rel
            );
        }
        h.push_str("</table>\n</body></html>\n");
        h
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc4648_vectors() {
        let cases = [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ];
        for (i, o) in cases {
            assert_eq!(base64(i.as_bytes()), o, "{i}");
        }
    }

    #[test]
    fn page_embeds_both_pictures_and_loads_nothing() {
        let g = SceneGraphJson {
            version: 3,
            stamp_ns: 0,
            objects: vec![],
            edges: vec![],
        };
        let page = HtmlPage {
            title: "memory <x>".into(),
            graph: &g,
            diff: None,
            map_png: b"map",
            graph_png: b"graph",
            notes: &["recall 1.000".to_string()],
        }
        .render();
        assert!(page.contains(&base64(b"map")) && page.contains(&base64(b"graph")));
        assert!(page.contains("memory &lt;x&gt;"));
        assert!(page.contains("recall 1.000"));
        for remote in ["http://", "https://", "<script", "<link"] {
            assert!(!page.contains(remote), "{remote}");
        }
    }
}
