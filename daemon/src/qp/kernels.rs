//! The dense level-1 kernels (dot product, axpy and two fused reductions) that the solver's
//! hot loops and the per-revision precompute share.
//!
//! Each reduction keeps four independent accumulators and combines them in one fixed order,
//! so that the compiler can vectorise the loop while every result stays reproducible: the
//! same inputs give the same bits on every call, which warm/cold comparisons and the benches'
//! figures rely on. Slices of unequal length are cut to the shorter one. They are `#[inline]`
//! so that a caller in any file (and so in any codegen unit) of the crate can inline them.

/// Dot product with four independent accumulators: lets the compiler use SIMD and hides the
/// add latency, with a fixed summation order (so results are reproducible).
#[inline]
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut lanes = [0.0; 4];
    let (a4, b4) = (a.chunks_exact(4), b.chunks_exact(4));
    let (a_rest, b_rest) = (a4.remainder(), b4.remainder());
    for (x, y) in a4.zip(b4) {
        for lane in 0..4 {
            lanes[lane] += x[lane] * y[lane];
        }
    }
    let mut sum = (lanes[0] + lanes[2]) + (lanes[1] + lanes[3]);
    for (x, y) in a_rest.iter().zip(b_rest) {
        sum += x * y;
    }
    sum
}

/// `y += alpha·x`.
#[inline]
pub(super) fn axpy(y: &mut [f64], alpha: f64, x: &[f64]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += alpha * x;
    }
}

/// (maxᵢ |xᵢ|, maxᵢ |hᵢxᵢ + gᵢ|) in one pass, four lanes each (see [`dot`]).
#[inline]
pub(super) fn max_abs_and_gradient(x: &[f64], h: &[f64], g: &[f64]) -> (f64, f64) {
    let n = x.len().min(h.len()).min(g.len());
    let (x, h, g) = (&x[..n], &h[..n], &g[..n]);
    let (mut x_max, mut gradient_max) = ([0.0_f64; 4], [0.0_f64; 4]);
    let (x4, h4, g4) = (x.chunks_exact(4), h.chunks_exact(4), g.chunks_exact(4));
    let rest = (x4.remainder(), h4.remainder(), g4.remainder());
    for ((x, h), g) in x4.zip(h4).zip(g4) {
        for lane in 0..4 {
            x_max[lane] = x_max[lane].max(x[lane].abs());
            gradient_max[lane] = gradient_max[lane].max((h[lane] * x[lane] + g[lane]).abs());
        }
    }
    let mut result = (
        x_max[0].max(x_max[1]).max(x_max[2].max(x_max[3])),
        gradient_max[0]
            .max(gradient_max[1])
            .max(gradient_max[2].max(gradient_max[3])),
    );
    for ((x, h), g) in rest.0.iter().zip(rest.1).zip(rest.2) {
        result.0 = result.0.max(x.abs());
        result.1 = result.1.max((h * x + g).abs());
    }
    result
}

/// (Σ aᵢ², Σ aᵢ²·wᵢ) in one pass, four lanes each (see [`dot`]).
#[inline]
pub(super) fn squares_and_weighted_squares(a: &[f64], w: &[f64]) -> (f64, f64) {
    let n = a.len().min(w.len());
    let (a, w) = (&a[..n], &w[..n]);
    let (mut plain, mut weighted) = ([0.0; 4], [0.0; 4]);
    let (a4, w4) = (a.chunks_exact(4), w.chunks_exact(4));
    let (a_rest, w_rest) = (a4.remainder(), w4.remainder());
    for (x, y) in a4.zip(w4) {
        for lane in 0..4 {
            let square = x[lane] * x[lane];
            plain[lane] += square;
            weighted[lane] += square * y[lane];
        }
    }
    let mut sums = (
        (plain[0] + plain[2]) + (plain[1] + plain[3]),
        (weighted[0] + weighted[2]) + (weighted[1] + weighted[3]),
    );
    for (x, y) in a_rest.iter().zip(w_rest) {
        sums.0 += x * x;
        sums.1 += x * x * y;
    }
    sums
}
