//! Per-frame detection filters of DovSG (§5): mask area, confidence and contained-mask
//! subtraction, each counting what it dropped or trimmed so a run can report why objects
//! vanished.

use super::detection::{Detection, Mask};
use crate::config::DetectionConfig;
use crate::geometry::camera::Pinhole;
use crate::geometry::image::DepthImage;
use crate::geometry::math::Real;

/// The frame's depth, for the filters that judge a mask by its 3D size.
#[derive(Clone, Copy, Debug)]
pub struct DepthView<'a> {
    pub depth: &'a DepthImage,
    pub camera: &'a Pinhole,
    /// Depth outside `[min_m, max_m]` is ignored (`camera.depth_min_m` / `depth_max_m`).
    pub min_m: Real,
    pub max_m: Real,
}

/// Every `MASK_EXTENT_STRIDE`-th mask pixel is back-projected to size a large mask: a mask
/// over the area limit has tens of thousands of pixels, a few thousand give its extent.
const MASK_EXTENT_STRIDE: usize = 7;

/// The 3D size of a mask: the largest 5-95 % span of its depth points over the three camera
/// axes, metres (robust to the few pixels that bleed onto the background). `None` when fewer
/// than 20 of the sampled pixels have valid depth.
pub fn mask_extent_m(mask: &Mask, view: &DepthView<'_>) -> Option<Real> {
    let mut axes: [Vec<Real>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    for (u, v) in mask.pixels().step_by(MASK_EXTENT_STRIDE) {
        let Some(z) = view.depth.get(u, v) else {
            continue;
        };
        if z < view.min_m || z > view.max_m {
            continue;
        }
        let p = view.camera.back_project(u as Real, v as Real, z);
        for (a, c) in axes.iter_mut().zip([p.x, p.y, p.z]) {
            a.push(c);
        }
    }
    if axes[0].len() < 20 {
        return None;
    }
    let span = |a: &mut Vec<Real>| {
        a.sort_by(|x, y| x.total_cmp(y));
        let n = a.len() - 1;
        a[(n as Real * 0.95).round() as usize] - a[(n as Real * 0.05).round() as usize]
    };
    Some(axes.iter_mut().map(span).fold(0.0, Real::max))
}

/// What the filters did to one frame's detections.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FilterReport {
    /// Detections given to the filters.
    pub input: usize,
    /// Dropped: mask smaller than `detection.min_mask_area_px`.
    pub too_small: usize,
    /// Dropped: mask larger than `detection.max_mask_area_fraction` of the image, and wider in
    /// 3D than `detection.large_mask_max_extent_m` (or without depth to tell).
    pub too_large: usize,
    /// Kept although larger than the area limit: furniture-sized in 3D.
    pub large_kept_by_extent: usize,
    /// Dropped: score below `detection.min_confidence`.
    pub low_confidence: usize,
    /// Masks that lost pixels to a detection contained in them.
    pub masks_trimmed: usize,
    /// Pixels removed by contained-mask subtraction, all masks together.
    pub pixels_subtracted: u64,
    /// Dropped: fewer than `detection.min_mask_area_px` pixels left after subtraction.
    pub emptied_by_subtraction: usize,
    /// Detections kept.
    pub kept: usize,
}

/// Drops masks outside `[min_mask_area_px, max_mask_area_fraction * width * height]`
/// (DovSG `filter_gsam2_obs`: the upper bound is on the mask area, not the box), except that a
/// mask over the upper bound whose depth points span at most
/// `large_mask_max_extent_m` (see [`mask_extent_m`]) is kept: the 2D bound stands for "too big
/// to be an object" only at the camera distance DovSG tuned it for.
pub fn filter_by_mask_area(
    detections: Vec<Detection>,
    image_width: u32,
    image_height: u32,
    config: &DetectionConfig,
    depth: Option<&DepthView<'_>>,
    report: &mut FilterReport,
) -> Vec<Detection> {
    let max_extent = config.large_mask_max_extent_m as Real;
    let image_area = image_width as f64 * image_height as f64;
    let max_area = config.max_mask_area_fraction as f64 * image_area;
    detections
        .into_iter()
        .filter(|d| {
            let area = d.mask.area();
            if area < config.min_mask_area_px as u64 {
                report.too_small += 1;
                false
            } else if area as f64 > max_area {
                let compact = max_extent > 0.0
                    && depth
                        .and_then(|view| mask_extent_m(&d.mask, view))
                        .is_some_and(|e| e <= max_extent);
                if compact {
                    report.large_kept_by_extent += 1;
                } else {
                    report.too_large += 1;
                }
                compact
            } else {
                true
            }
        })
        .collect()
}

/// Drops detections scored below `min_confidence` (a non-finite score counts as low).
pub fn filter_by_confidence(
    detections: Vec<Detection>,
    config: &DetectionConfig,
    report: &mut FilterReport,
) -> Vec<Detection> {
    detections
        .into_iter()
        .filter(|d| {
            let keep = d.score.is_finite() && d.score >= config.min_confidence;
            if !keep {
                report.low_confidence += 1;
            }
            keep
        })
        .collect()
}

/// Contained-mask subtraction (DovSG / ConceptGraphs `mask_subtract_contained`).
///
/// With `I = area(box_i ∩ box_j)`: box `j` is contained in box `i` when
/// `I / area(box_j) > contained_min_inside_ratio` (0.8: `j` lies mostly inside `i`) and
/// `I / area(box_i) < contained_max_container_ratio` (0.7: `i` is clearly bigger, so two boxes
/// of about the same extent never eat each other). Then mask `i` loses the pixels of mask `j`:
/// a cabinet keeps its own surface and gives its handle's pixels to the handle.
///
/// The tests are on boxes, as in DovSG. Unlike DovSG's loop, which subtracts masks already
/// trimmed earlier in the same loop (so the result depends on detection order), every mask
/// here loses the ORIGINAL masks it contains: the result is order-independent. For the usual
/// nesting (cabinet ⊃ door ⊃ handle) both give the same pixels.
pub fn subtract_contained_masks(
    detections: &mut [Detection],
    config: &DetectionConfig,
    report: &mut FilterReport,
) {
    let n = detections.len();
    let mut contained_in: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (i, di) in detections.iter().enumerate() {
        let area_i = di.bbox.area();
        for (j, dj) in detections.iter().enumerate() {
            let area_j = dj.bbox.area();
            if i == j || area_i <= 0.0 || area_j <= 0.0 {
                continue;
            }
            let inter = di.bbox.intersection_area(&dj.bbox);
            if inter / area_j > config.contained_min_inside_ratio
                && inter / area_i < config.contained_max_container_ratio
            {
                contained_in[i].push(j);
            }
        }
    }
    // Snapshot the masks that get subtracted, so every subtraction uses the originals.
    let originals: Vec<Vec<_>> = contained_in
        .iter()
        .map(|js| js.iter().map(|&j| detections[j].mask.clone()).collect())
        .collect();
    for (det, inner) in detections.iter_mut().zip(&originals) {
        let removed: u64 = inner.iter().map(|m| det.mask.subtract(m)).sum();
        if removed > 0 {
            report.masks_trimmed += 1;
            report.pixels_subtracted += removed;
        }
    }
}

/// All filters in DovSG's order: mask area, confidence, contained-mask subtraction, then
/// drops masks that subtraction left below the minimum area (DovSG drops them later, when
/// they yield too few 3D points; dropping here keeps empty masks out of the embedders).
pub fn filter_frame(
    detections: Vec<Detection>,
    image_width: u32,
    image_height: u32,
    config: &DetectionConfig,
    depth: Option<&DepthView<'_>>,
) -> (Vec<Detection>, FilterReport) {
    let mut report = FilterReport {
        input: detections.len(),
        ..FilterReport::default()
    };
    let kept = filter_by_mask_area(
        detections,
        image_width,
        image_height,
        config,
        depth,
        &mut report,
    );
    let mut kept = filter_by_confidence(kept, config, &mut report);
    subtract_contained_masks(&mut kept, config, &mut report);
    let kept: Vec<_> = kept
        .into_iter()
        .filter(|d| {
            let keep = d.mask.area() >= config.min_mask_area_px as u64;
            if !keep {
                report.emptied_by_subtraction += 1;
            }
            keep
        })
        .collect();
    report.kept = kept.len();
    (kept, report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::detection::{BoxPx, Mask};

    fn rect_det(name: &str, score: f32, x0: u32, y0: u32, w: u32, h: u32) -> Detection {
        let mask = Mask::from_fn(x0, y0, w, h, |_, _| true);
        Detection::from_mask(name, score, mask).expect("non-empty")
    }

    #[test]
    fn area_bounds_are_inclusive_and_counted() {
        let cfg = DetectionConfig::default(); // 25 px .. 0.3 x image
        // 100 x 100 image: max area 3000 px.
        let dets = vec![
            rect_det("a", 0.9, 0, 0, 5, 5),   // 25: kept (bound inclusive)
            rect_det("b", 0.9, 0, 0, 4, 6),   // 24: too small
            rect_det("c", 0.9, 0, 0, 50, 60), // 3000: kept
            rect_det("d", 0.9, 0, 0, 61, 50), // 3050: too large
        ];
        let mut r = FilterReport::default();
        let kept = filter_by_mask_area(dets, 100, 100, &cfg, None, &mut r);
        let names: Vec<_> = kept.iter().map(|d| d.class_name.as_str()).collect();
        assert_eq!(names, ["a", "c"]);
        assert_eq!((r.too_small, r.too_large), (1, 1));
    }

    /// A 100x100 camera with f = 100 px: at depth z a pixel is z / 100 m wide.
    fn view<'a>(depth: &'a DepthImage, camera: &'a Pinhole) -> DepthView<'a> {
        DepthView {
            depth,
            camera,
            min_m: 0.1,
            max_m: 6.0,
        }
    }

    #[test]
    fn a_large_mask_is_kept_only_when_it_is_furniture_sized_in_3d() {
        let cfg = DetectionConfig::default(); // 0.3 x image, 2.5 m
        let camera = Pinhole {
            fx: 100.0,
            fy: 100.0,
            cx: 50.0,
            cy: 50.0,
            width: 100,
            height: 100,
        };
        // 60 x 60 px = 0.36 of the image: over the 2D limit in both cases.
        let at = |z: Real| {
            let mut d = DepthImage::new(100, 100);
            d.data.iter_mut().for_each(|x| *x = z);
            d
        };
        // The 60 x 60 px cabinet mask through the area filter over `depth`.
        let filter = |depth: &DepthImage, cfg: &DetectionConfig| {
            let mut r = FilterReport::default();
            let kept = filter_by_mask_area(
                vec![rect_det("cabinet", 0.9, 20, 20, 60, 60)],
                100,
                100,
                cfg,
                Some(&view(depth, &camera)),
                &mut r,
            );
            (kept, r)
        };
        // At 1 m the mask spans 0.6 m (a cabinet seen close up): kept.
        let near = at(1.0);
        let (kept, r) = filter(&near, &cfg);
        assert_eq!(kept.len(), 1);
        assert_eq!((r.too_large, r.large_kept_by_extent), (0, 1));
        let e = mask_extent_m(&kept[0].mask, &view(&near, &camera)).expect("depth");
        assert!((e - 0.54).abs() < 0.03, "5-95 % of 0.6 m: {e}");
        // At 5 m the same mask spans 3 m (a wall called a cabinet): dropped.
        let (kept, r) = filter(&at(5.0), &cfg);
        assert!(kept.is_empty());
        assert_eq!((r.too_large, r.large_kept_by_extent), (1, 0));
        // No depth under the mask, or the rule off (0 m, DovSG): dropped.
        for (depth, max) in [(DepthImage::new(100, 100), 2.5), (near.clone(), 0.0)] {
            let cfg = DetectionConfig {
                large_mask_max_extent_m: max,
                ..DetectionConfig::default()
            };
            let (kept, r) = filter(&depth, &cfg);
            assert!(kept.is_empty() && r.too_large == 1);
        }
    }

    #[test]
    fn confidence_threshold_and_nan() {
        let cfg = DetectionConfig::default();
        let dets = vec![
            rect_det("keep", 0.25, 0, 0, 6, 6),
            rect_det("low", 0.2499, 0, 0, 6, 6),
            rect_det("nan", f32::NAN, 0, 0, 6, 6),
        ];
        let mut r = FilterReport::default();
        let kept = filter_by_confidence(dets, &cfg, &mut r);
        assert_eq!(kept.len(), 1);
        assert_eq!(kept[0].class_name, "keep");
        assert_eq!(r.low_confidence, 2);
    }

    #[test]
    fn contained_handle_is_cut_out_of_its_cabinet() {
        let cfg = DetectionConfig::default();
        // Cabinet 40x40 at (10,10); handle 4x10 at (40,20), fully inside the cabinet box.
        let cabinet = rect_det("cabinet", 0.8, 10, 10, 40, 40);
        let handle = rect_det("handle", 0.7, 40, 20, 4, 10);
        // A neighbour box of nearly the same extent: overlaps a lot but contains nothing.
        let twin = rect_det("twin", 0.7, 12, 10, 40, 40);
        let mut dets = vec![cabinet, handle, twin];
        let mut r = FilterReport::default();
        subtract_contained_masks(&mut dets, &cfg, &mut r);
        assert_eq!(dets[0].mask.area(), 1600 - 40);
        assert!(!dets[0].mask.contains(41, 25) && dets[0].mask.contains(39, 25));
        assert_eq!(dets[1].mask.area(), 40, "the contained mask is untouched");
        // The handle is also inside the twin's box, so the twin loses it too; the twin and the
        // cabinet (IoU 0.9) do not subtract each other.
        assert_eq!(dets[2].mask.area(), 1600 - 40);
        assert_eq!((r.masks_trimmed, r.pixels_subtracted), (2, 80));
    }

    #[test]
    fn subtraction_is_order_independent() {
        let cfg = DetectionConfig::default();
        let make = || {
            vec![
                rect_det("cabinet", 0.9, 0, 0, 60, 60),
                rect_det("door", 0.9, 5, 5, 30, 50),
                rect_det("handle", 0.9, 25, 20, 5, 10),
            ]
        };
        let mut a = make();
        let mut b = make();
        b.reverse();
        subtract_contained_masks(&mut a, &cfg, &mut FilterReport::default());
        subtract_contained_masks(&mut b, &cfg, &mut FilterReport::default());
        b.reverse();
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.mask, y.mask, "{}", x.class_name);
        }
        assert_eq!(a[0].mask.area(), 3600 - 1500); // the door covers the handle
        assert_eq!(a[1].mask.area(), 1500 - 50);
    }

    #[test]
    fn filter_frame_counts_every_reason() {
        let cfg = DetectionConfig::default();
        // A 6x6 box whose mask is a 5x5 block plus a 5-px column; a "sticker" box exactly over
        // the block is contained in it (inside ratio 1 > 0.8, container ratio 25/36 < 0.7)
        // and takes the block, leaving 5 px < 25: emptied by subtraction.
        let label = Detection::new(
            "label",
            0.9,
            BoxPx::new(0.0, 0.0, 6.0, 6.0).expect("finite"),
            Mask::from_fn(0, 0, 6, 6, |u, v| v < 5 && u < 6),
        );
        let sticker = rect_det("sticker", 0.9, 0, 0, 5, 5);
        let dets = vec![
            label,
            sticker,
            rect_det("tiny", 0.9, 50, 50, 2, 2),
            rect_det("wall", 0.9, 0, 0, 100, 100),
            rect_det("ghost", 0.1, 60, 60, 10, 10),
            rect_det("mug", 0.6, 70, 10, 10, 12),
        ];
        let (kept, r) = filter_frame(dets, 100, 100, &cfg, None);
        let names: Vec<_> = kept.iter().map(|d| d.class_name.as_str()).collect();
        assert_eq!(names, ["sticker", "mug"]);
        assert_eq!(
            r,
            FilterReport {
                input: 6,
                too_small: 1,
                too_large: 1,
                large_kept_by_extent: 0,
                low_confidence: 1,
                masks_trimmed: 1,
                pixels_subtracted: 25,
                emptied_by_subtraction: 1,
                kept: 2,
            }
        );
    }

    #[test]
    fn empty_frame() {
        let (kept, r) = filter_frame(Vec::new(), 640, 480, &DetectionConfig::default(), None);
        assert!(kept.is_empty());
        assert_eq!(r, FilterReport::default());
    }
}
