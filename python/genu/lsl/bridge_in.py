"""``genu lsl in``: an LSL marker stream becomes ``P/markers`` (names on ``P/marker_layout``),
an LSL force stream becomes ``P/force_plates`` and an LSL EMG stream ``P/emg``.

LSL carries no sequence numbers, so the bridge numbers samples itself; where a stream with a
nominal rate skips time stamps, the seq skips too, and genud sees the loss as the gap it is,
while stamps that resume after a silence are a pause, counted apart. Bad samples are flagged
(NaN or a zero validity is an untracked marker; a non-finite plate value is a
``PLATE_INVALID`` plate) and a stream that falls silent is reported once, then again when it
comes back. None of them stops the bridge. Finding, opening and re-opening the streams is
``sources``' part.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import List, Optional

import pylsl

from .. import wire
from ..ports import EMG, FORCE_PLATES, MARKER_LAYOUT, MARKERS
from .channels import (
    ChannelError,
    MarkerChannels,
    PlateChannels,
    cop_from_moments,
    parse_emg,
    parse_forces,
    parse_markers,
    to_z_up,
)
from .clock import LatencyTally, StreamClock
from .streams import acquisition, channels_of, describe, is_local, log, monotonic_ns

# A stream is silent when no sample came for this long (or 5 periods, if longer); time stamps
# that resume after a gap that long are a pause, not lost samples.
SILENT_S = 1.0
LAYOUT_REPEAT_S = 1.0


class _Numbering:
    """Seq numbers from time stamps: +1 per sample, and +k more where k samples are missing
    from a stream with a nominal rate. A gap of ``pause_after_s`` or more is a pause (the
    source stopped and started again): the seq goes on by 1, and the pause is counted apart,
    so genud sees a new course rather than a flood of lost frames."""

    def __init__(self, rate_hz: float, pause_after_s: float):
        self.rate_hz = rate_hz
        self.pause_after_ns = int(pause_after_s * 1e9)
        self.seq = -1
        self.last_t_ns: Optional[int] = None
        self.missing = 0
        self.pauses = 0
        self.paused_s = 0.0

    def is_pause(self, t_ns: int) -> bool:
        """Whether a sample at ``t_ns`` ends a pause."""
        return self.last_t_ns is not None and t_ns - self.last_t_ns >= self.pause_after_ns

    def next(self, t_ns: int) -> int:
        skip = 0
        if self.is_pause(t_ns):
            self.pauses += 1
            self.paused_s += (t_ns - self.last_t_ns) / 1e9
        elif self.rate_hz > 0 and self.last_t_ns is not None and t_ns > self.last_t_ns:
            periods = (t_ns - self.last_t_ns) * self.rate_hz / 1e9
            skip = max(0, int(round(periods)) - 1)
        self.missing += skip
        self.seq += 1 + skip
        self.last_t_ns = t_ns
        return self.seq


class _Tally:
    """What an input counts, carried over when its source is re-opened (a restarted source
    may come back in another format on a new inlet), so the seq runs on across it."""

    def __init__(self, rate_hz: float, pause_after_s: float):
        self.numbering = _Numbering(rate_hz, pause_after_s)
        self.samples = 0
        self.overlap = 0
        self.latency = LatencyTally()


@dataclasses.dataclass
class Stream:
    """An opened LSL stream: its inlet, its full description, the bridge's one LSL clock −
    CLOCK_MONOTONIC (s), and what its source counted before, if it was re-opened."""

    inlet: object
    info: object
    offset_s: float
    carried: Optional[_Tally] = None


class _Input:
    """What every input shares: the inlet, its clock, numbering, silence and latency. Its
    ports come from the caller (``ports.publisher(topic)``), one per topic for the bridge's
    life, whichever inlet feeds them."""

    def __init__(self, stream: "Stream", what: str):
        inlet, info, carried = stream.inlet, stream.info, stream.carried
        self.inlet = inlet
        self.info = info
        self.what = what
        self.clock = StreamClock(inlet, what, stream.offset_s)
        self.local = is_local(info)
        rate = info.nominal_srate()
        self.silent_after_s = max(SILENT_S, 5.0 / rate) if rate > 0 else SILENT_S
        self.tally = carried or _Tally(rate, self.silent_after_s)
        self.tally.numbering.rate_hz = rate
        self.numbering = self.tally.numbering
        self.latency = self.tally.latency
        # None until the first sample: a stream that has not begun is not one that stopped.
        self.last_sample_at: Optional[float] = None
        self.silent = False

    def t_ns(self, stamp_s: float) -> int:
        self.clock.refresh()
        # On one machine the source's clock is this one's: the correction liblsl estimates
        # there is only noise, so it is reported but not applied.
        if self.local:
            return int(round((stamp_s - self.clock.local_offset_s) * 1e9))
        return self.clock.t_ns(stamp_s)

    def pull(self):
        """The next chunk as (samples, CLOCK_MONOTONIC ns); samples a re-opened source
        delivers twice (the old inlet had them) are left out."""
        if not self.local and not self.clock.corrections:
            # A remote source's stamps are on its clock: they wait in the inlet until the
            # correction onto this one is known (liblsl measures it within a second or so).
            self.clock.refresh(force=True)
            if not self.clock.corrections:
                return [], []
        try:
            samples, stamps = self.inlet.pull_chunk(timeout=0.0, max_samples=1024)
        except pylsl.util.LostError:
            samples, stamps = [], []
        now = time.monotonic()
        t_ns = [self.t_ns(s) for s in stamps]
        last = self.numbering.last_t_ns
        if last is not None and t_ns and t_ns[0] <= last:
            fresh = [i for i, t in enumerate(t_ns) if t > last]
            self.tally.overlap += len(t_ns) - len(fresh)
            samples, t_ns = [samples[i] for i in fresh], [t_ns[i] for i in fresh]
        if samples:
            self._resumed(now, t_ns[0])
            self.last_sample_at = now
        elif (
            not self.silent
            and self.last_sample_at is not None
            and now - self.last_sample_at > self.silent_after_s
        ):
            log(f"{self.what}: no samples for {self.silent_after_s:.1f} s; waiting for them")
            self.silent = True
        return samples, t_ns

    def _resumed(self, now: float, first_t_ns: int) -> None:
        if not self.silent and not self.numbering.is_pause(first_t_ns):
            return
        self.silent = False
        if self.numbering.is_pause(first_t_ns):
            gap_s = (first_t_ns - self.numbering.last_t_ns) / 1e9
            log(
                f"{self.what}: samples again after a {gap_s:.1f}-s pause in the time stamps: "
                f"counted as a pause (genud starts a new course), not as lost samples"
            )
        else:
            log(f"{self.what}: samples again after {now - self.last_sample_at:.1f} s, none missing")

    def summary(self) -> str:
        n = self.numbering
        return (
            f"{self.what}: {self.tally.samples} samples, {n.missing} missing by time stamp, "
            f"{n.pauses} pauses ({n.paused_s:.1f} s); time stamp → published "
            f"{self.latency.summary()}"
        )


class MarkerInput(_Input):
    """A mocap stream → ``P/markers``."""

    def __init__(self, ports, stream: Stream, up: str, unit: Optional[str]):
        super().__init__(stream, "markers")
        info = stream.info
        self.up = up
        self.channels: MarkerChannels = parse_markers(
            channels_of(info),
            manufacturer=acquisition(info, "manufacturer"),
            default_unit=unit,
            stream=describe(info),
        )
        self.layout = wire.MarkerLayout.from_names(self.channels.names)
        self.layout_port = ports.publisher(MARKER_LAYOUT)
        self.port = ports.publisher(MARKERS)
        self.layout_port.send(self.layout)
        self.layout_sent_at = time.monotonic()
        if self.channels.skipped:
            log(f"markers: left out {', '.join(self.channels.skipped)}")

    def poll(self) -> int:
        if time.monotonic() - self.layout_sent_at >= LAYOUT_REPEAT_S:
            self.layout_port.send(self.layout)
            self.layout_sent_at = time.monotonic()
        samples, stamps = self.pull()
        for sample, t_ns in zip(samples, stamps):
            frame = wire.MarkerFrame.for_layout(self.layout, self.numbering.next(t_ns), t_ns)
            for i, p in enumerate(self.channels.positions(sample)):
                frame.set(i, to_z_up(p, self.up) if p is not None else (math.nan,) * 3)
            self.port.send(frame)
            self.tally.samples += 1
            self.latency.add(monotonic_ns() - t_ns)
        return len(samples)


class ForceInput(_Input):
    """A force stream → ``P/force_plates``."""

    def __init__(
        self,
        ports,
        stream: Stream,
        up: str,
        force_on: Optional[str],
        origins: dict,
        surface_z_m: float,
    ):
        super().__init__(stream, "forces")
        info = stream.info
        self.up = up
        declared = acquisition(info, "force_on").strip().lower()
        self.force_on = force_on or declared or "plate"
        if self.force_on not in ("plate", "body"):
            raise ChannelError(f"{describe(info)}: force_on {self.force_on!r}: plate or body")
        self.plates: List[PlateChannels] = parse_forces(channels_of(info), stream=describe(info))
        if len(self.plates) > wire.MAX_PLATES:
            raise ChannelError(
                f"{describe(info)}: {len(self.plates)} plates; a frame carries {wire.MAX_PLATES}"
            )
        for p in self.plates:
            if p.moment is not None and p.number not in origins:
                raise ChannelError(
                    f"{describe(info)}: plate {p.number} gives moments, not a COP: pass "
                    f"--plate-origin {p.number}:X,Y,Z (m, lab frame, the point they are about)"
                )
        self.origins = origins
        self.surface_z_m = surface_z_m
        self.port = ports.publisher(FORCE_PLATES)

    def reading(self, p: PlateChannels, sample):
        """(force on the body, COP, free moment, flags) of one plate, lab frame Z up."""
        f = tuple(sample[i] * p.force_scale for i in p.force)
        if p.cop is not None:
            cop = tuple(
                sample[i] * p.cop_scale if i is not None else self.surface_z_m for i in p.cop
            )
            tz = sample[p.free_moment] * p.moment_scale if p.free_moment is not None else 0.0
        else:
            m = tuple(sample[i] * p.moment_scale for i in p.moment)
            placed = cop_from_moments(f, m, self.origins[p.number], self.surface_z_m)
            # An unloaded plate has no COP: it sits at the plate origin, as genu's readers do.
            cop, tz = placed if placed is not None else (self.origins[p.number], 0.0)
        sign = -1.0 if self.force_on == "plate" else 1.0
        f = tuple(sign * v for v in f)
        values = f + tuple(cop) + (tz,)
        flags = 0 if all(math.isfinite(v) for v in values) else wire.PLATE_INVALID
        return to_z_up(f, self.up), to_z_up(cop, self.up), sign * tz, flags

    def poll(self) -> int:
        samples, stamps = self.pull()
        for sample, t_ns in zip(samples, stamps):
            frame = wire.ForcePlateFrame(seq=self.numbering.next(t_ns), t_ns=t_ns)
            for k, p in enumerate(self.plates):
                force, cop, tz, flags = self.reading(p, sample)
                frame.set_plate(k, force, cop, tz, flags)
            self.port.send(frame)
            self.tally.samples += 1
            self.latency.add(monotonic_ns() - t_ns)
        return len(samples)


class EmgInput(_Input):
    """An EMG stream → ``P/emg``: each chunk's samples, on the plates' clock, in frames of up
    to ``EMG_FRAME_SAMPLES``; a frame goes out when full, where samples are missing by time
    stamp (the next starts at the later seq), and at the end of every chunk."""

    def __init__(self, ports, stream: Stream, wanted: Optional[List[str]]):
        super().__init__(stream, "emg")
        info = stream.info
        self.channels = parse_emg(
            channels_of(info),
            info.channel_format(),
            wanted,
            wire.MAX_EMG_CHANNELS,
            stream=describe(info),
        )
        self.labels: Optional[List[str]] = self.channels.labels
        if any(not label for label in self.labels):
            # Unlabelled channels: frames name none, and genud checks only their count.
            self.labels = None
        elif self.labels != sorted(self.labels):
            log(
                "emg: channels " + ", ".join(self.labels) + " are not in alphabetical order, "
                "the order genud numbers [emg.muscles] in: genud refuses these frames unless "
                "--emg-channels lists them as [emg.muscles] does"
            )
        self.port = ports.publisher(EMG)
        self.frame: Optional[wire.EmgFrame] = None
        self.frames = 0

    def _flush(self) -> None:
        if self.frame is not None and self.frame.sample_count > 0:
            self.port.send(self.frame)
            self.frames += 1
        self.frame = None

    def poll(self) -> int:
        samples, stamps = self.pull()
        for sample, t_ns in zip(samples, stamps):
            seq = self.numbering.next(t_ns)
            if self.frame is not None and (self.frame.is_full() or seq != self.frame.next_seq()):
                self._flush()
            if self.frame is None:
                self.frame = wire.EmgFrame.starting(seq, self.labels, len(self.channels.index))
            self.frame.push(t_ns, self.channels.values(sample))
            self.tally.samples += 1
            self.latency.add(monotonic_ns() - t_ns)
        self._flush()
        return len(samples)

    def summary(self) -> str:
        return super().summary() + f"; {self.frames} P/emg frames"
