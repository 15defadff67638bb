"""Each stream ``genu lsl in`` wants, through its source's life: waited for, opened, refused,
read, paused, gone and replaced.

Nothing here blocks: streams are found by liblsl's continuous resolver in the background,
an inlet's description is asked for without waiting, and every call returns within
milliseconds, so one slow or vanished source holds up neither the other inputs nor a
SIGTERM. A stream is known by its LSL uid, which a restarted outlet never keeps: a stream
refused once, or one that stopped answering, is never opened again, while a restart of the
same source (the same ``source_id``, perhaps another format) is a new uid, found and opened
as soon as the old inlet has gone silent.
"""

from __future__ import annotations

import time
from typing import Callable, Dict, Optional

import pylsl

from .channels import ChannelError
from .streams import describe, log, matches

# How long a stream may take to send its description before it counts as gone.
OPEN_TIMEOUT_S = 10.0
# The resolver forgets a stream not heard of for this long.
FORGET_S = 5.0


# Every resolver made in this process. liblsl's resolver takes up to a second to wind down
# when destroyed (it finishes its wave of queries), so a bridge that stops on SIGINT or SIGTERM
# keeps them alive here and exits without destroying them (``genu.lsl.__main__``): nothing of
# a resolver outlives the process.
LIVE_RESOLVERS: list = []


class Resolver:
    """Every LSL stream on the network, resolved continuously in the background."""

    def __init__(self):
        self._resolver = pylsl.ContinuousResolver(forget_after=FORGET_S)
        LIVE_RESOLVERS.append(self._resolver)

    def find(self, query: str, skip) -> Optional["pylsl.StreamInfo"]:
        """The first stream ``query`` picks whose uid is not in ``skip``, or None."""
        for info in self._resolver.results():
            if matches(info, query) and info.uid() not in skip:
                return info
        return None


class Ports:
    """One publisher per topic for the bridge's life: a source re-opened on a new inlet
    keeps publishing through the same port, so genud sees one publisher, not a restart."""

    def __init__(self, session):
        self._session = session
        self._publishers: Dict[str, object] = {}

    def publisher(self, topic):
        if topic.leaf not in self._publishers:
            self._publishers[topic.leaf] = self._session.publisher(topic)
        return self._publishers[topic.leaf]


class _Opening:
    """An inlet on a found stream whose full description has not come yet."""

    def __init__(self, info: "pylsl.StreamInfo"):
        self.uid = info.uid()
        self.found = info
        # recover: liblsl reconnects the inlet itself when a source restarts in its format.
        self.inlet = pylsl.StreamInlet(info, max_buflen=30, recover=True)
        self.deadline = time.monotonic() + OPEN_TIMEOUT_S

    def description(self) -> Optional["pylsl.StreamInfo"]:
        """The full description once it came, None until then; raises ``TimeoutError`` (or
        ``LostError``) once the source is taken for gone."""
        try:
            return self.inlet.info(timeout=0.0)
        except pylsl.util.TimeoutError:
            if time.monotonic() > self.deadline:
                raise
            return None


class Source:
    """One wanted stream (``what``: markers, forces or emg) for the bridge's life.

    ``build(inlet, info, carried)`` makes the input, raising ``ChannelError`` for a stream
    genu cannot read; ``carried`` is what the previous input of this source counted (its
    seq numbering above all), so a re-opened source's seq runs on."""

    def __init__(self, what: str, query: str, build: Callable, resolver: Resolver):
        self.what = what
        self.query = query
        self.build = build
        self.resolver = resolver
        self.input = None
        self._opening: Optional[_Opening] = None
        # uids never to open again: refused, or gone while opening; and the one being read.
        self._skip = set()
        log(f"{what}: waiting for an LSL stream {query}")

    def poll(self) -> int:
        """Reads what came; looks for the stream, or its replacement once it went silent."""
        n = self.input.poll() if self.input is not None else 0
        if self._opening is None and (self.input is None or self.input.silent):
            info = self.resolver.find(self.query, self._skip)
            if info is not None:
                self._opening = _Opening(info)
        if self._opening is not None:
            self._advance()
        return n

    def _advance(self) -> None:
        opening = self._opening
        try:
            full = opening.description()
        except (pylsl.util.TimeoutError, pylsl.util.LostError):
            log(
                f"{self.what}: {describe(opening.found)} did not send its description within "
                f"{OPEN_TIMEOUT_S:g} s (gone?); waiting for an LSL stream {self.query}"
            )
            self._skip.add(opening.uid)
            self._opening = None
            return
        if full is None:
            return
        self._opening = None
        self._skip.add(opening.uid)
        if self.input is not None and not self.input.silent:
            # The old inlet recovered by itself (the source came back in its format).
            return
        carried = self.input.tally if self.input is not None else None
        try:
            new = self.build(opening.inlet, full, carried)
        except ChannelError as e:
            # Said once per stream: its uid is never opened again. A corrected source is a
            # new stream, and is read as soon as it appears.
            log(f"{self.what}: {e}")
            return
        verb = "re-opened on" if self.input is not None else "reading"
        self.input = new
        log(f"{self.what}: {verb} {describe(full)}")

    def summary(self) -> str:
        if self.input is None:
            return f"{self.what}: no stream read"
        return self.input.summary()
