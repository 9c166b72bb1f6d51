//! Gives detections their features (DESIGN §5): image feature = 0.75 x masked crop + 0.25 x
//! padded crop (20 px padding), text feature = embedding of the bare class name; and composes
//! tagger -> detector -> segmenter into one frame's detections.

use super::detection::{BoxPx, Detection, Mask};
use super::text::l2_normalize;
use super::{Detector, ImageEmbedder, PerceptionError, Segmenter, Tagger, TextEmbedder};
use crate::config::EmbeddingConfig;
use crate::geometry::image::RgbImage;

/// A crop handed to an [`ImageEmbedder`]: the pixels as in the frame, and which of them
/// belong to the object.
///
/// A CLIP-like backend embeds [`ImageCrop::masked_image`] (outside pixels black, as DovSG
/// feeds CLIP); a descriptor backend may instead use only the selected pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageCrop {
    pub image: RgbImage,
    /// Row-major over `image`; `None` selects every pixel. Entries past the end count as
    /// unselected.
    pub mask: Option<Vec<bool>>,
}

impl ImageCrop {
    pub fn new(image: RgbImage, mask: Option<Vec<bool>>) -> Self {
        Self { image, mask }
    }

    /// Whether crop pixel `(u, v)` belongs to the object.
    pub fn is_selected(&self, u: u32, v: u32) -> bool {
        if u >= self.image.width || v >= self.image.height {
            return false;
        }
        match &self.mask {
            None => true,
            Some(m) => {
                let i = v as usize * self.image.width as usize + u as usize;
                m.get(i).copied().unwrap_or(false)
            }
        }
    }

    /// The crop with unselected pixels set to black (DovSG's masked crop).
    pub fn masked_image(&self) -> RgbImage {
        let mut out = self.image.clone();
        if let Some(mask) = &self.mask {
            let n = out.width as usize * out.height as usize;
            let selected = mask.iter().copied().chain(std::iter::repeat(false));
            for (px, keep) in out.data.chunks_exact_mut(3).take(n).zip(selected) {
                if !keep {
                    px.fill(0);
                }
            }
        }
        out
    }
}

/// The pixel rectangle `(x0, y0, x1, y1)`, half-open, of `bbox` grown by `padding_px` on each
/// side and clipped to the image (DovSG: the padding shrinks where the image ends). Fractional
/// edges are rounded as PIL's `Image.crop` rounds the padded box (Python `round`, halves to
/// even), which DovSG's crop goes through. `None` when nothing of it lies in the image.
pub fn crop_box(
    bbox: &BoxPx,
    padding_px: u32,
    image_width: u32,
    image_height: u32,
) -> Option<(u32, u32, u32, u32)> {
    let pad = padding_px as f64;
    let round = crate::perception::onnx::round_half_even;
    let x0 = round((bbox.x_min as f64 - pad).max(0.0));
    let y0 = round((bbox.y_min as f64 - pad).max(0.0));
    let x1 = round((bbox.x_max as f64 + pad).min(image_width as f64));
    let y1 = round((bbox.y_max as f64 + pad).min(image_height as f64));
    (x0 < x1 && y0 < y1).then_some((x0 as u32, y0 as u32, x1 as u32, y1 as u32))
}

/// An image whose buffer disagrees with its size (the fields are public) is an error, not an
/// out-of-bounds panic.
pub(crate) fn check_pixels(image: &RgbImage, what: &str) -> Result<(), PerceptionError> {
    let expected = image.width as usize * image.height as usize * 3;
    if image.data.len() == expected {
        Ok(())
    } else {
        Err(PerceptionError::Dimension {
            what: format!("{what} pixel buffer of {}x{}", image.width, image.height),
            expected,
            found: image.data.len(),
        })
    }
}

fn cut(image: &RgbImage, (x0, y0, x1, y1): (u32, u32, u32, u32)) -> RgbImage {
    let (w, h) = (x1 - x0, y1 - y0);
    let mut data = Vec::with_capacity(w as usize * h as usize * 3);
    for v in y0..y1 {
        let start = (v as usize * image.width as usize + x0 as usize) * 3;
        data.extend_from_slice(&image.data[start..start + w as usize * 3]);
    }
    RgbImage {
        width: w,
        height: h,
        data,
    }
}

fn crop_mask(mask: &Mask, (x0, y0, x1, y1): (u32, u32, u32, u32)) -> Vec<bool> {
    (y0..y1)
        .flat_map(|v| (x0..x1).map(move |u| mask.contains(u, v)))
        .collect()
}

/// Fused image feature: `normalise(w * masked + (1 - w) * padded)`. Both inputs are unit
/// vectors of one backend; DovSG leaves the sum unnormalised, we normalise it so every stored
/// feature is a unit vector (cosines are unchanged).
pub fn fuse_features(
    masked: &[f32],
    padded: &[f32],
    masked_weight: f32,
) -> Result<Vec<f32>, PerceptionError> {
    if masked.len() != padded.len() {
        return Err(PerceptionError::Dimension {
            what: "padded-crop feature".to_string(),
            expected: masked.len(),
            found: padded.len(),
        });
    }
    let mut f: Vec<f32> = masked
        .iter()
        .zip(padded)
        .map(|(&m, &p)| masked_weight * m + (1.0 - masked_weight) * p)
        .collect();
    l2_normalize(&mut f);
    Ok(f)
}

/// What [`embed_detections`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EmbedReport {
    /// Detections that got an image feature.
    pub embedded: usize,
    /// Detections left without an image feature: no mask pixel inside the image.
    pub no_pixels: usize,
}

/// Sets `image_feature` (fused masked + padded crop) and `text_feature` (bare class name) of
/// every detection of one frame. All crops go to the image embedder in one batch, and each
/// distinct class name to the text embedder once.
pub fn embed_detections(
    image: &RgbImage,
    detections: &mut [Detection],
    image_embedder: &dyn ImageEmbedder,
    text_embedder: &dyn TextEmbedder,
    config: &EmbeddingConfig,
) -> Result<EmbedReport, PerceptionError> {
    check_pixels(image, "frame")?;
    let mut report = EmbedReport::default();
    let mut crops = Vec::new();
    let mut owners = Vec::new();
    for (k, det) in detections.iter_mut().enumerate() {
        det.image_feature = None;
        let rect = crop_box(&det.bbox, config.crop_padding_px, image.width, image.height);
        let Some(rect) = rect else {
            report.no_pixels += 1;
            continue;
        };
        let mask = crop_mask(&det.mask, rect);
        if !mask.iter().any(|&b| b) {
            report.no_pixels += 1;
            continue;
        }
        let pixels = cut(image, rect);
        crops.push(ImageCrop::new(pixels.clone(), Some(mask)));
        crops.push(ImageCrop::new(pixels, None));
        owners.push(k);
    }
    if !crops.is_empty() {
        let features = image_embedder.embed_crops(&crops)?;
        if features.len() != crops.len() {
            return Err(PerceptionError::Count {
                stage: image_embedder.name().to_string(),
                expected: crops.len(),
                found: features.len(),
            });
        }
        for (pair, &k) in features.chunks_exact(2).zip(&owners) {
            if pair[0].len() != image_embedder.dim() {
                return Err(PerceptionError::Dimension {
                    what: format!("{} feature", image_embedder.name()),
                    expected: image_embedder.dim(),
                    found: pair[0].len(),
                });
            }
            detections[k].image_feature = Some(fuse_features(
                &pair[0],
                &pair[1],
                config.masked_crop_weight,
            )?);
            report.embedded += 1;
        }
    }

    let mut names: Vec<&str> = Vec::new();
    for d in detections.iter() {
        if !names.contains(&d.class_name.as_str()) {
            names.push(&d.class_name);
        }
    }
    let text = text_embedder.embed(&names)?;
    if text.len() != names.len() {
        return Err(PerceptionError::Count {
            stage: text_embedder.name().to_string(),
            expected: names.len(),
            found: text.len(),
        });
    }
    let by_name: Vec<(String, Vec<f32>)> = names.iter().map(|s| s.to_string()).zip(text).collect();
    for d in detections.iter_mut() {
        d.text_feature = by_name
            .iter()
            .find(|(n, _)| *n == d.class_name)
            .map(|(_, f)| f.clone());
    }
    Ok(report)
}

/// One frame through the model chain of DovSG: tags (RAM) -> boxes (Grounding DINO) ->
/// masks (SAM 2). Detections come out unfiltered and without features.
pub fn detect_frame(
    tagger: &dyn Tagger,
    detector: &dyn Detector,
    segmenter: &dyn Segmenter,
    image: &RgbImage,
) -> Result<Vec<Detection>, PerceptionError> {
    let tags = tagger.tag(image)?;
    if tags.is_empty() {
        return Ok(Vec::new());
    }
    let boxes = detector.detect(image, &tags)?;
    if boxes.is_empty() {
        return Ok(Vec::new());
    }
    let rects: Vec<BoxPx> = boxes.iter().map(|b| b.bbox).collect();
    let masks = segmenter.segment(image, &rects)?;
    if masks.len() != boxes.len() {
        return Err(PerceptionError::Count {
            stage: "segmenter".to_string(),
            expected: boxes.len(),
            found: masks.len(),
        });
    }
    Ok(boxes
        .into_iter()
        .zip(masks)
        .map(|(b, m)| Detection::new(b.class_name, b.score, b.bbox, m))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::{BoxDetection, HashedTextEmbedder, HistogramEmbedder, cosine};

    #[test]
    fn crop_box_pads_and_clips() {
        let b = BoxPx::new(30.5, 5.0, 50.2, 40.0).expect("finite");
        // 10.5 rounds to even 10, 70.2 to 70 (PIL's crop of the padded box).
        assert_eq!(crop_box(&b, 20, 640, 480), Some((10, 0, 70, 60)));
        assert_eq!(crop_box(&b, 20, 60, 480), Some((10, 0, 60, 60)));
        let half = BoxPx::new(31.5, 5.0, 50.5, 40.0).expect("finite");
        assert_eq!(crop_box(&half, 20, 640, 480), Some((12, 0, 70, 60)));
        let outside = BoxPx::new(700.0, 0.0, 710.0, 10.0).expect("finite");
        assert_eq!(crop_box(&outside, 0, 640, 480), None);
    }

    #[test]
    fn fusion_weights_and_dimension_check() -> Result<(), PerceptionError> {
        let f = fuse_features(&[1.0, 0.0], &[0.0, 1.0], 0.75)?;
        assert!((f[0] - 0.75 / 0.625f32.sqrt()).abs() < 1e-6, "{f:?}");
        assert!((f[1] - 0.25 / 0.625f32.sqrt()).abs() < 1e-6);
        assert!(fuse_features(&[1.0], &[1.0, 0.0], 0.75).is_err());
        // Opposite features cancel to zero: no NaN.
        assert_eq!(fuse_features(&[1.0], &[-1.0], 0.5)?, [0.0]);
        Ok(())
    }

    #[test]
    fn masked_image_blacks_out_the_rest() {
        let mut im = RgbImage::new(2, 1);
        im.put(0, 0, [9, 9, 9]);
        im.put(1, 0, [7, 7, 7]);
        let c = ImageCrop::new(im, Some(vec![false, true]));
        assert_eq!(c.masked_image().data, [0, 0, 0, 7, 7, 7]);
        assert!(!c.is_selected(5, 0));
    }

    /// Records the crops it is given; answers a constant feature.
    struct Recorder(std::sync::Mutex<Vec<ImageCrop>>);
    impl ImageEmbedder for Recorder {
        fn name(&self) -> &str {
            "recorder"
        }
        fn dim(&self) -> usize {
            2
        }
        fn embed_crops(&self, crops: &[ImageCrop]) -> Result<Vec<Vec<f32>>, PerceptionError> {
            self.0.lock().expect("lock").extend_from_slice(crops);
            Ok(crops
                .iter()
                .map(|c| {
                    if c.mask.is_some() {
                        vec![1.0, 0.0]
                    } else {
                        vec![0.0, 1.0]
                    }
                })
                .collect())
        }
    }

    #[test]
    fn embed_detections_crops_fuses_and_names() -> Result<(), PerceptionError> {
        let image = RgbImage::new(100, 80);
        let mask = Mask::from_fn(40, 30, 10, 10, |_, _| true);
        let mut dets = vec![
            Detection::from_mask("mug", 0.9, mask.clone()).expect("pixels"),
            Detection::from_mask("cup", 0.9, Mask::from_fn(0, 0, 3, 3, |_, _| true))
                .expect("pixels"),
            Detection::from_mask("mug", 0.8, mask).expect("pixels"),
        ];
        // A detection whose mask lies outside the image gets no image feature.
        dets.push(
            Detection::from_mask("ghost", 0.9, Mask::from_fn(200, 200, 5, 5, |_, _| true))
                .expect("pixels"),
        );
        let rec = Recorder(std::sync::Mutex::new(Vec::new()));
        let text = HashedTextEmbedder::new();
        let cfg = EmbeddingConfig::default();
        let r = embed_detections(&image, &mut dets, &rec, &text, &cfg)?;
        assert_eq!(
            r,
            EmbedReport {
                embedded: 3,
                no_pixels: 1
            }
        );
        let crops = rec.0.lock().expect("lock");
        assert_eq!(crops.len(), 6);
        // 10x10 mask at (40,30) + 20 px padding: a 50x50 crop with the mask in its middle.
        assert_eq!((crops[0].image.width, crops[0].image.height), (50, 50));
        assert!(crops[0].is_selected(20, 20) && !crops[0].is_selected(19, 20));
        // Near the corner the padding is clipped: 3x3 mask at (0,0) -> 23x23 crop.
        assert_eq!((crops[2].image.width, crops[2].image.height), (23, 23));
        let f = dets[0].image_feature.as_ref().expect("feature");
        assert!(
            (f[0] / f[1] - 3.0).abs() < 1e-5,
            "0.75 / 0.25 fusion: {f:?}"
        );
        assert!(dets[3].image_feature.is_none());
        let t: Vec<_> = dets
            .iter()
            .map(|d| d.text_feature.clone().expect("text"))
            .collect();
        assert_eq!(t[0], t[2]);
        assert!(cosine(&t[0], &t[1]) < 0.5);
        assert_eq!(t[3].len(), 384);
        Ok(())
    }

    struct Tags(Vec<String>);
    impl Tagger for Tags {
        fn tag(&self, _: &RgbImage) -> Result<Vec<String>, PerceptionError> {
            Ok(self.0.clone())
        }
    }
    /// One box per tag, stacked 10 px apart.
    struct Boxes;
    impl Detector for Boxes {
        fn detect(&self, _: &RgbImage, c: &[String]) -> Result<Vec<BoxDetection>, PerceptionError> {
            Ok(c.iter()
                .enumerate()
                .filter_map(|(i, n)| {
                    let y = 10.0 * i as f32;
                    Some(BoxDetection {
                        class_name: n.clone(),
                        score: 0.5,
                        bbox: BoxPx::new(0.0, y, 8.0, y + 8.0)?,
                    })
                })
                .collect())
        }
    }
    /// Fills each box; `drop_last` simulates a broken backend.
    struct Fill {
        drop_last: bool,
    }
    impl Segmenter for Fill {
        fn segment(&self, _: &RgbImage, b: &[BoxPx]) -> Result<Vec<Mask>, PerceptionError> {
            let mut m: Vec<Mask> = b
                .iter()
                .map(|r| Mask::from_fn(r.x_min as u32, r.y_min as u32, 8, 8, |_, _| true))
                .collect();
            if self.drop_last {
                m.pop();
            }
            Ok(m)
        }
    }

    #[test]
    fn detect_frame_composes_the_chain() -> Result<(), PerceptionError> {
        let im = RgbImage::new(32, 32);
        let tags = Tags(vec!["mug".into(), "book".into()]);
        let dets = detect_frame(&tags, &Boxes, &Fill { drop_last: false }, &im)?;
        assert_eq!(dets.len(), 2);
        assert_eq!(dets[1].class_name, "book");
        assert!(dets[1].mask.contains(3, 12) && !dets[1].mask.contains(3, 5));
        let err = detect_frame(&tags, &Boxes, &Fill { drop_last: true }, &im);
        assert!(matches!(
            err,
            Err(PerceptionError::Count {
                expected: 2,
                found: 1,
                ..
            })
        ));
        assert!(detect_frame(&Tags(vec![]), &Boxes, &Fill { drop_last: true }, &im)?.is_empty());
        // The stand-in image embedder runs on real crops of this frame.
        let mut dets = dets;
        let text = HashedTextEmbedder::new();
        embed_detections(
            &im,
            &mut dets,
            &HistogramEmbedder,
            &text,
            &EmbeddingConfig::default(),
        )?;
        assert!(dets.iter().all(|d| d.image_feature.is_some()));
        Ok(())
    }
}
