//! An overground walkway with three plates, through the pipeline with `auto` mapping: the
//! synthetic gait, moved forward at its walking speed so the stance foot stands still in the
//! lab, with its first three foot strikes put on three plates in the order a walkway gave
//! (the second plate, then the first in double support with it, then the third). Each
//! strike must give one step, of the foot that struck, as long as its stance.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use genu_client::formats::stream::TrialSample;
use genu_client::offline::synthetic::{SyntheticConfig, SyntheticGait};
use genu_daemon::config::Config;
use genu_daemon::pipeline::Pipeline;
use genu_schemas::{ForcePlateFrame, Leg, PlateReading, StepEvent, flags};

/// Plate index of the first, second and third foot strike.
const STRIKE_PLATES: [usize; 3] = [1, 0, 2];
/// A belt carries a foot above this (the generator's swing noise is a few N).
const LOADED_N: f64 = 50.0;

/// The treadmill walk as overground: everything moves forward by speed × time.
struct Overground {
    speed_m_s: f64,
    t0_ns: Option<u64>,
    /// Per belt (0 right, 1 left): the plate its current loading is on, if any.
    on_plate: [Option<usize>; 2],
    strikes: usize,
    /// Per belt: seen unloaded, so its next loading begins with a foot strike (the
    /// generator starts mid-gait, one foot already down).
    seen_unloaded: [bool; 2],
    /// (leg, plate, loaded from, loaded until) of each strike put on a plate, in order.
    struck: Vec<(Leg, usize, u64, u64)>,
}

impl Overground {
    fn forward_m(&mut self, t_ns: u64) -> f64 {
        let t0 = *self.t0_ns.get_or_insert(t_ns);
        self.speed_m_s * (t_ns.saturating_sub(t0) as f64 * 1e-9)
    }

    fn plates(&mut self, f: &ForcePlateFrame) -> ForcePlateFrame {
        let dx = self.forward_m(f.t_ns);
        let mut out = ForcePlateFrame {
            seq: f.seq,
            t_ns: f.t_ns,
            plate_count: 3,
            ..Default::default()
        };
        for belt in 0..2 {
            let r = f.plates[belt];
            let loaded = r.force_n[2] > LOADED_N;
            if !loaded {
                self.seen_unloaded[belt] = true;
            }
            match (loaded, self.on_plate[belt]) {
                (true, None) if !self.seen_unloaded[belt] => {
                    self.on_plate[belt] = Some(usize::MAX);
                }
                (true, None) => {
                    let plate = STRIKE_PLATES.get(self.strikes).copied();
                    self.strikes += 1;
                    if let Some(p) = plate {
                        let leg = if belt == 0 { Leg::Right } else { Leg::Left };
                        self.struck.push((leg, p, f.t_ns, f.t_ns));
                        self.on_plate[belt] = Some(p);
                    } else {
                        // Off the plates: a marker that this loading is not on one.
                        self.on_plate[belt] = Some(usize::MAX);
                    }
                }
                (false, Some(_)) => self.on_plate[belt] = None,
                _ => {}
            }
            if let Some(p) = self.on_plate[belt].filter(|&p| p < 3) {
                let mut reading: PlateReading = r;
                reading.cop_m[0] += dx;
                out.plates[p] = reading;
                if let Some(s) = self.struck.iter_mut().find(|s| s.1 == p) {
                    s.3 = f.t_ns;
                }
            }
        }
        out
    }
}

#[test]
fn three_plates_in_a_walkways_order_give_one_step_per_foot_strike() {
    let cfg = SyntheticConfig {
        steps: Some(8),
        ..SyntheticConfig::default()
    };
    let mut walk = Overground {
        speed_m_s: cfg.speed_m_s,
        t0_ns: None,
        on_plate: [None; 2],
        strikes: 0,
        seen_unloaded: [false; 2],
        struck: Vec::new(),
    };
    let mut pipeline = Pipeline::new(&Config::default()).unwrap();
    let mut steps: Vec<StepEvent> = Vec::new();
    for sample in SyntheticGait::new(cfg) {
        match sample {
            TrialSample::Plates(f) => {
                let frame = walk.plates(&f);
                let out = pipeline.process_plates(&frame);
                steps.extend(out.steps.iter().flatten().copied());
            }
            TrialSample::Kinematics(mut k) => {
                let dx = walk.forward_m(k.t_ns);
                for s in k.segments.iter_mut() {
                    s.origin_m[0] += dx;
                }
                pipeline.push_kinematics(&k);
            }
        }
    }
    assert_eq!(walk.struck.len(), 3, "strikes on plates: {:?}", walk.struck);
    assert_eq!(
        steps.len(),
        3,
        "one step per strike on a plate: {:#?}",
        steps
            .iter()
            .map(|s| (s.leg, s.t_heel_strike_ns, s.t_toe_off_ns, s.quality))
            .collect::<Vec<_>>()
    );
    // The steps come out at toe-off; the strikes were numbered at heel strike.
    steps.sort_by_key(|s| s.t_heel_strike_ns);
    for (step, (leg, plate, from, until)) in steps.iter().zip(&walk.struck) {
        assert_eq!(step.leg, *leg as u32, "the strike on plate {plate}");
        // The loading above 50 N lies within the stance above the detector's 20–30 N.
        let duration_s = (step.t_toe_off_ns - step.t_heel_strike_ns) as f64 * 1e-9;
        let loaded_s = (until - from) as f64 * 1e-9;
        assert!(
            duration_s >= loaded_s && duration_s < loaded_s + 0.05,
            "a {duration_s:.3} s stance on plate {plate}, loaded for {loaded_s:.3} s"
        );
        assert_eq!(step.quality & flags::STEP_INTERRUPTED, 0);
        assert!(step.peak1_medial_n > 0.0);
    }
}
