use super::*;
use crate::geometry::voxel::Voxel;
use crate::memory::graph_json::{MovedObject, ObjectJson};
use crate::report::raster::pixel;

const V: Real = 0.02;

/// A box of voxels from key `lo` to key `hi` (inclusive), all of colour `rgb`.
fn block(class: &str, lo: [i32; 3], hi: [i32; 3], rgb: [u8; 3]) -> MapObject {
    let mut voxels = crate::geometry::voxel::VoxelSet::new();
    for x in lo[0]..=hi[0] {
        for y in lo[1]..=hi[1] {
            for z in lo[2]..=hi[2] {
                voxels.insert([x, y, z], Voxel { rgb, count: 1 });
            }
        }
    }
    MapObject {
        id: 0,
        class: class.to_string(),
        class_votes: BTreeMap::new(),
        voxels,
        image_feature: vec![],
        text_feature: vec![],
        n_detections: 3,
        score_sum: 3.0,
    }
}

fn home() -> (ObjectMap, u32, u32) {
    let mut map = ObjectMap::new(V);
    // A 1.2 m x 0.8 m table top at 0.7 m, a small box on it.
    let table = map.insert_new(block("table", [0, 0, 34], [59, 39, 36], [150, 100, 50]));
    let mug = map.insert_new(block("mug", [10, 10, 37], [13, 13, 41], [20, 20, 200]));
    (map, table, mug)
}

fn input(map: &ObjectMap, colour: ColourBy) -> MapInput<'_> {
    MapInput {
        map,
        grid: None,
        diff: None,
        colour,
        px_per_m: DEFAULT_PX_PER_M,
    }
}

/// `after` drawn against `before`, objects coloured.
fn diff_input<'a>(
    before: &'a ObjectMap,
    diff: &'a GraphDiff,
    after: &'a ObjectMap,
) -> MapInput<'a> {
    MapInput {
        diff: Some(MapDiff { before, diff }),
        ..input(after, ColourBy::Object)
    }
}

fn json(o: &MapObject, id: u32) -> ObjectJson {
    let c = o
        .centroid(V)
        .unwrap_or(crate::geometry::math::Point3::origin());
    ObjectJson {
        id,
        class: o.class.clone(),
        centroid: [c.x, c.y, c.z],
        bbox_min: [0.0; 3],
        bbox_max: [0.0; 3],
        n_voxels: o.voxels.len(),
        n_detections: 1,
        confidence: 1.0,
    }
}

#[test]
fn footprint_pixels_have_the_objects_colour() -> Result<(), ReportError> {
    let (map, table, mug) = home();
    let pic = render_map(&input(&map, ColourBy::Object))?;
    // Near a corner of the table, away from its label and the mug.
    let (x, y) = pic.to_px(1.1, 0.7);
    assert_eq!(
        pixel(&pic.pixmap, x as u32, y as u32),
        Some(object_colour(table))
    );
    // The mug is drawn over the table (its voxels are higher); its label covers part of it.
    let (x0, y0) = pic.to_px(0.20, 0.26);
    let (x1, y1) = pic.to_px(0.26, 0.20);
    let (mut inside, mut mug_coloured) = (0, 0);
    for x in x0 as u32..x1 as u32 {
        for y in y0 as u32..y1 as u32 {
            inside += 1;
            mug_coloured += usize::from(pixel(&pic.pixmap, x, y) == Some(object_colour(mug)));
        }
    }
    assert!(3 * mug_coloured >= inside, "{mug_coloured} of {inside}");
    // Outside everything: white.
    let (x, y) = pic.to_px(-0.3, -0.3);
    assert_eq!(
        pixel(&pic.pixmap, x as u32, y as u32),
        Some([255, 255, 255])
    );
    Ok(())
}

#[test]
fn rgb_mode_uses_the_top_voxels_colour() -> Result<(), ReportError> {
    let (map, _, _) = home();
    let pic = render_map(&input(&map, ColourBy::Rgb))?;
    let (x, y) = pic.to_px(1.1, 0.7);
    assert_eq!(pixel(&pic.pixmap, x as u32, y as u32), Some([150, 100, 50]));
    Ok(())
}

#[test]
fn labels_and_outlines_are_drawn() -> Result<(), ReportError> {
    let (map, table, _) = home();
    let pic = render_map(&input(&map, ColourBy::Object))?;
    let svg = overlay(&input(&map, ColourBy::Object), &pic);
    assert!(svg.contains(&format!(">table #{table}</text>")), "{svg}");
    assert!(svg.contains("<path d=\"M"));
    // The label ink is dark text on the table's colour: some pixels near the centroid are
    // neither the table's colour nor white.
    let (cx, cy) = pic.to_px(0.59, 0.39);
    let dark = (-30..30)
        .flat_map(|dx| (-40..40).map(move |dy| (dx, dy)))
        .filter_map(|(dx, dy)| {
            pixel(
                &pic.pixmap,
                (cx + dx as f64) as u32,
                (cy + dy as f64) as u32,
            )
        })
        .filter(|c| c.iter().all(|v| *v < 60))
        .count();
    assert!(dark > 20, "{dark} dark label pixels");
    Ok(())
}

#[test]
fn a_diff_draws_arrows_strikes_and_highlights() -> Result<(), ReportError> {
    let (before, _, mug) = home();
    let mut after = before.clone();
    // The mug moves 0.6 m along x; a chair appears; nothing is removed from `after` but a
    // book that was in `before` only.
    let mut before = before;
    let book = before.insert_new(block("book", [70, 0, 0], [75, 5, 2], [0, 0, 0]));
    let moved_mug = block("mug", [40, 10, 37], [43, 13, 41], [20, 20, 200]);
    after.objects.insert(
        mug,
        MapObject {
            id: mug,
            ..moved_mug
        },
    );
    after.next_id = before.next_id;
    let chair = after.insert_new(block("chair", [0, 50, 0], [20, 70, 20], [9, 9, 9]));
    let diff = GraphDiff {
        added: vec![json(&after.objects[&chair], chair)],
        removed: vec![json(&before.objects[&book], book)],
        moved: vec![MovedObject {
            id: mug,
            class: "mug".into(),
            from: json(&before.objects[&mug], mug).centroid,
            to: json(&after.objects[&mug], mug).centroid,
            distance_m: 0.6,
        }],
        changed_edges: vec![],
    };
    let inp = diff_input(&before, &diff, &after);
    let pic = render_map(&inp)?;
    let svg = overlay(&inp, &pic);
    assert!(svg.contains("marker-end=\"url(#head)\""), "moved arrow");
    assert!(svg.contains(&format!("book #{book} (removed)")));
    assert!(svg.contains(&format!("chair #{chair} (new)")));
    assert!(svg.contains(&format!("mug #{mug} (moved)")));
    // The arrow's middle is red.
    let (x, y) = pic.to_px(0.36, 0.23);
    let c = pixel(&pic.pixmap, x as u32, y as u32).unwrap_or([0; 3]);
    assert!(c[0] > 180 && c[1] < 60 && c[2] < 60, "{c:?}");
    Ok(())
}

/// An opened cabinet: its body and the door swung out at a right angle make an L from above.
/// The outline follows the L (seen on the door's inner edge); a convex hull would cut across
/// the empty floor in the L's corner.
#[test]
fn an_opened_cabinet_is_outlined_as_an_l_not_its_hull() -> Result<(), ReportError> {
    let mut map = ObjectMap::new(V);
    let mut cabinet = block("cabinet", [0, 0, 0], [29, 19, 20], [150, 100, 50]);
    let door = block("cabinet", [28, -25, 0], [29, -1, 20], [150, 100, 50]);
    cabinet.voxels.extend(door.voxels);
    let id = map.insert_new(cabinet);
    let inp = input(&map, ColourBy::Object);
    let pic = render_map(&inp)?;
    let at = |x: f64, y: f64| {
        let (px, py) = pic.to_px(x, y);
        pixel(&pic.pixmap, px as u32, py as u32).unwrap_or([0; 3])
    };
    // The middle of the hull's diagonal, from the body's corner (-0.01, -0.01) to the door's
    // far corner (0.55, -0.51), and the pixels around it: floor, white.
    let (cx, cy) = pic.to_px(0.27, -0.26);
    for dx in -3..=3 {
        for dy in -3..=3 {
            let c = pixel(
                &pic.pixmap,
                (cx + f64::from(dx)) as u32,
                (cy + f64::from(dy)) as u32,
            )
            .unwrap_or([0; 3]);
            assert_eq!(c, [255; 3], "the L's corner at ({dx}, {dy})");
        }
    }
    // The door's inner edge (x = 0.55 m) is outlined in the object's darkened colour: a pixel
    // within 3 px outside it is inked (anti-aliased, so partly), not floor.
    let dark = (1..=3).any(|k| {
        let c = at(0.55 - f64::from(k) / pic.px_per_m, -0.25);
        c.iter().all(|v| *v <= 200)
    });
    assert!(
        dark,
        "no outline on the door's inner edge: {:?}",
        at(0.545, -0.25)
    );
    assert!(overlay(&inp, &pic).contains(&format!("cabinet #{id}")));
    Ok(())
}

/// A big object's label sits on its centroid, where the move arrow ends: the head must stay
/// visible (red pixels in the middle of the head), the label moved off it.
#[test]
fn a_moved_objects_label_leaves_its_arrow_head_visible() -> Result<(), ReportError> {
    let (before, table, _) = home();
    let mut after = before.clone();
    let shifted = block("table", [0, 25, 34], [59, 64, 36], [150, 100, 50]);
    after.objects.insert(
        table,
        MapObject {
            id: table,
            ..shifted
        },
    );
    let from = json(&before.objects[&table], table).centroid;
    let to = json(&after.objects[&table], table).centroid;
    let diff = GraphDiff {
        added: vec![],
        removed: vec![],
        moved: vec![MovedObject {
            id: table,
            class: "table".into(),
            from,
            to,
            distance_m: 0.5,
        }],
        changed_edges: vec![],
    };
    let inp = diff_input(&before, &diff, &after);
    let pic = render_map(&inp)?;
    // The arrow points straight up in the picture (+y in the world). Its head is 30 px long
    // and 24 px wide; a strip 4 px wide along its middle, from 5 to 20 px behind the end, lies
    // inside it and must be all red, not under a label's ink or halo.
    let (x2, y2) = pic.to_px(f64::from(to[0]), f64::from(to[1]));
    let (x1, _) = pic.to_px(f64::from(from[0]), f64::from(from[1]));
    assert!((x2 - x1).abs() < 1.0);
    let mut not_red = Vec::new();
    for dy in 5..=20 {
        for dx in -2..=2 {
            let (x, y) = ((x2 + f64::from(dx)) as u32, (y2 + f64::from(dy)) as u32);
            let c = pixel(&pic.pixmap, x, y).unwrap_or([0; 3]);
            if !(c[0] > 180 && c[1] < 80 && c[2] < 80) {
                not_red.push((dx, dy, c));
            }
        }
    }
    assert!(not_red.is_empty(), "arrow head covered: {not_red:?}");
    assert!(overlay(&inp, &pic).contains(&format!("table #{table} (moved)")));
    Ok(())
}

#[test]
fn an_empty_map_is_a_blank_picture_with_a_legend() -> Result<(), ReportError> {
    let map = ObjectMap::new(V);
    let pic = render_map(&input(&map, ColourBy::Object))?;
    assert!(pic.pixmap.width() > LEGEND_W && pic.pixmap.height() > 10);
    Ok(())
}
