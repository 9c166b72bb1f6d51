//! The stand-in image descriptor used while no CLIP weights can be had (DESIGN §6): colour and
//! gradient histograms over a crop's selected pixels. It is NOT CLIP and knows nothing of
//! object categories; it only says whether two crops look alike in colour and texture.

use super::embed::{ImageCrop, check_pixels};
use super::{ImageEmbedder, PerceptionError};

const HUE_BINS: usize = 12;
const GREY_BINS: usize = 4;
const CHROMA_VALUE_BINS: usize = 3;
const ORIENT_BINS: usize = 8;
const MAGNITUDE_BINS: usize = 4;
const COLOUR_LEN: usize = HUE_BINS + GREY_BINS + CHROMA_VALUE_BINS;
/// Descriptor length: colour block, then orientation, then gradient magnitude.
pub const HISTOGRAM_DIM: usize = COLOUR_LEN + ORIENT_BINS + MAGNITUDE_BINS;
/// Share of each block in the cosine of two descriptors (they sum to 1).
const BLOCK_WEIGHTS: [f32; 3] = [0.5, 0.3, 0.2];
/// Upper edges of the gradient-magnitude bins (Sobel on luminance in [0, 1]; the largest
/// possible magnitude is about 5.7): flat, faint, textured, strong edges.
const MAGNITUDE_EDGES: [f32; MAGNITUDE_BINS - 1] = [0.05, 0.25, 0.8];

/// Masked colour + texture histogram, unit-normalised.
///
/// Over the crop's selected pixels (the mask, or all pixels):
/// - colour: hue (12 circular bins, weighted by chroma = max - min of RGB, so grey pixels do
///   not vote a random hue), grey level (4 bins, weighted by 1 - chroma) and value of the
///   coloured pixels (3 bins, weighted by chroma); soft (linear) binning everywhere;
/// - texture: Sobel gradient orientation modulo pi (8 circular bins, weighted by magnitude)
///   and gradient magnitude (4 bins: flat, faint, textured, strong).
///
/// Each block is made a distribution, square-rooted (Hellinger: the cosine of two
/// descriptors is a weighted sum of Bhattacharyya coefficients, robust to a few odd pixels)
/// and weighted 0.5 / 0.3 / 0.2. Gradients use the crop's neighbours with replicated borders,
/// so a mask's outline counts as the object's edges.
#[derive(Clone, Debug, Default)]
pub struct HistogramEmbedder;

impl HistogramEmbedder {
    pub fn new() -> Self {
        Self
    }

    /// The descriptor of one crop; `None` when it selects no pixel.
    pub fn describe(crop: &ImageCrop) -> Option<Vec<f32>> {
        let (w, h) = (crop.image.width as usize, crop.image.height as usize);
        if w == 0 || h == 0 || crop.image.data.len() != w * h * 3 {
            return None;
        }
        let px = &crop.image.data;
        let luma: Vec<f32> = px
            .chunks_exact(3)
            .map(|p| (0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32) / 255.0)
            .collect();
        let at = |u: isize, v: isize| {
            let u = u.clamp(0, w as isize - 1) as usize;
            let v = v.clamp(0, h as isize - 1) as usize;
            luma[v * w + u]
        };
        let mut colour = [0.0f32; COLOUR_LEN];
        let mut orient = [0.0f32; ORIENT_BINS];
        let mut magnitude = [0.0f32; MAGNITUDE_BINS];
        let mut selected = 0usize;
        for v in 0..h {
            for u in 0..w {
                if !crop.is_selected(u as u32, v as u32) {
                    continue;
                }
                selected += 1;
                let i = (v * w + u) * 3;
                let (r, g, b) = (
                    px[i] as f32 / 255.0,
                    px[i + 1] as f32 / 255.0,
                    px[i + 2] as f32 / 255.0,
                );
                let max = r.max(g).max(b);
                let chroma = max - r.min(g).min(b);
                if chroma > 0.0 {
                    let hue6 = if max == r {
                        ((g - b) / chroma).rem_euclid(6.0)
                    } else if max == g {
                        (b - r) / chroma + 2.0
                    } else {
                        (r - g) / chroma + 4.0
                    };
                    soft_circular(&mut colour[..HUE_BINS], hue6 / 6.0, chroma);
                    soft_linear(&mut colour[HUE_BINS + GREY_BINS..], max, chroma);
                }
                soft_linear(
                    &mut colour[HUE_BINS..HUE_BINS + GREY_BINS],
                    max,
                    1.0 - chroma,
                );

                let (ui, vi) = (u as isize, v as isize);
                let gx = (at(ui + 1, vi - 1) + 2.0 * at(ui + 1, vi) + at(ui + 1, vi + 1))
                    - (at(ui - 1, vi - 1) + 2.0 * at(ui - 1, vi) + at(ui - 1, vi + 1));
                let gy = (at(ui - 1, vi + 1) + 2.0 * at(ui, vi + 1) + at(ui + 1, vi + 1))
                    - (at(ui - 1, vi - 1) + 2.0 * at(ui, vi - 1) + at(ui + 1, vi - 1));
                let m = (gx * gx + gy * gy).sqrt();
                if m > 0.0 {
                    let theta = gy.atan2(gx).rem_euclid(std::f32::consts::PI);
                    soft_circular(&mut orient, theta / std::f32::consts::PI, m);
                }
                let bin = MAGNITUDE_EDGES.iter().take_while(|&&e| m >= e).count();
                magnitude[bin] += 1.0;
            }
        }
        if selected == 0 {
            return None;
        }
        let mut out = Vec::with_capacity(HISTOGRAM_DIM);
        for (block, weight) in [&colour[..], &orient[..], &magnitude[..]]
            .into_iter()
            .zip(BLOCK_WEIGHTS)
        {
            let sum: f32 = block.iter().sum();
            let scale = weight.sqrt();
            if sum > 0.0 {
                out.extend(block.iter().map(|&x| (x / sum).sqrt() * scale));
            } else {
                // No gradient at all (a flat patch): no preferred orientation.
                let uniform = (1.0 / block.len() as f32).sqrt() * scale;
                out.extend(std::iter::repeat_n(uniform, block.len()));
            }
        }
        super::text::l2_normalize(&mut out);
        Some(out)
    }
}

/// Adds `weight` to the two bins around `t` in [0, 1), wrapping around.
fn soft_circular(bins: &mut [f32], t: f32, weight: f32) {
    let n = bins.len();
    let x = t * n as f32 - 0.5;
    let lo = x.floor();
    let frac = x - lo;
    let lo = (lo as isize).rem_euclid(n as isize) as usize;
    bins[lo] += weight * (1.0 - frac);
    bins[(lo + 1) % n] += weight * frac;
}

/// Adds `weight` to the two bins around `t` in [0, 1], clamped at the ends.
fn soft_linear(bins: &mut [f32], t: f32, weight: f32) {
    let n = bins.len();
    let x = (t.clamp(0.0, 1.0) * n as f32 - 0.5).clamp(0.0, (n - 1) as f32);
    let lo = x.floor() as usize;
    let frac = x - lo as f32;
    bins[lo] += weight * (1.0 - frac);
    if lo + 1 < n {
        bins[lo + 1] += weight * frac;
    }
}

impl ImageEmbedder for HistogramEmbedder {
    fn name(&self) -> &str {
        "histogram-v1"
    }

    fn dim(&self) -> usize {
        HISTOGRAM_DIM
    }

    fn embed_crops(&self, crops: &[ImageCrop]) -> Result<Vec<Vec<f32>>, PerceptionError> {
        crops
            .iter()
            .enumerate()
            .map(|(index, c)| {
                check_pixels(&c.image, &format!("crop #{index}"))?;
                Self::describe(c).ok_or(PerceptionError::EmptyCrop { index })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::image::RgbImage;
    use crate::perception::text::cosine;

    fn patch(w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 3]) -> ImageCrop {
        let mut im = RgbImage::new(w, h);
        for v in 0..h {
            for u in 0..w {
                im.put(u, v, f(u, v));
            }
        }
        ImageCrop::new(im, None)
    }

    #[test]
    fn soft_bins_keep_mass() {
        let mut b = [0.0f32; 4];
        soft_circular(&mut b, 0.99, 2.0);
        assert!((b.iter().sum::<f32>() - 2.0).abs() < 1e-6);
        assert!(b[3] > 0.0 && b[0] > 0.0, "wraps around: {b:?}");
        let mut l = [0.0f32; 3];
        soft_linear(&mut l, 1.0, 1.0);
        assert_eq!(l, [0.0, 0.0, 1.0]);
    }

    #[test]
    fn colour_and_texture_separate() -> Result<(), PerceptionError> {
        let red = patch(20, 20, |_, _| [200, 30, 30]);
        let red_light = patch(20, 20, |_, _| [220, 45, 40]);
        let blue = patch(20, 20, |_, _| [30, 30, 200]);
        let red_stripes = patch(20, 20, |_, v| {
            if v % 4 < 2 {
                [200, 30, 30]
            } else {
                [90, 10, 10]
            }
        });
        let e = HistogramEmbedder::new();
        let f = e.embed_crops(&[red, red_light, blue, red_stripes])?;
        for x in &f {
            assert_eq!(x.len(), HISTOGRAM_DIM);
            assert!((cosine(x, x) - 1.0).abs() < 1e-5);
        }
        let same = cosine(&f[0], &f[1]);
        assert!(same > 0.95, "{same}");
        // Red and blue flat patches share their (empty) texture: 0.4 of the cosine.
        assert!(
            cosine(&f[0], &f[2]) < same - 0.15,
            "{}",
            cosine(&f[0], &f[2])
        );
        let colour_only = cosine(&f[0][..COLOUR_LEN], &f[2][..COLOUR_LEN]);
        assert!(colour_only < 0.6, "{colour_only}");
        assert!(
            cosine(&f[0], &f[3]) < same - 0.1,
            "{}",
            cosine(&f[0], &f[3])
        );
        Ok(())
    }

    #[test]
    fn mask_selects_pixels_and_empty_is_an_error() {
        // Left half red, right half blue; the mask takes the left half only.
        let im = patch(10, 10, |u, _| if u < 5 { [200, 0, 0] } else { [0, 0, 200] }).image;
        let left: Vec<bool> = (0..100).map(|i| i % 10 < 5).collect();
        let masked = ImageCrop::new(im.clone(), Some(left));
        let red = patch(5, 10, |_, _| [200, 0, 0]);
        let a = HistogramEmbedder::describe(&masked).expect("pixels");
        let b = HistogramEmbedder::describe(&red).expect("pixels");
        // Same colours exactly; only the outline gradient differs.
        assert!(cosine(&a[..COLOUR_LEN], &b[..COLOUR_LEN]) > 0.999);
        let none = ImageCrop::new(im, Some(vec![false; 100]));
        assert!(matches!(
            HistogramEmbedder.embed_crops(&[red, none]),
            Err(PerceptionError::EmptyCrop { index: 1 })
        ));
        assert!(HistogramEmbedder::describe(&ImageCrop::new(RgbImage::new(0, 0), None)).is_none());
        let broken = RgbImage {
            width: 4,
            height: 4,
            data: vec![0; 5],
        };
        assert!(matches!(
            HistogramEmbedder.embed_crops(&[ImageCrop::new(broken, None)]),
            Err(PerceptionError::Dimension {
                expected: 48,
                found: 5,
                ..
            })
        ));
    }
}
