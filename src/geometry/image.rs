//! Plain image buffers (row-major, tightly packed) that the algorithm modules exchange.
//!
//! Decoding from ROS messages (encodings, row padding, byte order) happens in `bag`; these
//! types hold only valid, dense pixels so the algorithms never re-check layouts.

use super::math::Real;

/// 8-bit RGB image, `data.len() == width * height * 3`.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl RgbImage {
    /// A black image.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![0; width as usize * height as usize * 3],
        }
    }

    /// Wraps a buffer; `None` when its length disagrees with the size.
    pub fn from_raw(width: u32, height: u32, data: Vec<u8>) -> Option<Self> {
        (data.len() == width as usize * height as usize * 3).then_some(Self {
            width,
            height,
            data,
        })
    }

    /// The pixel at (u, v) (column, row), or `None` outside the image.
    pub fn get(&self, u: u32, v: u32) -> Option<[u8; 3]> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let i = (v as usize * self.width as usize + u as usize) * 3;
        Some([self.data[i], self.data[i + 1], self.data[i + 2]])
    }

    /// Sets the pixel at (u, v); ignored outside the image.
    pub fn put(&mut self, u: u32, v: u32, rgb: [u8; 3]) {
        if u < self.width && v < self.height {
            let i = (v as usize * self.width as usize + u as usize) * 3;
            self.data[i..i + 3].copy_from_slice(&rgb);
        }
    }
}

/// Depth in metres, `f32`; `0` or non-finite means "no depth".
#[derive(Clone, Debug, PartialEq, Default)]
pub struct DepthImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<Real>,
}

impl DepthImage {
    /// An image with no depth anywhere.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![0.0; width as usize * height as usize],
        }
    }

    /// Wraps a buffer; `None` when its length disagrees with the size.
    pub fn from_raw(width: u32, height: u32, data: Vec<Real>) -> Option<Self> {
        (data.len() == width as usize * height as usize).then_some(Self {
            width,
            height,
            data,
        })
    }

    /// From 16-bit millimetres (RealSense `16UC1`); 0 stays "no depth".
    pub fn from_millimetres(width: u32, height: u32, mm: &[u16]) -> Option<Self> {
        Self::from_raw(
            width,
            height,
            mm.iter().map(|&d| d as Real * 0.001).collect(),
        )
    }

    /// To 16-bit millimetres, rounding; invalid or out-of-range depth becomes 0.
    pub fn to_millimetres(&self) -> Vec<u16> {
        self.data
            .iter()
            .map(|&d| {
                let mm = (d * 1000.0).round();
                if mm.is_finite() && mm > 0.0 && mm <= u16::MAX as Real {
                    mm as u16
                } else {
                    0
                }
            })
            .collect()
    }

    /// Depth at (u, v) if valid (finite and positive).
    pub fn get(&self, u: u32, v: u32) -> Option<Real> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let d = self.data[v as usize * self.width as usize + u as usize];
        (d.is_finite() && d > 0.0).then_some(d)
    }
}

/// Instance-id image: pixel = detection id, 0 = none (`/dovsg/detection_masks`).
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct MaskImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u16>,
}

impl MaskImage {
    /// An empty mask.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![0; width as usize * height as usize],
        }
    }

    /// Wraps a buffer; `None` when its length disagrees with the size.
    pub fn from_raw(width: u32, height: u32, data: Vec<u16>) -> Option<Self> {
        (data.len() == width as usize * height as usize).then_some(Self {
            width,
            height,
            data,
        })
    }

    /// Id at (u, v), or 0 outside the image.
    pub fn get(&self, u: u32, v: u32) -> u16 {
        if u >= self.width || v >= self.height {
            return 0;
        }
        self.data[v as usize * self.width as usize + u as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_checked() {
        assert!(RgbImage::from_raw(2, 2, vec![0; 11]).is_none());
        assert!(RgbImage::from_raw(2, 2, vec![0; 12]).is_some());
        assert!(DepthImage::from_raw(2, 2, vec![0.0; 3]).is_none());
        assert!(MaskImage::from_raw(0, 0, vec![]).is_some());
    }

    #[test]
    fn millimetres_round_trip_and_invalid_depth() {
        let d = DepthImage::from_millimetres(4, 1, &[0, 1, 1234, 65535]).expect("size");
        assert_eq!(d.get(0, 0), None);
        assert_eq!(d.to_millimetres(), vec![0, 1, 1234, 65535]);
        let bad = DepthImage::from_raw(3, 1, vec![Real::NAN, -1.0, 100.0]).expect("size");
        assert_eq!(bad.to_millimetres(), vec![0, 0, 0]);
        assert_eq!(bad.get(0, 0), None);
        assert_eq!(bad.get(1, 0), None);
        assert_eq!(bad.get(9, 9), None);
    }

    #[test]
    fn pixel_access() {
        let mut im = RgbImage::new(3, 2);
        im.put(2, 1, [1, 2, 3]);
        im.put(5, 5, [9, 9, 9]);
        assert_eq!(im.get(2, 1), Some([1, 2, 3]));
        assert_eq!(im.get(3, 0), None);
    }
}
