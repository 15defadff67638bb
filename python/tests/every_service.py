"""Test helper for tests/python.rs: a publisher and a subscriber on every genu service.

iceoryx2 refuses to open a service created with other settings, so whichever side creates
the services (this script or the Rust test, one test each), the other side opening them
proves the settings agree. Protocol on stdout/stdin:

1. open every service, print ``ready``;
2. receive one sample of every topic from the Rust side, check its tag field, print one
   JSON line of what arrived;
3. send one sample of every topic back, tags + 100, print ``sent``;
4. close when stdin closes.

A MarkerLayout carries names both ways, so the layout id hash is checked across languages.
"""

import argparse
import json
import sys
import time

import genu

# The field each topic's sample is told apart by, and the value the Rust side sends in it.
TAGS = {
    "force_plates": ("seq", 101),
    "kinematics": ("seq", 102),
    "knee_load": ("seq", 103),
    "steps": ("step_index", 104),
    "status": ("seq", 105),
    "markers": ("seq", 106),
    "track_control": ("seq", 108),
    "subject": ("session_id", 109),
    "emg": ("seq", 110),
    "first_peaks": ("step_index", 111),
}
EMG_LABELS = ["EMG1", "EMG2"]
RUST_MARKER_NAMES = ["RASI", "LASI"]
PYTHON_MARKER_NAMES = ["LTHI", "RKNE", "Subject01:RTOE"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--prefix", required=True)
    ap.add_argument("--timeout", type=float, default=60.0)
    args = ap.parse_args()

    with genu.Session(prefix=args.prefix, name="genu-py-every") as session:
        subscribers = {t.leaf: session.subscriber(t) for t in genu.TOPICS}
        publishers = {t.leaf: session.publisher(t) for t in genu.TOPICS}
        print("ready", flush=True)

        received = {}
        deadline = time.monotonic() + args.timeout
        while len(received) < len(subscribers):
            for leaf, sub in subscribers.items():
                if leaf not in received:
                    value = sub.receive()
                    if value is not None:
                        received[leaf] = value
            missing = [leaf for leaf in subscribers if leaf not in received]
            if not missing:
                break
            if time.monotonic() > deadline:
                print(f"nothing arrived on {missing} within {args.timeout} s", file=sys.stderr)
                return 1
            subscribers[missing[0]].wait(0.05)

        report = {"tags": {}, "problems": []}
        for leaf, (field, value) in TAGS.items():
            got = getattr(received[leaf], field)
            report["tags"][leaf] = got
            if got != value:
                report["problems"].append(f"{leaf}.{field} = {got}, sent {value}")
        layout = received["marker_layout"]
        report["marker_names"] = layout.marker_names()
        report["layout_consistent"] = layout.is_consistent()
        if layout.marker_names() != RUST_MARKER_NAMES or not layout.is_consistent():
            report["problems"].append("marker layout names or id differ")
        print(json.dumps(report), flush=True)

        for t in genu.TOPICS:
            if t.leaf == "marker_layout":
                value = genu.MarkerLayout.from_names(PYTHON_MARKER_NAMES)
            elif t.leaf == "emg":
                # The channels' id is a hash each language computes itself.
                value = genu.EmgFrame.starting(TAGS["emg"][1] + 100, EMG_LABELS)
            else:
                field, tag = TAGS[t.leaf]
                value = t.payload()
                setattr(value, field, tag + 100)
            publishers[t.leaf].send(value)
        print("sent", flush=True)

        # The Rust side reads the samples while this session keeps them alive, then closes
        # stdin; it may leave first or last.
        sys.stdin.read()
    return 0 if not report["problems"] else 1


if __name__ == "__main__":
    sys.exit(main())
