//! Per-frame detection filters of DovSG (§5): mask area, confidence and contained-mask
//! subtraction, each counting what it dropped or trimmed so a run can report why objects
//! vanished.

use super::detection::Detection;
use crate::config::DetectionConfig;

/// What the filters did to one frame's detections.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FilterReport {
    /// Detections given to the filters.
    pub input: usize,
    /// Dropped: mask smaller than `detection.min_mask_area_px`.
    pub too_small: usize,
    /// Dropped: mask larger than `detection.max_mask_area_fraction` of the image.
    pub too_large: usize,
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
/// (DovSG `filter_gsam2_obs`: the upper bound is on the mask area, not the box).
pub fn filter_by_mask_area(
    detections: Vec<Detection>,
    image_width: u32,
    image_height: u32,
    config: &DetectionConfig,
    report: &mut FilterReport,
) -> Vec<Detection> {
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
                report.too_large += 1;
                false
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
) -> (Vec<Detection>, FilterReport) {
    let mut report = FilterReport {
        input: detections.len(),
        ..FilterReport::default()
    };
    let kept = filter_by_mask_area(detections, image_width, image_height, config, &mut report);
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
        let kept = filter_by_mask_area(dets, 100, 100, &cfg, &mut r);
        let names: Vec<_> = kept.iter().map(|d| d.class_name.as_str()).collect();
        assert_eq!(names, ["a", "c"]);
        assert_eq!((r.too_small, r.too_large), (1, 1));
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
        let (kept, r) = filter_frame(dets, 100, 100, &cfg);
        let names: Vec<_> = kept.iter().map(|d| d.class_name.as_str()).collect();
        assert_eq!(names, ["sticker", "mug"]);
        assert_eq!(
            r,
            FilterReport {
                input: 6,
                too_small: 1,
                too_large: 1,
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
        let (kept, r) = filter_frame(Vec::new(), 640, 480, &DetectionConfig::default());
        assert!(kept.is_empty());
        assert_eq!(r, FilterReport::default());
    }
}
