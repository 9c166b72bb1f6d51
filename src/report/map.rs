//! The top-down map of a memory version: the navigation grid faintly behind, each voxel column
//! in its top voxel's colour (or its object's), every object's footprint outlined and labelled
//! `class #id`, and, against an earlier version, arrows for moved objects, struck-through
//! outlines for removed ones and a highlight on added ones. Voxels are pixels (tiny-skia);
//! outlines, arrows and text are one SVG overlay so they are drawn with the embedded font.

use super::raster::{FONT_FAMILY, render_over, white_canvas};
use super::{ReportError, escape, hex, object_colour};
use crate::geometry::math::Real;
use crate::memory::graph_json::GraphDiff;
use crate::memory::map::ObjectMap;
use crate::memory::object::MapObject;
use crate::navigation::NavGrid;
use resvg::tiny_skia::{Color, Paint, Pixmap, Rect, Transform};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

/// How voxels are coloured.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum ColourBy {
    /// Each object in its own palette colour, with a legend.
    #[default]
    Object,
    /// Each voxel column in the fused colour of its top voxel.
    Rgb,
}

/// The earlier version a map is compared with.
pub struct MapDiff<'a> {
    pub before: &'a ObjectMap,
    pub diff: &'a GraphDiff,
}

/// What the map shows.
pub struct MapInput<'a> {
    pub map: &'a ObjectMap,
    pub grid: Option<&'a NavGrid>,
    pub diff: Option<MapDiff<'a>>,
    pub colour: ColourBy,
    /// Picture scale, pixels per metre.
    pub px_per_m: f64,
}

/// The picture and where the world lies in it.
pub struct MapPicture {
    pub pixmap: Pixmap,
    /// World x, y of the picture's top-left corner, metres.
    pub top_left_m: [f64; 2],
    pub px_per_m: f64,
    /// Width of the map part (the legend panel lies to its right), pixels.
    pub map_width_px: u32,
}

impl MapPicture {
    /// The pixel of a world point (x to the right, y up).
    pub fn to_px(&self, x: f64, y: f64) -> (f64, f64) {
        (
            (x - self.top_left_m[0]) * self.px_per_m,
            (self.top_left_m[1] - y) * self.px_per_m,
        )
    }
}

/// Default scale: a 1 cm voxel is 1.6 px, a 6 m room about 1000 px.
pub const DEFAULT_PX_PER_M: f64 = 160.0;
/// The longer side of the map part is kept at or below this.
const MAX_SIDE_PX: f64 = 1600.0;
const MARGIN_M: f64 = 0.4;
const LEGEND_W: u32 = 260;
const FONT_PX: f64 = 14.0;
const ROW_PX: f64 = 20.0;

const ADDED: &str = "#00a651";
const REMOVED: &str = "#555555";
const MOVED: &str = "#d00000";
/// A move arrow's stroke width, pixels; its head marker's length, width and reference point
/// (where the line ends) in stroke widths.
const ARROW_PX: f64 = 3.0;
const HEAD_LEN: f64 = 10.0;
const HEAD_WIDTH: f64 = 8.0;
const HEAD_REF_X: f64 = 9.0;

fn bounds_of(maps: &[&ObjectMap], grid: Option<&NavGrid>) -> Option<[f64; 4]> {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    let mut grow = |x: f64, y: f64| {
        b[0] = b[0].min(x);
        b[1] = b[1].min(y);
        b[2] = b[2].max(x);
        b[3] = b[3].max(y);
    };
    for m in maps {
        for o in m.objects.values() {
            if let Some((lo, hi)) = o.aabb(m.voxel_size) {
                grow(f64::from(lo.x), f64::from(lo.y));
                grow(f64::from(hi.x), f64::from(hi.y));
            }
        }
    }
    if let Some(g) = grid {
        let o = g.origin();
        grow(o[0], o[1]);
        grow(
            o[0] + g.width() as f64 * g.cell_size_m(),
            o[1] + g.height() as f64 * g.cell_size_m(),
        );
    }
    (b[0] <= b[2] && b[1] <= b[3]).then_some(b)
}

/// The faint grey of a grid cell; `None` for free (white) cells.
fn grid_shade(grid: &NavGrid, i: usize) -> Option<[u8; 3]> {
    let c = grid.cell(i);
    if grid.is_obstacle(c) {
        Some([200, 200, 200])
    } else if !grid.is_known(c) {
        Some([238, 238, 238])
    } else if grid.is_blocked(c) {
        Some([246, 232, 232])
    } else {
        None
    }
}

fn fill(pixmap: &mut Pixmap, x: f64, y: f64, w: f64, h: f64, c: [u8; 3]) {
    let mut paint = Paint::default();
    paint.set_color(Color::from_rgba8(c[0], c[1], c[2], 255));
    paint.anti_alias = false;
    if let Some(r) = Rect::from_xywh(x as f32, y as f32, w.max(1.0) as f32, h.max(1.0) as f32) {
        pixmap.fill_rect(r, &paint, Transform::identity(), None);
    }
}

/// The top voxel of each xy column of an object: (column, z key, colour).
fn columns(o: &MapObject) -> BTreeMap<[i32; 2], (i32, [u8; 3])> {
    let mut top: BTreeMap<[i32; 2], (i32, [u8; 3])> = BTreeMap::new();
    for (k, v) in &o.voxels {
        let e = top.entry([k[0], k[1]]).or_insert((k[2], v.rgb));
        if k[2] > e.0 {
            *e = (k[2], v.rgb);
        }
    }
    top
}

fn centroid_xy(o: &MapObject, voxel: Real) -> Option<[f64; 2]> {
    o.centroid(voxel).map(|c| [f64::from(c.x), f64::from(c.y)])
}

/// Where an object's label goes: on its centroid when the object is tall enough in the
/// picture to hold it, else just above it, so a mug is not hidden under its own name.
fn label_anchor(o: &MapObject, voxel: Real, pic: &MapPicture) -> Option<(f64, f64)> {
    let c = centroid_xy(o, voxel)?;
    let (x, y) = pic.to_px(c[0], c[1]);
    let (lo, hi) = o.aabb(voxel)?;
    let top = pic.to_px(f64::from(lo.x), f64::from(hi.y)).1;
    let bottom = pic.to_px(f64::from(lo.x), f64::from(lo.y)).1;
    Some(if bottom - top >= 3.0 * FONT_PX {
        (x, y)
    } else {
        (x, top - 0.5 * FONT_PX - 6.0)
    })
}

/// Greedy label placement: a label that overlaps an earlier one moves a row up, then down,
/// then two rows up, and so on.
struct Labels {
    placed: Vec<[f64; 4]>,
}

impl Labels {
    fn place(&mut self, x: f64, y: f64, text: &str) -> (f64, f64) {
        let w = 0.62 * FONT_PX * text.chars().count() as f64 + 6.0;
        let h = FONT_PX + 4.0;
        for k in 0..13 {
            let step = f64::from((k + 1) / 2) * if k % 2 == 1 { -1.0 } else { 1.0 };
            let yy = y + step * h;
            let b = [x - w / 2.0, yy - h / 2.0, x + w / 2.0, yy + h / 2.0];
            let hit = self
                .placed
                .iter()
                .any(|p| b[0] < p[2] && p[0] < b[2] && b[1] < p[3] && p[1] < b[3]);
            if !hit {
                self.placed.push(b);
                return (x, yy);
            }
        }
        (x, y)
    }
}

/// Side of the blocks an outline is traced on, metres: coarse enough that the gaps of a seen
/// surface close, fine enough that a door stands apart from its cabinet.
const OUTLINE_BLOCK_M: Real = 0.03;

/// The footprint's outline as SVG path data, in picture pixels: the boundary of the object's
/// occupied columns, traced on blocks of about [`OUTLINE_BLOCK_M`] and closed by one block (a
/// 3 x 3 dilation, then an erosion) so the gaps of a seen surface draw no holes. Unlike the
/// convex hull, an opened door or an L-shaped sofa keeps its shape: the hull of a cabinet
/// and its open door is a triangle over empty floor.
fn outline_path(o: &MapObject, voxel: Real, pic: &MapPicture) -> String {
    let b = (OUTLINE_BLOCK_M / voxel).round().max(1.0) as i32;
    let blocks: BTreeSet<[i32; 2]> = o
        .voxels
        .keys()
        .map(|k| [k[0].div_euclid(b), k[1].div_euclid(b)])
        .collect();
    let around =
        |c: [i32; 2]| (-1..=1).flat_map(move |dx| (-1..=1).map(move |dy| [c[0] + dx, c[1] + dy]));
    let dilated: BTreeSet<[i32; 2]> = blocks.iter().flat_map(|c| around(*c)).collect();
    let closed: BTreeSet<[i32; 2]> = dilated
        .iter()
        .copied()
        .filter(|c| around(*c).all(|n| dilated.contains(&n)))
        .collect();
    // Unit boundary edges in block corner units (block [x, y] spans x..x+1, y..y+1): vertical
    // ones keyed by their x, horizontal ones by their y, then merged into runs.
    let mut vertical: BTreeMap<i32, Vec<i32>> = BTreeMap::new();
    let mut horizontal: BTreeMap<i32, Vec<i32>> = BTreeMap::new();
    for &[x, y] in &closed {
        for (dx, line) in [(-1, x), (1, x + 1)] {
            if !closed.contains(&[x + dx, y]) {
                vertical.entry(line).or_default().push(y);
            }
        }
        for (dy, line) in [(-1, y), (1, y + 1)] {
            if !closed.contains(&[x, y + dy]) {
                horizontal.entry(line).or_default().push(x);
            }
        }
    }
    // A corner unit u lies at world (u b - 1/2) voxels: a block's outer voxel edge.
    let world = |u: i32| f64::from((u * b) as Real - 0.5) * f64::from(voxel);
    let mut d = String::new();
    let mut runs = |lines: BTreeMap<i32, Vec<i32>>, is_vertical: bool| {
        for (line, mut units) in lines {
            units.sort_unstable();
            let mut i = 0;
            while i < units.len() {
                let mut j = i;
                while j + 1 < units.len() && units[j + 1] == units[j] + 1 {
                    j += 1;
                }
                let (a, z) = (world(units[i]), world(units[j] + 1));
                let l = world(line);
                let ((x0, y0), (x1, y1)) = if is_vertical {
                    (pic.to_px(l, a), pic.to_px(l, z))
                } else {
                    (pic.to_px(a, l), pic.to_px(z, l))
                };
                let _ = write!(d, "M{x0:.1},{y0:.1}L{x1:.1},{y1:.1}");
                i = j + 1;
            }
        }
    };
    runs(vertical, true);
    runs(horizontal, false);
    d
}

/// An outline's path data (from [`outline_path`]) drawn in `style`.
fn outline(svg: &mut String, d: &str, style: &str) {
    if !d.is_empty() {
        let _ = writeln!(
            svg,
            r#"<path d="{d}" fill="none" stroke-linecap="square" {style}/>"#
        );
    }
}

fn label(svg: &mut String, x: f64, y: f64, text: &str, fill: &str, strike: bool) {
    let _ = writeln!(
        svg,
        r#"<text x="{x:.1}" y="{:.1}" text-anchor="middle" font-size="{FONT_PX}" fill="{fill}" stroke="white" stroke-width="3.5" stroke-linejoin="round" paint-order="stroke">{}</text>"#,
        y + FONT_PX * 0.35,
        escape(text)
    );
    if strike {
        let w = 0.31 * FONT_PX * text.chars().count() as f64;
        let _ = writeln!(
            svg,
            r#"<line x1="{:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="{fill}" stroke-width="2"/>"#,
            x - w,
            x + w
        );
    }
}

/// Draws the map.
pub fn render_map(input: &MapInput<'_>) -> Result<MapPicture, ReportError> {
    let mut maps = vec![input.map];
    if let Some(d) = &input.diff {
        maps.push(d.before);
    }
    let b = bounds_of(&maps, input.grid).unwrap_or([-1.0, -1.0, 1.0, 1.0]);
    let (w_m, h_m) = (b[2] - b[0] + 2.0 * MARGIN_M, b[3] - b[1] + 2.0 * MARGIN_M);
    let px_per_m = input.px_per_m.min(MAX_SIDE_PX / w_m.max(h_m)).max(1.0);
    let map_w = (w_m * px_per_m).ceil() as u32;
    let n_legend = input.map.objects.len() + 8;
    let height = ((h_m * px_per_m).ceil() as u32).max((n_legend as f64 * ROW_PX + 40.0) as u32);
    let mut pic = MapPicture {
        pixmap: white_canvas(map_w + LEGEND_W, height)?,
        top_left_m: [b[0] - MARGIN_M, b[3] + MARGIN_M],
        px_per_m,
        map_width_px: map_w,
    };

    // The grid, faintly.
    if let Some(g) = input.grid {
        let s = g.cell_size_m() * px_per_m;
        for i in 0..g.width() * g.height() {
            if let Some(shade) = grid_shade(g, i) {
                let c = g.cell(i);
                let o = g.origin();
                let (x, y) = pic.to_px(
                    o[0] + c.x as f64 * g.cell_size_m(),
                    o[1] + (c.y + 1) as f64 * g.cell_size_m(),
                );
                fill(&mut pic.pixmap, x, y, s, s, shade);
            }
        }
    }

    // Voxel columns, lowest tops first, so what stands on a table covers the table.
    let voxel = input.map.voxel_size;
    let mut cols: Vec<(i32, u32, [i32; 2], [u8; 3])> = Vec::new();
    for (id, o) in &input.map.objects {
        for (xy, (z, rgb)) in columns(o) {
            let c = match input.colour {
                ColourBy::Object => object_colour(*id),
                ColourBy::Rgb => rgb,
            };
            cols.push((z, *id, xy, c));
        }
    }
    cols.sort_unstable();
    // Cell edges rounded to whole pixels, so neighbouring columns meet without seams.
    let half = 0.5 * f64::from(voxel);
    for (_, _, xy, c) in &cols {
        let (cx, cy) = (
            f64::from(xy[0] as Real * voxel),
            f64::from(xy[1] as Real * voxel),
        );
        let (x0, y0) = pic.to_px(cx - half, cy + half);
        let (x1, y1) = pic.to_px(cx + half, cy - half);
        let (x0, y0, x1, y1) = (x0.round(), y0.round(), x1.round(), y1.round());
        fill(&mut pic.pixmap, x0, y0, x1 - x0, y1 - y0, *c);
    }

    let svg = overlay(input, &pic);
    render_over(&mut pic.pixmap, &svg, "map overlay")?;
    Ok(pic)
}

/// Outlines, arrows, labels and the legend, as SVG in picture pixels.
fn overlay(input: &MapInput<'_>, pic: &MapPicture) -> String {
    let voxel = input.map.voxel_size;
    let (w, h) = (pic.pixmap.width(), pic.pixmap.height());
    let mut svg = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="{FONT_FAMILY}">"#
    );
    svg.push('\n');
    svg.push_str(
        &format!(
            r#"<defs><marker id="head" markerWidth="{HEAD_LEN}" markerHeight="{HEAD_WIDTH}" refX="{HEAD_REF_X}" refY="{}" orient="auto"><polygon points="0 0, {HEAD_LEN} {}, 0 {HEAD_WIDTH}" fill="{MOVED}"/></marker></defs>"#,
            0.5 * HEAD_WIDTH,
            0.5 * HEAD_WIDTH
        ),
    );
    svg.push('\n');
    let added: BTreeSet<u32> = input
        .diff
        .as_ref()
        .map(|d| d.diff.added.iter().map(|o| o.id).collect())
        .unwrap_or_default();
    let moved: BTreeMap<u32, ([f64; 2], [f64; 2])> = input
        .diff
        .as_ref()
        .map(|d| {
            d.diff
                .moved
                .iter()
                .map(|m| {
                    let f = [f64::from(m.from[0]), f64::from(m.from[1])];
                    let t = [f64::from(m.to[0]), f64::from(m.to[1])];
                    (m.id, (f, t))
                })
                .collect()
        })
        .unwrap_or_default();
    // Labels are placed after everything else, smallest objects first: a big object has room
    // for its label elsewhere, a mug does not.
    let mut wanted: Vec<(usize, f64, f64, String, &str, bool)> = Vec::new();

    // Removed objects: their old outline dashed, the label struck through.
    if let Some(d) = &input.diff {
        for r in &d.diff.removed {
            let Some(o) = d.before.objects.get(&r.id) else {
                continue;
            };
            outline(
                &mut svg,
                &outline_path(o, d.before.voxel_size, pic),
                &format!(r#"stroke="{REMOVED}" stroke-width="2" stroke-dasharray="6,4""#),
            );
            if let Some((x, y)) = label_anchor(o, d.before.voxel_size, pic) {
                let t = format!("{} #{} (removed)", o.class, o.id);
                wanted.push((o.voxels.len(), x, y, t, REMOVED, true));
            }
        }
        // Moved objects: the old outline dotted where it stood.
        for id in moved.keys() {
            if let Some(o) = d.before.objects.get(id) {
                outline(
                    &mut svg,
                    &outline_path(o, d.before.voxel_size, pic),
                    &format!(r#"stroke="{MOVED}" stroke-width="1.5" stroke-dasharray="2,3""#),
                );
            }
        }
    }

    for (id, o) in &input.map.objects {
        let style = if added.contains(id) {
            format!(r#"stroke="{ADDED}" stroke-width="4""#)
        } else {
            // On voxels of the object's own colour the outline is darker, to be seen.
            let c = object_colour(*id);
            let c = match input.colour {
                ColourBy::Object => c.map(|v| (f32::from(v) * 0.5) as u8),
                ColourBy::Rgb => c,
            };
            format!(r#"stroke="{}" stroke-width="2""#, hex(c))
        };
        let path = outline_path(o, voxel, pic);
        if added.contains(id) {
            // A halo: the outline again, wide and faint, under the outline itself.
            outline(
                &mut svg,
                &path,
                &format!(r#"stroke="{ADDED}" stroke-width="12" stroke-opacity="0.25""#),
            );
        }
        outline(&mut svg, &path, &style);
        let Some((x, y)) = label_anchor(o, voxel, pic) else {
            continue;
        };
        let mut t = format!("{} #{}", o.class, id);
        let colour = if added.contains(id) {
            t.push_str(" (new)");
            ADDED
        } else if moved.contains_key(id) {
            t.push_str(" (moved)");
            MOVED
        } else {
            "#111111"
        };
        wanted.push((o.voxels.len(), x, y, t, colour, false));
    }

    for (from, to) in moved.values() {
        let (x1, y1) = pic.to_px(from[0], from[1]);
        let (x2, y2) = pic.to_px(to[0], to[1]);
        let _ = writeln!(
            svg,
            r#"<line x1="{x1:.1}" y1="{y1:.1}" x2="{x2:.1}" y2="{y2:.1}" stroke="{MOVED}" stroke-width="{ARROW_PX}" marker-end="url(#head)"/>"#
        );
        let _ = writeln!(
            svg,
            r#"<circle cx="{x1:.1}" cy="{y1:.1}" r="4" fill="{MOVED}"/>"#
        );
    }
    wanted.sort_by_key(|w| w.0);
    // An arrow ends on the moved object's centroid, where its label would go: the head's box
    // is taken first so the label moves a row instead of hiding it.
    let mut labels = Labels {
        placed: moved
            .values()
            .map(|(from, to)| {
                let (x1, y1) = pic.to_px(from[0], from[1]);
                let (x2, y2) = pic.to_px(to[0], to[1]);
                arrow_head_box(x1, y1, x2, y2)
            })
            .collect(),
    };
    for (_, x, y, t, colour, strike) in &wanted {
        let (x, y) = labels.place(*x, *y, t);
        label(&mut svg, x, y, t, colour, *strike);
    }
    legend(&mut svg, input, pic);
    svg.push_str("</svg>\n");
    svg
}

/// The pixel box of the `head` marker at the end of a move arrow from (x1, y1) to (x2, y2):
/// the marker's units are the arrow's stroke widths, its tip `HEAD_LEN - HEAD_REF_X` units
/// past the end.
fn arrow_head_box(x1: f64, y1: f64, x2: f64, y2: f64) -> [f64; 4] {
    let len = (x2 - x1).hypot(y2 - y1).max(1e-9);
    let (ux, uy) = ((x2 - x1) / len, (y2 - y1) / len);
    let (nx, ny) = (-uy, ux);
    let (ahead, back) = ((HEAD_LEN - HEAD_REF_X) * ARROW_PX, HEAD_REF_X * ARROW_PX);
    let half = 0.5 * HEAD_WIDTH * ARROW_PX;
    let pts = [
        (x2 + ahead * ux, y2 + ahead * uy),
        (x2 - back * ux + half * nx, y2 - back * uy + half * ny),
        (x2 - back * ux - half * nx, y2 - back * uy - half * ny),
    ];
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for (x, y) in pts {
        b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
    }
    b
}

/// One legend row: a swatch (SVG at row height `y`) and its text.
fn legend_row(svg: &mut String, x0: f64, y: &mut f64, swatch: &str, text: &str) {
    let _ = writeln!(
        svg,
        r##"{swatch}<text x="{:.1}" y="{:.1}" font-size="{FONT_PX}" fill="#111111">{}</text>"##,
        x0 + 26.0,
        *y + 5.0,
        escape(text)
    );
    *y += ROW_PX;
}

fn legend(svg: &mut String, input: &MapInput<'_>, pic: &MapPicture) {
    let x0 = f64::from(pic.map_width_px) + 12.0;
    let mut y = 24.0;
    let _ = writeln!(
        svg,
        r##"<line x1="{0:.1}" y1="0" x2="{0:.1}" y2="{1}" stroke="#cccccc"/>"##,
        f64::from(pic.map_width_px) + 0.5,
        pic.pixmap.height()
    );
    // Scale bar: one metre (shortened, and said so, when a metre is wider than the panel).
    let (bar_px, bar_text) = if pic.px_per_m <= 200.0 {
        (pic.px_per_m, "1 m".to_string())
    } else {
        (0.5 * pic.px_per_m, "0.5 m".to_string())
    };
    let _ = writeln!(
        svg,
        r##"<line x1="{x0:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#111111" stroke-width="3"/><text x="{:.1}" y="{:.1}" font-size="{FONT_PX}" fill="#111111">{bar_text}</text>"##,
        x0 + bar_px,
        x0 + bar_px + 6.0,
        y + 5.0
    );
    y += ROW_PX * 1.5;
    let rect = |y: f64, c: &str| {
        format!(
            r##"<rect x="{x0:.1}" y="{:.1}" width="18" height="12" fill="{c}" stroke="#999999"/>"##,
            y - 6.0
        )
    };
    let line = |y: f64, style: &str| {
        format!(
            r#"<line x1="{x0:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" {style}/>"#,
            x0 + 18.0
        )
    };
    if input.grid.is_some() {
        for (c, t) in [
            ("#c8c8c8", "grid: obstacle"),
            ("#f6e8e8", "grid: too close for the base"),
            ("#eeeeee", "grid: never seen"),
        ] {
            let sw = rect(y, c);
            legend_row(svg, x0, &mut y, &sw, t);
        }
    }
    if input.diff.is_some() {
        for (style, t) in [
            (
                format!(r#"stroke="{MOVED}" stroke-width="3""#),
                "moved: old place to new",
            ),
            (format!(r#"stroke="{ADDED}" stroke-width="4""#), "added"),
            (
                format!(r#"stroke="{REMOVED}" stroke-width="2" stroke-dasharray="6,4""#),
                "removed (struck through)",
            ),
        ] {
            let sw = line(y, &style);
            legend_row(svg, x0, &mut y, &sw, t);
        }
    }
    y += ROW_PX * 0.5;
    if input.colour == ColourBy::Object {
        for (id, o) in &input.map.objects {
            let sw = format!(
                r#"<rect x="{x0:.1}" y="{:.1}" width="18" height="12" fill="{}"/>"#,
                y - 6.0,
                hex(object_colour(*id))
            );
            legend_row(svg, x0, &mut y, &sw, &format!("{} #{id}", o.class));
        }
    } else {
        legend_row(svg, x0, &mut y, "", "voxels in their fused colour");
    }
}

#[cfg(test)]
mod tests;
