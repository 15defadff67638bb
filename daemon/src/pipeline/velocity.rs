//! Joint velocities q̇ from the pose stream, for force–length–velocity static optimisation
//! (`[solver] muscle_physiology = "thelen2003"`, docs/static-optimisation.md).
//!
//! Owns one leg's causal estimate: the backward difference of the joint angles between the
//! two newest distinct kinematics samples, q̇ = (q_k − q_{k−1}) / (t_k − t_{k−1}), held over
//! the plate frames that repeat sample k (poses come at 100–200 Hz, plates at 1–2 kHz). It is
//! the slope of the chord, so it lags the newest pose by half a kinematics period, on top of
//! the pose filter's delay that q has too, and the hold adds up to one more period before the
//! next sample replaces it. Noise: the difference of two filtered angles, σ_q̇ ≈ √2·σ_q/Δt for
//! independent angle errors σ_q. A leg without valid poses, a sample older than the last one
//! (a restart, or the newest-sample fallback of interpolation) or a gap past the staleness
//! bound starts again with q̇ = 0 until the next distinct sample. Plain data; allocates nothing.

/// One leg's joint-velocity estimate.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct JointVelocity {
    /// The newest distinct sample's time, ns, and its joint angles, rad.
    last: Option<(u64, [f64; 5])>,
    q_dot_rad_per_s: [f64; 5],
}

impl JointVelocity {
    /// Takes the joint angles `q_rad` of the kinematics sample stamped `t_pose_ns` and returns
    /// the current q̇, rad/s. Samples further apart than `max_gap_ns` are not differenced.
    pub fn update(&mut self, t_pose_ns: u64, q_rad: &[f64; 5], max_gap_ns: u64) -> [f64; 5] {
        match self.last {
            Some((t, _)) if t == t_pose_ns => {}
            Some((t, previous)) if t < t_pose_ns && t_pose_ns - t <= max_gap_ns => {
                let dt_s = (t_pose_ns - t) as f64 * 1e-9;
                for j in 0..5 {
                    self.q_dot_rad_per_s[j] = (q_rad[j] - previous[j]) / dt_s;
                }
                self.last = Some((t_pose_ns, *q_rad));
            }
            _ => {
                self.q_dot_rad_per_s = [0.0; 5];
                self.last = Some((t_pose_ns, *q_rad));
            }
        }
        self.q_dot_rad_per_s
    }

    /// Forgets the stream: the leg has no valid poses, or the kinematics restarted.
    pub fn reset(&mut self) {
        *self = JointVelocity::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn q_dot_is_the_backward_difference_held_between_poses_and_reset_on_a_break() {
        let mut v = JointVelocity::default();
        let gap = 50_000_000;
        assert_eq!(v.update(1_000_000, &[0.0; 5], gap), [0.0; 5]);
        // 10 ms later the knee has moved 0.02 rad: 2 rad/s, held while the pose repeats.
        let q = [0.0, 0.0, 0.0, 0.02, -0.01];
        let want = [0.0, 0.0, 0.0, 2.0, -1.0];
        let close = |a: [f64; 5]| a.iter().zip(&want).all(|(x, y)| (x - y).abs() < 1e-12);
        assert!(close(v.update(11_000_000, &q, gap)));
        assert!(close(v.update(11_000_000, &q, gap)));
        // A sample from before the last one (a restart): start again.
        assert_eq!(v.update(5_000_000, &q, gap), [0.0; 5]);
        // A gap past the bound: start again too.
        assert_eq!(v.update(100_000_000, &[1.0; 5], gap), [0.0; 5]);
        v.reset();
        assert_eq!(v, JointVelocity::default());
    }
}
