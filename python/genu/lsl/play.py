"""``genu lsl play``: a recording's raw streams as LSL outlets, played at their own rates.

It collects what ``genu replay --markers`` sends into a domain (``P/markers`` with its names
from ``P/marker_layout``, and ``P/force_plates``; replay at any speed), and once the replay has
finished opens a ``Mocap`` stream laid out as the Qualisys and OptiTrack apps lay theirs out
and a ``Force`` stream in genu's own layout. It waits until each has a consumer, then plays
both in real time with fresh time stamps on one time base, as a lab's cameras and plates
would stream. What ``genu lsl in``, LabRecorder or any LSL client can be tried against
without a lab, and what genu's end-to-end test drives the live path with.
"""

from __future__ import annotations

import math
import time

import pylsl

from .. import wire
from ..ports import FORCE_PLATES, MARKER_LAYOUT, MARKERS, Session
from .bridge_out import source_id
from .clock import LatencyTally, local_minus_monotonic_s
from .streams import estimate_rate_hz, log, monotonic_ns

# The replay is over once nothing came for this long.
IDLE_S = 1.0
# Between the last consumer connecting and the first sample.
LEAD_IN_S = 2.0
PLATE_CHANNELS = (
    ("Fx", "N", "ForceX"),
    ("Fy", "N", "ForceY"),
    ("Fz", "N", "ForceZ"),
    ("COPx", "meters", "CopX"),
    ("COPy", "meters", "CopY"),
    ("COPz", "meters", "CopZ"),
    ("Tz", "N*m", "FreeMomentZ"),
)


class Player:
    """A domain's markers and plates, collected, then played as two LSL outlets."""

    def __init__(self, session: Session):
        self.session = session
        self.prefix = session.prefix
        self.layouts = session.subscriber(MARKER_LAYOUT, buffer=4, history=1)
        self.markers = session.subscriber(MARKERS, buffer=MARKERS.max_buffer)
        self.plates = session.subscriber(FORCE_PLATES, buffer=FORCE_PLATES.max_buffer)
        self.offset_s = local_minus_monotonic_s()
        self.layout = None
        self.marker_frames = []
        self.plate_frames = []
        self.unnamed = 0
        self.sent_markers = 0
        self.sent_plates = 0
        self.late = LatencyTally()

    def collect(self) -> bool:
        """Takes what the replay sends until it has been quiet for ``IDLE_S`` after its
        first frame. False when interrupted or nothing came."""
        last = None
        while not self.session.interrupted():
            self.plates.wait(0.05)
            got = False
            for layout in self.layouts.receive_all():
                if layout.is_consistent():
                    if self.layout is not None and layout.layout_id != self.layout.layout_id:
                        log("the marker layout changed mid-recording: frames of the new one are left out")
                    elif self.layout is None:
                        self.layout = layout
            for f in self.markers.receive_all():
                got = True
                if self.layout is not None and f.layout_id == self.layout.layout_id:
                    self.marker_frames.append(f)
                else:
                    self.unnamed += 1
            for f in self.plates.receive_all():
                got = True
                self.plate_frames.append(f)
            now = time.monotonic()
            if got:
                last = now
            elif last is not None and now - last >= IDLE_S:
                break
        log(
            f"play: collected {len(self.marker_frames)} marker and {len(self.plate_frames)} "
            "plate frames"
        )
        return bool(self.marker_frames or self.plate_frames) and not self.session.interrupted()

    def _mocap_outlet(self, rate_hz: float):
        names = self.layout.marker_names()
        info = pylsl.StreamInfo(
            "genu Mocap",
            "Mocap",
            3 * len(names),
            rate_hz,
            pylsl.cf_double64,
            source_id(self.prefix, "mocap"),
        )
        desc = info.desc()
        desc.append_child("acquisition").append_child_value("manufacturer", "genu")
        chans = desc.append_child("channels")
        for n in names:
            for axis in "XYZ":
                c = chans.append_child("channel")
                c.append_child_value("label", f"{n}_{axis}")
                c.append_child_value("marker", n)
                c.append_child_value("type", f"Position{axis}")
                c.append_child_value("unit", "meters")
        markers = desc.append_child("setup").append_child("markers")
        for n in names:
            markers.append_child("marker").append_child_value("label", n)
        log(f"play: Mocap outlet, {len(names)} markers at {rate_hz:g} Hz")
        return pylsl.StreamOutlet(info, chunk_size=1)

    def _force_outlet(self, rate_hz: float, plates: int):
        info = pylsl.StreamInfo(
            "genu Force",
            "Force",
            len(PLATE_CHANNELS) * plates,
            rate_hz,
            pylsl.cf_double64,
            source_id(self.prefix, "force"),
        )
        desc = info.desc()
        acq = desc.append_child("acquisition")
        acq.append_child_value("manufacturer", "genu")
        # genu's plates carry the force on the body; a plate's own output is the opposite.
        acq.append_child_value("force_on", "body")
        chans = desc.append_child("channels")
        for k in range(1, plates + 1):
            for label, unit, kind in PLATE_CHANNELS:
                c = chans.append_child("channel")
                c.append_child_value("label", f"{label}{k}")
                c.append_child_value("unit", unit)
                c.append_child_value("type", kind)
        log(f"play: Force outlet, {plates} plates at {rate_hz:g} Hz")
        return pylsl.StreamOutlet(info, chunk_size=1)

    def _marker_values(self, f):
        values = []
        for i in range(self.layout.marker_count):
            p = f.position(i)
            values += list(p) if p is not None else [math.nan] * 3
        return values

    def _plate_values(self, f, plate_count: int):
        values = []
        for k in range(plate_count):
            p = f.plates[k]
            v = list(p.force_n) + list(p.cop_m) + [p.free_moment_nm]
            if k >= f.plate_count or p.flags & wire.PLATE_INVALID:
                v = [math.nan] * len(v)
            values += v
        return values

    def play(self, consumers_timeout_s: float = 60.0) -> None:
        """Opens the outlets, waits for their consumers, and plays every frame at its time."""
        items = []
        outlets = []
        if self.marker_frames:
            mocap = self._mocap_outlet(estimate_rate_hz([f.t_ns for f in self.marker_frames]))
            outlets.append(mocap)
            items += [(f.t_ns, 0, mocap, self._marker_values(f)) for f in self.marker_frames]
        if self.plate_frames:
            count = max(f.plate_count for f in self.plate_frames)
            force = self._force_outlet(estimate_rate_hz([f.t_ns for f in self.plate_frames]), count)
            outlets.append(force)
            items += [(f.t_ns, 1, force, self._plate_values(f, count)) for f in self.plate_frames]
        deadline = time.monotonic() + consumers_timeout_s
        # Looked at in short sleeps, not liblsl's blocking wait, so a SIGTERM ends it at once.
        while not all(o.have_consumers() for o in outlets):
            if time.monotonic() > deadline:
                log(f"play: no consumer within {consumers_timeout_s:g} s; playing anyway")
                break
            self.session.sleep(0.02)
        # A consumer that has just connected is still setting up (its clock, its other
        # streams): in a lab the streams would long be flowing, so play after a lead-in.
        self.session.sleep(LEAD_IN_S)
        # In time order; at equal times the pose first, as a camera frame precedes the
        # plate samples it is paired with.
        items.sort(key=lambda it: (it[0], it[1]))
        first = items[0][0]
        start_ns = monotonic_ns() + 10_000_000
        for t_ns, kind, outlet, values in items:
            due = start_ns + (t_ns - first)
            wait = due - monotonic_ns()
            if wait > 0:
                time.sleep(wait * 1e-9)
            outlet.push_sample(values, due * 1e-9 + self.offset_s)
            self.late.add(monotonic_ns() - due)
            if kind == 0:
                self.sent_markers += 1
            else:
                self.sent_plates += 1
            if self.session.interrupted():
                break

    def summary(self) -> str:
        extra = f", {self.unnamed} marker frames without their names left out" if self.unnamed else ""
        return (
            f"play: {self.sent_markers} Mocap and {self.sent_plates} Force samples sent{extra}; "
            f"lateness {self.late.summary()}"
        )
