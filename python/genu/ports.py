"""Sessions and ports on genu's services, opened exactly as genu's Rust processes open them.

iceoryx2 refuses to open a service whose settings differ from its creator's (QoS numbers,
overflow behaviour, event ids), and a Python peer may be the one that creates a service
(a plate publisher started before genud). So every builder call of the Rust side's
``genu_schemas::services::open_topic`` and ``ports::Session`` is mirrored here, number for
number; ``TOPICS`` holds the QoS table, which the layout check compares with
``genu schema --json``, and the end-to-end tests open every service from both sides in both
orders.
"""

from __future__ import annotations

import atexit
import ctypes
import dataclasses
import importlib.metadata
import os
import re
import signal
import threading
import time
import weakref
from typing import Optional, Union

import iceoryx2 as iox2

from .errors import (
    BadName,
    BadPrefix,
    BadTimeout,
    Closed,
    Interrupted,
    OpenError,
    PayloadTypeError,
    UnknownTopic,
)
from .wire import (
    EVENT_NEW_DATA,
    EVENT_NOTIFIER_DEAD,
    DaemonStatus,
    EmgFrame,
    FirstPeakEvent,
    ForcePlateFrame,
    KinematicsFrame,
    KneeLoadFrame,
    MarkerFrame,
    MarkerLayout,
    StepEvent,
    Subject,
    TrackRequest,
)

DEFAULT_PREFIX = "genu"

# Rust: services::OPEN_RETRIES and OPEN_RETRY_PAUSE. An open can fail while another process
# is creating or removing the same service at that moment (iceoryx2 #1578); it is retried.
_OPEN_RETRIES = 50
_OPEN_RETRY_PAUSE_S = 0.020
# Rust: every subscriber may hold two samples at once (`subscriber_max_borrowed_samples`).
_MAX_BORROWED_SAMPLES = 2
# Waits and sleeps look for SIGINT/SIGTERM at least this often: a signal that lands just
# before a wait's syscall does not interrupt it, so a long wait would hold up the stop.
_SIGNAL_SLICE_S = 0.02
# Set for good once any session saw SIGINT or SIGTERM. iceoryx2 forgets a signal once asked
# about it, so without this only the first look (of any session, or any port's wait) would
# see it, and a loop on `interrupted()` could miss it.
_terminated = False
# Whether iceoryx2's SIGINT/SIGTERM capture is installed in this process (it is once, by the
# first session's first look, and stays).
_capturing = False


def _note_termination(signum, frame) -> None:
    """SIGINT/SIGTERM while the first session's node is being made, before iceoryx2
    captures them: noted, so that session is interrupted from its start."""
    global _terminated
    _terminated = True


@dataclasses.dataclass(frozen=True)
class Topic:
    """One genu service ``P/<leaf>``: its payload type and queue limits (Rust: ``Topic`` and
    ``Topic::qos``). On open, iceoryx2 takes the numbers as requirements, so they must be
    genu's own."""

    leaf: str
    payload: type
    max_publishers: int
    max_subscribers: int
    max_buffer: int
    history: int

    def service_name(self, prefix: str) -> str:
        """The service's name in domain ``prefix``, e.g. ``genu/knee_load``."""
        return f"{prefix}/{self.leaf}"


FORCE_PLATES = Topic("force_plates", ForcePlateFrame, 4, 8, 1024, 0)
KINEMATICS = Topic("kinematics", KinematicsFrame, 4, 8, 256, 0)
KNEE_LOAD = Topic("knee_load", KneeLoadFrame, 2, 12, 1024, 0)
STEPS = Topic("steps", StepEvent, 2, 12, 64, 0)
STATUS = Topic("status", DaemonStatus, 2, 12, 4, 1)
MARKERS = Topic("markers", MarkerFrame, 4, 8, 256, 0)
MARKER_LAYOUT = Topic("marker_layout", MarkerLayout, 4, 8, 4, 1)
TRACK_CONTROL = Topic("track_control", TrackRequest, 4, 4, 4, 0)
SUBJECT = Topic("subject", Subject, 4, 8, 4, 1)
EMG = Topic("emg", EmgFrame, 4, 8, 256, 0)
FIRST_PEAKS = Topic("first_peaks", FirstPeakEvent, 2, 12, 64, 0)

#: Every genu service, in the Rust side's ``Topic::ALL`` order.
TOPICS = (
    FORCE_PLATES,
    KINEMATICS,
    KNEE_LOAD,
    STEPS,
    STATUS,
    MARKERS,
    MARKER_LAYOUT,
    TRACK_CONTROL,
    SUBJECT,
    EMG,
    FIRST_PEAKS,
)

TopicLike = Union[Topic, str, type]


def topic(which: TopicLike) -> Topic:
    """The topic for a ``Topic``, a leaf (``"knee_load"``) or a payload class."""
    if isinstance(which, Topic):
        return which
    for t in TOPICS:
        if which == t.leaf or which is t.payload:
            return t
    known = ", ".join(t.leaf for t in TOPICS)
    name = which.__name__ if isinstance(which, type) else repr(which)
    raise UnknownTopic(f"genu has no service for {name}; its services are: {known}")


_PREFIX_RULE = re.compile(r"[A-Za-z0-9_-]{1,32}")


def validate_prefix(prefix: str) -> str:
    """``prefix`` if genu accepts it as a domain prefix (the Rust side's rule)."""
    if not isinstance(prefix, str) or not _PREFIX_RULE.fullmatch(prefix):
        raise BadPrefix(
            f"invalid prefix {prefix!r}: use 1–32 characters from A–Z, a–z, 0–9, '_' and '-'"
        )
    return prefix


def config_for_prefix(prefix: str):
    """An iceoryx2 config isolated to ``prefix`` (files named ``P_…``), as the Rust side's
    ``services::config_for_prefix`` makes it: the defaults, not a config file's."""
    validate_prefix(prefix)
    cfg = iox2.config.default()
    cfg.global_cfg.prefix = iox2.FileName.new(f"{prefix}_")
    return cfg


def _hint(reason: str) -> str:
    """What to do about an iceoryx2 refusal, from its reason."""
    if "IncompatibleTypes" in reason:
        return (
            "the service exists with another payload type: the process that created it "
            "(genud or a client) is another genu version than this package; use the Python "
            "package from the same genu checkout as the binaries"
        )
    if "Incompatible" in reason or "DoesNotSupport" in reason:
        return (
            "the service exists with settings other than genu's: another genu version or a "
            "non-genu program created it; stop it, or use another prefix"
        )
    if "ExceedsMax" in reason:
        return "too many processes use this service at once: stop one of them"
    return "is another process creating or removing the same service? try again"


def _seconds(value: float) -> "iox2.Duration":
    try:
        seconds = float(value)
    except (TypeError, ValueError):
        seconds = float("nan")
    if not 0.0 <= seconds < float("inf"):
        raise BadTimeout(f"a timeout is a number of seconds ≥ 0, not {value!r}")
    return iox2.Duration.from_secs_f64(seconds)


class Session:
    """A node in a genu domain. Every port belongs to one session; closing the session
    closes them, and the last session of a domain to leave removes what iceoryx2 keeps
    (as the Rust ``Session`` does).

    With ``handle_signals`` (the default) iceoryx2 captures SIGINT and SIGTERM, so loops
    stop cleanly on Ctrl-C or ``kill`` and nothing is left in ``/dev/shm``: check
    ``interrupted()``, or catch ``Interrupted`` from ``Subscriber.wait``. Python then sees no
    ``KeyboardInterrupt``; pass ``handle_signals=False`` to keep Python's own handlers.
    """

    def __init__(
        self,
        prefix: str = DEFAULT_PREFIX,
        name: str = "genu-python",
        handle_signals: bool = True,
    ):
        self.prefix = validate_prefix(prefix)
        self._config = config_for_prefix(prefix)
        try:
            node_name = iox2.NodeName.new(name)
        except iox2.SemanticStringError as e:
            raise BadName(
                f"node name {name!r}: {e}; use a short name without '/' (e.g. 'my-display')"
            ) from None
        mode = (
            iox2.SignalHandlingMode.HandleTerminationRequests
            if handle_signals
            else iox2.SignalHandlingMode.Disabled
        )
        global _capturing
        if handle_signals and not _capturing and threading.current_thread() is threading.main_thread():
            # A SIGTERM's default action in the middle of node creation would leave a
            # half-made node in /dev/shm; until iceoryx2 captures the signals, Python notes them.
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, _note_termination)
        try:
            self._node = (
                iox2.NodeBuilder.new()
                .name(node_name)
                .config(self._config)
                .signal_handling_mode(mode)
                .create(iox2.ServiceType.Ipc)
            )
        except iox2.NodeCreationFailure as e:
            raise OpenError(
                f"cannot join genu domain {prefix!r} as node {name!r}: {e}; "
                "are /dev/shm and /tmp writable?"
            ) from None
        self._ports: list = []
        if handle_signals:
            # iceoryx2 installs its SIGINT/SIGTERM handlers on the first wait, not at node
            # creation; until then a SIGTERM would kill the process and leave its files.
            self.interrupted()
            _capturing = True
        _open_sessions.add(self)

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _require_open(self):
        if self._node is None:
            raise Closed(f"the session on prefix {self.prefix!r} is closed")
        return self._node

    def interrupted(self) -> bool:
        """True once SIGINT or SIGTERM arrived (with ``handle_signals``), and from then on."""
        global _terminated
        node = self._require_open()
        if _terminated:
            return True
        try:
            node.wait(iox2.Duration.from_secs_f64(0.0))
            return False
        except iox2.NodeWaitFailure:
            _terminated = True
            return True

    def sleep(self, seconds: float) -> None:
        """Sleeps ``seconds``; raises ``Interrupted`` on SIGINT/SIGTERM, within
        ``_SIGNAL_SLICE_S`` of it."""
        _seconds(seconds)
        deadline = time.monotonic() + float(seconds)
        while True:
            if self.interrupted():
                raise Interrupted("interrupted by SIGINT or SIGTERM")
            left = deadline - time.monotonic()
            if left <= 0:
                return
            try:
                self._node.wait(_seconds(min(left, _SIGNAL_SLICE_S)))
            except iox2.NodeWaitFailure:
                global _terminated
                _terminated = True

    def subscriber(
        self, which: TopicLike, buffer: Optional[int] = None, history: int = 0
    ) -> "Subscriber":
        """Subscribes to a topic; see ``Subscriber``."""
        return Subscriber(self, which, buffer=buffer, history=history)

    def publisher(self, which: TopicLike) -> "Publisher":
        """Publishes a topic; see ``Publisher``."""
        return Publisher(self, which)

    def _open_topic(self, t: Topic):
        """The topic's publish-subscribe service and its event service, built call for call
        as ``genu_schemas::services::open_topic`` builds them."""
        node = self._require_open()
        name_text = t.service_name(self.prefix)
        name = iox2.ServiceName.new(name_text)
        last = ""
        for _ in range(_OPEN_RETRIES):
            try:
                data = (
                    node.service_builder(name)
                    .publish_subscribe(t.payload)
                    .max_publishers(t.max_publishers)
                    .max_subscribers(t.max_subscribers)
                    .max_nodes(t.max_publishers + t.max_subscribers + 4)
                    .subscriber_max_buffer_size(t.max_buffer)
                    .subscriber_max_borrowed_samples(_MAX_BORROWED_SAMPLES)
                    .history_size(t.history)
                    .enable_safe_overflow(True)
                    .open_or_create()
                )
                event = (
                    node.service_builder(name)
                    .event()
                    .max_notifiers(t.max_publishers + 2)
                    .max_listeners(t.max_subscribers + 2)
                    .max_nodes(t.max_publishers + t.max_subscribers + 8)
                    .notifier_dead_event(iox2.EventId.new(EVENT_NOTIFIER_DEAD))
                    .open_or_create()
                )
                return data, event
            except (iox2.PublishSubscribeOpenOrCreateError, iox2.EventOpenOrCreateError) as e:
                last = str(e)
                time.sleep(_OPEN_RETRY_PAUSE_S)
        raise OpenError(f"cannot open service {name_text!r}: {last}; {_hint(last)}")

    def _adopt(self, port) -> None:
        self._ports.append(weakref.ref(port))

    def close(self) -> None:
        """Closes every port of the session, then the session. Idempotent."""
        if self._node is None:
            return
        for ref in reversed(self._ports):
            port = ref()
            if port is not None:
                port.close()
        self._ports.clear()
        # Dropping the last reference drops the node; iceoryx2 then removes its files.
        self._node = None
        _open_sessions.discard(self)
        _remove_domain_counter_if_last(self._config)


class Subscriber:
    """Receives one topic, with the topic's event service to sleep on instead of polling.

    ``buffer`` is the queue depth in samples (default: the deepest the topic allows, so a
    slow Python loop loses nothing; a display that wants only the newest can ask for 1);
    ``history`` asks for up to that many samples published before it joined (``status``,
    ``marker_layout`` and ``subject`` keep one).
    """

    def __init__(
        self,
        session: Session,
        which: TopicLike,
        buffer: Optional[int] = None,
        history: int = 0,
    ):
        self.topic = topic(which)
        self.session = session
        t = self.topic
        data, event = session._open_topic(t)
        depth = t.max_buffer if buffer is None else min(max(int(buffer), 1), t.max_buffer)
        try:
            self._subscriber = (
                data.subscriber_builder()
                .buffer_size(depth)
                .history_request(min(max(int(history), 0), t.history))
                .create()
            )
            self._listener = event.listener_builder().create()
        except (iox2.SubscriberCreateError, iox2.ListenerCreateError) as e:
            raise OpenError(
                f"cannot subscribe to {t.service_name(session.prefix)!r}: {e}; {_hint(str(e))}"
            ) from None
        session._adopt(self)

    def _ports(self):
        if self._subscriber is None:
            raise Closed(f"the subscriber of {self.topic.leaf!r} is closed")
        return self._subscriber, self._listener

    def has_samples(self) -> bool:
        """True when samples are queued."""
        sub, _ = self._ports()
        return bool(sub.has_samples())

    def receive(self):
        """The next queued sample as a copy of the payload (a ``genu.wire`` object that
        stays valid), or None when nothing is queued."""
        sub, _ = self._ports()
        try:
            sample = sub.receive()
        except iox2.ReceiveError as e:
            raise OpenError(f"receive on {self.topic.leaf!r} failed: {e}") from None
        if sample is None:
            return None
        value = self.topic.payload()
        ctypes.memmove(ctypes.addressof(value), sample.payload_ptr, ctypes.sizeof(value))
        # Back to the publisher at once: a subscriber may only hold two samples.
        sample.delete()
        return value

    def receive_all(self) -> list:
        """Every queued sample, oldest first."""
        out = []
        while True:
            value = self.receive()
            if value is None:
                return out
            out.append(value)

    def wait(self, timeout_s: float) -> bool:
        """Sleeps until a publisher notifies or ``timeout_s`` passes; returns at once when
        samples are queued. True when samples are queued afterwards. Raises ``Interrupted``
        on SIGINT/SIGTERM, within ``_SIGNAL_SLICE_S`` of it (the wait goes in slices)."""
        sub, listener = self._ports()
        deadline = time.monotonic() + _seconds(timeout_s).as_secs_f64()
        while True:
            if sub.has_samples():
                # Consume the wake-ups of what is queued, so the next wait sleeps.
                listener.try_wait()
                return True
            if self.session.interrupted():
                raise Interrupted("interrupted by SIGINT or SIGTERM")
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            try:
                listener.timed_wait(_seconds(min(left, _SIGNAL_SLICE_S)))
            except iox2.ListenerWaitError as e:
                # Any signal cuts the wait short; whether it was SIGINT/SIGTERM is the
                # session's to say, on the next turn.
                if "Interrupt" not in str(e):
                    raise OpenError(f"waiting on {self.topic.leaf!r} failed: {e}") from None

    def next(self, timeout_s: float):
        """The next sample within ``timeout_s`` seconds, or None."""
        _seconds(timeout_s)
        deadline = time.monotonic() + float(timeout_s)
        while True:
            value = self.receive()
            if value is not None:
                return value
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            if self.session.interrupted():
                raise Interrupted("interrupted by SIGINT or SIGTERM")
            # Wake-ups are not the only way a sample arrives (a missed notification is not
            # lost data), so sleep in slices and look again.
            self.wait(min(left, 0.1))

    def close(self) -> None:
        """Releases the subscriber and its listener. Idempotent."""
        for port in (getattr(self, "_subscriber", None), getattr(self, "_listener", None)):
            if port is not None:
                port.delete()
        self._subscriber = None
        self._listener = None

    def __enter__(self) -> "Subscriber":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Publisher:
    """Publishes one topic and wakes its subscribers: each ``send`` is a copy into shared
    memory, then a notification with ``EVENT_NEW_DATA``, as genu's Rust publishers do."""

    def __init__(self, session: Session, which: TopicLike):
        self.topic = topic(which)
        self.session = session
        t = self.topic
        data, event = session._open_topic(t)
        try:
            self._publisher = data.publisher_builder().create()
            self._notifier = (
                event.notifier_builder().default_event_id(iox2.EventId.new(EVENT_NEW_DATA)).create()
            )
        except (iox2.PublisherCreateError, iox2.NotifierCreateError) as e:
            raise OpenError(
                f"cannot publish {t.service_name(session.prefix)!r}: {e}; "
                f"it allows {t.max_publishers} publishers: {_hint(str(e))}"
            ) from None
        session._adopt(self)

    def publish(self, value) -> int:
        """Sends a copy of ``value`` without waking anyone; returns the subscribers reached."""
        if self._publisher is None:
            raise Closed(f"the publisher of {self.topic.leaf!r} is closed")
        # Exactly the topic's class: a subclass with more fields would not fit the sample.
        if type(value) is not self.topic.payload:
            raise PayloadTypeError(
                f"{self.topic.leaf!r} carries {self.topic.payload.__name__}, "
                f"not {type(value).__name__}: build a genu.wire.{self.topic.payload.__name__}"
            )
        try:
            return int(self._publisher.send_copy(value))
        except (iox2.LoanError, iox2.SendError) as e:
            raise OpenError(f"send on {self.topic.leaf!r} failed: {e}") from None

    def notify(self) -> None:
        """Wakes the subscribers. A missed wake-up is not lost data (subscribers also look
        on their timeouts), so a failure is ignored, as on the Rust side."""
        if self._notifier is None:
            raise Closed(f"the publisher of {self.topic.leaf!r} is closed")
        try:
            self._notifier.notify()
        except iox2.NotifierNotifyError:
            pass

    def send(self, value) -> int:
        """Sends a copy of ``value``, then notifies; returns the subscribers reached."""
        reached = self.publish(value)
        self.notify()
        return reached

    def close(self) -> None:
        """Releases the publisher and its notifier. Idempotent."""
        for port in (getattr(self, "_publisher", None), getattr(self, "_notifier", None)):
            if port is not None:
                port.delete()
        self._publisher = None
        self._notifier = None

    def __enter__(self) -> "Publisher":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _remove_domain_counter_if_last(config) -> None:
    """Removes the domain's node-counter segment when no node of the domain is left, as the
    Rust side's ``LastOneOut`` does (see its docs in genu_schemas::ports for why that is
    safe). iceoryx2 creates it per prefix, outliving every process on purpose, and nothing
    else removes it, so without this every prefix a Python process was last to leave would
    stay in /dev/shm.

    The Python bindings lack the helper Rust calls, so the name is iceoryx2 0.10's own
    pattern, ``<prefix><hash>_node.<version><global_mgmt_suffix>``, built from the config and
    the installed iceoryx2 version; a rename in a later iceoryx2 shows as a leftover in the
    end-to-end tests' clean-domain check.
    """
    try:
        if iox2.Node.list(iox2.ServiceType.Ipc, config):
            return
    except iox2.NodeListFailure:
        return
    prefix = config.global_cfg.prefix.to_string()
    suffix = config.global_cfg.node.global_mgmt_suffix.to_string()
    version = importlib.metadata.version("iceoryx2").replace(".", "_")
    # Exactly this prefix: a longer one ("genu_x_" beside "genu_") has its own counter, and
    # the part between prefix and tail is a hex hash, which holds no '_'.
    name = re.compile(re.escape(prefix) + "[0-9a-f]+" + re.escape(f"_node.{version}{suffix}"))
    try:
        entries = os.listdir("/dev/shm")
    except OSError:
        return
    for entry in entries:
        if name.fullmatch(entry):
            try:
                os.unlink(os.path.join("/dev/shm", entry))
            except OSError:
                # Already gone, or another user's: nothing to do at exit.
                pass


# Sessions still open at interpreter exit are closed before the interpreter tears modules
# down, so their ports go in order and the last one out still cleans up.
_open_sessions: "weakref.WeakSet[Session]" = weakref.WeakSet()


@atexit.register
def _close_open_sessions() -> None:
    for session in list(_open_sessions):
        session.close()
