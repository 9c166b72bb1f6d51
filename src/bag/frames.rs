//! The bag as a frame source: resolves which topics of the bag feed which input stream, reads
//! them in log-time order, decodes each message and pushes it into the pure
//! [`FrameAssembler`]; frames come out as the assembler completes them. The live ROS 2 node
//! pushes the same messages into the same assembler (`ros::FrameSubscribers`).

use super::BagError;
use super::reader::{BagReader, MessageIter, RawMessage};
use crate::config::Config;
use crate::input::{AssemblerConfig, FrameAssembler, InputMessage, RgbdFrame, Stream, SyncStats};
use crate::msg::RosMessage;
use crate::msg::sensor_msgs::{CameraInfo, Image};
use crate::msg::tf2_msgs::TFMessage;
use crate::msg::vision_msgs::Detection2DArray;

/// The bag topics behind each input stream (None = not in the bag, or not used).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FrameTopics {
    pub color: String,
    pub depth: Option<String>,
    pub camera_info: Option<String>,
    pub tf: Option<String>,
    pub tf_static: Option<String>,
    pub detections: Option<String>,
    pub masks: Option<String>,
}

impl FrameTopics {
    /// Checks the types of the configured topics present in the bag (a mismatch is an error
    /// naming the topic). The colour topic must be present; detection topics are used only
    /// when `sync.use_detections` is set.
    pub fn resolve(reader: &BagReader, config: &Config) -> Result<Self, BagError> {
        let t = &config.topics;
        fn check<M: RosMessage>(
            reader: &BagReader,
            topic: &str,
        ) -> Result<Option<String>, BagError> {
            for c in reader.channels().filter(|c| c.topic == topic) {
                c.check_type::<M>()?;
            }
            Ok(reader.channel(topic).map(|_| topic.to_string()))
        }
        if reader.channel(&t.color).is_none() {
            return Err(BagError::MissingTopic {
                topic: t.color.clone(),
            });
        }
        check::<Image>(reader, &t.color)?;
        // The `onnx` backend detects on the colour frames itself: detection topics are not read.
        let use_det = config.sync.use_detections
            && config.perception.backend == crate::config::PerceptionBackend::Labels;
        Ok(Self {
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
        })
    }

    /// Every topic to read, colour first.
    pub fn wanted(&self) -> Vec<&str> {
        let mut wanted: Vec<&str> = vec![&self.color];
        for topic in [
            &self.depth,
            &self.camera_info,
            &self.tf,
            &self.tf_static,
            &self.detections,
            &self.masks,
        ]
        .into_iter()
        .flatten()
        {
            wanted.push(topic);
        }
        wanted
    }

    /// The stream a topic feeds (colour wins when one topic is configured twice).
    pub fn stream_of(&self, topic: &str) -> Option<Stream> {
        let is = |t: &Option<String>| t.as_deref() == Some(topic);
        if topic == self.color {
            Some(Stream::Color)
        } else if is(&self.depth) {
            Some(Stream::Depth)
        } else if is(&self.camera_info) {
            Some(Stream::CameraInfo)
        } else if is(&self.tf_static) {
            Some(Stream::TfStatic)
        } else if is(&self.tf) {
            Some(Stream::Tf)
        } else if is(&self.detections) {
            Some(Stream::Detections)
        } else if is(&self.masks) {
            Some(Stream::Mask)
        } else {
            None
        }
    }
}

/// Decodes a bag message as the message of `stream`.
pub fn decode_input(m: &RawMessage<'_>, stream: Stream) -> Result<InputMessage, BagError> {
    Ok(match stream {
        Stream::Color => InputMessage::Color(m.decode()?),
        Stream::Depth => InputMessage::Depth(m.decode()?),
        Stream::CameraInfo => InputMessage::CameraInfo(Box::new(m.decode()?)),
        Stream::Tf => InputMessage::Tf(m.decode()?),
        Stream::TfStatic => InputMessage::TfStatic(m.decode()?),
        Stream::Detections => InputMessage::Detections(m.decode()?),
        Stream::Mask => InputMessage::Mask(m.decode()?),
    })
}

/// Synchronised frames of a bag, in colour-stamp order of arrival.
pub struct BagFrames<'a> {
    messages: MessageIter<'a>,
    topics: FrameTopics,
    assembler: FrameAssembler,
    finished: bool,
}

impl<'a> BagFrames<'a> {
    /// Resolves the topics (see [`FrameTopics::resolve`]) and starts reading.
    pub fn new(reader: &'a BagReader, config: &Config) -> Result<Self, BagError> {
        let topics = FrameTopics::resolve(reader, config)?;
        let messages = reader.messages(&topics.wanted())?;
        let assembler = FrameAssembler::new(AssemblerConfig::from_config(
            config,
            topics.detections.is_some(),
        ));
        Ok(Self {
            messages,
            topics,
            assembler,
            finished: false,
        })
    }

    /// Counts so far (final once the iterator has ended).
    pub fn stats(&self) -> &SyncStats {
        self.assembler.stats()
    }

    /// The topics this source reads.
    pub fn topics(&self) -> &FrameTopics {
        &self.topics
    }
}

impl Iterator for BagFrames<'_> {
    type Item = Result<RgbdFrame, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(frame) = self.assembler.pop() {
                return Some(Ok(frame));
            }
            if self.finished {
                return None;
            }
            match self.messages.next() {
                Some(Ok(m)) => {
                    if let Some(stream) = self.topics.stream_of(&m.channel.topic) {
                        match decode_input(&m, stream) {
                            Ok(msg) => self.assembler.push(msg),
                            Err(_) => self.assembler.push_undecodable(stream),
                        }
                    }
                }
                Some(Err(e)) => return Some(Err(e)),
                None => {
                    self.assembler.finish();
                    self.finished = true;
                }
            }
        }
    }
}
