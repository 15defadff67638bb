//! The ports every genu process uses: a [`Session`] (a node in a domain), an [`Inbox`] to
//! receive a topic and an [`Outbox`] to publish one, each paired with the topic's event
//! service so nobody has to busy-poll. genud and the clients share this one implementation,
//! so QoS and wake-up behaviour cannot drift apart.
//!
//! A client whose daemon restarts keeps its ports: the service outlives the daemon while a
//! client holds it, and the new daemon's publisher connects on its first send.
//!
//! When the last session of a domain closes cleanly, nothing of the domain stays in
//! `/dev/shm` or `/tmp/iceoryx2` (see `LastOneOut` for the one file iceoryx2 would keep).

use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use crate::services::{self, EVENT_NEW_DATA, OpenError, TopicPayload};
use crate::signals;

/// The longest a wait or sleep goes without looking for a termination request: a signalled
/// genu process stops within about this.
pub const SIGNAL_SLICE: Duration = Duration::from_millis(10);

/// Errors of the ports.
#[derive(Debug)]
pub enum IpcError {
    /// The service or node could not be opened.
    Open(OpenError),
    /// A port could not be created or used.
    Port(String),
    /// SIGINT or SIGTERM arrived.
    Interrupted,
}

impl core::fmt::Display for IpcError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            IpcError::Open(e) => e.fmt(f),
            IpcError::Port(msg) => f.write_str(msg),
            IpcError::Interrupted => f.write_str("interrupted"),
        }
    }
}

impl std::error::Error for IpcError {}

impl From<OpenError> for IpcError {
    fn from(e: OpenError) -> Self {
        IpcError::Open(e)
    }
}

fn port_error(what: &str, e: impl core::fmt::Debug) -> IpcError {
    IpcError::Port(format!("{what}: {e:?}"))
}

/// A node in a genu domain. Ports borrow nothing from it but must not outlive it.
///
/// Closing the last session of a domain on the machine leaves nothing of the domain behind:
/// iceoryx2 removes a node's own files once the node and every port made from it are dropped,
/// and `LastOneOut` then removes the one file iceoryx2 keeps on purpose.
pub struct Session {
    node: Node<ipc::Service>,
    prefix: String,
    // Shared with every port of this session and declared after their iceoryx2 handles
    // (fields drop in declaration order), so it runs after the last of them is gone: only
    // then has iceoryx2 removed this node, and only then does the check for other nodes mean
    // anything. genud's two threads close their sessions at the same moment, and a session
    // dropped before its ports would otherwise see its sibling still alive, and vice versa.
    last_one_out: Arc<LastOneOut>,
}

impl Session {
    /// Joins the domain `prefix` as a node named `name`. SIGINT/SIGTERM are captured so that
    /// [`Session::interrupted`] can end loops cleanly.
    pub fn open(prefix: &str, name: &str) -> Result<Session, IpcError> {
        // genu's handler is in place before the node exists, so a signal during start-up is
        // kept, never the default action that would leave the node's files behind. iceoryx2
        // installs its own at the node's first wait (a signal then is in its slot, which
        // `interrupted` reads too); genu's takes over again after that, for good (`signals`).
        signals::install().map_err(|e| port_error("signal handler", e))?;
        let node = services::create_node(prefix, name, true)?;
        let _ = node.wait(Duration::ZERO);
        signals::install().map_err(|e| port_error("signal handler", e))?;
        let last_one_out = Arc::new(LastOneOut {
            config: node.config().clone(),
            own_id: *node.id(),
        });
        Ok(Session {
            node,
            prefix: prefix.to_string(),
            last_one_out,
        })
    }

    /// The domain prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// Sleeps `duration` (0 just checks); `Err(Interrupted)` on SIGINT/SIGTERM, within
    /// [`SIGNAL_SLICE`] of it.
    pub fn sleep(&self, duration: Duration) -> Result<(), IpcError> {
        let deadline = Instant::now() + duration;
        loop {
            if self.interrupted() {
                return Err(IpcError::Interrupted);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(());
            }
            std::thread::sleep(left.min(SIGNAL_SLICE));
        }
    }

    /// True once SIGINT/SIGTERM arrived, whatever came after it (`signals`).
    pub fn interrupted(&self) -> bool {
        signals::termination_requested() || self.node.wait(Duration::ZERO).is_err()
    }

    /// Removes resources of dead nodes in this domain; returns (cleaned, failed).
    pub fn cleanup_dead_nodes(&self) -> (u64, u64) {
        let c = self.node.try_cleanup_dead_nodes();
        (c.cleanups, c.failed_cleanups)
    }

    /// Subscribes to `T`'s topic with a queue of `buffer` samples (1–4 for displays, deep for
    /// recorders) and up to `history` samples replayed on connect.
    pub fn inbox<T: TopicPayload>(
        &self,
        buffer: usize,
        history: usize,
    ) -> Result<Inbox<T>, IpcError> {
        let ports = services::open_topic::<T>(&self.node, &self.prefix)?;
        let qos = T::TOPIC.qos();
        let subscriber = ports
            .data
            .subscriber_builder()
            .buffer_size(buffer.clamp(1, qos.max_buffer))
            .history_request(history.min(qos.history))
            .create()
            .map_err(|e| port_error("subscriber", e))?;
        let listener = ports
            .event
            .listener_builder()
            .create()
            .map_err(|e| port_error("listener", e))?;
        Ok(Inbox {
            subscriber,
            listener,
            _last_one_out: Arc::clone(&self.last_one_out),
        })
    }

    /// Publishes `T`'s topic.
    pub fn outbox<T: TopicPayload>(&self) -> Result<Outbox<T>, IpcError> {
        let ports = services::open_topic::<T>(&self.node, &self.prefix)?;
        let publisher = ports
            .data
            .publisher_builder()
            .create()
            .map_err(|e| port_error("publisher", e))?;
        let notifier = ports
            .event
            .notifier_builder()
            .default_event_id(EventId::new(EVENT_NEW_DATA))
            .create()
            .map_err(|e| port_error("notifier", e))?;
        Ok(Outbox {
            publisher,
            notifier,
            _last_one_out: Arc::clone(&self.last_one_out),
        })
    }
}

/// Removes the domain's node-counter segment when the last node of the domain leaves.
///
/// What the file is: every iceoryx2 0.10 node id is (time, pid, counter), and the counter
/// comes from a 16-byte shared-memory segment per prefix, iceoryx2's private
/// `GlobalManagementSegment` (`src/node/global_management_segment.rs`), named
/// `/dev/shm/<prefix>_<hash>_node.0_10_0.global_mgmt`. `NodeBuilder::create` opens or creates it
/// only to increment the counter and closes it again at once. iceoryx2 creates it without
/// ownership (`has_ownership(false)`: it outlives every process, by design, so the counter
/// keeps counting) and with `enable_global_access(true)` (mode 0666, so nodes of different
/// users share one counter). Nothing in iceoryx2 removes it except a `#[doc(hidden)]` test
/// helper, so without this guard every prefix ever used stays in `/dev/shm`.
///
/// Why removing it is safe: the segment holds no state any live node depends on. Nobody keeps
/// it mapped; a node being created while it is unlinked keeps its open mapping and gets its
/// counter value as usual, and one that finds the name gone creates a fresh segment (its
/// `open_or_create` falls back to create), at 0, exactly as the domain's first node did. Node
/// ids stay unique through pid and creation time in nanoseconds. To also keep within the
/// helper's stated contract (no other process in the domain), it runs only when iceoryx2 lists
/// no node of the domain but this one: none alive, dead (the dropped node has already cleaned
/// those it could), inaccessible or undefined. A failed listing keeps the file.
///
/// The removal goes through that helper (`iceoryx2::testing::remove_global_mgmt_segment`), so
/// the name stays iceoryx2's own. It is not a stable API: an iceoryx2 upgrade that drops it
/// fails the build here, and one that renames the file fails the end-to-end tests'
/// `Domain::assert_clean`.
struct LastOneOut {
    config: Config,
    own_id: UniqueNodeId,
}

impl Drop for LastOneOut {
    fn drop(&mut self) {
        let mut others = false;
        let listed = Node::<ipc::Service>::list(&self.config, |state| {
            if *state.node_id() == self.own_id {
                // Not expected (this runs after the node's last handle is gone), but if
                // something still held it, the file is safe to remove all the same.
                CallbackProgression::Continue
            } else {
                others = true;
                CallbackProgression::Stop
            }
        });
        if listed.is_err() || others {
            return;
        }
        // SAFETY: the contract is that no other process uses the domain; the listing above
        // found no other node, and the type doc explains why a node created concurrently is
        // not harmed either. A failure (already gone, or another user's file) leaves nothing
        // to do at exit.
        let _ =
            unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&self.config) };
    }
}

/// Receives one topic.
pub struct Inbox<T: TopicPayload> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
    // Last: see `Session::last_one_out`.
    _last_one_out: Arc<LastOneOut>,
}

impl<T: TopicPayload> Inbox<T> {
    /// The next queued sample, copied out of shared memory, or `None`.
    pub fn try_next(&self) -> Result<Option<T>, IpcError> {
        self.receive_with(|v| *v)
    }

    /// Runs `f` on the next queued sample in place, without copying it out, and returns the
    /// sample to the publisher afterwards; `None` when nothing is queued.
    #[inline]
    pub fn receive_with<R>(&self, f: impl FnOnce(&T) -> R) -> Result<Option<R>, IpcError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(f(sample.payload()))),
            Ok(None) => Ok(None),
            Err(e) => Err(port_error("receive", e)),
        }
    }

    /// Connects the publishers that appeared since the last call. iceoryx2 does this inside
    /// every receive, mapping a new publisher's segments and allocating as it does; a caller
    /// that counts its own allocations (genud's hot loop) calls it first, apart, so that a
    /// publisher's restart is not charged to the frame it sends.
    #[inline]
    pub fn update_connections(&self) -> Result<(), IpcError> {
        self.subscriber
            .update_connections()
            .map_err(|e| port_error("connect", e))
    }

    /// True when samples are queued.
    #[inline]
    pub fn has_samples(&self) -> bool {
        self.subscriber.has_samples().unwrap_or(false)
    }

    /// Sleeps until the publisher notifies or `timeout` passes. Returns early, without
    /// sleeping, when samples are already queued. `Err(Interrupted)` when a signal cut the
    /// wait short.
    pub fn wait(&self, timeout: Duration) -> Result<(), IpcError> {
        if self.subscriber.has_samples().unwrap_or(false) {
            let _ = self.listener.try_wait(|_| {});
            return Ok(());
        }
        // In slices, so a termination request is seen within one (`signals`: genu's handler
        // sets a flag; the wait's syscall may resume rather than return).
        let deadline = Instant::now() + timeout;
        loop {
            if signals::termination_requested() {
                return Err(IpcError::Interrupted);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            // iceoryx2 waits on a socket with SO_RCVTIMEO (µs), where 0 means for ever.
            if left < Duration::from_micros(1) {
                return Ok(());
            }
            let mut notified = false;
            // A signal interrupts the wait's syscall; reporting it as `Interrupted` lets
            // callers that stop on SIGTERM exit cleanly instead of failing with a port error.
            match self
                .listener
                .timed_wait(|_| notified = true, left.min(SIGNAL_SLICE))
            {
                Ok(_) if notified || left <= SIGNAL_SLICE => return Ok(()),
                Ok(_) => {}
                Err(ListenerWaitError::InterruptSignal) => return Err(IpcError::Interrupted),
                Err(e) => return Err(port_error("wait", e)),
            }
        }
    }

    /// Waits up to `timeout` for one sample.
    pub fn next_within(&self, session: &Session, timeout: Duration) -> Result<Option<T>, IpcError> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Some(v) = self.try_next()? {
                return Ok(Some(v));
            }
            let now = std::time::Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            if session.interrupted() {
                return Err(IpcError::Interrupted);
            }
            self.wait((deadline - now).min(Duration::from_millis(100)))?;
        }
    }
}

/// Publishes one topic and wakes its subscribers.
pub struct Outbox<T: TopicPayload> {
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    // Last: see `Session::last_one_out`.
    _last_one_out: Arc<LastOneOut>,
}

impl<T: TopicPayload> Outbox<T> {
    /// Sends a copy of `value`, then notifies. Returns the number of subscribers reached.
    pub fn send(&self, value: T) -> Result<usize, IpcError> {
        let n = self.publish(value)?;
        self.notify();
        Ok(n)
    }

    /// Sends a copy of `value` without waking anyone; returns the subscribers reached.
    #[inline]
    pub fn publish(&self, value: T) -> Result<usize, IpcError> {
        self.publisher
            .send_copy(value)
            .map_err(|e| port_error("send", e))
    }

    /// Wakes the subscribers. A missed wake-up is not lost data: subscribers also poll on
    /// their timeouts, so a failure here is ignored.
    #[inline]
    pub fn notify(&self) {
        let _ = self.notifier.notify();
    }
}
