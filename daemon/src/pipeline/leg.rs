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

/// Reserve activation |ρⱼ| above which a frame is flagged `reserves_used`: a reserve carrying
/// more than its own strength Rⱼ.
///
/// Why 1, and not a moment in N·m: the reserves are quadratic, so the optimum always gives
/// each one a share (docs/static-optimisation.md). The optimality conditions of the QP give
/// 2ρⱼ = Rⱼ·λⱼ for reserve j (λⱼ the multiplier of coordinate j's balance row) and, while the
/// compartment rows are inactive, 2Wᵢ·aᵢ = Σⱼ λⱼ·F0ᵢ·rᵢⱼ for a muscle strictly between its
/// bounds. For a muscle that crosses one balanced coordinate, aᵢ = ρⱼ·F0ᵢ·rᵢⱼ/(Wᵢ·Rⱼ): with
/// |ρⱼ| > 1 every such muscle that helps and has F0ᵢ·|rᵢⱼ| ≥ Wᵢ·Rⱼ is at full activation. At
/// the default 5 N·m those are all four single-joint knee muscles (vasti, biceps femoris short
/// head, 18–83 N·m) and every ankle muscle but flex_dig, per_brev and per_tert (2–5 N·m). In
/// words: a reserve above 1 costs more per N·m than a fully active muscle of its own strength,
/// which the optimum accepts only once the muscles that could take its moment over are spent.
/// The earlier rule, 1 N·m on Σⱼ|Rⱼρⱼ|, fired on both subject01 steps and 4 of the 7 right
/// Vicon steps while no reserve exceeded |ρⱼ| = 0.18 (0.90 N·m), no coordinate's moment
/// reached half its muscles' capacity and none left the fitted range (docs/validation.md,
/// "Reserves"; `client/tests/reserves.rs`).
const RESERVE_FLAG_ACTIVATION: f64 = 1.0;

impl Pipeline {
    /// The leg's published load. Adds the solver's bits to `quality`. A leg without poses
    /// gets its vertical force only; a leg without a plate gets moments but no contact force.
    /// `poses` come with their kinematics sample's time, ns (for the joint velocities).
    pub(super) fn leg_load(
        &mut self,
        leg: Leg,
        poses: Option<(&LegPoses, u64)>,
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
        let Some((poses, t_pose_ns)) = poses else {
            self.statics.leg_unloaded(leg);
            self.joint_velocity[i].reset();
            return out;
        };
        let angles = mechanics::joint_angles(leg, poses);
        // Updated in swing too, so that a heel strike already has a velocity.
        let q_dot_rad_per_s =
            self.joint_velocity[i].update(t_pose_ns, &angles.to_array(), self.max_age_ns);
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
            // Published lifted off, as a contact can only push (docs/estimators.md); the QP
            // below starts from the unclamped axial load and keeps its own compartments ≥ 0.
            let published = external.lifted_off();
            out.alternatives.external_medial_n = published.medial_n;
            out.alternatives.external_lateral_n = published.lateral_n;
            let input = LegLoadInput {
                q_rad: angles.to_array(),
                external_moments_nm: moments,
                external_axial_n: external.total_n,
                kam_nm: knee.kam_nm,
                segment_lengths: SegmentLengths::from_poses(poses),
                emg: self.emg_now,
                q_dot_rad_per_s,
            };
            self.solve_stance(leg, input, &mut out, quality, clock)
        } else {
            self.statics.leg_unloaded(leg);
            ContactForces::default()
        };
        self.set_contact(&mut out, &contact, knee.kam_nm);
        out
    }

    /// Static optimisation of a stance leg on `input`, timed on `clock`, into `out`'s solver
    /// report and envelope. Returns the contact forces with muscles.
    fn solve_stance(
        &mut self,
        leg: Leg,
        input: LegLoadInput,
        out: &mut LegLoad,
        quality: &mut u32,
        clock: &mut dyn FrameClock,
    ) -> ContactForces {
        self.last_static_inputs[leg.index()] = Some(input);
        let started_ns = clock.now_ns();
        let so = self
            .statics
            .solve_leg(leg, &input, &self.geometry, &mut || clock.budget_spent());
        out.solver = SolverReport {
            status: so.path.code(),
            iterations: so.iterations,
            solve_ns: clock.now_ns().saturating_sub(started_ns),
        };
        *quality |= self.solution_quality(leg, &so);
        out.envelope_min_n = so.envelope_n.0;
        out.envelope_max_n = so.envelope_n.1;
        so.contact
    }

    /// The primary contact forces and the alternatives derived from their total.
    fn set_contact(&self, out: &mut LegLoad, contact: &ContactForces, kam_nm: f64) {
        out.medial_n = contact.medial_n;
        out.lateral_n = contact.lateral_n;
        out.total_n = contact.total_n;
        out.medial_fraction = contact.medial_fraction();
        out.alternatives.ml_ratio_medial_n =
            self.ml_ratio
                .medial_share(kam_nm, self.body_weight_n, self.height_m)
                * contact.total_n;
        out.alternatives.constant_split_medial_n = self.constant_split_medial * contact.total_n;
    }

    /// The bits a static-optimisation solution raises, and the fallback count it bumps.
    fn solution_quality(&mut self, leg: Leg, so: &LegSolution) -> u32 {
        let mut quality = 0;
        if self.statics.emg_informs(leg) && so.emg_channels_used == 0 {
            quality |= flags::EMG_MISSING;
        }
        if so.path != SolvePath::Warm {
            quality |= flags::SOLVER_FALLBACK;
            self.counters.fallbacks += 1;
        }
        if so.path == SolvePath::Failed {
            quality |= flags::NO_MUSCLES;
        }
        if so.reserve_activation_peak > RESERVE_FLAG_ACTIVATION {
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
