//! Frontal-plane geometry for the radiograph models: 2-D points and vectors in the model
//! frame (`u` medial-positive, `z` up, metres), forces with a point of application, moments,
//! line intersections, the three-point circle the landmark tool fits, and a 3×3 solve.
//!
//! Assumes nothing about knees; every function here is pure and total (a degenerate case is
//! `None`, never a panic).

use std::ops::{Add, Mul, Neg, Sub};

/// A point or vector in the frontal plane: `u` toward the leg's medial side, `z` up, m.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct P2 {
    /// Medial-positive horizontal coordinate, m.
    pub u: f64,
    /// Upward coordinate, m.
    pub z: f64,
}

impl P2 {
    /// The point (u, z).
    pub const fn new(u: f64, z: f64) -> P2 {
        P2 { u, z }
    }

    /// Straight up, unit.
    pub const UP: P2 = P2 { u: 0.0, z: 1.0 };

    /// a · b.
    pub fn dot(self, b: P2) -> f64 {
        self.u * b.u + self.z * b.z
    }

    /// The z-component of a × b (positive when b is counter-clockwise of a, seen with `u`
    /// to the right and `z` up).
    pub fn cross(self, b: P2) -> f64 {
        self.u * b.z - self.z * b.u
    }

    /// |a|.
    pub fn norm(self) -> f64 {
        self.dot(self).sqrt()
    }

    /// a / |a|, or `None` for a (near-)zero or non-finite vector.
    pub fn unit(self) -> Option<P2> {
        let n = self.norm();
        (n.is_finite() && n > 1e-12).then(|| self * (1.0 / n))
    }

    /// The vector turned 90° counter-clockwise.
    pub fn perp(self) -> P2 {
        P2::new(-self.z, self.u)
    }

    /// The vector turned by `angle_rad` counter-clockwise.
    pub fn rotated(self, angle_rad: f64) -> P2 {
        let (s, c) = angle_rad.sin_cos();
        P2::new(c * self.u - s * self.z, s * self.u + c * self.z)
    }

    /// The midpoint of a and b.
    pub fn mid(self, b: P2) -> P2 {
        (self + b) * 0.5
    }

    /// Both coordinates finite.
    pub fn is_finite(self) -> bool {
        self.u.is_finite() && self.z.is_finite()
    }
}

impl Add for P2 {
    type Output = P2;
    fn add(self, b: P2) -> P2 {
        P2::new(self.u + b.u, self.z + b.z)
    }
}

impl Sub for P2 {
    type Output = P2;
    fn sub(self, b: P2) -> P2 {
        P2::new(self.u - b.u, self.z - b.z)
    }
}

impl Neg for P2 {
    type Output = P2;
    fn neg(self) -> P2 {
        P2::new(-self.u, -self.z)
    }
}

impl Mul<f64> for P2 {
    type Output = P2;
    fn mul(self, k: f64) -> P2 {
        P2::new(self.u * k, self.z * k)
    }
}

/// A force on a free body: its vector (N) and a point on its line of action (m).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Force {
    /// Where the force acts (any point on its line gives the same moment).
    pub at: P2,
    /// The force vector, N.
    pub vector_n: P2,
}

impl Force {
    /// The force's moment about `point`, N·m (counter-clockwise positive).
    pub fn moment_about(&self, point: P2) -> f64 {
        (self.at - point).cross(self.vector_n)
    }
}

/// The resultant of `forces`: their vector sum and the sum of their moments about `point`.
pub fn net(forces: &[Force], point: P2) -> (P2, f64) {
    forces.iter().fold((P2::default(), 0.0), |(f, m), force| {
        (f + force.vector_n, m + force.moment_about(point))
    })
}

/// Where the line through `p` along `d` meets the line through `q` along `e`, or `None`
/// when they are (near-)parallel.
pub fn intersect(p: P2, d: P2, q: P2, e: P2) -> Option<P2> {
    let denom = d.cross(e);
    if denom.abs() < 1e-12 * d.norm().max(1.0) * e.norm().max(1.0) {
        return None;
    }
    let t = (q - p).cross(e) / denom;
    Some(p + d * t)
}

/// The foot of the perpendicular from `x` onto the line through `p` along unit `d`.
pub fn project(x: P2, p: P2, d: P2) -> P2 {
    p + d * (x - p).dot(d)
}

/// The centre of the circle through three points (the landmark tool's circle: three clicks
/// round the femoral head or a condyle), or `None` when they are collinear or coincide.
pub fn circle_centre(a: P2, b: P2, c: P2) -> Option<P2> {
    let ab = b - a;
    let ac = c - a;
    let d = 2.0 * ab.cross(ac);
    let scale = ab.norm().max(ac.norm());
    // Collinear to within a micro-radian of spread: no circle a person meant.
    if d.is_nan() || d.abs() <= 1e-6 * scale * scale {
        return None;
    }
    let (ab2, ac2) = (ab.dot(ab), ac.dot(ac));
    let centre = a + P2::new(ac.z * ab2 - ab.z * ac2, ab.u * ac2 - ac.u * ab2) * (1.0 / d);
    centre.is_finite().then_some(centre)
}

/// Solves the 3×3 system `m · x = rhs` by Cramer's rule, or `None` when it is singular.
/// The models' systems are 3×3 (two force components and one moment), so a general
/// factorisation would only hide which equation failed.
pub fn solve3(m: [[f64; 3]; 3], rhs: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(m);
    let size: f64 = m.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    if d.is_nan() || d.abs() <= 1e-12 * size * size * size {
        return None;
    }
    let mut x = [0.0; 3];
    for (k, xk) in x.iter_mut().enumerate() {
        let mut mk = m;
        for (row, r) in mk.iter_mut().zip(rhs) {
            row[k] = r;
        }
        *xk = det(mk) / d;
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn circle_through_three_rim_points_finds_the_centre_and_refuses_a_line() {
        let c = P2::new(0.1, -0.3);
        let r = 0.024;
        let on = |a: f64| c + P2::new(a.cos(), a.sin()) * r;
        let got = circle_centre(on(0.3), on(1.9), on(4.0)).unwrap();
        assert!((got - c).norm() < 1e-12);
        assert!(circle_centre(P2::new(0.0, 0.0), P2::new(1.0, 1.0), P2::new(2.0, 2.0)).is_none());
    }

    #[test]
    fn solve3_inverts_and_refuses_a_singular_system() {
        let m = [[2.0, 1.0, 0.0], [0.0, 3.0, 1.0], [1.0, 0.0, 4.0]];
        let x = [0.5, -1.0, 2.0];
        let rhs = [0, 1, 2].map(|i| (0..3).map(|j| m[i][j] * x[j]).sum());
        let got = solve3(m, rhs).unwrap();
        for k in 0..3 {
            assert!((got[k] - x[k]).abs() < 1e-12);
        }
        assert!(
            solve3(
                [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]],
                [1.0; 3]
            )
            .is_none()
        );
    }

    #[test]
    fn lines_meet_where_both_pass_and_parallel_lines_do_not() {
        let p = intersect(
            P2::new(0.0, 0.0),
            P2::new(1.0, 1.0),
            P2::new(2.0, 0.0),
            P2::UP,
        )
        .unwrap();
        assert!((p - P2::new(2.0, 2.0)).norm() < 1e-12);
        assert!(intersect(P2::new(0.0, 0.0), P2::UP, P2::new(1.0, 0.0), P2::UP).is_none());
    }
}
