//! Input built in the test process itself, for the fault tests: a subject walking in place
//! on two plates ([`WalkInPlace`]), the publisher that sends it into genud ([`Crafter`], the
//! same `Session`/`Outbox` ports every genu process uses), and an in-process subscriber that
//! keeps every knee-load frame whole with the time it arrived ([`Tap`]), for measurements the
//! recorder's CSV cannot make (it has no `t_publish_ns` column and prints rounded numbers).
//!
//! The walk is deliberately plain, so that what a test corrupts is the only thing wrong:
//! exact 1 kHz plate and 100 Hz kinematics clocks, a static upright pose, and per leg a
//! double-hump vertical force over a 600 ms stance in a 1 s cycle (legs half a cycle apart),
//! with the COP rolling heel to toe 2 cm medial of the ankle.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;

use genu_schemas::clock::monotonic_ns;
use genu_schemas::ports::{Outbox, Session};
use genu_schemas::services::Topic;
use genu_schemas::{
    ForcePlateFrame, KinematicsFrame, KneeLoadFrame, Leg, SEGMENT_COUNT, Segment, SegmentPose,
    StepEvent,
};

/// Plate period, ns (1 kHz).
pub const PLATE_PERIOD_NS: u64 = 1_000_000;
/// Plate frames per kinematics frame (100 Hz kinematics).
pub const PLATES_PER_POSE: u64 = 10;
/// Gait cycle, ns. Each leg's stance starts at its offset into the cycle.
pub const CYCLE_NS: u64 = 1_000_000_000;
/// Stance duration, ns: 0.6 of the cycle leaves two 100 ms double supports.
pub const STANCE_NS: u64 = 600_000_000;
/// The left leg's stance starts this far into the cycle; the right one's at 0.
pub const LEFT_OFFSET_NS: u64 = 500_000_000;

/// Rotation of every segment of an upright subject facing lab +X, column-major: segment
/// x = lab X (anterior), y = lab Z (superior), z = −lab Y (the subject's right).
const UPRIGHT: [f64; 9] = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0];
/// Segment origins (proximal joint centres), index = `Segment::index()`: hips 0.9 m up and
/// ±0.1 m to the side, knees at 0.5 m, ankles at 0.08 m. Right is −Y.
const ORIGINS: [[f64; 3]; SEGMENT_COUNT] = [
    [0.0, 0.0, 0.9],
    [0.0, -0.1, 0.9],
    [0.0, -0.1, 0.5],
    [0.0, -0.1, 0.08],
    [0.0, 0.1, 0.9],
    [0.0, 0.1, 0.5],
    [0.0, 0.1, 0.08],
];

/// A subject walking in place: the clean streams the fault tests corrupt.
#[derive(Debug, Clone, Copy)]
pub struct WalkInPlace {
    /// Body weight, N (genud's default subject: 75 kg).
    pub body_weight_n: f64,
}

impl Default for WalkInPlace {
    fn default() -> Self {
        WalkInPlace {
            body_weight_n: 75.0 * 9.81,
        }
    }
}

impl WalkInPlace {
    /// Stance progress 0..1 of `leg` at stream time `t_ns`, or `None` in swing.
    pub fn stance_progress(leg: Leg, t_ns: u64) -> Option<f64> {
        let offset = match leg {
            Leg::Right => 0,
            Leg::Left => LEFT_OFFSET_NS,
        };
        let phase = (t_ns + CYCLE_NS - offset) % CYCLE_NS;
        (phase < STANCE_NS).then(|| phase as f64 / STANCE_NS as f64)
    }

    /// The plate frame at stream time `t_ns` (plate 0 under the right foot, plate 1 under
    /// the left). `seq` and `t_ns` are left 0 for the caller to stamp.
    pub fn plates(&self, t_ns: u64) -> ForcePlateFrame {
        let mut f = ForcePlateFrame {
            plate_count: 2,
            ..Default::default()
        };
        for leg in Leg::BOTH {
            let Some(p) = Self::stance_progress(leg, t_ns) else {
                continue;
            };
            let pi = std::f64::consts::PI;
            let bw = self.body_weight_n;
            // Peaks of 1.1 BW at 20 % and 80 % of stance over a 0.8 BW valley.
            let fz = bw * (1.208 * (pi * p).sin() + 0.408 * (3.0 * pi * p).sin());
            // Medial is towards the midline: +Y for the right foot (at −Y), −Y for the left.
            let medial = leg.side_sign();
            let ankle_y = ORIGINS[Segment::of_leg(leg)[2].index()][1];
            let r = &mut f.plates[leg.index()];
            r.force_n = [
                -0.15 * bw * (2.0 * pi * p).sin(),
                medial * 0.04 * bw * (pi * p).sin(),
                fz,
            ];
            r.cop_m = [-0.06 + 0.20 * p, ankle_y + medial * 0.02, 0.0];
            r.free_moment_nm = 3.0 * (pi * p).sin();
        }
        f
    }

    /// The kinematics frame: every segment valid, upright. `seq` and `t_ns` are left 0.
    pub fn kinematics(&self) -> KinematicsFrame {
        let mut f = KinematicsFrame {
            valid_mask: (1 << SEGMENT_COUNT) - 1,
            ..Default::default()
        };
        for (s, o) in f.segments.iter_mut().zip(ORIGINS) {
            *s = SegmentPose {
                origin_m: o,
                rotation: UPRIGHT,
            };
        }
        f
    }
}

/// A plate and kinematics publisher in the test process, in its own node.
pub struct Crafter {
    pub session: Session,
    plates: Outbox<ForcePlateFrame>,
    kinematics: Outbox<KinematicsFrame>,
}

impl Crafter {
    pub fn open(prefix: &str, name: &str) -> Crafter {
        let session = Session::open(prefix, name).unwrap();
        let plates = session.outbox::<ForcePlateFrame>().unwrap();
        let kinematics = session.outbox::<KinematicsFrame>().unwrap();
        Crafter {
            session,
            plates,
            kinematics,
        }
    }

    pub fn plate(&self, f: ForcePlateFrame) {
        self.plates.send(f).unwrap();
    }

    pub fn pose(&self, f: KinematicsFrame) {
        self.kinematics.send(f).unwrap();
    }
}

/// A knee-load frame as the tap received it.
#[derive(Debug, Clone, Copy)]
pub struct Tapped {
    pub frame: KneeLoadFrame,
    /// CLOCK_MONOTONIC when the tap took it off its queue, ns.
    pub t_received_ns: u64,
}

/// What a tap saw.
pub struct TapLog {
    pub frames: Vec<Tapped>,
    pub steps: Vec<StepEvent>,
}

/// An in-process subscriber to P/knee_load and P/steps on its own thread (iceoryx2 ports are
/// not `Send`, so the thread opens its own session), with a recorder's deep queue.
pub struct Tap {
    stop: Arc<AtomicBool>,
    received: Arc<AtomicU64>,
    handle: Option<JoinHandle<TapLog>>,
}

impl Tap {
    /// Subscribes and returns once the subscriptions exist.
    pub fn start(prefix: &str) -> Tap {
        Tap::spawn(prefix, true)
    }

    /// A tap that only counts frames (for pacing a publisher by genud's progress).
    pub fn counting(prefix: &str) -> Tap {
        Tap::spawn(prefix, false)
    }

    fn spawn(prefix: &str, keep: bool) -> Tap {
        let stop = Arc::new(AtomicBool::new(false));
        let received = Arc::new(AtomicU64::new(0));
        let (ready_tx, ready_rx) = mpsc::channel();
        let prefix = prefix.to_string();
        let stop_flag = Arc::clone(&stop);
        let count = Arc::clone(&received);
        let handle = std::thread::spawn(move || {
            let session = Session::open(&prefix, "tap").unwrap();
            let frames = session
                .inbox::<KneeLoadFrame>(Topic::KneeLoad.qos().max_buffer, 0)
                .unwrap();
            let steps = session
                .inbox::<StepEvent>(Topic::Steps.qos().max_buffer, 0)
                .unwrap();
            ready_tx.send(()).unwrap();
            let mut log = TapLog {
                frames: Vec::with_capacity(if keep { 1 << 16 } else { 0 }),
                steps: Vec::new(),
            };
            // One more drain after the stop request, so frames published before it are kept.
            let mut last_round = false;
            loop {
                while let Some(frame) = frames.try_next().unwrap() {
                    count.fetch_add(1, Ordering::Relaxed);
                    if keep {
                        log.frames.push(Tapped {
                            frame,
                            t_received_ns: monotonic_ns(),
                        });
                    }
                }
                while let Some(s) = steps.try_next().unwrap() {
                    log.steps.push(s);
                }
                if last_round {
                    return log;
                }
                last_round = stop_flag.load(Ordering::Relaxed);
                let _ = frames.wait(Duration::from_millis(10));
            }
        });
        ready_rx
            .recv_timeout(Duration::from_secs(20))
            .expect("the tap never subscribed");
        Tap {
            stop,
            received,
            handle: Some(handle),
        }
    }

    /// Knee-load frames received so far.
    pub fn received(&self) -> u64 {
        self.received.load(Ordering::Relaxed)
    }

    /// Stops the tap and returns everything it received.
    pub fn finish(mut self) -> TapLog {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.take().unwrap().join().unwrap()
    }
}

impl Drop for Tap {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
