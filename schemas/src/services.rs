//! Service names, queue sizes and the one way every genu process opens them.
//!
//! All peers must open a service with the same QoS, or iceoryx2 refuses the second one
//! (`DoesNotSupportRequested…`, `IncompatibleOverflowBehavior`). Keeping the numbers and the
//! builder calls here, beside the payload types, makes that impossible to get wrong.
//!
//! A *prefix* P (default `genu`) isolates one genu domain from another: iceoryx2's global
//! prefix becomes `P_` (so its shared memory is `/dev/shm/P_*`) and service names are `P/...`.

use core::fmt;
use core::time::Duration;

use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::{
    DaemonStatus, EmgFrame, FirstPeakEvent, ForcePlateFrame, KinematicsFrame, KneeLoadFrame,
    MarkerFrame, MarkerLayout, StepEvent, Subject, TrackRequest,
};

/// Default domain prefix.
pub const DEFAULT_PREFIX: &str = "genu";

/// Event id a publisher notifies with after each send.
pub const EVENT_NEW_DATA: usize = 1;
/// Event id iceoryx2 emits to listeners when a dead notifier is cleaned up.
pub const EVENT_NOTIFIER_DEAD: usize = 254;

/// One of genu's services (README, Services).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    /// `P/force_plates`: [`ForcePlateFrame`], 1–2 kHz.
    ForcePlates,
    /// `P/kinematics`: [`KinematicsFrame`], 100–200 Hz.
    Kinematics,
    /// `P/knee_load`: [`KneeLoadFrame`], one per plate frame.
    KneeLoad,
    /// `P/steps`: [`StepEvent`], one per stance.
    Steps,
    /// `P/status`: [`DaemonStatus`], 1 Hz.
    Status,
    /// `P/markers`: [`MarkerFrame`], raw marker positions at the camera rate (100–200 Hz).
    Markers,
    /// `P/marker_layout`: [`MarkerLayout`], the names of `P/markers`' indices, on change.
    MarkerLayout,
    /// `P/track_control`: [`TrackRequest`]s to `genu track`.
    TrackControl,
    /// `P/subject`: [`Subject`], the session's subject, on change.
    Subject,
    /// `P/emg`: [`EmgFrame`], surface EMG, several samples to a frame (1–2 kHz samples).
    Emg,
    /// `P/first_peaks`: [`FirstPeakEvent`], a stance's first peak while the foot is down.
    FirstPeaks,
}

/// Queue limits of a service. On open, iceoryx2 treats these as minimum requirements, so
/// every process must use the same numbers: they live only here.
#[derive(Debug, Clone, Copy)]
pub struct Qos {
    /// Publishers allowed at once; headroom lets a restarted publisher in before cleanup.
    pub max_publishers: usize,
    /// Subscribers allowed at once.
    pub max_subscribers: usize,
    /// Deepest subscriber queue any subscriber may ask for.
    pub max_buffer: usize,
    /// Samples replayed to a late joiner.
    pub history: usize,
}

impl Topic {
    /// Every topic, for cleanup and listing.
    pub const ALL: [Topic; 11] = [
        Topic::ForcePlates,
        Topic::Kinematics,
        Topic::KneeLoad,
        Topic::Steps,
        Topic::Status,
        Topic::Markers,
        Topic::MarkerLayout,
        Topic::TrackControl,
        Topic::Subject,
        Topic::Emg,
        Topic::FirstPeaks,
    ];

    /// The service name under `prefix`, e.g. `genu/knee_load`.
    pub fn service_name(self, prefix: &str) -> String {
        let leaf = match self {
            Topic::ForcePlates => "force_plates",
            Topic::Kinematics => "kinematics",
            Topic::KneeLoad => "knee_load",
            Topic::Steps => "steps",
            Topic::Status => "status",
            Topic::Markers => "markers",
            Topic::MarkerLayout => "marker_layout",
            Topic::TrackControl => "track_control",
            Topic::Subject => "subject",
            Topic::Emg => "emg",
            Topic::FirstPeaks => "first_peaks",
        };
        format!("{prefix}/{leaf}")
    }

    /// The service's queue limits. Memory is preallocated for the worst case per publisher
    /// (subscribers × (buffer + 2) × payload), which is why the numbers are not larger.
    pub const fn qos(self) -> Qos {
        match self {
            // genud asks for the deepest queue: at 10 kHz, 1024 frames are 100 ms of slack.
            Topic::ForcePlates => Qos {
                max_publishers: 4,
                max_subscribers: 8,
                max_buffer: 1024,
                history: 0,
            },
            Topic::Kinematics => Qos {
                max_publishers: 4,
                max_subscribers: 8,
                max_buffer: 256,
                history: 0,
            },
            // Recorders ask for the deep end, displays for 1–4.
            Topic::KneeLoad => Qos {
                max_publishers: 2,
                max_subscribers: 12,
                max_buffer: 1024,
                history: 0,
            },
            Topic::Steps | Topic::FirstPeaks => Qos {
                max_publishers: 2,
                max_subscribers: 12,
                max_buffer: 64,
                history: 0,
            },
            // History 1: `genu status` gets the latest report at once.
            Topic::Status => Qos {
                max_publishers: 2,
                max_subscribers: 12,
                max_buffer: 4,
                history: 1,
            },
            // As deep as the kinematics a tracker turns them into.
            Topic::Markers => Qos {
                max_publishers: 4,
                max_subscribers: 8,
                max_buffer: 256,
                history: 0,
            },
            // History 1: a tracker that starts after the mocap bridge still learns the names.
            Topic::MarkerLayout => Qos {
                max_publishers: 4,
                max_subscribers: 8,
                max_buffer: 4,
                history: 1,
            },
            Topic::TrackControl => Qos {
                max_publishers: 4,
                max_subscribers: 4,
                max_buffer: 4,
                history: 0,
            },
            // History 1: a genud that starts after the session's publisher still learns who walks.
            Topic::Subject => Qos {
                max_publishers: 4,
                max_subscribers: 8,
                max_buffer: 4,
                history: 1,
            },
            // genud asks for the deepest queue: 256 frames hold 2 s at 2 kHz in one-sample
            // frames (a replay's), far more in full ones, beside a full plate queue.
            Topic::Emg => Qos {
                max_publishers: 4,
                max_subscribers: 8,
                max_buffer: 256,
                history: 0,
            },
        }
    }
}

/// Why a genu service could not be opened.
#[derive(Debug)]
pub enum OpenError {
    /// The prefix is not a valid file-name fragment (`[A-Za-z0-9_-]`, 1–32 characters).
    BadPrefix(String),
    /// iceoryx2 refused; the text names the service and iceoryx2's reason.
    Iceoryx(String),
}

impl fmt::Display for OpenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OpenError::BadPrefix(p) => write!(
                f,
                "invalid prefix {p:?}: use 1–32 characters from A–Z, a–z, 0–9, '_' and '-'"
            ),
            OpenError::Iceoryx(msg) => f.write_str(msg),
        }
    }
}

impl std::error::Error for OpenError {}

/// Checks a domain prefix.
pub fn validate_prefix(prefix: &str) -> Result<(), OpenError> {
    let ok = !prefix.is_empty()
        && prefix.len() <= 32
        && prefix
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(OpenError::BadPrefix(prefix.to_string()))
    }
}

/// An iceoryx2 config isolated to `prefix`: its files are named `P_…`.
pub fn config_for_prefix(prefix: &str) -> Result<Config, OpenError> {
    validate_prefix(prefix)?;
    let mut cfg = Config::default();
    let file_prefix = format!("{prefix}_");
    cfg.global.prefix = FileName::new(file_prefix.as_bytes())
        .map_err(|e| OpenError::Iceoryx(format!("prefix {prefix:?}: {e:?}")))?;
    Ok(cfg)
}

/// Creates a node in the `prefix` domain. `handle_signals` lets iceoryx2 capture
/// SIGINT/SIGTERM so that `SignalHandler`-based shutdown checks see them. Crate-private: every
/// node goes through [`crate::ports::Session`], which removes what iceoryx2 leaves behind.
pub(crate) fn create_node(
    prefix: &str,
    name: &str,
    handle_signals: bool,
) -> Result<Node<ipc::Service>, OpenError> {
    let cfg = config_for_prefix(prefix)?;
    let node_name: NodeName = name
        .try_into()
        .map_err(|e| OpenError::Iceoryx(format!("node name {name:?}: {e:?}")))?;
    let mode = if handle_signals {
        SignalHandlingMode::HandleTerminationRequests
    } else {
        SignalHandlingMode::Disabled
    };
    NodeBuilder::new()
        .name(&node_name)
        .config(&cfg)
        .signal_handling_mode(mode)
        .create::<ipc::Service>()
        .map_err(|e| OpenError::Iceoryx(format!("cannot create node {name:?}: {e:?}")))
}

/// Payload type of each topic, so that [`open_topic`] can be generic and still type-safe.
pub trait TopicPayload: ZeroCopySend + Copy + core::fmt::Debug + 'static {
    /// The topic that carries this payload.
    const TOPIC: Topic;
}
impl TopicPayload for ForcePlateFrame {
    const TOPIC: Topic = Topic::ForcePlates;
}
impl TopicPayload for KinematicsFrame {
    const TOPIC: Topic = Topic::Kinematics;
}
impl TopicPayload for KneeLoadFrame {
    const TOPIC: Topic = Topic::KneeLoad;
}
impl TopicPayload for StepEvent {
    const TOPIC: Topic = Topic::Steps;
}
impl TopicPayload for FirstPeakEvent {
    const TOPIC: Topic = Topic::FirstPeaks;
}
impl TopicPayload for DaemonStatus {
    const TOPIC: Topic = Topic::Status;
}
impl TopicPayload for MarkerFrame {
    const TOPIC: Topic = Topic::Markers;
}
impl TopicPayload for MarkerLayout {
    const TOPIC: Topic = Topic::MarkerLayout;
}
impl TopicPayload for TrackRequest {
    const TOPIC: Topic = Topic::TrackControl;
}
impl TopicPayload for Subject {
    const TOPIC: Topic = Topic::Subject;
}
impl TopicPayload for EmgFrame {
    const TOPIC: Topic = Topic::Emg;
}

/// A topic's publish-subscribe service and its companion event service.
pub struct TopicPorts<T: TopicPayload> {
    /// The publish-subscribe service.
    pub data: publish_subscribe::PortFactory<ipc::Service, T, ()>,
    /// The event service of the same name, used to wake sleeping subscribers.
    pub event: event::PortFactory<ipc::Service>,
}

/// How often to retry an open that failed because another process was creating or removing
/// the same service at that moment (iceoryx2 #1578).
const OPEN_RETRIES: u32 = 50;
const OPEN_RETRY_PAUSE: Duration = Duration::from_millis(20);

/// Opens (or creates) `T`'s service and its event service with the shared QoS.
pub fn open_topic<T: TopicPayload>(
    node: &Node<ipc::Service>,
    prefix: &str,
) -> Result<TopicPorts<T>, OpenError> {
    let topic = T::TOPIC;
    let qos = topic.qos();
    let name_text = topic.service_name(prefix);
    let name: ServiceName = name_text
        .as_str()
        .try_into()
        .map_err(|e| OpenError::Iceoryx(format!("service name {name_text:?}: {e:?}")))?;

    let mut last_err = String::new();
    for _ in 0..OPEN_RETRIES {
        let data = node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(qos.max_publishers)
            .max_subscribers(qos.max_subscribers)
            .max_nodes(qos.max_publishers + qos.max_subscribers + 4)
            .subscriber_max_buffer_size(qos.max_buffer)
            .subscriber_max_borrowed_samples(2)
            .history_size(qos.history)
            .enable_safe_overflow(true)
            .open_or_create();
        let data = match data {
            Ok(d) => d,
            Err(e) => {
                last_err = format!("{e:?}");
                std::thread::sleep(OPEN_RETRY_PAUSE);
                continue;
            }
        };
        let event = node
            .service_builder(&name)
            .event()
            .max_notifiers(qos.max_publishers + 2)
            .max_listeners(qos.max_subscribers + 2)
            .max_nodes(qos.max_publishers + qos.max_subscribers + 8)
            .notifier_dead_event(EventId::new(EVENT_NOTIFIER_DEAD))
            .open_or_create();
        match event {
            Ok(event) => return Ok(TopicPorts { data, event }),
            Err(e) => {
                last_err = format!("{e:?}");
                std::thread::sleep(OPEN_RETRY_PAUSE);
            }
        }
    }
    Err(OpenError::Iceoryx(format!(
        "cannot open service {name_text:?}: {last_err}"
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_prefix() {
        assert_eq!(Topic::KneeLoad.service_name("genu"), "genu/knee_load");
        assert_eq!(Topic::ForcePlates.service_name("t1"), "t1/force_plates");
    }

    #[test]
    fn prefixes_are_checked() {
        assert!(validate_prefix("genu").is_ok());
        assert!(validate_prefix("test_12-a").is_ok());
        assert!(validate_prefix("").is_err());
        assert!(validate_prefix("a/b").is_err());
        assert!(validate_prefix(&"x".repeat(33)).is_err());
    }
}
