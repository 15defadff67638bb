"""The source-life test's mocap and force sources, one life scripted in time:

1. a Mocap stream genu cannot read (marker B has no Z channel) for 3 s, then gone;
2. three runs of a readable Mocap stream (100 Hz) and Force stream (500 Hz) on the same
   source ids, each waiting for its consumer, then 1 s of samples in real time, then gone
   for PAUSE_S: float32, float32 again (a pause), then double64 (a new format).

Usage: python lsl_source_life.py SOURCE_ID_PREFIX PAUSE_S
Prints one JSON line: the samples sent per run. Exits 1 if the bridge never connects to a run.
"""

import json
import sys
import time

import pylsl

MARKER_HZ, FORCE_HZ = 100, 500
FORMATS = {"float32": pylsl.cf_float32, "double64": pylsl.cf_double64}


def describe(info, channels):
    chans = info.desc().append_child("channels")
    for label, unit, kind in channels:
        c = chans.append_child("channel")
        c.append_child_value("label", label)
        c.append_child_value("unit", unit)
        c.append_child_value("type", kind)


def mocap(source_id, fmt, readable=True):
    channels = [(f"{m}_{a}", "meters", f"Position{a}") for m in "AB" for a in "XYZ"]
    if not readable:
        channels = channels[:-1]
    info = pylsl.StreamInfo("life-mocap", "Mocap", len(channels), MARKER_HZ, FORMATS[fmt], source_id)
    describe(info, channels)
    return pylsl.StreamOutlet(info)


def forces(source_id, fmt):
    channels = [(f"F{a}1", "N", "Force") for a in "xyz"]
    channels += [(f"COP{a}1", "m", "Position") for a in "xy"] + [("Tz1", "N*m", "Moment")]
    info = pylsl.StreamInfo("life-force", "Force", len(channels), FORCE_HZ, FORMATS[fmt], source_id)
    describe(info, channels)
    return pylsl.StreamOutlet(info)


def play(marker_out, force_out, seconds):
    """Real-time samples, 10 ms chunks; marker A at (0.1, 0.2, 0.3) m, B at (0.4, 0.5, 0.6)
    m, plate 1 loaded with 700 N onto the plate at COP (0.2, 0.3) m."""
    start = pylsl.local_clock()
    for tick in range(int(seconds * 100)):
        due = start + tick * 0.01
        wait = due - pylsl.local_clock()
        if wait > 0:
            time.sleep(wait)
        marker_out.push_sample([0.1, 0.2, 0.3, 0.4, 0.5, 0.6], due)
        per = FORCE_HZ // 100
        force_out.push_chunk(
            [[0.0, 0.0, -700.0, 0.2, 0.3, 0.0]] * per,
            [due + k / FORCE_HZ for k in range(per)],
        )
    return int(seconds * MARKER_HZ), int(seconds * FORCE_HZ)


def main() -> int:
    prefix, pause_s = sys.argv[1], float(sys.argv[2])
    bad = mocap(f"{prefix}:mocap", "float32", readable=False)
    time.sleep(3.0)
    del bad
    time.sleep(1.0)
    runs = []
    for fmt in ("float32", "float32", "double64"):
        m, f = mocap(f"{prefix}:mocap", fmt), forces(f"{prefix}:force", fmt)
        if not (m.wait_for_consumers(30.0) and f.wait_for_consumers(30.0)):
            print(f"the bridge never connected to the {fmt} run {len(runs) + 1}", file=sys.stderr)
            return 1
        # The consumer is registered; give its data connection a moment, as the EMG test does.
        time.sleep(0.3)
        markers, plates = play(m, f, 1.0)
        runs.append({"format": fmt, "markers": markers, "plates": plates})
        # Time for the last chunk to leave before the outlets go.
        time.sleep(0.5)
        del m, f
        time.sleep(pause_s)
    print(json.dumps(runs), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
