//! One leg of one frame: joint angles and external moments from its poses and load
//! (`mechanics`), static optimisation over its muscles (`static_opt`) with the solver's
//! report and flags, and the contact forces and alternative estimates published in its
//! [`LegLoad`].
//!
//! Assumes the poses are valid (the caller passes `None` otherwise) and the load is the
//! leg's share of the frame's plates.

use genu_schemas::{Leg, LegLoad, SolverReport, flags};

use crate::contact::{ContactForces, point_contact_external};
use crate::mechanics::{self, LegPoses};
use crate::muscles::SegmentLengths;
use crate::static_opt::{LegLoadInput, LegSolution, SolvePath};

use super::plates::LegLoads;
use super::{FrameClock, Pipeline};

/// Reserve moment above which a frame is flagged `reserves_used`, N·m.
const RESERVE_FLAG_NM: f64 = 1.0;

impl Pipeline {
    /// The leg's published load. Adds the solver's bits to `quality`. A leg without poses
    /// gets its vertical force only; a leg without a plate gets moments but no contact force.
    pub(super) fn leg_load(
        &mut self,
        leg: Leg,
        poses: Option<&LegPoses>,
        loads: &LegLoads,
        quality: &mut u32,
        clock: &mut dyn FrameClock,
    ) -> LegLoad {
        let i = leg.index();
        let load = &loads.wrench[i];
        let mut out = LegLoad {
            vertical_grf_n: load.force_n.z,
            solver: SolverReport {
                status: flags::SOLVER_NOT_RUN,
                iterations: 0,
                solve_ns: 0,
            },
            ..LegLoad::default()
        };
        let Some(poses) = poses else {
            self.statics.leg_unloaded(leg);
            return out;
        };
        let angles = mechanics::joint_angles(leg, poses);
        let knee = mechanics::knee_moments(leg, &poses.shank, load);
        let moments = mechanics::external_coordinate_moments(leg, poses, &angles, load);
        out.kam_nm = knee.kam_nm;
        out.kfm_nm = knee.kfm_nm;
        out.flexion_rad = angles.knee_flexion();
        out.joint_angles_rad = angles.to_array();
        out.external_coordinate_moments_nm = moments;
        let contact = if loads.has_plate[i] {
            let external =
                point_contact_external(&self.geometry, leg, &knee.force_shank_n, knee.kam_nm);
            out.alternatives.external_medial_n = external.medial_n;
            out.alternatives.external_lateral_n = external.lateral_n;
            let input = LegLoadInput {
                q_rad: angles.to_array(),
                external_moments_nm: moments,
                external_axial_n: external.total_n,
                kam_nm: knee.kam_nm,
                segment_lengths: SegmentLengths::from_poses(poses),
            };
            self.last_static_inputs[i] = Some(input);
            let started_ns = clock.now_ns();
            let so = self
                .statics
                .solve_leg(leg, &input, &self.geometry, &mut || clock.budget_spent());
            out.solver = SolverReport {
                status: so.path.code(),
                iterations: so.iterations,
                solve_ns: clock.now_ns().saturating_sub(started_ns),
            };
            *quality |= self.solution_quality(&so);
            out.envelope_min_n = so.envelope_n.0;
            out.envelope_max_n = so.envelope_n.1;
            so.contact
        } else {
            self.statics.leg_unloaded(leg);
            ContactForces::default()
        };
        out.medial_n = contact.medial_n;
        out.lateral_n = contact.lateral_n;
        out.total_n = contact.total_n;
        out.medial_fraction = contact.medial_fraction();
        out.alternatives.ml_ratio_medial_n =
            self.ml_ratio
                .medial_share(knee.kam_nm, self.body_weight_n, self.height_m)
                * contact.total_n;
        out.alternatives.constant_split_medial_n = self.constant_split_medial * contact.total_n;
        out
    }

    /// The bits a static-optimisation solution raises, and the fallback count it bumps.
    fn solution_quality(&mut self, so: &LegSolution) -> u32 {
        let mut quality = 0;
        if so.path != SolvePath::Warm {
            quality |= flags::SOLVER_FALLBACK;
            self.counters.fallbacks += 1;
        }
        if so.path == SolvePath::Failed {
            quality |= flags::NO_MUSCLES;
        }
        if so.reserve_moment_nm > RESERVE_FLAG_NM {
            quality |= flags::RESERVES_USED;
        }
        if so.clamped_coordinates != 0 {
            quality |= flags::MUSCLE_RANGE;
        }
        if so.envelope_approximate {
            quality |= flags::ENVELOPE_APPROXIMATE;
        }
        quality
    }
}
