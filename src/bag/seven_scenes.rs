//! A loader for Microsoft 7-Scenes sequences (`frame-NNNNNN.color.png`, `.depth.png` in
//! millimetres, `.pose.txt` world_from_camera, `camera-intrinsics.txt`): real RGB-D with real
//! depth holes, turned into the same [`RgbdFrame`]s a bag gives (without detections).

use super::{BagError, RgbdFrame};
use crate::geometry::camera::Pinhole;
use crate::geometry::image::{DepthImage, RgbImage};
use crate::geometry::math::{Mat3, iso_from_matrix};
use std::path::{Path, PathBuf};

fn err(path: &Path, reason: impl Into<String>) -> BagError {
    BagError::Dataset {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

fn read_numbers(path: &Path) -> Result<Vec<f64>, BagError> {
    let text = std::fs::read_to_string(path).map_err(|source| BagError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    text.split_whitespace()
        .map(|t| {
            t.parse::<f64>()
                .map_err(|_| err(path, format!("not a number: {t:?}")))
        })
        .collect()
}

/// Decodes a PNG into (width, height, colour type, bit depth, samples as bytes).
fn decode_png(path: &Path) -> Result<(u32, u32, png::ColorType, png::BitDepth, Vec<u8>), BagError> {
    let file = std::fs::File::open(path).map_err(|source| BagError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .map_err(|e| err(path, format!("PNG: {e}")))?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| err(path, "PNG too large"))?;
    let mut buf = vec![0; size];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| err(path, format!("PNG: {e}")))?;
    buf.truncate(info.buffer_size());
    Ok((
        info.width,
        info.height,
        info.color_type,
        info.bit_depth,
        buf,
    ))
}

fn load_rgb(path: &Path) -> Result<RgbImage, BagError> {
    let (w, h, ct, bd, buf) = decode_png(path)?;
    if bd != png::BitDepth::Eight {
        return Err(err(path, format!("colour must be 8-bit, is {bd:?}")));
    }
    let data = match ct {
        png::ColorType::Rgb => buf,
        png::ColorType::Rgba => buf
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect(),
        other => return Err(err(path, format!("colour type {other:?} is not RGB"))),
    };
    RgbImage::from_raw(w, h, data).ok_or_else(|| err(path, "pixel data does not match the size"))
}

fn load_depth(path: &Path) -> Result<DepthImage, BagError> {
    let (w, h, ct, bd, buf) = decode_png(path)?;
    if ct != png::ColorType::Grayscale || bd != png::BitDepth::Sixteen {
        return Err(err(
            path,
            format!("depth must be 16-bit grey, is {ct:?} {bd:?}"),
        ));
    }
    // PNG stores 16-bit samples big-endian; 0 and 65535 (the Kinect's "unknown") are holes.
    let mm: Vec<u16> = buf
        .chunks_exact(2)
        .map(|b| u16::from_be_bytes([b[0], b[1]]))
        .map(|d| if d == u16::MAX { 0 } else { d })
        .collect();
    DepthImage::from_millimetres(w, h, &mm)
        .ok_or_else(|| err(path, "pixel data does not match the size"))
}

/// The frame stems (`frame-000150`) of a 7-Scenes folder, sorted.
pub fn frame_stems(dir: &Path) -> Result<Vec<String>, BagError> {
    let entries = std::fs::read_dir(dir).map_err(|source| BagError::Open {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut stems: Vec<String> = entries
        .flatten()
        .filter_map(|e| {
            e.file_name()
                .to_str()
                .and_then(|n| n.strip_suffix(".color.png"))
                .map(String::from)
        })
        .collect();
    stems.sort();
    Ok(stems)
}

/// Loads every `stride`-th frame of a 7-Scenes folder. Stamps are the frame numbers at 30 Hz.
pub fn load_frames(dir: &Path, stride: usize) -> Result<Vec<RgbdFrame>, BagError> {
    let k_path = dir.join("camera-intrinsics.txt");
    let k = read_numbers(&k_path)?;
    if k.len() != 9 {
        return Err(err(
            &k_path,
            format!("{} numbers, expected a 3x3 matrix", k.len()),
        ));
    }
    let kmat = Mat3::from_row_slice(&k.iter().map(|v| *v as f32).collect::<Vec<_>>());
    let mut frames = Vec::new();
    for stem in frame_stems(dir)?.into_iter().step_by(stride.max(1)) {
        let path = |ext: &str| -> PathBuf { dir.join(format!("{stem}.{ext}")) };
        let rgb = load_rgb(&path("color.png"))?;
        let depth_m = load_depth(&path("depth.png"))?;
        if (rgb.width, rgb.height) != (depth_m.width, depth_m.height) {
            return Err(err(&path("depth.png"), "depth and colour sizes differ"));
        }
        let camera = Pinhole::from_k(&kmat, rgb.width, rgb.height)
            .map_err(|e| err(&k_path, e.to_string()))?;
        let pose_path = path("pose.txt");
        let m = read_numbers(&pose_path)?;
        if m.len() != 16 {
            return Err(err(
                &pose_path,
                format!("{} numbers, expected a 4x4 matrix", m.len()),
            ));
        }
        let world_from_camera = iso_from_matrix(&nalgebra::Matrix4::from_row_slice(&m))
            .ok_or_else(|| err(&pose_path, "not a rigid transform"))?;
        let index: u64 = stem.trim_start_matches("frame-").parse().unwrap_or(0);
        frames.push(RgbdFrame {
            stamp_ns: index * 33_333_333,
            frame_id: "kinect".to_string(),
            rgb,
            depth_m,
            camera,
            world_from_camera,
            detections: None,
        });
    }
    Ok(frames)
}
