"""genu for Python: subscribe to genud's knee loads and steps, or publish plates and poses
into it, zero-copy over iceoryx2 shared memory, as genu's own Rust processes do.

    import genu
    with genu.Session(prefix="genu", name="my-display") as session:
        loads = session.subscriber(genu.KNEE_LOAD)
        while not session.interrupted():
            if loads.wait(1.0):
                for frame in loads.receive_all():
                    print(frame.seq, frame.right.medial_n)

``genu.wire`` holds the payload types (ctypes mirrors of genu-schemas); ``genu.ports`` the
session, the ports and the topic table. ``python -m genu.check_layout`` checks the mirrors
against a genu build's ``genu schema --json``.
"""

from .errors import (
    BadName,
    BadPrefix,
    BadTimeout,
    Closed,
    GenuError,
    Interrupted,
    LayoutError,
    OpenError,
    PayloadTypeError,
    UnknownTopic,
)
from .ports import (
    DEFAULT_PREFIX,
    EMG,
    FIRST_PEAKS,
    FORCE_PLATES,
    KINEMATICS,
    KNEE_LOAD,
    MARKER_LAYOUT,
    MARKERS,
    STATUS,
    STEPS,
    SUBJECT,
    TOPICS,
    TRACK_CONTROL,
    Publisher,
    Session,
    Subscriber,
    Topic,
    topic,
)
from .wire import (
    DaemonStatus,
    EmgFrame,
    FirstPeakEvent,
    ForcePlateFrame,
    KinematicsFrame,
    KneeLoadFrame,
    Leg,
    MarkerFrame,
    MarkerLayout,
    Segment,
    StepEvent,
    Subject,
    TrackRequest,
    describe_quality,
    emg_channels_id,
)

__version__ = "0.1.0"

__all__ = [
    "BadName",
    "BadPrefix",
    "BadTimeout",
    "Closed",
    "GenuError",
    "Interrupted",
    "LayoutError",
    "OpenError",
    "PayloadTypeError",
    "UnknownTopic",
    "DEFAULT_PREFIX",
    "EMG",
    "FIRST_PEAKS",
    "FORCE_PLATES",
    "KINEMATICS",
    "KNEE_LOAD",
    "MARKER_LAYOUT",
    "MARKERS",
    "STATUS",
    "STEPS",
    "SUBJECT",
    "TOPICS",
    "TRACK_CONTROL",
    "Publisher",
    "Session",
    "Subscriber",
    "Topic",
    "topic",
    "DaemonStatus",
    "EmgFrame",
    "FirstPeakEvent",
    "ForcePlateFrame",
    "KinematicsFrame",
    "KneeLoadFrame",
    "Leg",
    "MarkerFrame",
    "MarkerLayout",
    "Segment",
    "StepEvent",
    "Subject",
    "TrackRequest",
    "describe_quality",
    "emg_channels_id",
]
