"""``python -m genu.lsl in|out|play``: the command line of genu's LSL bridges (also
``genu lsl …``). Each runs until SIGINT or SIGTERM and then prints what it did."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time

# Until a session captures SIGINT, Ctrl-C ends the bridge quietly, not with a traceback.
signal.signal(signal.SIGINT, signal.SIG_DFL)

from ..errors import GenuError, Interrupted
from ..ports import DEFAULT_PREFIX, Session

# Imported before any session exists: loading liblsl takes about a second, and a signal in
# that time should end the bridge at once (SIGINT's and SIGTERM's default), not be captured
# and acted on only after it.
from .bridge_in import EmgInput, ForceInput, MarkerInput, Stream
from .bridge_out import KneeLoadOutput
from .clock import local_minus_monotonic_s
from .play import Player
from .sources import Ports, Resolver, Source
from .streams import log


def _origin(text: str):
    try:
        k, _, xyz = text.partition(":")
        x, y, z = (float(v) for v in xyz.split(","))
        return int(k), (x, y, z)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--plate-origin {text!r}: write PLATE:X,Y,Z, e.g. 1:0.2,0.3,-0.04 (m)"
        ) from None


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="genu lsl", description=__doc__)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--prefix", default=DEFAULT_PREFIX, help="genu domain prefix")
    sub = p.add_subparsers(dest="command", required=True)
    i = sub.add_parser("in", parents=[common], help="LSL mocap, force and EMG streams → P/markers, P/force_plates, P/emg")
    i.add_argument("--markers", default="type=Mocap", metavar="QUERY",
                   help="the marker stream: name=…, type=…, source_id=… or a name; 'none' for no markers")
    i.add_argument("--forces", default="type=Force", metavar="QUERY",
                   help="the force stream, as --markers; 'none' for no plates")
    i.add_argument("--emg", default="none", metavar="QUERY",
                   help="the EMG stream (float32 or double64 channels), as --markers, e.g. type=EMG; "
                        "default none")
    i.add_argument("--emg-channels", type=lambda t: [c for c in t.split(",") if c], metavar="A,B,…",
                   help="the EMG channels to publish, by label, in genud's [emg.muscles] (alphabetical) "
                        "order (default: every channel in the stream's order)")
    i.add_argument("--up", choices=("z", "y"), default="z",
                   help="the lab's up axis in the streams (y: Motive's default); genu's lab is Z up")
    i.add_argument("--marker-unit", metavar="UNIT",
                   help="unit of marker channels that declare none (mm, cm, m)")
    i.add_argument("--force-on", choices=("plate", "body"),
                   help="whom the streamed force acts on (default: as the stream declares, else plate)")
    i.add_argument("--plate-origin", type=_origin, action="append", default=[], metavar="K:X,Y,Z",
                   help="for plates streamed as force and moment: the point, m in the lab, the moments are about")
    i.add_argument("--surface-z-m", type=float, default=0.0,
                   help="height of the plate surfaces in the lab, m (default 0: flush with the floor)")
    o = sub.add_parser("out", parents=[common], help="P/knee_load and P/steps → LSL KneeLoad and KneeSteps")
    o.add_argument("--rate", type=float, default=0.0,
                   help="KneeLoad's nominal rate, Hz (default: learnt from the first frames)")
    pl = sub.add_parser("play", parents=[common], help="a replay's P/markers and P/force_plates → LSL Mocap and Force, in real time")
    pl.add_argument("--consumers-timeout", type=float, default=60.0, metavar="S",
                    help="how long to wait for a consumer of each outlet before playing")
    return p


def _builders(a, ports, offset_s: float) -> dict:
    """Per wanted stream, how to make its input from an opened inlet."""
    def stream(inlet, info, carried):
        return Stream(inlet, info, offset_s, carried)

    return {
        "markers": lambda *s: MarkerInput(ports, stream(*s), a.up, a.marker_unit),
        "forces": lambda *s: ForceInput(
            ports, stream(*s), a.up, a.force_on, dict(a.plate_origin), a.surface_z_m
        ),
        "emg": lambda *s: EmgInput(ports, stream(*s), a.emg_channels),
    }


def _run_in(session: Session, a) -> list:
    # One offset for every input: plates and poses with the same LSL stamp get the same ns.
    offset_s = local_minus_monotonic_s()
    log(f"in: LSL clock − CLOCK_MONOTONIC {offset_s * 1e6:+.1f} µs, shared by every input")
    builders = _builders(a, Ports(session), offset_s)
    resolver = Resolver()
    wanted = {"markers": a.markers, "forces": a.forces, "emg": a.emg}
    sources = [
        Source(what, query, builders[what], resolver)
        for what, query in wanted.items()
        if query != "none"
    ]
    while not session.interrupted():
        if sum(s.poll() for s in sources) == 0:
            time.sleep(0.0005)
    return sources


def main(argv=None) -> int:
    parser = _parser()
    a = parser.parse_args(argv)
    if a.command == "in" and a.markers == a.forces == a.emg == "none":
        parser.error(
            "in: --markers, --forces and --emg are all 'none', so there is nothing to bridge; "
            "name at least one stream (e.g. --forces type=Force)"
        )
    try:
        with Session(prefix=a.prefix, name=f"genu-lsl-{a.command}") as session:
            parts = []
            try:
                if a.command == "in":
                    parts = _run_in(session, a)
                elif a.command == "out":
                    out = KneeLoadOutput(session, rate_hz=a.rate)
                    parts = [out]
                    log(f"out: P/knee_load and P/steps of {a.prefix} → LSL")
                    while not session.interrupted():
                        out.poll()
                else:
                    player = Player(session)
                    parts = [player]
                    log(f"play: collecting P/markers and P/force_plates of {a.prefix}")
                    if player.collect():
                        player.play(a.consumers_timeout)
            except Interrupted:
                pass
            for part in parts:
                log(part.summary())
                clock = getattr(getattr(part, "input", part), "clock", None)
                if clock is not None:
                    log(clock.report())
    except GenuError as e:
        log(str(e))
        return 1
    return 0


def _exit(code: int) -> None:
    """Ends the process once its session has closed (the domain's files are gone by then),
    without the interpreter's teardown, in which liblsl's resolvers would take up to a second
    to wind down (``sources.LIVE_RESOLVERS``) after a SIGINT or SIGTERM."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    _exit(main())
