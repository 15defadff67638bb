//! One stance as samples of medial force and its envelope, time-normalised to 0…100 % of
//! stance, and the mean of several. The session report builds stances from frames.csv and the
//! patient screen from the live knee-load stream; both resample them here, so a baseline
//! curve means the same thing in both.
//!
//! Assumes samples sorted by time, all from one leg's one stance.

/// Points per stance curve: 0, 1, …, 100 % stance.
pub const STANCE_POINTS: usize = 101;

/// One knee-load frame of a stance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StanceSample {
    /// Time, s (any origin).
    pub t_s: f64,
    /// Medial contact force, N.
    pub medial_n: f64,
    /// Lowest medial force over near-optimal muscle strategies, N.
    pub envelope_min_n: f64,
    /// Highest medial force over those strategies, N.
    pub envelope_max_n: f64,
}

impl StanceSample {
    fn values(&self) -> [f64; 3] {
        [self.medial_n, self.envelope_min_n, self.envelope_max_n]
    }
}

/// A stance resampled at 0…100 %: medial force, envelope lower and upper end, N.
pub type Resampled = [Vec<f64>; 3];

/// Linear interpolation of the samples at `t`, clamped to the first and last.
fn interpolate(samples: &[StanceSample], t: f64) -> [f64; 3] {
    let i = samples.partition_point(|s| s.t_s < t);
    if i == 0 {
        return samples[0].values();
    }
    if i >= samples.len() {
        return samples[samples.len() - 1].values();
    }
    let (a, b) = (samples[i - 1], samples[i]);
    let w = if b.t_s > a.t_s {
        (t - a.t_s) / (b.t_s - a.t_s)
    } else {
        0.0
    };
    let (a, b) = (a.values(), b.values());
    [0, 1, 2].map(|k| a[k] + w * (b[k] - a[k]))
}

/// The stance from its first to its last sample, resampled at [`STANCE_POINTS`] points.
/// `None` with fewer than two samples or no time between them.
pub fn resample(samples: &[StanceSample]) -> Option<Resampled> {
    let (first, last) = (samples.first()?.t_s, samples.last()?.t_s);
    // NaN times compare false both ways: such a stance has no duration.
    if samples.len() < 2 || last.partial_cmp(&first) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let mut out: Resampled = Default::default();
    for k in 0..STANCE_POINTS {
        let t = first + (last - first) * k as f64 / (STANCE_POINTS - 1) as f64;
        for (o, v) in out.iter_mut().zip(interpolate(samples, t)) {
            o.push(v);
        }
    }
    Some(out)
}

/// A mean stance curve over some steps: medial force and its envelope, N, at 0…100 % stance.
#[derive(Debug, Clone, PartialEq)]
pub struct StanceCurve {
    /// Steps averaged.
    pub steps: usize,
    /// Medial force, N, at each % of stance.
    pub medial_n: Vec<f64>,
    /// Envelope lower end, N.
    pub envelope_min_n: Vec<f64>,
    /// Envelope upper end, N.
    pub envelope_max_n: Vec<f64>,
}

impl StanceCurve {
    /// The point-by-point mean of resampled stances; `None` for none.
    pub fn mean(curves: &[Resampled]) -> Option<StanceCurve> {
        if curves.is_empty() {
            return None;
        }
        let n = curves.len() as f64;
        let mean = |k: usize| -> Vec<f64> {
            (0..STANCE_POINTS)
                .map(|i| curves.iter().map(|c| c[k][i]).sum::<f64>() / n)
                .collect()
        };
        Some(StanceCurve {
            steps: curves.len(),
            medial_n: mean(0),
            envelope_min_n: mean(1),
            envelope_max_n: mean(2),
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn sample(t_s: f64, medial_n: f64) -> StanceSample {
        StanceSample {
            t_s,
            medial_n,
            envelope_min_n: medial_n - 10.0,
            envelope_max_n: medial_n + 10.0,
        }
    }

    #[test]
    fn a_stance_is_resampled_from_its_first_to_its_last_sample() {
        // A ramp 0 → 1000 N over 0.5 s, sampled unevenly: the resampled ramp is exact.
        let samples: Vec<_> = [0.0, 0.1, 0.15, 0.4, 0.5]
            .iter()
            .map(|&t| sample(10.0 + t, 2000.0 * t))
            .collect();
        let r = resample(&samples).unwrap();
        assert_eq!(r[0].len(), STANCE_POINTS);
        for (k, v) in r[0].iter().enumerate() {
            assert!((v - 10.0 * k as f64).abs() < 1e-9, "{k}: {v}");
        }
        assert!((r[2][50] - r[0][50] - 10.0).abs() < 1e-9);
    }

    #[test]
    fn fewer_than_two_samples_or_no_time_is_no_stance() {
        assert!(resample(&[]).is_none());
        assert!(resample(&[sample(1.0, 5.0)]).is_none());
        assert!(resample(&[sample(1.0, 5.0), sample(1.0, 6.0)]).is_none());
    }

    #[test]
    fn the_mean_curve_is_the_pointwise_mean() {
        let a = resample(&[sample(0.0, 100.0), sample(1.0, 100.0)]).unwrap();
        let b = resample(&[sample(0.0, 300.0), sample(2.0, 300.0)]).unwrap();
        let m = StanceCurve::mean(&[a, b]).unwrap();
        assert_eq!(m.steps, 2);
        assert!(m.medial_n.iter().all(|v| (v - 200.0).abs() < 1e-9));
        assert!(StanceCurve::mean(&[]).is_none());
    }
}
