//! PNG output of synthetic frames for looking at them: colour, depth (16-bit millimetres or
//! false colour) and masks (one false colour per detection id).

use super::SimError;
use super::record::Frame;
use crate::geometry::image::{DepthImage, MaskImage, RgbImage};
use crate::geometry::math::Real;
use std::path::{Path, PathBuf};

fn write_png(
    path: &Path,
    width: u32,
    height: u32,
    color: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<(), SimError> {
    let file = std::fs::File::create(path).map_err(|source| SimError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let png_err = |source| SimError::Png {
        path: path.to_path_buf(),
        source,
    };
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    enc.set_color(color);
    enc.set_depth(depth);
    let mut writer = enc.write_header().map_err(png_err)?;
    writer.write_image_data(data).map_err(png_err)?;
    writer.finish().map_err(png_err)
}

/// Saves an RGB image.
pub fn save_rgb(path: &Path, im: &RgbImage) -> Result<(), SimError> {
    write_png(
        path,
        im.width,
        im.height,
        png::ColorType::Rgb,
        png::BitDepth::Eight,
        &im.data,
    )
}

/// Saves depth as 16-bit grey in millimetres (the `16UC1` values; 0 = no depth).
pub fn save_depth_mm(path: &Path, depth: &DepthImage) -> Result<(), SimError> {
    let bytes: Vec<u8> = depth
        .to_millimetres()
        .iter()
        .flat_map(|v| v.to_be_bytes())
        .collect();
    write_png(
        path,
        depth.width,
        depth.height,
        png::ColorType::Grayscale,
        png::BitDepth::Sixteen,
        &bytes,
    )
}

/// A blue (near) to yellow (far) ramp; black = no depth.
fn ramp(t: Real) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let stops: [[Real; 3]; 5] = [
        [48.0, 18.0, 59.0],
        [40.0, 120.0, 240.0],
        [30.0, 200.0, 140.0],
        [220.0, 210.0, 40.0],
        [250.0, 80.0, 20.0],
    ];
    let x = t * (stops.len() - 1) as Real;
    let i = (x.floor() as usize).min(stops.len() - 2);
    let f = x - i as Real;
    let mut out = [0u8; 3];
    for (k, o) in out.iter_mut().enumerate() {
        *o = (stops[i][k] + (stops[i + 1][k] - stops[i][k]) * f) as u8;
    }
    out
}

/// Saves depth in false colour over [0, `max_m`] metres.
pub fn save_depth_color(path: &Path, depth: &DepthImage, max_m: Real) -> Result<(), SimError> {
    let data: Vec<u8> = depth
        .data
        .iter()
        .flat_map(|&d| {
            if d.is_finite() && d > 0.0 {
                ramp(d / max_m.max(1e-3))
            } else {
                [0, 0, 0]
            }
        })
        .collect();
    write_png(
        path,
        depth.width,
        depth.height,
        png::ColorType::Rgb,
        png::BitDepth::Eight,
        &data,
    )
}

/// A distinct colour per mask id (0 = black).
pub fn id_color(id: u16) -> [u8; 3] {
    if id == 0 {
        return [0, 0, 0];
    }
    let mut h = (id as u32).wrapping_mul(0x9e37_79b1);
    h ^= h >> 15;
    h = h.wrapping_mul(0x85eb_ca6b);
    h ^= h >> 13;
    [
        64 + (h & 0xbf) as u8,
        64 + ((h >> 8) & 0xbf) as u8,
        64 + ((h >> 16) & 0xbf) as u8,
    ]
}

/// Saves a mask in false colour (one colour per detection id).
pub fn save_mask_color(path: &Path, mask: &MaskImage) -> Result<(), SimError> {
    let data: Vec<u8> = mask.data.iter().flat_map(|&id| id_color(id)).collect();
    write_png(
        path,
        mask.width,
        mask.height,
        png::ColorType::Rgb,
        png::BitDepth::Eight,
        &data,
    )
}

/// Saves `<stem>_rgb.png`, `<stem>_depth.png` (false colour, 0-5 m), `<stem>_depth_mm.png`
/// (16-bit) and `<stem>_mask.png` of a frame into `dir`; returns the paths.
pub fn save_frame(dir: &Path, stem: &str, frame: &Frame) -> Result<Vec<PathBuf>, SimError> {
    std::fs::create_dir_all(dir).map_err(|source| SimError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let p = |suffix: &str| dir.join(format!("{stem}_{suffix}.png"));
    let paths = vec![p("rgb"), p("depth"), p("depth_mm"), p("mask")];
    save_rgb(&paths[0], &frame.rgb)?;
    save_depth_color(&paths[1], &frame.depth, 5.0)?;
    save_depth_mm(&paths[2], &frame.depth)?;
    save_mask_color(&paths[3], &frame.mask)?;
    Ok(paths)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_readable_pngs_and_reports_bad_paths() -> Result<(), SimError> {
        let dir = tempfile::tempdir().map_err(|source| SimError::Io {
            path: PathBuf::from("tempdir"),
            source,
        })?;
        let mut rgb = RgbImage::new(4, 3);
        rgb.put(1, 1, [10, 20, 30]);
        let path = dir.path().join("c.png");
        save_rgb(&path, &rgb)?;
        let bytes = std::fs::read(&path).map_err(|source| SimError::Io {
            path: path.clone(),
            source,
        })?;
        assert_eq!(&bytes[1..4], b"PNG");
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = decoder.read_info().expect("png header");
        let mut buf = vec![0; reader.output_buffer_size().expect("size")];
        reader.next_frame(&mut buf).expect("frame");
        assert_eq!(&buf[..rgb.data.len()], &rgb.data[..]);
        let d = DepthImage::from_raw(2, 1, vec![1.234, 0.0]).expect("size");
        save_depth_mm(&dir.path().join("d.png"), &d)?;
        save_depth_color(&dir.path().join("dc.png"), &d, 6.0)?;
        save_mask_color(&dir.path().join("m.png"), &MaskImage::new(2, 2))?;
        assert_ne!(id_color(1), id_color(2));
        let bad = save_rgb(Path::new("/nonexistent-dir/x.png"), &rgb);
        assert!(matches!(bad, Err(SimError::Io { .. })));
        Ok(())
    }
}
