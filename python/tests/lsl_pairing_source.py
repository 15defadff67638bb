"""The pairing test's source: a Mocap stream (100 Hz, marker A) and a Force stream (1 kHz)
from one clock, every marker sample stamped exactly as the plate sample of the same
instant (stamp = start + k ms for both), so a bridge must give the two the same
CLOCK_MONOTONIC ns. Waits for both consumers, sends 0.5 s in real time, then ends.

Usage: python lsl_pairing_source.py SOURCE_ID_PREFIX
"""

import sys
import time

import pylsl


def outlet(name, kind, labels, rate, source_id):
    info = pylsl.StreamInfo(name, kind, len(labels), rate, pylsl.cf_double64, source_id)
    chans = info.desc().append_child("channels")
    for label, unit in labels:
        c = chans.append_child("channel")
        c.append_child_value("label", label)
        c.append_child_value("unit", unit)
    return pylsl.StreamOutlet(info)


def main() -> int:
    prefix = sys.argv[1]
    m = outlet("pair-mocap", "Mocap", [(f"A_{a}", "meters") for a in "XYZ"], 100, f"{prefix}:mocap")
    plate = [(f"F{a}1", "N") for a in "xyz"] + [(f"COP{a}1", "m") for a in "xy"] + [("Tz1", "N*m")]
    f = outlet("pair-force", "Force", plate, 1000, f"{prefix}:force")
    if not (m.wait_for_consumers(30.0) and f.wait_for_consumers(30.0)):
        print("the bridge never connected", file=sys.stderr)
        return 1
    time.sleep(0.3)
    start = pylsl.local_clock()
    for ms in range(0, 500, 10):
        wait = start + ms * 1e-3 - pylsl.local_clock()
        if wait > 0:
            time.sleep(wait)
        # The same expression for both streams: equal instants are equal doubles.
        m.push_sample([0.1, 0.2, 0.3], start + ms * 1e-3)
        f.push_chunk([[0.0, 0.0, -700.0, 0.2, 0.3, 0.0]] * 10, [start + k * 1e-3 for k in range(ms, ms + 10)])
    time.sleep(0.5)
    return 0


if __name__ == "__main__":
    sys.exit(main())
