//! The frame synchroniser: pairs each colour image with its aligned depth, the latest
//! camera_info, the tf pose of the camera in the world frame at the image stamp and,
//! optionally, its detections and instance mask. Frames it cannot complete are counted by
//! reason, never returned half-filled.

use super::BagError;
use super::image::{depth_from_msg, mask_from_msg, rgb_from_msg};
use super::reader::{BagReader, MessageIter, RawMessage};
use super::tf::TfBuffer;
use crate::config::Config;
use crate::geometry::camera::Pinhole;
use crate::geometry::image::{DepthImage, MaskImage, RgbImage};
use crate::geometry::math::{Iso3, Mat3, Real};
use crate::msg::RosMessage;
use crate::msg::sensor_msgs::{CameraInfo, Image};
use crate::msg::tf2_msgs::TFMessage;
use crate::msg::vision_msgs::Detection2DArray;
use serde::Serialize;
use std::collections::VecDeque;

/// Most buffered partner messages per topic (a stream that stops must not grow memory).
const MAX_BUFFERED: usize = 256;

/// One synchronised RGB-D frame with its pose.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbdFrame {
    /// The colour image's header stamp, ns since the epoch.
    pub stamp_ns: u64,
    /// The colour image's optical frame.
    pub frame_id: String,
    pub rgb: RgbImage,
    /// Depth in metres, same size as `rgb`.
    pub depth_m: DepthImage,
    /// Intrinsics from `CameraInfo.k`.
    pub camera: Pinhole,
    /// The camera pose in the configured world frame at `stamp_ns`.
    pub world_from_camera: Iso3,
    pub detections: Option<FrameDetections>,
}

/// The detections of a frame as they came (perception converts them; ids are mask values
/// that mean nothing across frames).
#[derive(Clone, Debug, PartialEq)]
pub struct FrameDetections {
    pub array: Detection2DArray,
    pub mask: MaskImage,
}

/// Why a colour image gave no frame. Checked in this order; the first failing one counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SkipReason {
    /// No camera_info received yet.
    NoCameraInfo,
    /// The colour message did not decode or has an unsupported encoding / bad layout.
    BadColor,
    /// No depth image within the tolerance of the colour stamp.
    NoDepth,
    /// The depth partner has an unsupported encoding or bad layout.
    BadDepth,
    /// Colour, depth and camera_info sizes disagree.
    SizeMismatch,
    /// camera_info K is not a pinhole matrix.
    BadCameraInfo,
    /// tf has no world <- camera transform at the stamp.
    NoTransform,
}

/// Skipped colour images per reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct SkipCounts {
    pub no_camera_info: u64,
    pub bad_color: u64,
    pub no_depth: u64,
    pub bad_depth: u64,
    pub size_mismatch: u64,
    pub bad_camera_info: u64,
    pub no_transform: u64,
}

impl SkipCounts {
    fn add(&mut self, r: SkipReason) {
        let c = match r {
            SkipReason::NoCameraInfo => &mut self.no_camera_info,
            SkipReason::BadColor => &mut self.bad_color,
            SkipReason::NoDepth => &mut self.no_depth,
            SkipReason::BadDepth => &mut self.bad_depth,
            SkipReason::SizeMismatch => &mut self.size_mismatch,
            SkipReason::BadCameraInfo => &mut self.bad_camera_info,
            SkipReason::NoTransform => &mut self.no_transform,
        };
        *c += 1;
    }

    /// All skips.
    pub fn total(&self) -> u64 {
        self.no_camera_info
            + self.bad_color
            + self.no_depth
            + self.bad_depth
            + self.size_mismatch
            + self.bad_camera_info
            + self.no_transform
    }
}

/// What the synchroniser did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct SyncStats {
    /// Frames returned.
    pub frames: u64,
    pub skipped: SkipCounts,
    /// Frames returned without detections although detections were in use.
    pub frames_without_detections: u64,
    /// tf entries rejected (non-finite, zero quaternion, self-parented).
    pub bad_transforms: u64,
    /// Partner messages (depth, camera_info, tf, detections, masks) that did not decode.
    pub bad_messages: u64,
}

/// Resolved topic names (None = not in the bag or not used).
struct Topics {
    color: String,
    depth: Option<String>,
    camera_info: Option<String>,
    tf: Option<String>,
    tf_static: Option<String>,
    detections: Option<String>,
    masks: Option<String>,
}

/// Synchronised frames of a bag, in colour-stamp order of arrival.
pub struct FrameSync<'a> {
    messages: MessageIter<'a>,
    topics: Topics,
    world_frame: String,
    depth_tol_ns: u64,
    det_tol_ns: u64,
    delay_ns: u64,
    tf: TfBuffer,
    camera_info: Option<CameraInfo>,
    pending: VecDeque<Image>,
    depth: VecDeque<(u64, Image)>,
    detections: VecDeque<(u64, Detection2DArray)>,
    masks: VecDeque<(u64, Image)>,
    newest_stamp: u64,
    finished: bool,
    stats: SyncStats,
}

fn ms_to_ns(ms: f64) -> u64 {
    (ms * 1e6).round().max(0.0) as u64
}

fn stamp_of(img: &Image) -> u64 {
    img.header.stamp.to_nanos().unwrap_or(0)
}

/// The entry of `buf` whose stamp is nearest `t` and within `tol`.
fn nearest<T>(buf: &VecDeque<(u64, T)>, t: u64, tol: u64) -> Option<&T> {
    buf.iter()
        .map(|(s, v)| (s.abs_diff(t), v))
        .filter(|(d, _)| *d <= tol)
        .min_by_key(|(d, _)| *d)
        .map(|(_, v)| v)
}

fn push_bounded<T>(buf: &mut VecDeque<T>, v: T) {
    if buf.len() == MAX_BUFFERED {
        buf.pop_front();
    }
    buf.push_back(v);
}

impl<'a> FrameSync<'a> {
    /// Checks the types of the configured topics present in the bag (a mismatch is an error
    /// naming the topic) and starts reading. The colour topic must be present.
    pub fn new(reader: &'a BagReader, config: &Config) -> Result<Self, BagError> {
        let t = &config.topics;
        let present = |topic: &str| reader.channel(topic).is_some();
        fn check<M: RosMessage>(
            reader: &BagReader,
            topic: &str,
        ) -> Result<Option<String>, BagError> {
            for c in reader.channels().filter(|c| c.topic == topic) {
                c.check_type::<M>()?;
            }
            Ok(reader.channel(topic).map(|_| topic.to_string()))
        }
        if !present(&t.color) {
            return Err(BagError::MissingTopic {
                topic: t.color.clone(),
            });
        }
        check::<Image>(reader, &t.color)?;
        let use_det = config.sync.use_detections;
        let topics = Topics {
            color: t.color.clone(),
            depth: check::<Image>(reader, &t.depth)?,
            camera_info: check::<CameraInfo>(reader, &t.camera_info)?,
            tf: check::<TFMessage>(reader, &t.tf)?,
            tf_static: check::<TFMessage>(reader, &t.tf_static)?,
            detections: if use_det {
                check::<Detection2DArray>(reader, &t.detections)?
            } else {
                None
            },
            masks: if use_det {
                check::<Image>(reader, &t.detection_masks)?
            } else {
                None
            },
        };
        let mut wanted: Vec<&str> = vec![&topics.color];
        for tp in [
            &topics.depth,
            &topics.camera_info,
            &topics.tf,
            &topics.tf_static,
            &topics.detections,
            &topics.masks,
        ]
        .into_iter()
        .flatten()
        {
            wanted.push(tp);
        }
        let messages = reader.messages(&wanted)?;
        Ok(Self {
            messages,
            world_frame: config.map.world_frame.clone(),
            depth_tol_ns: ms_to_ns(config.sync.depth_tolerance_ms),
            det_tol_ns: ms_to_ns(config.sync.detection_tolerance_ms),
            delay_ns: ms_to_ns(config.sync.max_delay_ms),
            tf: TfBuffer::new(ms_to_ns(config.sync.tf_cache_ms)),
            topics,
            camera_info: None,
            pending: VecDeque::new(),
            depth: VecDeque::new(),
            detections: VecDeque::new(),
            masks: VecDeque::new(),
            newest_stamp: 0,
            finished: false,
            stats: SyncStats::default(),
        })
    }

    /// Counts so far (final once the iterator has ended).
    pub fn stats(&self) -> &SyncStats {
        &self.stats
    }

    fn is(topic: &Option<String>, name: &str) -> bool {
        topic.as_deref() == Some(name)
    }

    fn take(&mut self, m: &RawMessage<'_>) {
        let topic = m.channel.topic.as_str();
        if topic == self.topics.color {
            match m.decode::<Image>() {
                Ok(img) => {
                    self.newest_stamp = self.newest_stamp.max(stamp_of(&img));
                    push_bounded(&mut self.pending, img);
                }
                Err(_) => self.stats.skipped.add(SkipReason::BadColor),
            }
        } else if Self::is(&self.topics.depth, topic) {
            match m.decode::<Image>() {
                Ok(img) => {
                    let s = stamp_of(&img);
                    self.newest_stamp = self.newest_stamp.max(s);
                    push_bounded(&mut self.depth, (s, img));
                }
                Err(_) => self.stats.bad_messages += 1,
            }
        } else if Self::is(&self.topics.camera_info, topic) {
            match m.decode::<CameraInfo>() {
                Ok(ci) => self.camera_info = Some(ci),
                Err(_) => self.stats.bad_messages += 1,
            }
        } else if Self::is(&self.topics.tf, topic) || Self::is(&self.topics.tf_static, topic) {
            let is_static = Self::is(&self.topics.tf_static, topic);
            match m.decode::<TFMessage>() {
                Ok(tfm) => {
                    for t in &tfm.transforms {
                        match self.tf.insert(t, is_static) {
                            Ok(()) if !is_static => {
                                let s = t.header.stamp.to_nanos().unwrap_or(0);
                                self.newest_stamp = self.newest_stamp.max(s);
                            }
                            Ok(()) => {}
                            Err(_) => self.stats.bad_transforms += 1,
                        }
                    }
                }
                Err(_) => self.stats.bad_messages += 1,
            }
        } else if Self::is(&self.topics.detections, topic) {
            match m.decode::<Detection2DArray>() {
                Ok(d) => {
                    let s = d.header.stamp.to_nanos().unwrap_or(0);
                    push_bounded(&mut self.detections, (s, d));
                }
                Err(_) => self.stats.bad_messages += 1,
            }
        } else if Self::is(&self.topics.masks, topic) {
            match m.decode::<Image>() {
                Ok(img) => push_bounded(&mut self.masks, (stamp_of(&img), img)),
                Err(_) => self.stats.bad_messages += 1,
            }
        }
    }

    /// Builds the frame of one colour image, or says why it cannot.
    fn resolve(&mut self, img: &Image) -> Result<RgbdFrame, SkipReason> {
        let s = stamp_of(img);
        let ci = self.camera_info.as_ref().ok_or(SkipReason::NoCameraInfo)?;
        let rgb = rgb_from_msg(img).map_err(|_| SkipReason::BadColor)?;
        let depth_msg = nearest(&self.depth, s, self.depth_tol_ns).ok_or(SkipReason::NoDepth)?;
        let depth_m = depth_from_msg(depth_msg).map_err(|_| SkipReason::BadDepth)?;
        let ci_size_ok =
            (ci.width == 0 && ci.height == 0) || (ci.width == rgb.width && ci.height == rgb.height);
        if depth_m.width != rgb.width || depth_m.height != rgb.height || !ci_size_ok {
            return Err(SkipReason::SizeMismatch);
        }
        let k = Mat3::from_row_slice(&ci.k.map(|v| v as Real));
        let camera =
            Pinhole::from_k(&k, rgb.width, rgb.height).map_err(|_| SkipReason::BadCameraInfo)?;
        let world_from_camera = self
            .tf
            .lookup(&self.world_frame, &img.header.frame_id, s)
            .map_err(|_| SkipReason::NoTransform)?;
        let detections = if self.topics.detections.is_some() {
            let arr = nearest(&self.detections, s, self.det_tol_ns);
            let mask = nearest(&self.masks, s, self.det_tol_ns)
                .and_then(|m| mask_from_msg(m).ok())
                .filter(|m| m.width == rgb.width && m.height == rgb.height);
            match (arr, mask) {
                (Some(a), Some(m)) => Some(FrameDetections {
                    array: a.clone(),
                    mask: m,
                }),
                _ => None,
            }
        } else {
            None
        };
        Ok(RgbdFrame {
            stamp_ns: s,
            frame_id: img.header.frame_id.clone(),
            rgb,
            depth_m,
            camera,
            world_from_camera,
            detections,
        })
    }

    /// Drops partners too old to pair with any colour image still to come.
    fn prune(&mut self, resolved_stamp: u64) {
        let oldest = self
            .pending
            .iter()
            .map(stamp_of)
            .min()
            .unwrap_or(resolved_stamp)
            .min(resolved_stamp);
        let keep_after = oldest.saturating_sub(self.depth_tol_ns.max(self.det_tol_ns));
        self.depth.retain(|(s, _)| *s >= keep_after);
        self.detections.retain(|(s, _)| *s >= keep_after);
        self.masks.retain(|(s, _)| *s >= keep_after);
    }
}

impl Iterator for FrameSync<'_> {
    type Item = Result<RgbdFrame, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let ready = self.pending.front().is_some_and(|img| {
                self.finished || stamp_of(img).saturating_add(self.delay_ns) <= self.newest_stamp
            });
            if ready {
                let img = self.pending.pop_front()?;
                let result = self.resolve(&img);
                self.prune(stamp_of(&img));
                match result {
                    Ok(frame) => {
                        self.stats.frames += 1;
                        if self.topics.detections.is_some() && frame.detections.is_none() {
                            self.stats.frames_without_detections += 1;
                        }
                        return Some(Ok(frame));
                    }
                    Err(reason) => {
                        self.stats.skipped.add(reason);
                        continue;
                    }
                }
            }
            if self.finished {
                return None;
            }
            match self.messages.next() {
                Some(Ok(m)) => self.take(&m),
                Some(Err(e)) => return Some(Err(e)),
                None => self.finished = true,
            }
        }
    }
}
