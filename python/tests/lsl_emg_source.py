"""The EMG test's amplifier: an LSL outlet of type ``EMG`` with channels ``Trig``, ``EMG2``
and ``EMG1`` (float32, 1 kHz), which waits for a consumer, then sends SAMPLES samples in
chunks of 20 in real time, sample k being (0, -k, k) with LSL time stamp start + k ms.

Usage: python lsl_emg_source.py SOURCE_ID SAMPLES
Prints "sent N" when done and keeps the outlet until stdin closes.
"""

import sys
import time

import pylsl


def main() -> int:
    source_id, samples = sys.argv[1], int(sys.argv[2])
    info = pylsl.StreamInfo("genu-test-emg", "EMG", 3, 1000.0, pylsl.cf_float32, source_id)
    channels = info.desc().append_child("channels")
    for label in ("Trig", "EMG2", "EMG1"):
        ch = channels.append_child("channel")
        ch.append_child_value("label", label)
        ch.append_child_value("unit", "microvolts")
        ch.append_child_value("type", "EMG")
    outlet = pylsl.StreamOutlet(info, chunk_size=20)
    if not outlet.wait_for_consumers(60.0):
        print("no consumer within 60 s", file=sys.stderr)
        return 1
    time.sleep(0.5)
    start = pylsl.local_clock()
    for k0 in range(0, samples, 20):
        ks = range(k0, min(k0 + 20, samples))
        due = start + ks[-1] * 1e-3
        wait = due - pylsl.local_clock()
        if wait > 0:
            time.sleep(wait)
        outlet.push_chunk([[0.0, -float(k), float(k)] for k in ks], [start + k * 1e-3 for k in ks])
    print(f"sent {samples}", flush=True)
    sys.stdin.read()
    return 0


if __name__ == "__main__":
    sys.exit(main())
