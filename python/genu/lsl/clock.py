"""LSL time stamps onto CLOCK_MONOTONIC, genu's clock, and what that mapping costs.

An LSL time stamp is on the sender's ``lsl_local_clock``; an inlet's ``time_correction()``
is the offset that puts it on the receiver's. liblsl's local clock is C++'s steady_clock,
which on Linux is CLOCK_MONOTONIC, so on one machine the two differ by nothing but the
reading; ``local_minus_monotonic_s`` measures that rather than assuming it. Across machines
the correction carries the clock offset and its network jitter, which is why it is sampled
all along and reported.
"""

from __future__ import annotations

import math
import time
from typing import List

import pylsl


def local_minus_monotonic_s(reads: int = 50) -> float:
    """``lsl_local_clock() − CLOCK_MONOTONIC``, s: of several bracketed reads, the one with
    the tightest bracket (the least disturbed by preemption)."""
    best = None
    for _ in range(reads):
        a = time.monotonic()
        lsl = pylsl.local_clock()
        b = time.monotonic()
        width = b - a
        if best is None or width < best[0]:
            best = (width, lsl - 0.5 * (a + b))
    return best[1]


class StreamClock:
    """One inlet's mapping: ``t_ns(stamp)`` = (stamp + correction − local offset) in ns.

    The local offset is the bridge's, measured once and shared by all its inputs: two
    measurements differ by tens of ns, and a pose and a plate frame with the same LSL stamp
    must land on the same ns, or genud pairs the plate with the pose before it on some
    starts and not on others."""

    REFRESH_S = 2.0

    def __init__(self, inlet: "pylsl.StreamInlet", name: str, local_offset_s: float):
        self.name = name
        self._inlet = inlet
        self.local_offset_s = local_offset_s
        self.corrections: List[float] = []
        self.correction_s = 0.0
        self._next_refresh = 0.0
        self.refresh(force=True)

    def refresh(self, force: bool = False) -> None:
        """Samples the inlet's time correction every ``REFRESH_S``. liblsl estimates it in
        the background; asking never waits, so a source that is slow to answer (or gone)
        holds up neither the other inputs nor a SIGTERM."""
        now = time.monotonic()
        if not force and now < self._next_refresh:
            return
        self._next_refresh = now + self.REFRESH_S
        try:
            c = self._inlet.time_correction(timeout=0.0)
        except (pylsl.util.TimeoutError, pylsl.util.LostError):
            return
        if math.isfinite(c):
            self.correction_s = c
            self.corrections.append(c)

    def t_ns(self, stamp_s: float) -> int:
        """CLOCK_MONOTONIC ns of an LSL time stamp."""
        return int(round((stamp_s + self.correction_s - self.local_offset_s) * 1e9))

    def report(self) -> str:
        """The mapping's offset and jitter, for one log line."""
        c = self.corrections
        if not c:
            return f"{self.name}: no time correction from the source yet"
        mean = sum(c) / len(c)
        spread = max(c) - min(c)
        return (
            f"{self.name}: LSL clock − CLOCK_MONOTONIC {self.local_offset_s * 1e6:+.1f} µs; "
            f"source → local correction {mean * 1e6:+.1f} µs (jitter {spread * 1e6:.1f} µs "
            f"peak to peak over {len(c)} samples)"
        )


class LatencyTally:
    """Latencies in 10 µs bins up to 10 s: bounded memory over a session of any length."""

    BIN_NS = 10_000
    BINS = 1_000_000

    def __init__(self):
        self.counts = {}
        self.n = 0
        self.max_ns = 0

    def add(self, ns: int) -> None:
        b = min(max(ns, 0) // self.BIN_NS, self.BINS)
        self.counts[b] = self.counts.get(b, 0) + 1
        self.n += 1
        self.max_ns = max(self.max_ns, ns)

    def quantile_us(self, q: float) -> float:
        """The upper edge of the bin holding quantile ``q``, µs."""
        target = q * self.n
        seen = 0
        for b in sorted(self.counts):
            seen += self.counts[b]
            if seen >= target:
                return (b + 1) * self.BIN_NS / 1e3
        return self.max_ns / 1e3

    def summary(self) -> str:
        """'p50 … µs, p99 … µs, max … µs over N', or 'none' before the first."""
        if self.n == 0:
            return "none"
        return (
            f"p50 {self.quantile_us(0.5):.0f} µs, p99 {self.quantile_us(0.99):.0f} µs, "
            f"max {self.max_ns / 1e3:.0f} µs over {self.n}"
        )
