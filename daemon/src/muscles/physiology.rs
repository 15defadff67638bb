//! Muscle physiology: the Thelen 2003 muscle (Thelen DG, "Adjustment of muscle mechanics model
//! parameters to simulate dynamic contractions in older adults", J Biomech Eng 125:70–77,
//! 2003) as OpenSim 4's `Thelen2003Muscle` implements it, under a rigid tendon.
//!
//! Owns the pure functions that turn a musculotendon length l_MT and lengthening speed l̇_MT
//! into a muscle's strength along its tendon, F0·fL·fV·cos α, and its passive force. This is
//! what OpenSim's static optimisation uses by default (`use_muscle_physiology`): it calls
//! `calcInextensibleTendonActiveFiberForce(state, 1)`, the active fibre force along the
//! tendon at full activation with an inextensible tendon. Nothing here allocates or fails:
//! every finite input gives a finite output, with out-of-domain values clamped and flagged.
//!
//! Inputs must come from one model: l_MT from [`MuscleState::musculotendon_length_m`], the
//! parameters from [`Muscle::thelen2003`], and l̇_MT = −Σⱼ rⱼ·q̇ⱼ from the *unscaled* moment arms
//! (OpenSim's scale tool rescales l_opt and l_ts with the path, so the generic model's
//! normalised fibre length stands for a scaled one; scaled moment arms with generic l_opt
//! would not).
//!
//! [`MuscleState::musculotendon_length_m`]: super::MuscleState::musculotendon_length_m
//! [`Muscle::thelen2003`]: super::Muscle::thelen2003

use serde::Deserialize;

/// Longest normalised fibre length the functions accept. Far beyond physiology (the passive
/// curve is about 15·F0 there for gait2392's parameters), it only keeps fL and fPE finite.
pub const MAX_NORMALIZED_FIBER_LENGTH: f64 = 2.0;
/// The fastest normalised fibre velocity, in units of v_max·l_opt, either way. Shortening at
/// v_max gives fV = 0 already; lengthening beyond it is far outside gait.
pub const MAX_NORMALIZED_FIBER_SPEED: f64 = 1.0;
/// OpenSim's Thelen minimum fibre length is at least this share of l_opt.
const MIN_FIBER_LENGTH_SHARE: f64 = 0.01;

/// One muscle's Thelen2003Muscle parameters, as `models/export_gait2392.py` reads them from
/// the OpenSim model (the property names are OpenSim's in snake_case, with units).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Thelen2003 {
    /// l_opt, m.
    pub optimal_fiber_length_m: f64,
    /// l_ts, m: the tendon's length, rigid here.
    pub tendon_slack_length_m: f64,
    /// α₀, rad, the pennation at l_opt; it fixes the fibres' constant thickness l_opt·sin α₀.
    pub pennation_angle_at_optimal_rad: f64,
    /// v_max in optimal fibre lengths per second.
    pub max_contraction_velocity_per_s: f64,
    /// γ, the width of the Gaussian active force–length curve.
    pub kshape_active: f64,
    /// k_PE, the exponential shape of the passive force–length curve.
    pub kshape_passive: f64,
    /// ε₀ᴹ, passive fibre strain at F0.
    pub fmax_muscle_strain: f64,
    /// ε₀ᵀ, tendon strain at F0 (unused: the tendon is rigid here; kept for completeness).
    pub fmax_tendon_strain: f64,
    /// A_f, the force–velocity shape factor.
    pub af: f64,
    /// F̄ᴹ_len, the force–velocity multiplier's eccentric asymptote.
    pub flen: f64,
    /// Share of F̄ᴹ_len above which OpenSim continues fV linearly (it keeps the curve invertible).
    pub fv_linear_extrap_threshold: f64,
    /// The pennation model's largest angle, rad; it sets the shortest fibre.
    pub maximum_pennation_angle_rad: f64,
}

impl Thelen2003 {
    /// Checks every parameter's domain; the error names the field and the rule.
    pub fn validate(&self) -> Result<(), String> {
        let rules: [(&str, f64, bool); 12] = [
            (
                "optimal_fiber_length_m",
                self.optimal_fiber_length_m,
                self.optimal_fiber_length_m > 0.0,
            ),
            (
                "tendon_slack_length_m",
                self.tendon_slack_length_m,
                self.tendon_slack_length_m >= 0.0,
            ),
            (
                "maximum_pennation_angle_rad",
                self.maximum_pennation_angle_rad,
                self.maximum_pennation_angle_rad > 0.0
                    && self.maximum_pennation_angle_rad < std::f64::consts::FRAC_PI_2,
            ),
            (
                "pennation_angle_at_optimal_rad",
                self.pennation_angle_at_optimal_rad,
                (0.0..self.maximum_pennation_angle_rad)
                    .contains(&self.pennation_angle_at_optimal_rad),
            ),
            (
                "max_contraction_velocity_per_s",
                self.max_contraction_velocity_per_s,
                self.max_contraction_velocity_per_s > 0.0,
            ),
            (
                "kshape_active",
                self.kshape_active,
                self.kshape_active > 0.0,
            ),
            (
                "kshape_passive",
                self.kshape_passive,
                self.kshape_passive > 0.0,
            ),
            (
                "fmax_muscle_strain",
                self.fmax_muscle_strain,
                self.fmax_muscle_strain > 0.0,
            ),
            (
                "fmax_tendon_strain",
                self.fmax_tendon_strain,
                self.fmax_tendon_strain > 0.0,
            ),
            ("af", self.af, self.af > 0.0),
            ("flen", self.flen, self.flen > 1.0),
            (
                "fv_linear_extrap_threshold",
                self.fv_linear_extrap_threshold,
                self.fv_linear_extrap_threshold < 1.0
                    && self.fv_linear_extrap_threshold * self.flen > 1.0,
            ),
        ];
        for (field, value, ok) in rules {
            if !(value.is_finite() && ok) {
                return Err(format!(
                    "{field} = {value} is out of its domain (lengths, velocities and shape factors > 0, \
                     flen > 1, 0 ≤ pennation < maximum < π/2, 1/flen < fv_linear_extrap_threshold < 1)"
                ));
            }
        }
        Ok(())
    }

    /// Fibre thickness l_opt·sin α₀, m: constant in OpenSim's fixed-width pennation model.
    fn fiber_thickness_m(&self) -> f64 {
        self.optimal_fiber_length_m * self.pennation_angle_at_optimal_rad.sin()
    }

    /// Shortest normalised fibre length: OpenSim's pennation model stops the fibre where its
    /// pennation reaches the maximum angle, and Thelen's model at 1 % of l_opt.
    fn min_normalized_fiber_length(&self) -> f64 {
        let by_pennation = self.fiber_thickness_m() / self.maximum_pennation_angle_rad.sin();
        (by_pennation / self.optimal_fiber_length_m).max(MIN_FIBER_LENGTH_SHARE)
    }
}

/// A fibre's length and pennation under a rigid tendon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FiberLength {
    /// l̃_M = l_M / l_opt.
    pub normalized: f64,
    /// cos α.
    pub cos_pennation: f64,
    /// True when l_MT put the fibre outside [shortest, [`MAX_NORMALIZED_FIBER_LENGTH`]] (or was
    /// NaN: then l̃_M = 1) and the length was clamped.
    pub clamped: bool,
}

/// Normalised fibre length from l_MT, rigid tendon, constant-thickness pennation.
///
/// The fibre's projection on the tendon is l_MT − l_ts and its thickness h = l_opt·sin α₀ is
/// constant, so l_M = √((l_MT − l_ts)² + h²) and sin α = h / l_M (OpenSim's
/// `MuscleFixedWidthPennationModel`). A path shorter than the tendon plus the shortest fibre's
/// projection gives the shortest fibre, flagged.
pub fn fiber_length(p: &Thelen2003, musculotendon_length_m: f64) -> FiberLength {
    let h = p.fiber_thickness_m();
    let along_tendon_m = musculotendon_length_m - p.tendon_slack_length_m;
    let raw = along_tendon_m.hypot(h) / p.optimal_fiber_length_m;
    let shortest = p.min_normalized_fiber_length();
    let (normalized, clamped) = if raw.is_nan() {
        (1.0, true)
    } else if along_tendon_m <= 0.0 {
        (shortest, true)
    } else {
        let n = raw.clamp(shortest, MAX_NORMALIZED_FIBER_LENGTH);
        (n, n != raw)
    };
    let sin = (h / (normalized * p.optimal_fiber_length_m)).min(1.0);
    FiberLength {
        normalized,
        cos_pennation: (1.0 - sin * sin).max(0.0).sqrt(),
        clamped,
    }
}

/// Normalised fibre velocity ṽ = l̇_M / (v_max·l_opt) from l̇_MT (m/s, positive lengthening)
/// and the flag "clamped to ±[`MAX_NORMALIZED_FIBER_SPEED`]" (NaN gives 0, flagged).
///
/// With a rigid tendon and constant thickness, l_M² = (l_MT − l_ts)² + h² gives
/// l̇_M = l̇_MT·cos α. A caller gets l̇_MT = −Σⱼ rⱼ·q̇ⱼ from the moment arms (r = −∂l_MT/∂q).
pub fn normalized_fiber_velocity(
    p: &Thelen2003,
    fiber: &FiberLength,
    musculotendon_velocity_m_per_s: f64,
) -> (f64, bool) {
    let per_s = p.max_contraction_velocity_per_s * p.optimal_fiber_length_m;
    let raw = musculotendon_velocity_m_per_s * fiber.cos_pennation / per_s;
    if raw.is_nan() {
        return (0.0, true);
    }
    let v = raw.clamp(-MAX_NORMALIZED_FIBER_SPEED, MAX_NORMALIZED_FIBER_SPEED);
    (v, v != raw)
}

/// Active force–length multiplier, Thelen 2003's Gaussian: fL = exp(−(l̃_M − 1)² / γ).
/// fL(1) = 1; it is symmetric about 1 and positive everywhere.
pub fn active_force_length(p: &Thelen2003, normalized_length: f64) -> f64 {
    let d = normalized_length - 1.0;
    (-d * d / p.kshape_active).exp()
}

/// Passive force–length multiplier, Thelen 2003's exponential:
/// fPE = (exp(k_PE·(l̃_M − 1)/ε₀ᴹ) − 1) / (exp(k_PE) − 1) for l̃_M > 1, and 0 below optimal length
/// (as OpenSim 4 defines it). fPE(1 + ε₀ᴹ) = 1.
pub fn passive_force_length(p: &Thelen2003, normalized_length: f64) -> f64 {
    if normalized_length > 1.0 {
        let k = p.kshape_passive;
        ((k * (normalized_length - 1.0) / p.fmax_muscle_strain).exp() - 1.0) / (k.exp() - 1.0)
    } else {
        0.0
    }
}

/// Force–velocity multiplier fV(ṽ) at full activation, ṽ in v_max·l_opt units (> 0 lengthening).
///
/// Thelen 2003 (eqs. 6–7) gives the fibre velocity for a force; with a = 1, dividing by fL:
/// - concentric (fV ≤ 1): ṽ = (fV − 1) / (1 + fV/A_f), so fV = (1 + ṽ)/(1 − ṽ/A_f) for
///   −1 < ṽ ≤ 0 and fV = 0 for ṽ ≤ −1 (OpenSim clamps the inverse at 0);
/// - eccentric (fV > 1): ṽ = (fV − 1)(F̄_len − 1) / ((2 + 2/A_f)(F̄_len − fV)), so with
///   k = (2 + 2/A_f)/(F̄_len − 1), fV = (1 + k·F̄_len·ṽ)/(1 + k·ṽ), up to fV = t·F̄_len
///   (t = `fv_linear_extrap_threshold`); beyond, OpenSim continues linearly with the slope
///   there, dfV/dṽ = k(F̄_len − 1)/(1 + k·ṽ)².
///
/// Continuous at 0 (both branches give 1); the slope is 1 + 1/A_f concentric and twice that
/// eccentric, as Thelen has it. Thelen scales v_max by (0.25 + 0.75a); at a = 1, the
/// activation static optimisation evaluates strength at, that factor is 1.
pub fn force_velocity(p: &Thelen2003, normalized_velocity: f64) -> f64 {
    let v = normalized_velocity;
    if v <= -1.0 {
        return 0.0;
    }
    if v <= 0.0 {
        return (1.0 + v) / (1.0 - v / p.af);
    }
    let k = (2.0 + 2.0 / p.af) / (p.flen - 1.0);
    let f_linear = p.fv_linear_extrap_threshold * p.flen;
    let v_linear = (f_linear - 1.0) / (k * (p.flen - f_linear));
    if v < v_linear {
        (1.0 + k * p.flen * v) / (1.0 + k * v)
    } else {
        let slope = k * (p.flen - 1.0) / ((1.0 + k * v_linear) * (1.0 + k * v_linear));
        f_linear + slope * (v - v_linear)
    }
}

/// The largest fV the clamped velocity allows: fV(+[`MAX_NORMALIZED_FIBER_SPEED`]), since fV
/// rises monotonically.
pub fn max_force_velocity(p: &Thelen2003) -> f64 {
    force_velocity(p, MAX_NORMALIZED_FIBER_SPEED)
}

/// A muscle's force capacity along its tendon at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Strength {
    /// F0·fL·fV·cos α, N: the tendon force at full activation without the passive part, so
    /// that force = a·active_n + passive_n is linear in activation (what OpenSim's static
    /// optimisation puts in place of F0).
    pub active_n: f64,
    /// F0·fPE·cos α, N: the passive fibre force along the tendon.
    pub passive_n: f64,
    /// l̃_M.
    pub normalized_fiber_length: f64,
    /// ṽ, in v_max·l_opt units.
    pub normalized_fiber_velocity: f64,
    /// fL, fPE and fV.
    pub multipliers: Multipliers,
    /// cos α.
    pub cos_pennation: f64,
    /// The fibre length was clamped ([`FiberLength::clamped`]).
    pub length_clamped: bool,
    /// The fibre velocity was clamped ([`normalized_fiber_velocity`]).
    pub velocity_clamped: bool,
}

/// The three Thelen multipliers at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Multipliers {
    /// Active force–length, fL.
    pub active_force_length: f64,
    /// Passive force–length, fPE.
    pub passive_force_length: f64,
    /// Force–velocity, fV.
    pub force_velocity: f64,
}

/// A muscle's strength along its tendon for l_MT (m) and l̇_MT (m/s, positive lengthening).
/// Finite for every finite input; ≤ F0·[`max_force_velocity`] in `active_n`.
pub fn strength(
    p: &Thelen2003,
    max_isometric_force_n: f64,
    musculotendon_length_m: f64,
    musculotendon_velocity_m_per_s: f64,
) -> Strength {
    let fiber = fiber_length(p, musculotendon_length_m);
    let (v, velocity_clamped) =
        normalized_fiber_velocity(p, &fiber, musculotendon_velocity_m_per_s);
    let multipliers = Multipliers {
        active_force_length: active_force_length(p, fiber.normalized),
        passive_force_length: passive_force_length(p, fiber.normalized),
        force_velocity: force_velocity(p, v),
    };
    let along_tendon_n = max_isometric_force_n * fiber.cos_pennation;
    Strength {
        active_n: along_tendon_n * multipliers.active_force_length * multipliers.force_velocity,
        passive_n: along_tendon_n * multipliers.passive_force_length,
        normalized_fiber_length: fiber.normalized,
        normalized_fiber_velocity: v,
        multipliers,
        cos_pennation: fiber.cos_pennation,
        length_clamped: fiber.clamped,
        velocity_clamped,
    }
}
