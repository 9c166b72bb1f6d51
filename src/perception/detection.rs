//! What a detector hands the mapper for one frame: class name, score, 2D box, a compact mask
//! and (once embedded) the image and text features of Eq. 6.
//!
//! Masks live in image pixels but are stored only over their own bounding rectangle, bit-packed,
//! so a 20-object frame at 640x480 costs kilobytes, not 20 full-size bitmaps.

use crate::geometry::image::MaskImage;

/// Axis-aligned box in image pixels, `x_min <= x_max`, `y_min <= y_max`, continuous
/// coordinates: pixel `(u, v)` covers `[u, u+1) x [v, v+1)` (the xyxy convention of detectors).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct BoxPx {
    pub x_min: f32,
    pub y_min: f32,
    pub x_max: f32,
    pub y_max: f32,
}

impl BoxPx {
    /// A box from two corners in any order; `None` if a coordinate is not finite.
    pub fn new(x0: f32, y0: f32, x1: f32, y1: f32) -> Option<Self> {
        [x0, y0, x1, y1]
            .iter()
            .all(|c| c.is_finite())
            .then(|| Self {
                x_min: x0.min(x1),
                y_min: y0.min(y1),
                x_max: x0.max(x1),
                y_max: y0.max(y1),
            })
    }

    pub fn width(&self) -> f32 {
        (self.x_max - self.x_min).max(0.0)
    }

    pub fn height(&self) -> f32 {
        (self.y_max - self.y_min).max(0.0)
    }

    /// Area in square pixels.
    pub fn area(&self) -> f32 {
        self.width() * self.height()
    }

    /// Area of the overlap with `other` (0 when they do not touch).
    pub fn intersection_area(&self, other: &BoxPx) -> f32 {
        let w = self.x_max.min(other.x_max) - self.x_min.max(other.x_min);
        let h = self.y_max.min(other.y_max) - self.y_min.max(other.y_min);
        w.max(0.0) * h.max(0.0)
    }

    /// Intersection over union; 0 for two empty boxes.
    pub fn iou(&self, other: &BoxPx) -> f32 {
        let inter = self.intersection_area(other);
        let union = self.area() + other.area() - inter;
        if union > 0.0 { inter / union } else { 0.0 }
    }
}

/// A binary mask at image resolution, stored over its bounding rectangle
/// `[x0, x0 + width) x [y0, y0 + height)`, row-major, one bit per pixel.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct Mask {
    x0: u32,
    y0: u32,
    width: u32,
    height: u32,
    bits: Vec<u64>,
}

impl Mask {
    /// An empty mask (no pixels).
    pub fn empty() -> Self {
        Self::default()
    }

    /// All pixels of the rectangle `[x0, x0+width) x [y0, y0+height)` for which `inside(u, v)`
    /// holds (image coordinates), stored tight to the set pixels.
    pub fn from_fn(
        x0: u32,
        y0: u32,
        width: u32,
        height: u32,
        mut inside: impl FnMut(u32, u32) -> bool,
    ) -> Self {
        let mut raster = Self::blank(x0, y0, width, height);
        for v in 0..height {
            for u in 0..width {
                if inside(x0 + u, y0 + v) {
                    raster.set_local(u, v);
                }
            }
        }
        raster.shrink_to_fit()
    }

    /// The pixels of `image` equal to `id` (the `/dovsg/detection_masks` encoding); `None`
    /// when no pixel carries it. Id 0 means "no detection" and always gives `None`.
    pub fn from_id_image(image: &MaskImage, id: u16) -> Option<Self> {
        if id == 0 {
            return None;
        }
        let (w, h) = (image.width as usize, image.height as usize);
        let (mut u_lo, mut v_lo, mut u_hi, mut v_hi) = (usize::MAX, usize::MAX, 0, 0);
        for (i, &p) in image.data.iter().enumerate().take(w * h) {
            if p == id {
                let (u, v) = (i % w, i / w);
                u_lo = u_lo.min(u);
                v_lo = v_lo.min(v);
                u_hi = u_hi.max(u);
                v_hi = v_hi.max(v);
            }
        }
        if u_lo == usize::MAX {
            return None;
        }
        let mask = Self::from_fn(
            u_lo as u32,
            v_lo as u32,
            (u_hi - u_lo + 1) as u32,
            (v_hi - v_lo + 1) as u32,
            |u, v| image.data.get(v as usize * w + u as usize) == Some(&id),
        );
        Some(mask)
    }

    /// A mask from pixel coordinates (duplicates allowed).
    pub fn from_pixels(pixels: &[(u32, u32)]) -> Self {
        let Some(&(u0, v0)) = pixels.first() else {
            return Self::empty();
        };
        let (mut u_lo, mut v_lo, mut u_hi, mut v_hi) = (u0, v0, u0, v0);
        for &(u, v) in pixels {
            u_lo = u_lo.min(u);
            v_lo = v_lo.min(v);
            u_hi = u_hi.max(u);
            v_hi = v_hi.max(v);
        }
        let mut raster = Self::blank(u_lo, v_lo, u_hi - u_lo + 1, v_hi - v_lo + 1);
        for &(u, v) in pixels {
            raster.set_local(u - u_lo, v - v_lo);
        }
        raster
    }

    fn blank(x0: u32, y0: u32, width: u32, height: u32) -> Self {
        let n = width as usize * height as usize;
        Self {
            x0,
            y0,
            width,
            height,
            bits: vec![0; n.div_ceil(64)],
        }
    }

    fn set_local(&mut self, u: u32, v: u32) {
        let i = v as usize * self.width as usize + u as usize;
        self.bits[i / 64] |= 1 << (i % 64);
    }

    fn clear_local(&mut self, u: u32, v: u32) {
        let i = v as usize * self.width as usize + u as usize;
        self.bits[i / 64] &= !(1 << (i % 64));
    }

    fn get_local(&self, u: u32, v: u32) -> bool {
        let i = v as usize * self.width as usize + u as usize;
        self.bits[i / 64] & (1 << (i % 64)) != 0
    }

    /// Whether image pixel `(u, v)` belongs to the mask.
    pub fn contains(&self, u: u32, v: u32) -> bool {
        u >= self.x0
            && v >= self.y0
            && u - self.x0 < self.width
            && v - self.y0 < self.height
            && self.get_local(u - self.x0, v - self.y0)
    }

    /// Number of pixels in the mask.
    pub fn area(&self) -> u64 {
        self.bits.iter().map(|w| w.count_ones() as u64).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.bits.iter().all(|&w| w == 0)
    }

    /// The stored rectangle `(x0, y0, width, height)`; tight to the pixels after any
    /// constructor or [`Mask::subtract`].
    pub fn rect(&self) -> (u32, u32, u32, u32) {
        (self.x0, self.y0, self.width, self.height)
    }

    /// The pixel-covering box of the mask (`None` when empty).
    pub fn bounding_box(&self) -> Option<BoxPx> {
        (!self.is_empty()).then(|| BoxPx {
            x_min: self.x0 as f32,
            y_min: self.y0 as f32,
            x_max: (self.x0 + self.width) as f32,
            y_max: (self.y0 + self.height) as f32,
        })
    }

    /// The mask's pixels in image coordinates, row-major (deterministic order).
    pub fn pixels(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        (0..self.height).flat_map(move |v| {
            (0..self.width)
                .filter(move |&u| self.get_local(u, v))
                .map(move |u| (self.x0 + u, self.y0 + v))
        })
    }

    /// Overlapping part of the two stored rectangles, in image coordinates.
    fn overlap_rect(&self, other: &Mask) -> Option<(u32, u32, u32, u32)> {
        let u0 = self.x0.max(other.x0);
        let v0 = self.y0.max(other.y0);
        let u1 = (self.x0 + self.width).min(other.x0 + other.width);
        let v1 = (self.y0 + self.height).min(other.y0 + other.height);
        (u0 < u1 && v0 < v1).then_some((u0, v0, u1, v1))
    }

    /// Number of pixels in both masks.
    pub fn intersection_area(&self, other: &Mask) -> u64 {
        let Some((u0, v0, u1, v1)) = self.overlap_rect(other) else {
            return 0;
        };
        let mut n = 0;
        for v in v0..v1 {
            for u in u0..u1 {
                if self.contains(u, v) && other.contains(u, v) {
                    n += 1;
                }
            }
        }
        n
    }

    /// Removes the pixels of `other` from `self`; returns how many were removed.
    pub fn subtract(&mut self, other: &Mask) -> u64 {
        let Some((u0, v0, u1, v1)) = self.overlap_rect(other) else {
            return 0;
        };
        let mut removed = 0;
        for v in v0..v1 {
            for u in u0..u1 {
                if other.contains(u, v) && self.contains(u, v) {
                    self.clear_local(u - self.x0, v - self.y0);
                    removed += 1;
                }
            }
        }
        if removed > 0 {
            *self = std::mem::take(self).shrink_to_fit();
        }
        removed
    }

    /// The same pixels stored over their tight rectangle.
    fn shrink_to_fit(self) -> Self {
        let (mut u_lo, mut v_lo, mut u_hi, mut v_hi) = (u32::MAX, u32::MAX, 0, 0);
        for v in 0..self.height {
            for u in 0..self.width {
                if self.get_local(u, v) {
                    u_lo = u_lo.min(u);
                    v_lo = v_lo.min(v);
                    u_hi = u_hi.max(u);
                    v_hi = v_hi.max(v);
                }
            }
        }
        if u_lo == u32::MAX {
            return Self::empty();
        }
        if (u_lo, v_lo, u_hi + 1, v_hi + 1) == (0, 0, self.width, self.height) {
            return self;
        }
        let mut out = Self::blank(
            self.x0 + u_lo,
            self.y0 + v_lo,
            u_hi - u_lo + 1,
            v_hi - v_lo + 1,
        );
        for v in v_lo..=v_hi {
            for u in u_lo..=u_hi {
                if self.get_local(u, v) {
                    out.set_local(u - u_lo, v - v_lo);
                }
            }
        }
        out
    }
}

/// A detector's output before segmentation: what and where, no mask yet.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxDetection {
    pub class_name: String,
    /// Detector confidence in [0, 1].
    pub score: f32,
    pub bbox: BoxPx,
}

/// One object seen in one frame. Ids are deliberately absent: detections are associated with
/// map objects by Eq. 3-6, never by a per-frame id.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// The open-vocabulary class name (the tag or prompt the detector matched).
    pub class_name: String,
    /// Detector confidence in [0, 1].
    pub score: f32,
    /// The detector's box in pixels (drives contained-mask subtraction and the crops).
    pub bbox: BoxPx,
    /// The segmentation, at image resolution.
    pub mask: Mask,
    /// Unit-norm image feature (fused masked + padded crop, DovSG §5), once embedded.
    pub image_feature: Option<Vec<f32>>,
    /// Unit-norm text feature of the bare class name, once embedded.
    pub text_feature: Option<Vec<f32>>,
}

impl Detection {
    /// A detection without features yet.
    pub fn new(class_name: impl Into<String>, score: f32, bbox: BoxPx, mask: Mask) -> Self {
        Self {
            class_name: class_name.into(),
            score,
            bbox,
            mask,
            image_feature: None,
            text_feature: None,
        }
    }

    /// A detection whose box is the mask's pixel-covering box (ground-truth label sources
    /// give masks only); `None` for an empty mask.
    pub fn from_mask(class_name: impl Into<String>, score: f32, mask: Mask) -> Option<Self> {
        let bbox = mask.bounding_box()?;
        Some(Self::new(class_name, score, bbox, mask))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_area_iou_and_order() {
        let a = BoxPx::new(10.0, 10.0, 0.0, 0.0).expect("finite");
        assert_eq!((a.x_min, a.x_max), (0.0, 10.0));
        let b = BoxPx::new(5.0, 0.0, 15.0, 10.0).expect("finite");
        assert_eq!(a.area(), 100.0);
        assert_eq!(a.intersection_area(&b), 50.0);
        assert!((a.iou(&b) - 50.0 / 150.0).abs() < 1e-6);
        assert_eq!(BoxPx::default().iou(&BoxPx::default()), 0.0);
        assert!(BoxPx::new(f32::NAN, 0.0, 1.0, 1.0).is_none());
    }

    #[test]
    fn mask_from_fn_is_tight_and_exact() {
        // A disc of radius 5 centred at (20, 30) in a 64x64 window.
        let m = Mask::from_fn(0, 0, 64, 64, |u, v| {
            let (du, dv) = (u as f32 - 20.0, v as f32 - 30.0);
            du * du + dv * dv <= 25.0
        });
        assert_eq!(m.rect(), (15, 25, 11, 11));
        assert_eq!(m.area(), 81); // lattice points with du^2 + dv^2 <= 25
        assert!(m.contains(20, 30) && m.contains(25, 30) && !m.contains(26, 30));
        assert!(!m.contains(0, 0) && !m.contains(1000, 1000));
        assert_eq!(m.pixels().count() as u64, m.area());
        assert_eq!(m.pixels().next(), Some((20, 25)));
        let bb = m.bounding_box().expect("non-empty");
        assert_eq!(
            (bb.x_min, bb.y_min, bb.x_max, bb.y_max),
            (15.0, 25.0, 26.0, 36.0)
        );
    }

    #[test]
    fn mask_from_id_image_and_pixels() {
        let mut img = MaskImage::new(8, 6);
        for (u, v) in [(2, 1), (3, 1), (5, 4)] {
            img.data[v * 8 + u] = 7;
        }
        img.data[0] = 3;
        let m = Mask::from_id_image(&img, 7).expect("id present");
        assert_eq!(m.rect(), (2, 1, 4, 4));
        assert_eq!(m.area(), 3);
        assert_eq!(m, Mask::from_pixels(&[(5, 4), (2, 1), (3, 1), (3, 1)]));
        assert!(Mask::from_id_image(&img, 9).is_none());
        assert!(Mask::from_id_image(&img, 0).is_none());
        assert!(Mask::from_pixels(&[]).is_empty());
        // A buffer shorter than its size (public fields) reads only what is there.
        let short = MaskImage {
            width: 4,
            height: 4,
            data: vec![5; 6],
        };
        assert_eq!(Mask::from_id_image(&short, 5).map(|m| m.area()), Some(6));
    }

    #[test]
    fn subtract_and_intersect() {
        let mut big = Mask::from_fn(0, 0, 10, 10, |_, _| true);
        let small = Mask::from_fn(0, 0, 20, 20, |u, v| {
            (2..5).contains(&u) && (3..7).contains(&v)
        });
        assert_eq!(big.intersection_area(&small), 12);
        assert_eq!(big.subtract(&small), 12);
        assert_eq!(big.area(), 88);
        assert!(!big.contains(3, 4) && big.contains(5, 4));
        // Removing a full left column shrinks the stored rectangle.
        let left = Mask::from_fn(0, 0, 1, 10, |_, _| true);
        big.subtract(&left);
        assert_eq!(big.rect(), (1, 0, 9, 10));
        let mut all = Mask::from_fn(0, 0, 3, 3, |_, _| true);
        assert_eq!(all.subtract(&all.clone()), 9);
        assert!(all.is_empty());
        assert_eq!(all.bounding_box(), None);
        assert_eq!(Mask::empty().intersection_area(&small), 0);
    }
}
