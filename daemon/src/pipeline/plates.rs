//! The plate half of a frame: each reading validated (`validate::check_plate`), conditioned
//! (docs/signals.md: stance threshold, COP hold, Butterworth low-pass) and given to a leg
//! (`assign`), summed into one external wrench per leg.
//!
//! Assumes the frame is on its stream's course; a restart of the plate stream reaches the
//! conditioners through [`PlateConditioner::restart`]. [`Settling`] keeps the frames after
//! any disturbance of the filters' input flagged until it has decayed.

use nalgebra::Vector3;

use genu_schemas::{ForcePlateFrame, MAX_PLATES, PlateReading, flags};

use crate::assign::possible_owners;
use crate::filter::{BiquadCoefficients, FilterBank};
use crate::mechanics::Wrench;
use crate::validate;

use super::Pipeline;

/// Conditioning state of one plate.
#[derive(Debug, Clone, Copy)]
pub(super) struct PlateConditioner {
    pub(super) filter: FilterBank<7>,
    held_cop_m: [f64; 3],
    raw_loaded: bool,
    /// The next reading starts the filter afresh (after a restart of the stream).
    restart_pending: bool,
}

const CH_COP: usize = 3;
const CH_FREE_MOMENT: usize = 6;

/// A plate's conditioned reading.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct ConditionedPlate {
    force_n: Vector3<f64>,
    cop_m: Vector3<f64>,
    free_moment_nm: f64,
    loaded: bool,
}

/// Every plate of one frame, conditioned.
#[derive(Debug, Clone, Copy)]
pub(super) struct ConditionedPlates {
    plates: [ConditionedPlate; MAX_PLATES],
    count: usize,
    /// Quality bits the readings raised.
    pub(super) quality: u32,
}

/// The frame's load on each leg.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct LegLoads {
    /// External wrench per leg, `[right, left]`.
    pub(super) wrench: [Wrench; 2],
    /// True where at least one loaded plate was given to the leg.
    pub(super) has_plate: [bool; 2],
    /// Per leg, `[right, left]`: a loaded plate `auto` could not give to a foot might be
    /// this leg's (its foot's pose is unknown, or neither known foot is near it).
    pub(super) unowned: [bool; 2],
    /// `plate_unassigned` when a loaded plate went to no leg under `auto`.
    pub(super) quality: u32,
}

/// Bits of a plate reading the checks replaced before the filters (zero load, a held COP),
/// or used though its publisher flagged it.
const REPLACED: u32 =
    flags::NON_FINITE | flags::FORCE_RANGE | flags::COP_OUTSIDE | flags::PLATE_FLAGGED;

/// Until when the plate and pose filters are settling from their last disturbance.
#[derive(Debug, Clone, Copy)]
pub(super) struct Settling {
    /// How long a disturbance shows in the GRF filters' output, ns (0 without a filter).
    plate_ns: u64,
    /// Frame times, ns, before which the GRF and the pose filters are still settling.
    plate_until_ns: u64,
    kinematics_until_ns: u64,
    /// The seq of the last plate frame the GRF filters took: any other step is a sample
    /// they missed (lost on the way, rejected, or declaring no plate).
    last_seq: Option<u64>,
}

impl Settling {
    pub(super) fn new(c: &BiquadCoefficients, rate_hz: f64) -> Settling {
        Settling {
            plate_ns: settling_ns(c, rate_hz),
            plate_until_ns: 0,
            kinematics_until_ns: 0,
            last_seq: None,
        }
    }

    /// The GRF filters were redesigned for `rate_hz`.
    fn redesigned(&mut self, c: &BiquadCoefficients, rate_hz: f64) {
        self.plate_ns = settling_ns(c, rate_hz);
    }

    /// The pose filters were disturbed by the pose at `t_ns` and settle over `settle_ns`.
    pub(super) fn disturb_kinematics(&mut self, t_ns: u64, settle_ns: u64) {
        self.kinematics_until_ns = self.kinematics_until_ns.max(t_ns.saturating_add(settle_ns));
    }

    /// The GRF filters take plate frame (`seq`, `t_ns`); `disturbed` when its input is no
    /// continuation of the last (a restart, a redesign, a replaced reading). Returns
    /// `filter_settling` while either filter is still settling.
    pub(super) fn plate_frame(&mut self, seq: u64, t_ns: u64, disturbed: bool) -> u32 {
        let missed = self
            .last_seq
            .is_some_and(|last| seq != last.wrapping_add(1));
        self.last_seq = Some(seq);
        if disturbed || missed {
            self.plate_until_ns = t_ns.saturating_add(self.plate_ns);
        }
        if t_ns < self.plate_until_ns || t_ns < self.kinematics_until_ns {
            flags::FILTER_SETTLING
        } else {
            0
        }
    }
}

fn settling_ns(c: &BiquadCoefficients, rate_hz: f64) -> u64 {
    (f64::from(c.settling_samples()) * 1e9 / rate_hz) as u64
}

impl PlateConditioner {
    pub(super) fn new(c: BiquadCoefficients) -> Self {
        PlateConditioner {
            filter: FilterBank::new(c),
            held_cop_m: [0.0; 3],
            raw_loaded: false,
            restart_pending: false,
        }
    }

    /// Forgets the old course: the next reading is conditioned as if it were the first.
    pub(super) fn restart(&mut self) {
        self.raw_loaded = false;
        self.restart_pending = true;
    }

    /// docs/signals.md: below the stance threshold zero the force and hold the COP, before and
    /// after the low-pass, so the COP cannot blow up at heel strike and toe-off.
    fn condition(
        &mut self,
        r: &PlateReading,
        hold_cop: bool,
        threshold_n: f64,
    ) -> ConditionedPlate {
        let loaded = r.force_n[2] > threshold_n;
        let mut v = [0.0; 7];
        if loaded {
            v[..3].copy_from_slice(&r.force_n);
            v[CH_FREE_MOMENT] = r.free_moment_nm;
            if !hold_cop {
                if !self.raw_loaded {
                    // A new contact starts where it lands, not where the last one left.
                    for k in 0..3 {
                        self.filter.reset_channel(CH_COP + k, r.cop_m[k]);
                    }
                }
                self.held_cop_m = r.cop_m;
            }
        }
        self.raw_loaded = loaded;
        v[CH_COP..CH_COP + 3].copy_from_slice(&self.held_cop_m);
        if self.restart_pending {
            // The old course's load must not ring into the new one.
            for (k, value) in v.iter().enumerate() {
                self.filter.reset_channel(k, *value);
            }
            self.restart_pending = false;
        }
        self.filter.step(&mut v);
        if v[2] > threshold_n {
            ConditionedPlate {
                force_n: Vector3::new(v[0], v[1], v[2]),
                cop_m: Vector3::new(v[CH_COP], v[CH_COP + 1], v[CH_COP + 2]),
                free_moment_nm: v[CH_FREE_MOMENT],
                loaded: true,
            }
        } else {
            ConditionedPlate {
                cop_m: Vector3::from(self.held_cop_m),
                ..ConditionedPlate::default()
            }
        }
    }
}

impl Pipeline {
    /// Follows the plate rate, redesigning the GRF filters when it drifts; true when it did.
    fn observe_plate_rate(&mut self, seq: u64, t_ns: u64) -> bool {
        let Some(hz) = self.plate_rate.observe(seq, t_ns) else {
            return false;
        };
        let c = BiquadCoefficients::lowpass_or_identity(self.grf_cutoff_hz, hz);
        for p in self.plates.iter_mut() {
            p.filter.set_coefficients(c);
        }
        self.settling.redesigned(&c, hz);
        true
    }

    /// Validates and conditions every plate reading of the frame, the GRF filters designed
    /// for the stream's rate. `feet_xy` stand in for the plate outlines in the COP check
    /// where none are configured; `restarted` when the frame starts a new course. The
    /// quality includes `filter_settling` while the filters settle from a disturbance.
    pub(super) fn condition_plates(
        &mut self,
        input: &ForcePlateFrame,
        feet_xy: &[Option<[f64; 2]>; 2],
        restarted: bool,
    ) -> ConditionedPlates {
        let redesigned = self.observe_plate_rate(input.seq, input.t_ns);
        let mut quality = 0;
        let declared = input.plate_count as usize;
        if declared > self.configured_plates {
            quality |= flags::PLATE_FLAGGED;
        }
        let count = declared.min(self.configured_plates);
        let mut plates = [ConditionedPlate::default(); MAX_PLATES];
        for (i, c) in plates.iter_mut().enumerate().take(count) {
            let checked = validate::check_plate(
                &input.plates[i],
                &self.limits,
                self.bounds[i].as_ref(),
                feet_xy,
            );
            quality |= checked.quality;
            *c = self.plates[i].condition(
                &checked.reading,
                checked.hold_cop,
                self.stance_threshold_n,
            );
        }
        let disturbed = redesigned || restarted || quality & REPLACED != 0;
        quality |= self.settling.plate_frame(input.seq, input.t_ns, disturbed);
        ConditionedPlates {
            plates,
            count,
            quality,
        }
    }

    /// Gives each loaded plate to a leg and sums each leg's wrench. `feet_xy` are the feet's
    /// ankle centres, from each foot's own pose.
    pub(super) fn assign_loads(
        &mut self,
        conditioned: &ConditionedPlates,
        feet_xy: [Option<[f64; 2]>; 2],
    ) -> LegLoads {
        let mut loads = LegLoads::default();
        for (i, c) in conditioned
            .plates
            .iter()
            .enumerate()
            .take(conditioned.count)
        {
            let cop_xy = [c.cop_m.x, c.cop_m.y];
            match self.assigner.assign(i, c.loaded, cop_xy, feet_xy) {
                Some(leg) if c.loaded => {
                    loads.wrench[leg.index()].add_plate(c.force_n, c.cop_m, c.free_moment_nm);
                    loads.has_plate[leg.index()] = true;
                }
                None if c.loaded && self.assigner.is_auto() => {
                    loads.quality |= flags::PLATE_UNASSIGNED;
                    for (unowned, possible) in
                        loads.unowned.iter_mut().zip(possible_owners(feet_xy))
                    {
                        *unowned |= possible;
                    }
                }
                _ => {}
            }
        }
        // A foot that may be loaded, but we cannot tell: that leg may not be taken to be in
        // swing, or its next loading would count as a heel strike it was not. A leg whose
        // known foot is not near the load goes on as usual.
        for (leg, unowned) in self.legs.iter_mut().zip(loads.unowned) {
            if unowned {
                leg.detector.forget();
                leg.steps.abandon();
            }
        }
        loads
    }
}
