//! A whole synthetic "recording" for a seed: the home, the scan frames, and for each change
//! level the scene after it with wrist observations of the changed regions. [`plan`] fixes
//! everything but the pixels; [`FrameSource::render_all`] streams frames to a sink (a bag
//! writer), and [`record`] keeps them all in memory.

use super::SimError;
use super::change::{Change, ChangeLevel, apply_level};
use super::generate::generate_home;
use super::labels::{Detection, Labeler};
use super::noise::{DepthNoise, NoiseSelection, apply_depth_noise, perturb_pose, stream_rng};
use super::render::{RenderBuffers, RenderMode, Renderer};
use super::scene::Scene;
use super::trajectory::{camera_link_from_optical, d455_camera, scan_loop, wrist_views};
use crate::config::SimConfig;
use crate::geometry::camera::Pinhole;
use crate::geometry::image::{DepthImage, MaskImage, RgbImage};
use crate::geometry::math::Iso3;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Stamp of the first scan frame: 2023-11-14T22:13:20Z, in nanoseconds since the epoch.
pub const START_NS: u64 = 1_700_000_000_000_000_000;
/// Pause between the scan and the first level, and between levels, nanoseconds.
pub const LEVEL_GAP_NS: u64 = 60_000_000_000;

/// Where and when one frame is taken. The pose is the true one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub stamp_ns: u64,
    pub map_from_camera_link: Iso3,
}

/// One level's truth: what changed, the scene after it, and the wrist views to render.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelPlan {
    pub level: ChangeLevel,
    pub changes: Vec<Change>,
    pub scene: Scene,
    pub views: Vec<View>,
}

/// Everything of a recording except the pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub seed: u64,
    pub camera: Pinhole,
    /// The fixed mount (`/tf_static`: camera_link -> camera_color_optical_frame).
    pub camera_link_from_optical: Iso3,
    pub scene: Scene,
    pub scan: Vec<View>,
    /// In order minor, appearance, shift, removal; each applied on top of the previous one.
    pub levels: Vec<LevelPlan>,
}

/// A rendered frame, as a bag carries it.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub stamp_ns: u64,
    pub rgb: RgbImage,
    /// Metres (0 = no depth); `to_millimetres()` gives the 16UC1 image.
    pub depth: DepthImage,
    pub detections: Vec<Detection>,
    pub mask: MaskImage,
    /// The reported pose (`/tf` map -> camera_link), with pose noise when selected.
    pub map_from_camera_link: Iso3,
    /// The pose the frame was rendered from.
    pub true_map_from_camera_link: Iso3,
}

/// One level, rendered.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelRecording {
    pub level: ChangeLevel,
    pub changes: Vec<Change>,
    pub scene: Scene,
    pub frames: Vec<Frame>,
}

/// A whole recording in memory (about 2.7 MB per 640x480 frame: prefer [`FrameSource::render_all`] for
/// long scans).
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    pub seed: u64,
    pub camera: Pinhole,
    pub camera_link_from_optical: Iso3,
    pub scene: Scene,
    pub scan: Vec<Frame>,
    pub levels: Vec<LevelRecording>,
}

fn period_ns(cfg: &SimConfig) -> u64 {
    (1e9 / cfg.frame_rate_hz.max(1e-3) as f64).round() as u64
}

/// The home, its scan poses and the four change levels for `seed` (no rendering of full
/// frames; visibility checks render at low resolution).
pub fn plan(seed: u64, cfg: &SimConfig) -> Result<Plan, SimError> {
    let scene = generate_home(seed, cfg)?;
    let period = period_ns(cfg);
    let scan: Vec<View> = scan_loop(&scene.room, cfg.scan_frames as usize)
        .into_iter()
        .enumerate()
        .map(|(i, map_from_camera_link)| View {
            stamp_ns: START_NS + i as u64 * period,
            map_from_camera_link,
        })
        .collect();
    let mut t = START_NS + scan.len() as u64 * period;
    let mut rng = stream_rng(seed, 0x00c4_a96e, 0);
    let mut current = scene.clone();
    let mut levels = Vec::new();
    for level in ChangeLevel::ALL {
        let lc = apply_level(&current, level, cfg, &mut rng)?;
        t += LEVEL_GAP_NS;
        let mut views = Vec::new();
        for region in &lc.regions {
            for pose in wrist_views(&lc.scene.room, region, cfg.wrist_distance_m) {
                views.push(View {
                    stamp_ns: t,
                    map_from_camera_link: pose,
                });
                t += period;
            }
        }
        current = lc.scene.clone();
        levels.push(LevelPlan {
            level,
            changes: lc.changes,
            scene: lc.scene,
            views,
        });
    }
    Ok(Plan {
        seed,
        camera: d455_camera(cfg.image_width, cfg.image_height, cfg.fx_px, cfg.fy_px),
        camera_link_from_optical: camera_link_from_optical(),
        scene,
        scan,
        levels,
    })
}

/// Renders frames of one scene (reusing buffers), with the selected noise.
pub struct FrameSource {
    renderer: Renderer,
    labeler: Labeler,
    camera: Pinhole,
    optical: Iso3,
    noise: NoiseSelection,
    depth_noise: DepthNoise,
    pose_noise: (f32, f32),
    seed: u64,
    stream: u64,
    buffers: RenderBuffers,
}

impl FrameSource {
    /// `stream` separates the random streams of different frame sequences of one seed
    /// (scan = 0, level k = k + 1).
    pub fn new(
        scene: &Scene,
        cfg: &SimConfig,
        noise: NoiseSelection,
        seed: u64,
        stream: u64,
    ) -> Result<Self, SimError> {
        Ok(Self {
            renderer: Renderer::new(scene)?,
            labeler: Labeler::new(scene, cfg, noise.labels),
            camera: d455_camera(cfg.image_width, cfg.image_height, cfg.fx_px, cfg.fy_px),
            optical: camera_link_from_optical(),
            noise,
            depth_noise: DepthNoise {
                k_per_m: cfg.depth_noise_k_per_m,
                dropout_rate: cfg.depth_dropout_rate,
                flying_pixel_rate: cfg.flying_pixel_rate,
            },
            pose_noise: (cfg.pose_noise_trans_m, cfg.pose_noise_rot_rad),
            seed,
            stream,
            buffers: RenderBuffers::new(),
        })
    }

    /// Frame number `index` of this sequence, taken at `view`. The same inputs always give
    /// the same frame, whatever was rendered before.
    pub fn render(&mut self, index: usize, view: &View) -> Frame {
        let map_from_optical = view.map_from_camera_link * self.optical;
        self.renderer.render(
            &self.camera,
            &map_from_optical,
            RenderMode::Full,
            &mut self.buffers,
        );
        let rng = |k: u64| stream_rng(self.seed, self.stream * 4 + k, index as u64);
        let mut depth = self.buffers.depth.clone();
        if self.noise.depth {
            apply_depth_noise(&mut depth, &self.depth_noise, &mut rng(0));
        }
        let (detections, mask) = self.labeler.label(
            &self.buffers.ids,
            self.camera.width,
            self.camera.height,
            &mut rng(1),
        );
        let reported = if self.noise.pose {
            perturb_pose(
                &view.map_from_camera_link,
                self.pose_noise.0,
                self.pose_noise.1,
                &mut rng(2),
            )
        } else {
            view.map_from_camera_link
        };
        Frame {
            stamp_ns: view.stamp_ns,
            rgb: self.buffers.rgb.clone(),
            depth,
            detections,
            mask,
            map_from_camera_link: reported,
            true_map_from_camera_link: view.map_from_camera_link,
        }
    }

    /// Renders `views` in order (frame index = position) and hands each frame to `sink`
    /// (which may write it to a bag and drop it). A progress bar labelled `progress` is drawn
    /// on stderr when given.
    pub fn render_all<E: From<SimError>>(
        &mut self,
        views: &[View],
        progress: Option<&str>,
        mut sink: impl FnMut(Frame) -> Result<(), E>,
    ) -> Result<(), E> {
        let bar = progress_bar(views.len(), progress);
        for (i, view) in views.iter().enumerate() {
            sink(self.render(i, view))?;
            bar.inc(1);
        }
        bar.finish_and_clear();
        Ok(())
    }
}

fn progress_bar(len: usize, label: Option<&str>) -> ProgressBar {
    let Some(label) = label else {
        return ProgressBar::hidden();
    };
    let bar = ProgressBar::with_draw_target(Some(len as u64), ProgressDrawTarget::stderr());
    if let Ok(style) =
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} frames, {per_sec}, eta {eta}")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(label.to_string());
    bar
}

/// The whole recording of `seed` in memory: plan, scan frames and every level's frames.
pub fn record(
    seed: u64,
    cfg: &SimConfig,
    noise: NoiseSelection,
    progress: bool,
) -> Result<Recording, SimError> {
    let plan = plan(seed, cfg)?;
    let label = |s: &str| progress.then(|| s.to_string());
    let mut scan = Vec::with_capacity(plan.scan.len());
    FrameSource::new(&plan.scene, cfg, noise, seed, 0)?.render_all::<SimError>(
        &plan.scan,
        label("scan").as_deref(),
        |f| {
            scan.push(f);
            Ok(())
        },
    )?;
    let mut levels = Vec::new();
    for (k, lp) in plan.levels.into_iter().enumerate() {
        let mut frames = Vec::with_capacity(lp.views.len());
        FrameSource::new(&lp.scene, cfg, noise, seed, k as u64 + 1)?.render_all::<SimError>(
            &lp.views,
            label(lp.level.name()).as_deref(),
            |f| {
                frames.push(f);
                Ok(())
            },
        )?;
        levels.push(LevelRecording {
            level: lp.level,
            changes: lp.changes,
            scene: lp.scene,
            frames,
        });
    }
    Ok(Recording {
        seed,
        camera: plan.camera,
        camera_link_from_optical: plan.camera_link_from_optical,
        scene: plan.scene,
        scan,
        levels,
    })
}
