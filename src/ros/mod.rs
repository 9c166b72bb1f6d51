//! The live ROS 2 node: a ros2-client context and node, typed publishers and subscribers for
//! `msg` types, QoS presets. The only module that uses ros2-client (pure-Rust DDS, RustDDS);
//! the rest of the crate sees [`Node`], [`Publisher`], [`Subscriber`] and [`RosError`].

mod frames;
mod message;
mod qos;

#[cfg(test)]
mod tests;

pub use frames::{FrameQos, FrameSubscribers};
pub use message::{DdsMessage, message_type_name};
pub use qos::{RELIABLE_DEPTH, SENSOR_DEPTH, reliable_qos, sensor_qos, transient_local_qos};
/// The QoS type the presets return, re-exported so callers need not name ros2-client.
pub use ros2_client::QosProfile;

use ros2_client::names::NameError;
use ros2_client::{
    Context, ContextOptions, CreateError, Name, NodeCreateError, NodeName, NodeOptions, ReadError,
    WriteError,
};
use tracing_subscriber::EnvFilter;

/// The environment variable every ROS 2 tool reads for the domain id. ros2-client does not
/// read it, so [`domain_id_from_env`] does (DESIGN §9).
pub const ROS_DOMAIN_ID_ENV: &str = "ROS_DOMAIN_ID";

/// Largest usable domain id: above it the RTPS port formula (7400 + 250 * domain + offsets)
/// leaves the 16-bit port range.
pub const MAX_DOMAIN_ID: u16 = 232;

/// Target prefix of RustDDS's log records. RustDDS logs through the `log` crate;
/// tracing-subscriber's `tracing-log` bridge turns the records into events whose target is
/// RustDDS's module path (`rustdds::network::udp_sender`, ...), so `EnvFilter` directives on
/// this prefix apply to them.
pub const RUSTDDS_LOG_TARGET: &str = "rustdds";

/// `EnvFilter` directive that keeps RustDDS to errors. At `warn` it logs a line for every
/// datagram over 1500 bytes (`try_send_to_locator: Message size = ...`), that is for every
/// large sample such as a camera frame (DESIGN §9).
pub const QUIET_RUSTDDS_DIRECTIVE: &str = "rustdds=error";

/// Target prefix of ros2-client's log records, and the directive that keeps it to warnings:
/// at `info` it logs two lines for every topic a node creates.
pub const ROS2_CLIENT_LOG_TARGET: &str = "ros2_client";
pub const QUIET_ROS2_CLIENT_DIRECTIVE: &str = "ros2_client=warn";

/// Why a ROS 2 operation failed. Each variant names the topic, node or value involved.
#[derive(Debug, thiserror::Error)]
pub enum RosError {
    #[error("ROS domain id {domain_id} is out of range 0..={MAX_DOMAIN_ID}")]
    DomainIdRange { domain_id: u16 },
    #[error("{ROS_DOMAIN_ID_ENV}={value:?} is not a domain id (an integer in 0..={MAX_DOMAIN_ID})")]
    DomainIdEnv { value: String },
    #[error("cannot create the DDS participant for domain {domain_id}: {source}")]
    Context { domain_id: u16, source: CreateError },
    #[error("bad ROS name {name:?}: {source}")]
    Name { name: String, source: NameError },
    #[error("cannot create node {name}: {source}")]
    Node {
        name: String,
        source: NodeCreateError,
    },
    #[error("{type_name} is not a message type name of the form pkg/msg/Type")]
    TypeName { type_name: &'static str },
    #[error("cannot create topic {topic} ({type_name}): {source}")]
    Topic {
        topic: String,
        type_name: &'static str,
        source: CreateError,
    },
    #[error("cannot create a publisher on {topic}: {source}")]
    Publisher { topic: String, source: CreateError },
    #[error("cannot create a subscriber on {topic}: {source}")]
    Subscriber { topic: String, source: CreateError },
    #[error("cannot publish on {topic}: {source}")]
    Publish {
        topic: String,
        source: WriteError<()>,
    },
    #[error("cannot take a message from {topic}: {source}")]
    Take { topic: String, source: ReadError },
}

/// Checks that `domain_id` is usable (see [`MAX_DOMAIN_ID`]).
pub fn check_domain_id(domain_id: u16) -> Result<u16, RosError> {
    if domain_id > MAX_DOMAIN_ID {
        return Err(RosError::DomainIdRange { domain_id });
    }
    Ok(domain_id)
}

/// The domain id to use: `ROS_DOMAIN_ID` when it is set and not empty (as in every ROS 2
/// tool, the variable wins), else `configured` (the config value).
pub fn domain_id_from_env(configured: u16) -> Result<u16, RosError> {
    match std::env::var(ROS_DOMAIN_ID_ENV) {
        Ok(value) => parse_domain_id(&value, configured),
        Err(std::env::VarError::NotPresent) => check_domain_id(configured),
        Err(std::env::VarError::NotUnicode(raw)) => Err(RosError::DomainIdEnv {
            value: raw.to_string_lossy().into_owned(),
        }),
    }
}

/// Parses a `ROS_DOMAIN_ID` value; an empty one means unset (rcutils does the same) and
/// gives `configured`.
pub fn parse_domain_id(value: &str, configured: u16) -> Result<u16, RosError> {
    let trimmed = value.trim();
    if trimmed.is_empty() {
        return check_domain_id(configured);
    }
    match trimmed.parse::<u16>() {
        Ok(domain_id) if domain_id <= MAX_DOMAIN_ID => Ok(domain_id),
        _ => Err(RosError::DomainIdEnv {
            value: value.to_string(),
        }),
    }
}

/// Adds [`QUIET_RUSTDDS_DIRECTIVE`] and [`QUIET_ROS2_CLIENT_DIRECTIVE`] to a log filter,
/// each unless the filter already says something about that crate (a
/// `RUST_LOG=rustdds=debug` asked for on purpose wins).
pub fn quiet_rustdds(filter: EnvFilter) -> EnvFilter {
    let mut filter = filter;
    for (target, directive) in [
        (RUSTDDS_LOG_TARGET, QUIET_RUSTDDS_DIRECTIVE),
        (ROS2_CLIENT_LOG_TARGET, QUIET_ROS2_CLIENT_DIRECTIVE),
    ] {
        if filter.to_string().contains(target) {
            continue;
        }
        // The directives are constants that a unit test parses; a failure keeps the filter.
        if let Ok(d) = directive.parse() {
            filter = filter.add_directive(d);
        }
    }
    filter
}

/// A ROS 2 node with its own DDS participant. One context per node, because two nodes on one
/// context see nothing of each other when the network has only `lo` (DESIGN §9).
///
/// No spinner task runs, so the node offers no parameter services and reports no graph
/// events; publishing and subscribing need neither.
pub struct Node {
    context: Context,
    node: ros2_client::Node,
    name: NodeName,
}

impl Node {
    /// Creates a DDS participant on `domain_id` and the node `namespace`/`name` on it
    /// (`namespace` is absolute, e.g. `/` or `/dovsg`).
    pub fn new(namespace: &str, name: &str, domain_id: u16) -> Result<Self, RosError> {
        check_domain_id(domain_id)?;
        let node_name = NodeName::new(namespace, name).map_err(|source| RosError::Name {
            name: format!("{namespace}/{name}"),
            source,
        })?;
        let context = Context::with_options(ContextOptions::new().domain_id(domain_id))
            .map_err(|source| RosError::Context { domain_id, source })?;
        // No /rosout writer (we log through tracing) and no parameter services (they would
        // need the spinner this node does not run).
        let options = NodeOptions::new()
            .enable_rosout(false)
            .start_parameter_services(false);
        let node = context
            .new_node(node_name.clone(), options)
            .map_err(|source| RosError::Node {
                name: node_name.fully_qualified_name(),
                source,
            })?;
        Ok(Self {
            context,
            node,
            name: node_name,
        })
    }

    /// The DDS domain id of this node's participant.
    pub fn domain_id(&self) -> u16 {
        self.context.domain_id()
    }

    /// The node's fully qualified name (`/dovsg/executive`).
    pub fn fully_qualified_name(&self) -> String {
        self.name.fully_qualified_name()
    }

    /// A publisher of `M` on `topic` (a ROS name; relative ones resolve in the node's
    /// namespace) with the given QoS.
    pub fn publisher<M: DdsMessage>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<Publisher<M>, RosError> {
        let dds_topic = self.topic::<M>(topic, qos)?;
        let inner = self
            .node
            .create_publisher(&dds_topic, Some(qos.clone()))
            .map_err(|source| RosError::Publisher {
                topic: topic.to_string(),
                source,
            })?;
        Ok(Publisher {
            inner,
            topic: topic.to_string(),
        })
    }

    /// A subscriber to `M` on `topic` with the given QoS; it must be compatible with the
    /// publisher's, or the two never match (RustDDS says nothing about a mismatch).
    pub fn subscriber<M: DdsMessage>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<Subscriber<M>, RosError> {
        let dds_topic = self.topic::<M>(topic, qos)?;
        let inner = self
            .node
            .create_subscription(&dds_topic, Some(qos.clone()))
            .map_err(|source| RosError::Subscriber {
                topic: topic.to_string(),
                source,
            })?;
        Ok(Subscriber {
            inner,
            topic: topic.to_string(),
        })
    }

    /// How many readers of other participants have been discovered on `topic`. Discovered is
    /// not matched (QoS may still disagree), but it is what a wait for a peer can poll without
    /// a spinner.
    pub fn discovered_subscriptions(&self, topic: &str) -> Result<usize, RosError> {
        let dds_name = self.dds_topic_name(topic)?;
        Ok(self
            .context
            .domain_participant()
            .discovered_readers()
            .iter()
            .filter(|r| r.subscription_topic_data.topic_name == dds_name)
            .count())
    }

    /// How many writers of other participants have been discovered on `topic`.
    pub fn discovered_publishers(&self, topic: &str) -> Result<usize, RosError> {
        let dds_name = self.dds_topic_name(topic)?;
        Ok(self
            .context
            .domain_participant()
            .discovered_writers()
            .iter()
            .filter(|w| w.publication_topic_data.topic_name == dds_name)
            .count())
    }

    fn topic<M: DdsMessage>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<ros2_client::dds::rustdds::Topic, RosError> {
        let name = parse_topic_name(topic)?;
        self.node
            .create_topic(&name, message_type_name::<M>()?, qos)
            .map_err(|source| RosError::Topic {
                topic: topic.to_string(),
                type_name: M::TYPE_NAME,
                source,
            })
    }

    /// The DDS topic name of a ROS topic (`/chatter` -> `rt/chatter`), resolved as
    /// ros2-client resolves it when creating the topic.
    fn dds_topic_name(&self, topic: &str) -> Result<String, RosError> {
        Ok(parse_topic_name(topic)?.to_dds_name("rt", &self.name, ""))
    }
}

fn parse_topic_name(topic: &str) -> Result<Name, RosError> {
    Name::parse(topic).map_err(|source| RosError::Name {
        name: topic.to_string(),
        source,
    })
}

/// Publishes `M` on one topic.
pub struct Publisher<M: DdsMessage> {
    inner: ros2_client::Publisher<M>,
    topic: String,
}

impl<M: DdsMessage> Publisher<M> {
    /// Sends one message. A reliable publisher whose send window is full waits as its QoS says
    /// (100 ms for [`reliable_qos`]) and then fails.
    pub fn publish(&self, msg: M) -> Result<(), RosError> {
        self.inner.publish(msg).map_err(|source| RosError::Publish {
            topic: self.topic.clone(),
            source: source.forget_data(),
        })
    }

    /// The ROS topic name this publisher was made for.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// Receives `M` from one topic.
pub struct Subscriber<M: DdsMessage> {
    inner: ros2_client::Subscription<M>,
    topic: String,
}

impl<M: DdsMessage> Subscriber<M> {
    /// The oldest message not yet taken, or `None` when there is none (it does not wait).
    pub fn take(&self) -> Result<Option<M>, RosError> {
        self.inner
            .take()
            .map(|taken| taken.map(|(msg, _info)| msg))
            .map_err(|source| RosError::Take {
                topic: self.topic.clone(),
                source,
            })
    }

    /// The ROS topic name this subscriber was made for.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}
