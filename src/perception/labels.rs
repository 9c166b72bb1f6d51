//! The `labels` backend: detections and masks that arrive on `/dovsg/detections` and
//! `/dovsg/detection_masks` (a labelled bag, the synthetic homes, or an external detector node),
//! turned into [`Detection`]s exactly like a detector's output. The per-frame ids only pick
//! each detection's pixels out of the mask image; they never associate anything across frames.

use super::{BoxPx, Detection, Mask};
use crate::bag::FrameDetections;
use serde::Serialize;

/// What the conversion dropped, by reason.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct LabelCounts {
    /// Detections converted.
    pub converted: usize,
    /// `id` is not a mask value (an integer in 1..=65535).
    pub bad_id: usize,
    /// No result hypothesis (no class name).
    pub no_class: usize,
    /// The mask holds no pixel of this id.
    pub empty_mask: usize,
    /// Score not finite.
    pub bad_score: usize,
    /// Frames whose mask image is not the size of the colour image (all their detections).
    pub mask_size_mismatch: usize,
}

/// Converts one frame's labelled detections. The class is the best-scoring hypothesis; the
/// box is the message's box where it is valid, else the mask's pixel-covering box.
pub fn detections_from_labels(
    labels: &FrameDetections,
    image_width: u32,
    image_height: u32,
    counts: &mut LabelCounts,
) -> Vec<Detection> {
    if labels.mask.width != image_width || labels.mask.height != image_height {
        counts.mask_size_mismatch += labels.array.detections.len();
        return Vec::new();
    }
    let mut out = Vec::with_capacity(labels.array.detections.len());
    for d in &labels.array.detections {
        let Some(id) = d.id.trim().parse::<u16>().ok().filter(|&i| i > 0) else {
            counts.bad_id += 1;
            continue;
        };
        let Some(best) = d
            .results
            .iter()
            .filter(|r| !r.hypothesis.class_id.trim().is_empty())
            .max_by(|a, b| a.hypothesis.score.total_cmp(&b.hypothesis.score))
        else {
            counts.no_class += 1;
            continue;
        };
        let score = best.hypothesis.score as f32;
        if !score.is_finite() {
            counts.bad_score += 1;
            continue;
        }
        let Some(mask) = Mask::from_id_image(&labels.mask, id) else {
            counts.empty_mask += 1;
            continue;
        };
        let (cx, cy) = (
            d.bbox.center.position.x as f32,
            d.bbox.center.position.y as f32,
        );
        let (hw, hh) = (0.5 * d.bbox.size_x as f32, 0.5 * d.bbox.size_y as f32);
        let from_msg = BoxPx::new(cx - hw, cy - hh, cx + hw, cy + hh).filter(|b| b.area() > 0.0);
        let detection = match from_msg {
            Some(bbox) => Some(Detection::new(
                best.hypothesis.class_id.trim(),
                score,
                bbox,
                mask,
            )),
            None => Detection::from_mask(best.hypothesis.class_id.trim(), score, mask),
        };
        match detection {
            Some(det) => {
                counts.converted += 1;
                out.push(det);
            }
            None => counts.empty_mask += 1,
        }
    }
    out
}
