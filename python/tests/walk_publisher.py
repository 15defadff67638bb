"""The publisher-restart test's plate publisher: announces a subject, waits until genud
computes for it, then publishes ``examples/publish_plates.py``'s walk in place at 1 kHz.
Prints "walking" when the first frame goes and "mid-stance" 1.3 s in (the right foot's
second stance runs 1.0–1.6 s), then goes on to SECONDS unless killed.

Usage: python walk_publisher.py PREFIX SUBJECT_NAME SECONDS
"""

import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "examples"))

import genu  # noqa: E402
from publish_plates import synthetic  # noqa: E402

PERIOD_NS = 1_000_000


def main() -> int:
    prefix, name, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
    with genu.Session(prefix=prefix, name="py-walker") as session:
        status = session.subscriber(genu.STATUS, history=1)
        subject = genu.Subject.of(name, mass_kg=70.0, height_m=1.75)
        announcer = session.publisher(genu.SUBJECT)
        announcer.send(subject)
        while True:
            st = status.next(10.0)
            if st is None:
                sys.exit("genud never named the session")
            if st.subject_session_id == subject.session_id:
                break
        plates = session.publisher(genu.FORCE_PLATES)
        start_ns = time.monotonic_ns()
        print("walking", flush=True)
        for seq in range(int(seconds * 1000)):
            due_ns = start_ns + seq * PERIOD_NS
            wait_ns = due_ns - time.monotonic_ns()
            if wait_ns > 0:
                session.sleep(wait_ns * 1e-9)
            frame = genu.ForcePlateFrame(seq=seq, t_ns=due_ns)
            for i, (force_n, cop_m, free_moment_nm) in enumerate(synthetic(seq * 1e-3, 70.0)):
                frame.set_plate(i, force_n, cop_m, free_moment_nm)
            plates.send(frame)
            if seq == 1300:
                print("mid-stance", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
