"""``genu lsl out``: ``P/knee_load`` becomes an LSL stream of type ``KneeLoad`` at the plate
rate, and ``P/steps`` an irregular stream of type ``KneeSteps``, each with channel labels,
units and types in its description, so any LSL client (LabRecorder, Unity, PsychoPy, MATLAB)
reads them beside the mocap.

Time stamps are the plate frame's acquisition time (a step's: its toe-off) on the LSL
clock, not the push time, so LabRecorder aligns them with the mocap they came from. The
first channel of ``KneeLoad`` is genud's seq: a client proves it lost nothing as a genu
recorder does.
"""

from __future__ import annotations

import collections
import socket
import time

import pylsl

from ..ports import KNEE_LOAD, STATUS, STEPS, Session
from .clock import LatencyTally, local_minus_monotonic_s
from .streams import estimate_rate_hz, log, monotonic_ns

# Per leg, in this order, after `seq`: (channel, unit, LSL type).
LEG_CHANNELS = (
    ("medial_n", "N", "Force"),
    ("lateral_n", "N", "Force"),
    ("total_n", "N", "Force"),
    ("kam_nm", "N*m", "Moment"),
    ("kfm_nm", "N*m", "Moment"),
    ("envelope_min_n", "N", "Force"),
    ("envelope_max_n", "N", "Force"),
    ("stance", "boolean", "State"),
    ("quality", "bits", "Flags"),
)
STEP_CHANNELS = (
    ("leg", "0 right, 1 left", "Leg"),
    ("step", "count", "Index"),
    ("t_heel_strike_s", "s", "Time"),
    ("t_toe_off_s", "s", "Time"),
    ("peak1_medial_n", "N", "Force"),
    ("t_peak1_s", "s", "Time"),
    ("peak2_medial_n", "N", "Force"),
    ("t_peak2_s", "s", "Time"),
    ("peak_kam_nm", "N*m", "Moment"),
    ("peak_kfm_nm", "N*m", "Moment"),
    ("medial_impulse_ns", "N*s", "Impulse"),
    ("peak1_total_n", "N", "Force"),
    ("quality", "bits", "Flags"),
    ("body_weight_n", "N", "Force"),
)
# Frames whose spacing sets the stream's nominal rate before its outlet opens.
RATE_FRAMES = 50
# Samples held for an outlet's first consumer, at most (10 s of 2 kHz plates).
HOLD_SAMPLES = 20_000
# genud publishes P/status every second; this long without one means no genud.
NO_GENUD_S = 3.0


def knee_load_labels():
    """Channel labels of ``KneeLoad``: ``seq``, then ``right_medial_n`` … ``left_quality``."""
    return ["seq"] + [f"{leg}_{c[0]}" for leg in ("right", "left") for c in LEG_CHANNELS]


def _describe(info: "pylsl.StreamInfo", channels) -> None:
    desc = info.desc()
    acq = desc.append_child("acquisition")
    acq.append_child_value("manufacturer", "genu")
    acq.append_child_value("model", "genud: static optimisation, point-contact split")
    chans = desc.append_child("channels")
    for label, unit, kind in channels:
        c = chans.append_child("channel")
        c.append_child_value("label", label)
        c.append_child_value("unit", unit)
        c.append_child_value("type", kind)


def source_id(prefix: str, what: str) -> str:
    """Unique per genu domain and machine, so LSL clients tell two genuds apart."""
    return f"genu:{socket.gethostname()}:{prefix}:{what}"


class _Held:
    """Samples pushed before an outlet's first consumer, held and then sent to it: an LSL
    outlet keeps nothing for a consumer that connects later, so without this the frames of
    the seconds a client takes to find and open the stream never reach it. Bounded: beyond
    ``limit`` samples the oldest go (counted)."""

    def __init__(self, limit: int):
        self.samples = collections.deque(maxlen=limit)
        self.dropped = 0
        self.released = False

    def push(self, outlet, values, stamp: float) -> None:
        if self.released:
            outlet.push_sample(values, stamp)
            return
        if len(self.samples) == self.samples.maxlen:
            self.dropped += 1
        self.samples.append((values, stamp))
        self.release(outlet)

    def release(self, outlet) -> None:
        """Sends what is held once the outlet has its first consumer."""
        if self.released or outlet is None or not outlet.have_consumers():
            return
        self.released = True
        for v, t in self.samples:
            outlet.push_sample(v, t)
        self.samples.clear()


class _GenudWatch:
    """Says when no genud publishes on the domain (no ``P/status`` for ``NO_GENUD_S``), and
    when one does again: without one ``lsl out`` has nothing to send."""

    def __init__(self, session: Session):
        self.prefix = session.prefix
        self.status = session.subscriber(STATUS, buffer=1, history=1)
        self.last_seen = time.monotonic()
        self.absent = False

    def check(self) -> None:
        now = time.monotonic()
        if self.status.receive_all():
            self.last_seen = now
            if self.absent:
                log(f"out: genud is there on prefix {self.prefix!r}")
                self.absent = False
        elif not self.absent and now - self.last_seen > NO_GENUD_S:
            log(
                f"out: no genud on prefix {self.prefix!r} (no P/status for {NO_GENUD_S:g} s): "
                f"start one with `genud --prefix {self.prefix}`; waiting for it"
            )
            self.absent = True


class KneeLoadOutput:
    """``P/knee_load`` and ``P/steps`` → the two LSL outlets."""

    def __init__(self, session: Session, rate_hz: float = 0.0):
        self.prefix = session.prefix
        self.loads = session.subscriber(KNEE_LOAD, buffer=KNEE_LOAD.max_buffer)
        self.steps = session.subscriber(STEPS, buffer=STEPS.max_buffer)
        self.offset_s = local_minus_monotonic_s()
        self.rate_hz = rate_hz
        self.pending = []
        # With a rate given, the outlet is there before the first frame, so a client can
        # connect before data flow; without, it opens once the first frames give the rate.
        self.load_outlet = self._load_outlet(rate_hz) if rate_hz > 0 else None
        self.step_outlet = self._step_outlet()
        self.held_loads = _Held(HOLD_SAMPLES)
        self.held_steps = _Held(STEPS.max_buffer)
        self.genud = _GenudWatch(session)
        self.frames = 0
        self.steps_sent = 0
        self.latency = LatencyTally()

    def _step_outlet(self):
        info = pylsl.StreamInfo(
            "genu KneeSteps",
            "KneeSteps",
            len(STEP_CHANNELS),
            pylsl.IRREGULAR_RATE,
            pylsl.cf_double64,
            source_id(self.prefix, "steps"),
        )
        _describe(info, STEP_CHANNELS)
        return pylsl.StreamOutlet(info)

    def _load_outlet(self, rate_hz: float):
        labels = knee_load_labels()
        kinds = [("seq", "count", "Index")] + [
            (f"{leg}_{c[0]}", c[1], c[2]) for leg in ("right", "left") for c in LEG_CHANNELS
        ]
        info = pylsl.StreamInfo(
            "genu KneeLoad",
            "KneeLoad",
            len(labels),
            rate_hz,
            pylsl.cf_double64,
            source_id(self.prefix, "knee_load"),
        )
        _describe(info, kinds)
        log(f"KneeLoad outlet at {rate_hz:g} Hz, {len(labels)} channels")
        return pylsl.StreamOutlet(info, chunk_size=1)

    def lsl_s(self, t_ns: int) -> float:
        return t_ns * 1e-9 + self.offset_s

    def _push_frame(self, f) -> None:
        values = [float(f.seq)]
        for leg in f.legs:
            values += [
                leg.medial_n,
                leg.lateral_n,
                leg.total_n,
                leg.kam_nm,
                leg.kfm_nm,
                leg.envelope_min_n,
                leg.envelope_max_n,
                float(leg.stance),
                float(leg.quality),
            ]
        self.held_loads.push(self.load_outlet, values, self.lsl_s(f.t_source_ns))
        self.frames += 1
        self.latency.add(monotonic_ns() - f.t_publish_ns)

    def _push_step(self, s) -> None:
        t = self.lsl_s
        self.held_steps.push(
            self.step_outlet,
            [
                float(s.leg),
                float(s.step_index),
                t(s.t_heel_strike_ns),
                t(s.t_toe_off_ns),
                s.peak1_medial_n,
                t(s.t_peak1_ns),
                s.peak2_medial_n,
                t(s.t_peak2_ns),
                s.peak_kam_nm,
                s.peak_kfm_nm,
                s.medial_impulse_ns,
                s.peak1_total_n,
                float(s.quality),
                s.body_weight_n,
            ],
            t(s.t_toe_off_ns),
        )
        self.steps_sent += 1

    def poll(self, wait_s: float = 0.05) -> None:
        self.loads.wait(wait_s)
        for f in self.loads.receive_all():
            if self.load_outlet is None:
                # The outlet's nominal rate is the plate rate, learnt from the first frames.
                self.pending.append(f)
                if self.rate_hz <= 0 and len(self.pending) < RATE_FRAMES:
                    continue
                rate = self.rate_hz or estimate_rate_hz([p.t_source_ns for p in self.pending])
                self.load_outlet = self._load_outlet(rate)
                for p in self.pending:
                    self._push_frame(p)
                self.pending = []
            else:
                self._push_frame(f)
        for s in self.steps.receive_all():
            self._push_step(s)
        # A consumer may come after the last frame: what is held still reaches it.
        self.held_loads.release(self.load_outlet)
        self.held_steps.release(self.step_outlet)
        self.genud.check()

    def summary(self) -> str:
        dropped = self.held_loads.dropped + self.held_steps.dropped
        held = "" if not dropped else f"; {dropped} dropped before the first consumer came"
        return (
            f"out: {self.frames} KneeLoad samples, {self.steps_sent} KneeSteps{held}; "
            f"genud publish → LSL push {self.latency.summary()}"
        )
