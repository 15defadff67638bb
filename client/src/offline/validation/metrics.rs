//! The agreement measures of a validation, on plain slices: RMS, Pearson's r, bias, the
//! best lag on a grid, and linear interpolation of a sampled curve. Pure and allocation-light;
//! nothing here knows what the numbers are.

/// Root mean square of `a − b`, over paired samples.
pub fn rms_difference(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    if n == 0 {
        return f64::NAN;
    }
    let ss: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    (ss / n as f64).sqrt()
}

/// Mean of `a − b`.
pub fn bias(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    if n == 0 {
        return f64::NAN;
    }
    a.iter().zip(b).map(|(x, y)| x - y).sum::<f64>() / n as f64
}

/// RMS of `a − b` after removing its mean: what a lag changes, apart from an offset.
pub fn centred_rms_difference(a: &[f64], b: &[f64]) -> f64 {
    let m = bias(a, b);
    let n = a.len().min(b.len());
    if n == 0 {
        return f64::NAN;
    }
    let ss: f64 = a.iter().zip(b).map(|(x, y)| (x - y - m).powi(2)).sum();
    (ss / n as f64).sqrt()
}

/// Pearson's correlation coefficient; `None` when either series is constant (r undefined).
pub fn pearson(a: &[f64], b: &[f64]) -> Option<f64> {
    let n = a.len().min(b.len());
    if n < 2 {
        return None;
    }
    let mean = |v: &[f64]| v[..n].iter().sum::<f64>() / n as f64;
    let (ma, mb) = (mean(a), mean(b));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b).take(n) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    let denominator = (saa * sbb).sqrt();
    (denominator > 0.0).then(|| (sab / denominator).clamp(-1.0, 1.0))
}

/// Value of the curve sampled at increasing `times` at `t`, linear between samples and held
/// at the ends.
pub fn interpolate(times: &[f64], values: &[f64], t: f64) -> f64 {
    let n = times.len().min(values.len());
    if n == 0 {
        return f64::NAN;
    }
    let k = times[..n].partition_point(|&x| x <= t);
    if k == 0 {
        return values[0];
    }
    if k == n {
        return values[n - 1];
    }
    let (t0, t1) = (times[k - 1], times[k]);
    let w = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
    values[k - 1] + w * (values[k] - values[k - 1])
}

/// The lag on the grid `k·step_s`, |k·step_s| ≤ `search_s`, at which `curve(t − lag)` best
/// matches `reference(t)` by the centred RMS of their difference: positive when the reference
/// comes later. On a tie the smaller |lag| wins. Returns (lag s, the centred RMS there).
pub fn best_lag(
    curve_at: impl Fn(f64) -> f64,
    reference_times: &[f64],
    reference: &[f64],
    step_s: f64,
    search_s: f64,
) -> (f64, f64) {
    let steps = if step_s > 0.0 && search_s > 0.0 {
        (search_s / step_s + 1e-9).floor() as i64
    } else {
        0
    };
    let mut shifted = vec![0.0; reference_times.len()];
    let mut best = (0.0, f64::INFINITY);
    // Outward from 0, so that on a tie the smaller lag is kept.
    for k in std::iter::once(0).chain((1..=steps).flat_map(|k| [-k, k])) {
        let lag = k as f64 * step_s;
        for (s, &t) in shifted.iter_mut().zip(reference_times) {
            *s = curve_at(t - lag);
        }
        let e = centred_rms_difference(&shifted, reference);
        if e < best.1 - 1e-12 * (1.0 + best.1.abs().min(1e12)) {
            best = (lag, e);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn measures_of_known_series() {
        let a = [1.0, 2.0, 3.0, 4.0];
        let b = [2.0, 3.0, 4.0, 5.0];
        assert_eq!(bias(&a, &b), -1.0);
        assert_eq!(rms_difference(&a, &b), 1.0);
        assert_eq!(centred_rms_difference(&a, &b), 0.0);
        assert!((pearson(&a, &b).unwrap() - 1.0).abs() < 1e-15);
        let c = [4.0, 3.0, 2.0, 1.0];
        assert!((pearson(&a, &c).unwrap() + 1.0).abs() < 1e-15);
        assert_eq!(pearson(&a, &[1.0; 4]), None);
    }

    #[test]
    fn interpolation_is_linear_and_held_at_the_ends() {
        let t = [0.0, 1.0, 2.0];
        let v = [0.0, 10.0, 30.0];
        assert_eq!(interpolate(&t, &v, 0.5), 5.0);
        assert_eq!(interpolate(&t, &v, 1.5), 20.0);
        assert_eq!(interpolate(&t, &v, 1.0), 10.0);
        assert_eq!(interpolate(&t, &v, -1.0), 0.0);
        assert_eq!(interpolate(&t, &v, 3.0), 30.0);
    }

    #[test]
    fn the_best_lag_is_found_on_its_grid() {
        let curve = |t: f64| (t * 7.0).sin() + 0.3 * (t * 13.0).cos();
        let times: Vec<f64> = (0..200).map(|k| k as f64 * 0.005).collect();
        // The reference is the curve 12 ms later, plus an offset the lag must ignore.
        let reference: Vec<f64> = times.iter().map(|&t| curve(t - 0.012) + 50.0).collect();
        let (lag, e) = best_lag(curve, &times, &reference, 0.001, 0.05);
        assert!((lag - 0.012).abs() < 1e-12, "{lag}");
        assert!(e < 1e-12, "{e}");
        let (lag, _) = best_lag(curve, &times, &reference, 0.001, 0.0);
        assert_eq!(lag, 0.0);
    }
}
