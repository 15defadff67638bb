"""ctypes mirrors of genu's wire types (Rust: genu-schemas), with the same field names and
the same iceoryx2 type names.

iceoryx2 connects a Python port to a Rust one when the payload's type name, size and
alignment agree; it cannot see field offsets. Every class here is therefore checked field by
field against ``genu schema --json`` (``python -m genu.check_layout``), in CI and by anyone
who wants to know that this package matches their genu build.

Conventions are genu's: SI units (the unit is in each field's name), a Z-up right-handed lab
frame, timestamps in u64 nanoseconds on CLOCK_MONOTONIC (``time.monotonic_ns()`` on Linux),
per-leg arrays indexed ``[Leg.RIGHT, Leg.LEFT]``.
"""

from __future__ import annotations

import ctypes
import enum
import math
import os
import time
from typing import Iterable, Optional, Sequence

from .errors import LayoutError

# --- constants (genu_schemas; `genu schema --json` lists them under "constants") ---

EVENT_NEW_DATA = 1
EVENT_NOTIFIER_DEAD = 254
MAX_PLATES = 4
SEGMENT_COUNT = 7
MAX_MARKERS = 128
MARKER_NAME_BYTES = 32
TRACK_RECALIBRATE = 1
PLATE_SATURATED = 1 << 0
PLATE_INVALID = 1 << 1
SOLVER_NOT_RUN = 0
SOLVER_WARM = 1
SOLVER_COLD = 2
SOLVER_CLARABEL = 3
SOLVER_HELD = 4
SOLVER_FAILED = 5
SUBJECT_NAME_BYTES = 32
WEIGHT_NAME_BYTES = 24
MAX_SUBJECT_WEIGHTS = 16
SUBJECT_MASS = 1 << 0
SUBJECT_HEIGHT = 1 << 1
SUBJECT_LEGS = 1 << 2
SUBJECT_PLATE_MAPPING = 1 << 3
SUBJECT_KNEE = 1 << 4
SUBJECT_WEIGHTS = 1 << 5
LEGS_RIGHT = 1
LEGS_LEFT = 2
PLATE_TO_NONE = 0
PLATE_TO_RIGHT = 1
PLATE_TO_LEFT = 2
MAX_EMG_CHANNELS = 16
EMG_FRAME_SAMPLES = 16

_MASK_WORDS = (MAX_MARKERS + 63) // 64

#: Quality bits by name (genu_schemas::flags), as in CSV ``quality`` columns. 0 is clean.
QUALITY_BITS = {
    "no_muscles": 1 << 0,
    "non_finite": 1 << 1,
    "force_range": 1 << 2,
    "cop_outside": 1 << 3,
    "non_monotonic_time": 1 << 4,
    "duplicate_seq": 1 << 5,
    "seq_gap": 1 << 6,
    "stale_kinematics": 1 << 7,
    "no_kinematics": 1 << 8,
    "segment_invalid": 1 << 9,
    "plate_flagged": 1 << 10,
    "no_plate": 1 << 11,
    "solver_fallback": 1 << 12,
    "reserves_used": 1 << 13,
    "muscle_range": 1 << 14,
    "envelope_approximate": 1 << 15,
    "step_short": 1 << 16,
    "step_decimated": 1 << 17,
    "step_had_stale": 1 << 18,
    "step_interrupted": 1 << 19,
    "stream_outlier": 1 << 20,
    "stream_restart": 1 << 21,
    "pose_implausible": 1 << 22,
    "plate_unassigned": 1 << 23,
    "emg_missing": 1 << 24,
    "filter_settling": 1 << 25,
}


def describe_quality(quality: int) -> str:
    """The names of the bits set in ``quality`` joined with ``|``; ``clean`` for 0 (as genu's
    logs spell them)."""
    if quality == 0:
        return "clean"
    parts = [name for name, bit in QUALITY_BITS.items() if quality & bit]
    known = 0
    for bit in QUALITY_BITS.values():
        known |= bit
    if quality & ~known:
        parts.append(f"unknown(0x{quality & ~known:x})")
    return "|".join(parts)


class Leg(enum.IntEnum):
    """Index into every per-leg array on the wire."""

    RIGHT = 0
    LEFT = 1


class Segment(enum.IntEnum):
    """Index into ``KinematicsFrame.segments``; bit ``1 << index`` in its ``valid_mask``."""

    PELVIS = 0
    THIGH_RIGHT = 1
    SHANK_RIGHT = 2
    FOOT_RIGHT = 3
    THIGH_LEFT = 4
    SHANK_LEFT = 5
    FOOT_LEFT = 6

    @property
    def label(self) -> str:
        """``pelvis``, ``right thigh``, … as genu's messages spell it."""
        return _SEGMENT_LABELS[self]

    @property
    def bit(self) -> int:
        """This segment's bit in ``KinematicsFrame.valid_mask``."""
        return 1 << int(self)


_SEGMENT_LABELS = {
    Segment.PELVIS: "pelvis",
    Segment.THIGH_RIGHT: "right thigh",
    Segment.SHANK_RIGHT: "right shank",
    Segment.FOOT_RIGHT: "right foot",
    Segment.THIGH_LEFT: "left thigh",
    Segment.SHANK_LEFT: "left shank",
    Segment.FOOT_LEFT: "left foot",
}


def _padded_str(raw: ctypes.Array) -> str:
    """Zero-padded UTF-8 bytes up to the first zero; undecodable bytes are replaced (a
    publisher that wrote the field by hand)."""
    data = bytes(raw)
    return data.split(b"\0", 1)[0].decode("utf-8", errors="replace")


def _pad_str(field: str, text: str, size: int) -> ctypes.Array:
    data = text.encode("utf-8")
    if len(data) > size or b"\0" in data:
        raise LayoutError(f"{field} {text!r}: must be at most {size} bytes of UTF-8 without NUL")
    return (ctypes.c_uint8 * size)(*data)


class _Wire(ctypes.Structure):
    """Base of every mirror: iceoryx2's Python bindings send a payload under the name its
    class's ``type_name()`` returns, as genu's Rust types do under their ``#[type_name]``."""

    _type_name_ = ""

    @classmethod
    def type_name(cls) -> str:
        """The iceoryx2 type name, e.g. ``genu::KneeLoadFrame/v1``."""
        return cls._type_name_

    def to_dict(self) -> dict:
        """Every field by name, arrays as lists and nested types as dicts (e.g. for JSON)."""
        return {name: _plain(getattr(self, name)) for name, _ in self._fields_}

    def copy(self):
        """An independent copy."""
        return type(self).from_buffer_copy(self)


def _plain(value):
    if isinstance(value, _Wire):
        return value.to_dict()
    if isinstance(value, ctypes.Array):
        return [_plain(v) for v in value]
    return value


Vec3 = ctypes.c_double * 3


class PlateReading(_Wire):
    """One force plate's reading at one instant."""

    _type_name_ = "genu::PlateReading/v1"
    _fields_ = [
        ("force_n", Vec3),  # ground reaction force on the body, N, lab frame
        ("cop_m", Vec3),  # centre of pressure, m, lab frame
        ("free_moment_nm", ctypes.c_double),  # vertical torque about the COP, N·m
        ("flags", ctypes.c_uint32),  # PLATE_SATURATED | PLATE_INVALID; 0 when clean
        ("reserved", ctypes.c_uint32),
    ]


class ForcePlateFrame(_Wire):
    """Force-plate samples (``P/force_plates``), 1–2 kHz."""

    _type_name_ = "genu::ForcePlateFrame/v1"
    _fields_ = [
        ("seq", ctypes.c_uint64),  # +1 per frame; a gap is lost input
        ("t_ns", ctypes.c_uint64),  # acquisition time, CLOCK_MONOTONIC ns
        ("plate_count", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("plates", PlateReading * MAX_PLATES),
    ]

    def set_plate(
        self,
        index: int,
        force_n: Sequence[float],
        cop_m: Sequence[float],
        free_moment_nm: float = 0.0,
        flags: int = 0,
    ) -> None:
        """Sets plate ``index``'s reading and raises ``plate_count`` to cover it."""
        if not 0 <= index < MAX_PLATES:
            raise LayoutError(f"plate index {index}: a frame carries plates 0–{MAX_PLATES - 1}")
        if len(force_n) != 3 or len(cop_m) != 3:
            raise LayoutError("force_n and cop_m are 3-vectors (x, y, z in the lab frame)")
        p = self.plates[index]
        p.force_n[:] = [float(v) for v in force_n]
        p.cop_m[:] = [float(v) for v in cop_m]
        p.free_moment_nm = float(free_moment_nm)
        p.flags = int(flags)
        self.plate_count = max(self.plate_count, index + 1)


class SegmentPose(_Wire):
    """A rigid segment pose in the lab frame."""

    _type_name_ = "genu::SegmentPose/v1"
    _fields_ = [
        ("origin_m", Vec3),  # proximal joint centre, m
        ("rotation", ctypes.c_double * 9),  # column-major: x (anterior), y (superior), z (right)
    ]


class KinematicsFrame(_Wire):
    """Segment poses (``P/kinematics``), 100–200 Hz."""

    _type_name_ = "genu::KinematicsFrame/v1"
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("t_ns", ctypes.c_uint64),
        ("valid_mask", ctypes.c_uint32),  # Segment.bit set when that pose is tracked
        ("reserved", ctypes.c_uint32),
        ("segments", SegmentPose * SEGMENT_COUNT),
    ]

    def is_valid(self, segment: Segment) -> bool:
        """Whether ``segment``'s pose is tracked in this frame."""
        return bool(self.valid_mask & Segment(segment).bit)


class SolverReport(_Wire):
    """One leg's static-optimisation report in one frame."""

    _type_name_ = "genu::SolverReport/v1"
    _fields_ = [
        ("status", ctypes.c_uint32),  # SOLVER_*
        ("iterations", ctypes.c_uint32),
        ("solve_ns", ctypes.c_uint64),
    ]


class AlternativeEstimates(_Wire):
    """The alternative contact-force estimators published beside the primary one."""

    _type_name_ = "genu::AlternativeEstimates/v1"
    _fields_ = [
        ("external_medial_n", ctypes.c_double),
        ("external_lateral_n", ctypes.c_double),
        ("ml_ratio_medial_n", ctypes.c_double),
        ("constant_split_medial_n", ctypes.c_double),
    ]


class LegLoad(_Wire):
    """One leg's result in one plate frame."""

    _type_name_ = "genu::LegLoad/v1"
    _fields_ = [
        ("medial_n", ctypes.c_double),
        ("lateral_n", ctypes.c_double),
        ("total_n", ctypes.c_double),
        ("medial_fraction", ctypes.c_double),
        ("kam_nm", ctypes.c_double),
        ("kfm_nm", ctypes.c_double),
        ("flexion_rad", ctypes.c_double),
        ("envelope_min_n", ctypes.c_double),
        ("envelope_max_n", ctypes.c_double),
        ("alternatives", AlternativeEstimates),
        ("joint_angles_rad", ctypes.c_double * 5),
        ("external_coordinate_moments_nm", ctypes.c_double * 5),
        ("vertical_grf_n", ctypes.c_double),
        ("stance", ctypes.c_uint32),  # 1 in stance, 0 in swing
        ("quality", ctypes.c_uint32),  # QUALITY_BITS; 0 when clean
        ("solver", SolverReport),
    ]


class KneeLoadFrame(_Wire):
    """genud's output (``P/knee_load``): one per input plate frame, with its seq."""

    _type_name_ = "genu::KneeLoadFrame/v1"
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("t_source_ns", ctypes.c_uint64),  # the plate frame's t_ns
        ("t_kinematics_ns", ctypes.c_uint64),  # the pose used; 0 when none
        ("t_publish_ns", ctypes.c_uint64),  # CLOCK_MONOTONIC at publish
        ("quality", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("legs", LegLoad * 2),  # [Leg.RIGHT, Leg.LEFT]
    ]

    @property
    def right(self) -> LegLoad:
        """``legs[Leg.RIGHT]``."""
        return self.legs[Leg.RIGHT]

    @property
    def left(self) -> LegLoad:
        """``legs[Leg.LEFT]``."""
        return self.legs[Leg.LEFT]


class StepEvent(_Wire):
    """A completed stance (``P/steps``), at toe-off."""

    _type_name_ = "genu::StepEvent/v4"
    _fields_ = [
        ("leg", ctypes.c_uint32),  # Leg
        ("quality", ctypes.c_uint32),
        ("step_index", ctypes.c_uint64),
        ("t_heel_strike_ns", ctypes.c_uint64),
        ("t_toe_off_ns", ctypes.c_uint64),
        ("peak1_medial_n", ctypes.c_double),
        ("t_peak1_ns", ctypes.c_uint64),
        ("peak2_medial_n", ctypes.c_double),
        ("t_peak2_ns", ctypes.c_uint64),
        ("peak_kam_nm", ctypes.c_double),
        ("peak_kfm_nm", ctypes.c_double),
        ("medial_impulse_ns", ctypes.c_double),  # N·s
        ("peak1_total_n", ctypes.c_double),
        ("frames", ctypes.c_uint32),
        ("fallback_frames", ctypes.c_uint32),  # solver_fallback only if one is near a peak
        ("body_weight_n", ctypes.c_double),
    ]


class FirstPeakEvent(_Wire):
    """A stance's first medial peak (``P/first_peaks``), while the foot is still down; the
    ``StepEvent`` with the same ``leg`` and ``step_index`` follows at toe-off."""

    _type_name_ = "genu::FirstPeakEvent/v1"
    _fields_ = [
        ("leg", ctypes.c_uint32),  # Leg
        ("quality", ctypes.c_uint32),
        ("step_index", ctypes.c_uint64),
        ("t_heel_strike_ns", ctypes.c_uint64),
        ("t_peak1_ns", ctypes.c_uint64),
        ("t_confirmed_ns", ctypes.c_uint64),
        ("peak1_medial_n", ctypes.c_double),
        ("peak1_total_n", ctypes.c_double),
        ("body_weight_n", ctypes.c_double),
    ]


class DaemonStatus(_Wire):
    """genud's health (``P/status``), 1 Hz, history 1."""

    _type_name_ = "genu::DaemonStatus/v5"
    _fields_ = [
        (name, ctypes.c_uint64)
        for name in (
            "seq",
            "uptime_ns",
            "frames_in",
            "frames_out",
            "kinematics_in",
            "steps_out",
            "gaps",
            "rejected",
            "stale",
            "fallbacks",
            "kinematics_rejected",
            "kinematics_gaps",
            "outliers",
            "discontinuities",
            "steps_interrupted",
            "kinematics_waits",
            "kinematics_wait_timeouts",
            "publish_errors",
            "deadline_misses",
            "latency_records_dropped",
            "hot_loop_allocations",
            "ipc_allocations",
            "latency_p50_ns",
            "latency_p99_ns",
            "latency_p999_ns",
            "latency_max_ns",
            "latency_total_p99_ns",
        )
    ] + [
        ("knee_load_subscribers", ctypes.c_uint32),
        ("wait_strategy", ctypes.c_uint32),  # 0 event, 1 spin, 2 hybrid
        ("config_hash", ctypes.c_uint64),
        ("body_weight_n", ctypes.c_double),
        ("height_m", ctypes.c_double),
        ("subject_session_id", ctypes.c_uint64),
        ("subjects_rejected", ctypes.c_uint64),
        ("emg_in", ctypes.c_uint64),  # EMG samples taken from P/emg
        ("emg_rejected", ctypes.c_uint64),  # P/emg frames refused
        ("emg_gaps", ctypes.c_uint64),  # EMG samples lost by seq
        ("subject_name", ctypes.c_uint8 * SUBJECT_NAME_BYTES),
    ]

    @property
    def subject(self) -> str:
        """The name of the subject genud runs with; empty for its config's."""
        return _padded_str(self.subject_name)


def _fnv1a_layout_id(names: Iterable[bytes]) -> int:
    # The same hash as genu_schemas::MarkerLayout: FNV-1a over each name and a 0 byte, never 0.
    h = 0xCBF29CE484222325
    for name in names:
        for b in name + b"\0":
            h ^= b
            h = (h * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return max(h, 1)


class MarkerLayout(_Wire):
    """The names of ``P/markers``' indices (``P/marker_layout``, history 1)."""

    _type_name_ = "genu::MarkerLayout/v1"
    _fields_ = [
        ("layout_id", ctypes.c_uint64),  # FNV-1a of the names in order; never 0
        ("marker_count", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("names", (ctypes.c_uint8 * MARKER_NAME_BYTES) * MAX_MARKERS),
    ]

    @classmethod
    def from_names(cls, names: Sequence[str]) -> "MarkerLayout":
        """The layout of ``names``, in order, with its ``layout_id``."""
        if len(names) > MAX_MARKERS:
            raise LayoutError(
                f"{len(names)} markers: a marker stream carries at most {MAX_MARKERS}; "
                "drop the unused ones"
            )
        layout = cls(marker_count=len(names))
        for i, name in enumerate(names):
            if not name:
                raise LayoutError(f"marker {i}'s name is empty")
            if name in names[:i]:
                raise LayoutError(f"marker name {name!r} appears twice")
            layout.names[i] = _pad_str("marker name", name, MARKER_NAME_BYTES)
        layout.layout_id = _fnv1a_layout_id(n.encode("utf-8") for n in names)
        return layout

    def marker_names(self) -> list:
        """Every name in index order."""
        return [_padded_str(self.names[i]) for i in range(self._count())]

    def is_consistent(self) -> bool:
        """Whether ``layout_id`` matches the names (a payload that arrived whole)."""
        if self.marker_count > MAX_MARKERS:
            return False
        raw = (bytes(self.names[i]).split(b"\0", 1)[0] for i in range(self._count()))
        return self.layout_id == _fnv1a_layout_id(raw)

    def _count(self) -> int:
        return min(self.marker_count, MAX_MARKERS)


class MarkerFrame(_Wire):
    """One instant of every tracked marker (``P/markers``), by the layout's indices."""

    _type_name_ = "genu::MarkerFrame/v1"
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("t_ns", ctypes.c_uint64),
        ("layout_id", ctypes.c_uint64),
        ("marker_count", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("valid_mask", ctypes.c_uint64 * _MASK_WORDS),  # bit i % 64 of word i // 64
        ("positions_m", Vec3 * MAX_MARKERS),
    ]

    @classmethod
    def for_layout(cls, layout: MarkerLayout, seq: int, t_ns: int) -> "MarkerFrame":
        """An empty frame (no marker tracked) under ``layout``."""
        return cls(seq=seq, t_ns=t_ns, layout_id=layout.layout_id, marker_count=layout.marker_count)

    def set(self, index: int, position_m: Sequence[float]) -> None:
        """Marker ``index`` tracked at ``position_m``, or untracked when a coordinate is NaN
        or infinite (how a mocap stream marks an occlusion) or the position is exactly
        (0, 0, 0) (how many exporters write a gap). Indices past the count are ignored, as
        genu does."""
        if not 0 <= index < min(self.marker_count, MAX_MARKERS):
            return
        bit = 1 << (index % 64)
        values = [float(v) for v in position_m]
        if len(values) != 3:
            raise LayoutError("a marker position is a 3-vector (x, y, z in m, lab frame)")
        if all(math.isfinite(v) for v in values):
            self.positions_m[index][:] = values
            self.valid_mask[index // 64] |= bit
        else:
            self.positions_m[index][:] = [0.0, 0.0, 0.0]
            self.valid_mask[index // 64] &= ~bit & 0xFFFFFFFFFFFFFFFF

    def position(self, index: int):
        """Marker ``index``'s position (x, y, z) when tracked, else None."""
        if not 0 <= index < min(self.marker_count, MAX_MARKERS):
            return None
        if not self.valid_mask[index // 64] & (1 << (index % 64)):
            return None
        p = tuple(self.positions_m[index])
        return None if not any(p) else p


class TrackRequest(_Wire):
    """A request to a running ``genu track`` (``P/track_control``)."""

    _type_name_ = "genu::TrackRequest/v1"
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("request", ctypes.c_uint32),  # TRACK_RECALIBRATE
        ("reserved", ctypes.c_uint32),
        ("seconds", ctypes.c_double),  # recalibration: how long to collect, s
    ]


class MuscleWeight(_Wire):
    """One static-optimisation weight by muscle or group name."""

    _type_name_ = "genu::MuscleWeight/v1"
    _fields_ = [
        ("name", ctypes.c_uint8 * WEIGHT_NAME_BYTES),
        ("weight", ctypes.c_double),
    ]


class Subject(_Wire):
    """The session's subject (``P/subject``, history 1); ``given`` says which groups are set
    (SUBJECT_* bits), the rest stay as genud's config has them."""

    _type_name_ = "genu::Subject/v1"
    _fields_ = [
        ("session_id", ctypes.c_uint64),
        ("given", ctypes.c_uint32),
        ("legs", ctypes.c_uint8),  # LEGS_RIGHT | LEGS_LEFT
        ("plate_count", ctypes.c_uint8),
        ("weight_count", ctypes.c_uint8),
        ("reserved", ctypes.c_uint8),
        ("mass_kg", ctypes.c_double),
        ("height_m", ctypes.c_double),
        ("medial_offset_mm", ctypes.c_double),
        ("lateral_offset_mm", ctypes.c_double),
        ("plateau_tilt_deg", ctypes.c_double),
        ("plate_mapping", ctypes.c_uint8 * MAX_PLATES),  # PLATE_TO_* per plate
        ("reserved2", ctypes.c_uint32),
        ("weights", MuscleWeight * MAX_SUBJECT_WEIGHTS),
        ("name", ctypes.c_uint8 * SUBJECT_NAME_BYTES),
    ]

    @property
    def subject_name(self) -> str:
        """The subject's name or code."""
        return _padded_str(self.name)

    @classmethod
    def of(
        cls,
        name: str = "",
        mass_kg: "float | None" = None,
        height_m: "float | None" = None,
        plate_mapping: "str | Sequence[str] | None" = None,
        session_id: "int | None" = None,
    ) -> "Subject":
        """A new session's subject giving what is passed (``plate_mapping`` ``"auto"`` or one
        of ``"right"``/``"left"``/``"none"`` per plate); a fresh ``session_id`` unless given,
        made as the Rust side makes one (the monotonic clock and the process id)."""
        if session_id is None:
            session_id = max(1, (time.monotonic_ns() ^ (os.getpid() << 40)) & (2**64 - 1))
        s = cls(session_id=session_id, name=_pad_str("subject name", name, SUBJECT_NAME_BYTES))
        if mass_kg is not None:
            s.given |= SUBJECT_MASS
            s.mass_kg = float(mass_kg)
        if height_m is not None:
            s.given |= SUBJECT_HEIGHT
            s.height_m = float(height_m)
        if plate_mapping is not None:
            s.given |= SUBJECT_PLATE_MAPPING
            if plate_mapping != "auto":
                codes = {"none": PLATE_TO_NONE, "right": PLATE_TO_RIGHT, "left": PLATE_TO_LEFT}
                targets = list(plate_mapping)
                if not 1 <= len(targets) <= MAX_PLATES or any(t not in codes for t in targets):
                    raise LayoutError(
                        f"plate_mapping {plate_mapping!r}: \"auto\" or 1–{MAX_PLATES} of "
                        "\"right\", \"left\", \"none\""
                    )
                s.plate_count = len(targets)
                for i, t in enumerate(targets):
                    s.plate_mapping[i] = codes[t]
        return s


def emg_channels_id(labels: Sequence[str]) -> int:
    """``EmgFrame.channels_id`` of channels labelled ``labels``, in order (the hash
    ``MarkerLayout`` uses)."""
    return _fnv1a_layout_id(label.encode("utf-8") for label in labels)


class EmgFrame(_Wire):
    """Consecutive samples of an EMG amplifier's channels (``P/emg``), each with its own
    time on the plates' clock. Send a frame when it is full, when the source's chunk ends,
    and before any plate frame later than its samples."""

    _type_name_ = "genu::EmgFrame/v1"
    _fields_ = [
        ("seq", ctypes.c_uint64),  # number of the first sample; the next frame's is seq + sample_count
        ("channels_id", ctypes.c_uint64),  # emg_channels_id(labels); 0 names none
        ("channel_count", ctypes.c_uint32),
        ("sample_count", ctypes.c_uint32),
        ("t_ns", ctypes.c_uint64 * EMG_FRAME_SAMPLES),
        ("valid_mask", ctypes.c_uint32 * EMG_FRAME_SAMPLES),  # per sample, bit k: channel k present
        ("signal_v", (ctypes.c_double * MAX_EMG_CHANNELS) * EMG_FRAME_SAMPLES),
    ]

    @classmethod
    def starting(
        cls, seq: int, labels: Optional[Sequence[str]] = None, channel_count: int = 0
    ) -> "EmgFrame":
        """An empty frame whose first sample is number ``seq``, for channels ``labels``
        (their id in ``channels_id``), or ``channel_count`` channels the publisher names not
        (``channels_id`` 0: genud then checks only their count)."""
        count = len(labels) if labels is not None else channel_count
        if count > MAX_EMG_CHANNELS:
            raise LayoutError(
                f"{count} EMG channels: a frame carries at most {MAX_EMG_CHANNELS}; "
                "publish the channels genud's [emg.muscles] maps"
            )
        channels_id = emg_channels_id(labels) if labels is not None else 0
        return cls(seq=seq, channels_id=channels_id, channel_count=count)

    def push(self, t_ns: int, signal_v: Sequence[float]) -> bool:
        """Appends a sample (a non-finite value is a missing channel); False when full."""
        i = self.sample_count
        if i >= EMG_FRAME_SAMPLES:
            return False
        valid = 0
        for k, v in enumerate(list(signal_v)[: self.channel_count]):
            self.signal_v[i][k] = float(v)
            if math.isfinite(float(v)):
                valid |= 1 << k
        self.t_ns[i] = t_ns
        self.valid_mask[i] = valid
        self.sample_count = i + 1
        return True

    def is_full(self) -> bool:
        return self.sample_count >= EMG_FRAME_SAMPLES

    def next_seq(self) -> int:
        """The number of the next frame's first sample."""
        return self.seq + self.sample_count


#: Every mirror, for the layout check and for lookups by name.
WIRE_TYPES = (
    PlateReading,
    ForcePlateFrame,
    SegmentPose,
    KinematicsFrame,
    SolverReport,
    AlternativeEstimates,
    LegLoad,
    KneeLoadFrame,
    StepEvent,
    FirstPeakEvent,
    DaemonStatus,
    MarkerFrame,
    MarkerLayout,
    TrackRequest,
    MuscleWeight,
    Subject,
    EmgFrame,
)
