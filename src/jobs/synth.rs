//! `dovsg synth`: a synthetic home written as a robot would record it: `scan.mcap` (the topics
//! of DESIGN §4, poses on `/tf` from `map` to `camera_link` plus the static optical mount),
//! `scene.json` (ground truth), and per change level `<level>/obs.mcap` + `<level>/scene.json`.

use super::JobError;
use crate::bag::{BagError, BagWriter, Compression};
use crate::config::{Config, SimConfig};
use crate::geometry::camera::Pinhole;
use crate::geometry::math::Iso3;
use crate::input::image::{depth_to_msg_mm, mask_to_msg, rgb_to_msg};
use crate::msg::builtin_interfaces::Time;
use crate::msg::std_msgs::Header;
use crate::msg::tf2_msgs::TFMessage;
use crate::sim::SimError;
use crate::sim::noise::NoiseSelection;
use crate::sim::record::{Frame, FrameSource, Plan, plan};
use crate::sim::scene::Scene;
use crate::store::keyframes::{camera_info, transform_stamped};
use std::path::{Path, PathBuf};

/// The camera_link frame the scan poses are given for.
pub const CAMERA_LINK: &str = "camera_link";
/// The optical frame images are stamped with.
pub const OPTICAL_FRAME: &str = "camera_color_optical_frame";

/// What `synth` is asked to write.
#[derive(Clone, Debug)]
pub struct SynthOptions {
    pub seed: u64,
    pub out: PathBuf,
    /// Scan frames (the config's `sim.scan_frames` when `None`).
    pub frames: Option<u32>,
    pub noise: NoiseSelection,
    pub compression: Compression,
    pub quiet: bool,
    /// Scan frames to also save as PNG (colour, depth, mask) into `out/png/`, to look at.
    pub png_frames: Vec<usize>,
}

impl super::Report for SynthReport {
    fn text(&self) -> String {
        String::new()
    }

    fn json_only(&self) -> bool {
        true
    }
}

/// What was written.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SynthReport {
    pub seed: u64,
    pub out: String,
    pub scan_frames: usize,
    pub objects: usize,
    pub levels: Vec<(String, usize)>,
    /// PNG files written (`--png`).
    pub png: Vec<String>,
}

/// Errors of the synthesis sink: the renderer's or the bag writer's.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Bag(#[from] BagError),
}

impl From<SynthError> for JobError {
    fn from(e: SynthError) -> Self {
        match e {
            SynthError::Sim(e) => JobError::Sim(e),
            SynthError::Bag(e) => JobError::Bag(e),
        }
    }
}

/// Writes the frames of one sequence into a bag with the configured topic names.
pub struct FrameBagWriter<'c> {
    writer: BagWriter,
    config: &'c Config,
    camera: Pinhole,
    camera_link_from_optical: Iso3,
    wrote_static: bool,
}

impl<'c> FrameBagWriter<'c> {
    pub fn create(
        path: &Path,
        config: &'c Config,
        plan: &Plan,
        compression: Compression,
    ) -> Result<Self, BagError> {
        Ok(Self {
            writer: BagWriter::create(path, compression)?,
            config,
            camera: plan.camera,
            camera_link_from_optical: plan.camera_link_from_optical,
            wrote_static: false,
        })
    }

    /// Appends one frame: tf (and tf_static once), camera_info, depth, detections, mask and
    /// colour, all stamped with the frame's time.
    pub fn write(&mut self, frame: &Frame) -> Result<(), BagError> {
        let t = &self.config.topics;
        let stamp = frame.stamp_ns;
        let world = &self.config.map.world_frame;
        if !self.wrote_static {
            let mount = TFMessage {
                transforms: vec![transform_stamped(
                    CAMERA_LINK,
                    OPTICAL_FRAME,
                    &self.camera_link_from_optical,
                    stamp,
                )],
            };
            self.writer.write(&t.tf_static, &mount, stamp)?;
            self.wrote_static = true;
        }
        let tf = TFMessage {
            transforms: vec![transform_stamped(
                world,
                CAMERA_LINK,
                &frame.map_from_camera_link,
                stamp,
            )],
        };
        self.writer.write(&t.tf, &tf, stamp)?;
        let header = Header {
            stamp: Time::from_nanos(stamp),
            frame_id: OPTICAL_FRAME.to_string(),
        };
        self.writer.write(
            &t.camera_info,
            &camera_info(&self.camera, header.clone()),
            stamp,
        )?;
        self.writer.write(
            &t.depth,
            &depth_to_msg_mm(&frame.depth, header.clone()),
            stamp,
        )?;
        let detections = crate::sim::labels::detection_array(&frame.detections, &header);
        self.writer.write(&t.detections, &detections, stamp)?;
        self.writer.write(
            &t.detection_masks,
            &mask_to_msg(&frame.mask, header.clone()),
            stamp,
        )?;
        self.writer
            .write(&t.color, &rgb_to_msg(&frame.rgb, header), stamp)?;
        Ok(())
    }

    pub fn finish(self) -> Result<(), BagError> {
        self.writer.finish()
    }
}

fn write_json(path: &Path, scene: &Scene) -> Result<(), JobError> {
    let text = scene.to_json();
    std::fs::write(path, text).map_err(|source| JobError::Write {
        path: path.to_path_buf(),
        source,
    })
}

fn create_dir(path: &Path) -> Result<(), JobError> {
    std::fs::create_dir_all(path).map_err(|source| JobError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// The sim config with the requested scan length.
pub fn sim_config(config: &Config, frames: Option<u32>) -> SimConfig {
    let mut cfg = config.sim.clone();
    if let Some(f) = frames {
        cfg.scan_frames = f;
    }
    cfg
}

/// Renders a whole recording into bags and ground-truth JSON.
pub fn synth(config: &Config, opts: &SynthOptions) -> Result<SynthReport, JobError> {
    let cfg = sim_config(config, opts.frames);
    let plan = plan(opts.seed, &cfg)?;
    create_dir(&opts.out)?;
    write_json(&opts.out.join("scene.json"), &plan.scene)?;
    let label = |s: &'static str| if opts.quiet { None } else { Some(s) };
    let mut bag =
        FrameBagWriter::create(&opts.out.join("scan.mcap"), config, &plan, opts.compression)?;
    if let Some(&bad) = opts.png_frames.iter().find(|&&i| i >= plan.scan.len()) {
        return Err(JobError::PngFrame {
            frame: bad,
            frames: plan.scan.len(),
        });
    }
    let png_dir = opts.out.join("png");
    let mut png = Vec::new();
    let mut index = 0usize;
    FrameSource::new(&plan.scene, &cfg, opts.noise, opts.seed, 0)?.render_all(
        &plan.scan,
        label("scan"),
        |f| -> Result<(), SynthError> {
            let i = index;
            index += 1;
            if opts.png_frames.contains(&i) {
                let stem = format!("scan-{i:04}");
                for p in crate::sim::png_out::save_frame(&png_dir, &stem, &f)? {
                    png.push(p.display().to_string());
                }
            }
            Ok(bag.write(&f)?)
        },
    )?;
    bag.finish()?;
    let mut levels = Vec::new();
    for (k, lv) in plan.levels.iter().enumerate() {
        let name = lv.level.name();
        let dir = opts.out.join(name);
        create_dir(&dir)?;
        write_json(&dir.join("scene.json"), &lv.scene)?;
        let mut bag =
            FrameBagWriter::create(&dir.join("obs.mcap"), config, &plan, opts.compression)?;
        FrameSource::new(&lv.scene, &cfg, opts.noise, opts.seed, k as u64 + 1)?.render_all(
            &lv.views,
            label(name),
            |f| -> Result<(), SynthError> { Ok(bag.write(&f)?) },
        )?;
        bag.finish()?;
        levels.push((name.to_string(), lv.views.len()));
    }
    Ok(SynthReport {
        seed: opts.seed,
        out: opts.out.display().to_string(),
        scan_frames: plan.scan.len(),
        objects: plan.scene.objects.len(),
        levels,
        png,
    })
}
