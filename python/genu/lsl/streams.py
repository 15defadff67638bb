"""Finding LSL streams and reading their metadata: the part of the bridges that talks to
liblsl's resolver and stream descriptions, kept apart from what the bridges do with them."""

from __future__ import annotations

import socket
import sys
import time
from typing import List

import pylsl

from .channels import Channel, ChannelError


def log(line: str) -> None:
    """One line on stderr, as genu's Rust commands write theirs."""
    print(f"lsl: {line}", file=sys.stderr, flush=True)


def matches(info: "pylsl.StreamInfo", query: str) -> bool:
    """``query`` is ``name=…``, ``type=…``, ``source_id=…`` or a bare stream name; values
    compare case-insensitively (the apps spell the XDF type ``MoCap`` as ``Mocap``)."""
    key, _, value = query.partition("=")
    if not _:
        key, value = "name", query
    have = {
        "name": info.name(),
        "type": info.type(),
        "source_id": info.source_id(),
    }.get(key.strip())
    if have is None:
        raise ValueError(f"stream query {query!r}: use name=, type= or source_id=")
    return have.lower() == value.strip().lower()


def channels_of(info: "pylsl.StreamInfo") -> List[Channel]:
    """Each channel's declared metadata (``desc/channels/channel``), in order. A stream that
    describes no channels gets empty labels; one whose description lists another number of
    channels than it carries is refused, since which listed channel is which value is then a
    guess."""
    out = []
    ch = info.desc().child("channels").child("channel")
    while not ch.empty():
        out.append(
            Channel(
                label=ch.child_value("label"),
                type=ch.child_value("type"),
                unit=ch.child_value("unit"),
                marker=ch.child_value("marker"),
                object=ch.child_value("object"),
            )
        )
        ch = ch.next_sibling("channel")
    if not out:
        return [Channel(label="") for _ in range(info.channel_count())]
    if len(out) != info.channel_count():
        raise ChannelError(
            f"{describe(info)}: its description lists {len(out)} channels but the stream "
            f"carries {info.channel_count()}: make the source's channel description "
            f"(desc/channels) list exactly one entry per channel"
        )
    return out


def acquisition(info: "pylsl.StreamInfo", key: str) -> str:
    """``desc/acquisition/<key>``, empty when absent."""
    return info.desc().child("acquisition").child_value(key)


def is_local(info: "pylsl.StreamInfo") -> bool:
    """Whether the stream comes from this machine, where its clock is ours."""
    return info.hostname() == socket.gethostname()


# liblsl's channel formats by number (lsl_channel_format_t).
FORMATS = {1: "float32", 2: "double64", 3: "string", 4: "int32", 5: "int16", 6: "int8", 7: "int64"}


def describe(info: "pylsl.StreamInfo") -> str:
    rate = info.nominal_srate()
    fmt = FORMATS.get(info.channel_format(), "undefined format")
    return (
        f"{info.name()!r} (type {info.type()}, {info.channel_count()} {fmt} channels, "
        f"{'irregular' if rate == 0 else f'{rate:g} Hz'}, source {info.source_id()!r} "
        f"on {info.hostname()})"
    )


def estimate_rate_hz(t_ns: List[int]) -> float:
    """A stream's rate from its first time stamps: the median period, rounded to whole Hz
    (every mocap and plate rate is one)."""
    periods = sorted(b - a for a, b in zip(t_ns, t_ns[1:]) if b > a)
    if not periods:
        return 0.0
    return float(round(1e9 / periods[len(periods) // 2]))


def monotonic_ns() -> int:
    """CLOCK_MONOTONIC, ns (Python's monotonic clock on Linux)."""
    return time.monotonic_ns()
