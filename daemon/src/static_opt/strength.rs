//! Each muscle's force per unit activation in one frame, and the force it carries regardless
//! of activation: what `[solver] muscle_physiology` chooses (docs/static-optimisation.md).
//!
//! Owns the step from the evaluated muscles (lengths and moment arms at q) and the joint
//! velocities q̇ to the strengths the QP's rows multiply. `ideal` is F0 and no passive force;
//! `thelen2003` is OpenSim's static optimisation with `use_muscle_physiology` (its default):
//! with a rigid tendon at full activation the tendon force is a·F0·fL·fV·cos α + F0·fPE·cos α
//! (Thelen 2003, J Biomech Eng 125:70–77; `muscles::physiology`), linear in a. Allocates
//! nothing.

use crate::config::MusclePhysiology;
use crate::muscles::physiology::strength;
use crate::muscles::{LegMuscles, MAX_MUSCLES_PER_LEG, Muscle, Scaling};

/// One leg's strengths in one frame.
#[derive(Debug, Clone, Copy)]
pub(super) struct MuscleStrengths {
    /// Force along the tendon per unit activation, N: F0 (`ideal`) or F0·fL·fV·cos α.
    pub active_n: [f64; MAX_MUSCLES_PER_LEG],
    /// Passive force along the tendon, N: 0 (`ideal`) or F0·fPE·cos α.
    pub passive_n: [f64; MAX_MUSCLES_PER_LEG],
    /// Muscles whose fibre length or velocity left the physiology's domain and was clamped.
    pub clamped: u32,
}

impl Default for MuscleStrengths {
    fn default() -> Self {
        MuscleStrengths {
            active_n: [0.0; MAX_MUSCLES_PER_LEG],
            passive_n: [0.0; MAX_MUSCLES_PER_LEG],
            clamped: 0,
        }
    }
}

impl MuscleStrengths {
    /// Writes the strengths of `muscles` (evaluated at q, with lengths for `thelen2003`) moving
    /// at `q_dot_rad_per_s`. `model` is the leg's muscles in the same order; `scaling` is the
    /// one the moment arms were evaluated with.
    pub fn update(
        &mut self,
        physiology: MusclePhysiology,
        model: &[Muscle],
        muscles: &LegMuscles,
        scaling: &Scaling,
        q_dot_rad_per_s: &[f64; 5],
    ) {
        self.clamped = 0;
        let states = muscles.as_slice().iter().zip(model);
        for (i, (s, m)) in states.enumerate() {
            let params = match physiology {
                MusclePhysiology::Ideal => None,
                MusclePhysiology::Thelen2003 => m.thelen2003.as_ref(),
            };
            // A model without physiology is refused at start-up (`Config::load_muscle_model`,
            // `StaticOptimisation::new`), so `None` here is only ever `ideal`.
            let Some(p) = params else {
                self.active_n[i] = s.max_isometric_force_n;
                self.passive_n[i] = 0.0;
                continue;
            };
            let velocity = lengthening_velocity_m_per_s(&s.moment_arms_m, scaling, q_dot_rad_per_s);
            let st = strength(
                p,
                s.max_isometric_force_n,
                s.musculotendon_length_m,
                velocity,
            );
            self.active_n[i] = st.active_n;
            self.passive_n[i] = st.passive_n;
            if st.length_clamped || st.velocity_clamped {
                self.clamped |= 1 << i;
            }
        }
    }
}

/// l̇_MT = −Σⱼ rⱼ·q̇ⱼ, m/s, positive lengthening, from the moment arms (r = −∂l_MT/∂q, so this
/// is exact for the model's own path; differentiating the fitted l_MT(q) polynomial instead
/// would disagree with the fitted moment arms by up to 8.7 mm of length over the range).
/// The moment arms are unscaled first: the physiology pairs l_MT with the generic model's
/// l_opt and l_ts (`muscles::physiology`), and scaling multiplies each coordinate's arms by a
/// constant factor. A coordinate the muscle does not cross has r = 0.
fn lengthening_velocity_m_per_s(
    moment_arms_m: &[f64; 5],
    scaling: &Scaling,
    q_dot_rad_per_s: &[f64; 5],
) -> f64 {
    let mut rate = 0.0;
    for j in 0..5 {
        rate += moment_arms_m[j] / scaling.moment_arm[j] * q_dot_rad_per_s[j];
    }
    -rate
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::muscles::{MuscleModel, QuadricepsLine};
    use genu_schemas::Leg;

    #[test]
    fn ideal_is_f0_and_thelen_matches_the_physiology_at_each_muscles_own_state() {
        let model = MuscleModel::embedded().unwrap();
        let leg = Leg::Right;
        let mut muscles = LegMuscles::default();
        let q = [0.3, 0.05, 0.1, -0.5, 0.1];
        model.evaluate(
            leg,
            &q,
            QuadricepsLine::PerMuscle,
            &Scaling::NONE,
            &mut muscles,
        );
        let q_dot = [1.0, 0.2, -0.3, -3.0, 2.0];
        let mut s = MuscleStrengths::default();
        s.update(
            MusclePhysiology::Ideal,
            model.muscles(leg),
            &muscles,
            &Scaling::NONE,
            &q_dot,
        );
        for (i, st) in muscles.as_slice().iter().enumerate() {
            assert_eq!(s.active_n[i], st.max_isometric_force_n);
            assert_eq!(s.passive_n[i], 0.0);
        }
        s.update(
            MusclePhysiology::Thelen2003,
            model.muscles(leg),
            &muscles,
            &Scaling::NONE,
            &q_dot,
        );
        for (i, (st, m)) in muscles
            .as_slice()
            .iter()
            .zip(model.muscles(leg))
            .enumerate()
        {
            let v: f64 = -(0..5).map(|j| st.moment_arms_m[j] * q_dot[j]).sum::<f64>();
            let p = m.thelen2003.as_ref().unwrap();
            let want = strength(p, st.max_isometric_force_n, st.musculotendon_length_m, v);
            assert_eq!(s.active_n[i], want.active_n, "{}", m.name);
            assert_eq!(s.passive_n[i], want.passive_n, "{}", m.name);
        }
        // Scaled moment arms give the same velocity: the scaling is taken out first.
        let scaling = Scaling {
            moment_arm: [1.2, 1.2, 1.2, 1.1, 0.9],
            offset: 0.9,
        };
        let mut scaled = LegMuscles::default();
        model.evaluate(leg, &q, QuadricepsLine::PerMuscle, &scaling, &mut scaled);
        let mut t = MuscleStrengths::default();
        t.update(
            MusclePhysiology::Thelen2003,
            model.muscles(leg),
            &scaled,
            &scaling,
            &q_dot,
        );
        for i in 0..muscles.count {
            let close = (t.active_n[i] - s.active_n[i]).abs() <= 1e-9 * (1.0 + s.active_n[i]);
            assert!(close, "{i}: {} vs {}", t.active_n[i], s.active_n[i]);
        }
    }

    #[test]
    fn a_quickly_shortening_knee_extensor_is_weaker_and_a_lengthening_one_stronger() {
        let model = MuscleModel::embedded().unwrap();
        let leg = Leg::Right;
        let mut muscles = LegMuscles::default();
        model.evaluate(
            leg,
            &[0.0, 0.0, 0.0, -0.4, 0.0],
            QuadricepsLine::PerMuscle,
            &Scaling::NONE,
            &mut muscles,
        );
        let vasti = model
            .muscles(leg)
            .iter()
            .position(|m| m.name == "vas_int_r")
            .unwrap();
        let at = |knee_rad_per_s: f64| {
            let mut s = MuscleStrengths::default();
            let q_dot = [0.0, 0.0, 0.0, knee_rad_per_s, 0.0];
            s.update(
                MusclePhysiology::Thelen2003,
                model.muscles(leg),
                &muscles,
                &Scaling::NONE,
                &q_dot,
            );
            s.active_n[vasti]
        };
        // gait2392's knee angle is negative in flexion; the extensors' knee moment arm is
        // positive (r = −∂l/∂q), so q̇ > 0 (extending) shortens them.
        let (extending, still, flexing) = (at(3.0), at(0.0), at(-3.0));
        assert!(
            extending < still && still < flexing,
            "{extending} {still} {flexing}"
        );
    }
}
