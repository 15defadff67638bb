//! Tibiofemoral contact estimators: the point-contact split of the knee load into medial
//! and lateral forces, and the alternative estimators published beside it (docs/estimators.md).
//!
//! Owns the equations; takes the knee's external moments and axial load as inputs. Static
//! optimisation (`static_opt`) supplies the muscle forces; without them (a solve that failed)
//! the total is the GRF's component along the plateau normal, flagged `no_muscles` by the
//! pipeline. See docs/estimators.md.

use nalgebra::Vector3;

use genu_schemas::Leg;

use crate::config::{KneeConfig, MlRatioPreset};

/// Contact-point geometry in the shank frame (docs/conventions.md): the medial point d_M and
/// the lateral point d_L from the knee centre along the plateau's medio-lateral line, and the
/// plateau's tilt. Untilted, the points are −s·d_M·ẑ and +s·d_L·ẑ, at knee-centre height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactGeometry {
    /// d_M, m.
    pub medial_offset_m: f64,
    /// d_L, m.
    pub lateral_offset_m: f64,
    /// Plateau tilt θ about x̂ through the knee centre, rad, varus positive.
    pub plateau_tilt_rad: f64,
}

impl ContactGeometry {
    /// From `[subject.knee]`.
    pub fn from_config(k: &KneeConfig) -> Self {
        ContactGeometry {
            medial_offset_m: k.medial_offset_mm * 1e-3,
            lateral_offset_m: k.lateral_offset_mm * 1e-3,
            plateau_tilt_rad: k.plateau_tilt_deg.to_radians(),
        }
    }

    /// The plateau normal in the shank frame. Varus tilts the tibia's proximal end, and so
    /// the normal, laterally: n = cos θ·ŷ + s·sin θ·ẑ.
    pub fn plateau_normal(&self, leg: Leg) -> Vector3<f64> {
        let (sin, cos) = self.plateau_tilt_rad.sin_cos();
        Vector3::new(0.0, cos, leg.side_sign() * sin)
    }

    /// The plateau's medio-lateral line, pointing laterally: ẑ·s turned with the normal,
    /// ℓ = −sin θ·ŷ + s·cos θ·ẑ (ℓ ⟂ n; varus lowers the lateral side).
    pub fn plateau_lateral(&self, leg: Leg) -> Vector3<f64> {
        let (sin, cos) = self.plateau_tilt_rad.sin_cos();
        Vector3::new(0.0, -sin, leg.side_sign() * cos)
    }

    /// The medial and lateral contact points in the shank frame, m: −d_M·ℓ and +d_L·ℓ. They
    /// ride on the tilted plateau (Lerner 2015, Fig. 1: the compartments are welded to the
    /// tibial plateau body, which θ₂ rotates), so a varus tilt moves the lateral point
    /// d_L·(1 − cos θ) towards the knee centre's vertical and d_L·sin θ down.
    pub fn contact_points_m(&self, leg: Leg) -> (Vector3<f64>, Vector3<f64>) {
        let l = self.plateau_lateral(leg);
        (-self.medial_offset_m * l, self.lateral_offset_m * l)
    }
}

/// Medial, lateral and total compressive contact force, N.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ContactForces {
    /// F_M.
    pub medial_n: f64,
    /// F_L.
    pub lateral_n: f64,
    /// F_M + F_L, along the plateau normal.
    pub total_n: f64,
}

impl ContactForces {
    /// F_M / F_tot, or 0 when unloaded.
    pub fn medial_fraction(&self) -> f64 {
        if self.total_n.abs() > 1e-9 {
            self.medial_n / self.total_n
        } else {
            0.0
        }
    }
}

/// Point-contact split of a total load `total_n` along the plateau normal, given the frontal
/// moment the contact pair must carry, `frontal_moment_nm` (KAM plus the muscles' frontal
/// moment, s-signed like KAM).
///
/// Force sum along n and moment balance about x̂ through the knee centre (Winby 2009; Lerner
/// 2015, Fig. 1): F_M + F_L = F_tot and d_M·F_M − d_L·F_L = M, so
/// F_M = (d_L·F_tot + M)/(d_M + d_L) (docs/estimators.md). The tilt does not enter here: the
/// points lie on the plateau's line ℓ through the knee centre and the forces act along its
/// normal n ⟂ ℓ, so each force's moment arm about the knee centre is its point's distance
/// along ℓ, d_M or d_L, whatever θ is (s·x̂·(ℓ × n) = −1). θ enters through F_tot, the load's
/// component along n.
pub fn split_point_contact(
    geometry: &ContactGeometry,
    total_n: f64,
    frontal_moment_nm: f64,
) -> ContactForces {
    let d = geometry.medial_offset_m + geometry.lateral_offset_m;
    let medial = (geometry.lateral_offset_m * total_n + frontal_moment_nm) / d;
    ContactForces {
        medial_n: medial,
        lateral_n: total_n - medial,
        total_n,
    }
}

impl ContactForces {
    /// The pair with a compartment that would pull (F < 0) lifted off: that compartment
    /// carries 0 and the other the whole compressive load, and neither carries a load that
    /// is not compressive (F_tot ≤ 0). A contact can only push. Static optimisation keeps
    /// the primary's compartments ≥ 0 by recruiting muscles (docs/static-optimisation.md,
    /// "Compartment forces ≥ 0"); an estimate without muscles can only let the compartment
    /// open, leaving the rest of the frontal moment to the collateral ligament on the open
    /// side, as the radiograph models with lift-off do (Kettelkamp 1972; Minns 1981).
    /// Compressive pairs are returned unchanged, bit for bit.
    pub fn lifted_off(self) -> ContactForces {
        let load = self.total_n.max(0.0);
        if self.medial_n >= 0.0 && self.lateral_n >= 0.0 {
            return self;
        }
        let medial = self.medial_n.clamp(0.0, load);
        ContactForces {
            medial_n: medial,
            lateral_n: load - medial,
            total_n: self.total_n,
        }
    }
}

/// `point_contact_external`: muscles assumed to pass through the knee centre, so the contact
/// carries exactly the GRF's axial component and KAM (F/2 ± KAM/d for symmetric points, as
/// OpenCap and opensim-core's simple models do). `force_shank_n` is the GRF in the shank frame.
/// Unclamped: `total_n` is the load along n that static optimisation starts from; what is
/// published is [`ContactForces::lifted_off`].
pub fn point_contact_external(
    geometry: &ContactGeometry,
    leg: Leg,
    force_shank_n: &Vector3<f64>,
    kam_nm: f64,
) -> ContactForces {
    let total = force_shank_n.dot(&geometry.plateau_normal(leg));
    split_point_contact(geometry, total, kam_nm)
}

/// Lundberg 2013's linear model of the medial share from the frontal-plane moment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MlRatioModel {
    /// Slope constant c.
    pub c: f64,
    /// Intercept k: the medial share at zero moment.
    pub k: f64,
}

/// Their mean peak frontal moments, %BW·Ht (their M is negative for external adduction).
pub const LUNDBERG_M_MAX: f64 = 0.9336;
/// Their mean adduction peak, %BW·Ht.
pub const LUNDBERG_M_MIN: f64 = -2.5437;

impl MlRatioModel {
    /// The preset's constants, exactly as published (Lundberg 2013, J Biomech Eng).
    pub fn preset(p: MlRatioPreset) -> Self {
        let (c, k) = match p {
            MlRatioPreset::Blinded => (0.175, 0.5),
            MlRatioPreset::Normal => (0.4576, 0.6272),
            MlRatioPreset::MedialThrust => (0.2293, 0.5992),
        };
        MlRatioModel { c, k }
    }

    /// ml_ratio(t) = −c/(M̄max − M̄min)·M(t) + k, M in %BW·Ht with their sign:
    /// M = −100·KAM/(BW·Ht). Clamped to [0, 1]: it is a share.
    pub fn medial_share(&self, kam_nm: f64, body_weight_n: f64, height_m: f64) -> f64 {
        let m = -100.0 * kam_nm / (body_weight_n * height_m);
        (-self.c / (LUNDBERG_M_MAX - LUNDBERG_M_MIN) * m + self.k).clamp(0.0, 1.0)
    }
}

/// Zhao 2007 eq. A3: the medial and lateral loads a tibial tray's load cells read,
/// AM = ((b+d)·FM + (b−d)·FL)/(a+b) and AL = ((a−d)·FM + (a+d)·FL)/(a+b), for contact forces
/// FM, FL and their tray geometry a, b, d (m). Returns (AM, AL).
pub fn zhao_load_cell_statics(fm_n: f64, fl_n: f64, a_m: f64, b_m: f64, d_m: f64) -> (f64, f64) {
    let ab = a_m + b_m;
    (
        ((b_m + d_m) * fm_n + (b_m - d_m) * fl_n) / ab,
        ((a_m - d_m) * fm_n + (a_m + d_m) * fl_n) / ab,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn generic() -> ContactGeometry {
        ContactGeometry::from_config(&KneeConfig::default())
    }

    #[test]
    fn symmetric_points_give_half_plus_kam_over_d() {
        let f = split_point_contact(&generic(), 2000.0, 40.0);
        assert!((f.medial_n - (1000.0 + 40.0 / 0.04)).abs() < 1e-9);
        assert!((f.lateral_n - (1000.0 - 40.0 / 0.04)).abs() < 1e-9);
        assert!((f.medial_n + f.lateral_n - 2000.0).abs() < 1e-9);
    }

    #[test]
    fn external_estimator_uses_the_axial_grf_component() {
        let g = generic();
        let f = point_contact_external(&g, Leg::Left, &Vector3::new(50.0, 800.0, -30.0), 0.0);
        assert!((f.total_n - 800.0).abs() < 1e-9);
        assert!((f.medial_fraction() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn shifting_contact_points_medially_lowers_medial_force_by_ftot_over_d_per_mm() {
        // Moving both points 1 mm medially: the medial point moves away from the knee centre
        // (d_M + 1 mm) and the lateral point towards it (d_L − 1 mm).
        let base = generic();
        let shifted = ContactGeometry {
            medial_offset_m: 0.021,
            lateral_offset_m: 0.019,
            ..base
        };
        let (total, kam) = (2200.0, 35.0);
        let drop = split_point_contact(&base, total, kam).medial_n
            - split_point_contact(&shifted, total, kam).medial_n;
        assert!((drop - total * 0.001 / 0.04).abs() < 1e-9, "{drop}");
    }

    #[test]
    fn varus_tilt_points_the_normal_laterally_on_both_legs() {
        let g = ContactGeometry {
            plateau_tilt_rad: 6f64.to_radians(),
            ..generic()
        };
        // Lateral is +z for the right leg and −z for the left.
        assert!(g.plateau_normal(Leg::Right).z > 0.0);
        assert!(g.plateau_normal(Leg::Left).z < 0.0);
        assert!((g.plateau_normal(Leg::Right).norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_tilted_plateau_balances_the_moment_about_the_knee_centre_with_its_points() {
        // Lerner 2015, Fig. 1: the contact forces act along the tilted plateau's normal at
        // points that ride on the plateau. Their frontal moment about the knee centre must be
        // the moment the pair carries, and their sum along n the load, for any tilt and leg.
        // The former M/cos θ balanced points left on ẑ, which a tilted plateau does not have.
        for leg in Leg::BOTH {
            for tilt_deg in [-8.0f64, -3.0, 0.0, 4.0, 10.0] {
                let g = ContactGeometry {
                    medial_offset_m: 0.023,
                    lateral_offset_m: 0.017,
                    plateau_tilt_rad: tilt_deg.to_radians(),
                };
                let (total, moment) = (1800.0, 38.0);
                let f = split_point_contact(&g, total, moment);
                let n = g.plateau_normal(leg);
                let (p_m, p_l) = g.contact_points_m(leg);
                let carried = p_m.cross(&(f.medial_n * n)) + p_l.cross(&(f.lateral_n * n));
                // s-signed like KAM: the pair's moment about x̂ on the tibia.
                let frontal = leg.side_sign() * carried.x;
                assert!(
                    (frontal - moment).abs() < 1e-9,
                    "{leg:?} {tilt_deg}°: {frontal}"
                );
                assert!((f.medial_n + f.lateral_n - total).abs() < 1e-9);
                assert!(carried.y.abs() < 1e-12 && carried.z.abs() < 1e-12);
                // The points stay d_M and d_L from the knee centre, on the plateau.
                assert!((p_m.norm() - 0.023).abs() < 1e-15 && p_l.dot(&n).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn external_estimate_lifts_a_pulling_compartment_off() {
        // Heel strike: 150 N along the tibia with a 12 N·m KAM needs F_L = 75 − 300 N < 0.
        let g = generic();
        let raw = point_contact_external(&g, Leg::Left, &Vector3::new(0.0, 150.0, 0.0), 12.0);
        assert!(raw.lateral_n < 0.0);
        let f = raw.lifted_off();
        assert_eq!((f.medial_n, f.lateral_n, f.total_n), (150.0, 0.0, 150.0));
        // An abduction moment lifts the medial side instead.
        let f = split_point_contact(&g, 150.0, -12.0).lifted_off();
        assert_eq!((f.medial_n, f.lateral_n), (0.0, 150.0));
        // A load that is not compressive is carried by neither.
        let f = split_point_contact(&g, -40.0, 3.0).lifted_off();
        assert_eq!((f.medial_n, f.lateral_n, f.total_n), (0.0, 0.0, -40.0));
        // A compressive pair is untouched, bit for bit.
        let ok = split_point_contact(&g, 2000.0, 25.0);
        assert_eq!(ok.lifted_off(), ok);
    }

    #[test]
    fn lundberg_ml_ratio_matches_the_paper() {
        let (bw, ht) = (700.0, 1.7);
        let kam_at = |m_pct: f64| -m_pct * bw * ht / 100.0;
        let blinded = MlRatioModel::preset(MlRatioPreset::Blinded);
        // k at M = 0.
        assert!((blinded.medial_share(0.0, bw, ht) - 0.5).abs() < 1e-12);
        // Lundberg 2013's blinded preset gives 0.628 at the adduction peak, 63 % medial,
        // inside the paper's ~40–65 %.
        let at_peak = blinded.medial_share(kam_at(LUNDBERG_M_MIN), bw, ht);
        assert!((at_peak - 0.628).abs() < 5e-4, "{at_peak}");
        // At M̄max the share is k − c·M̄max/(M̄max − M̄min) for every preset.
        for p in [
            MlRatioPreset::Blinded,
            MlRatioPreset::Normal,
            MlRatioPreset::MedialThrust,
        ] {
            let m = MlRatioModel::preset(p);
            let expect = m.k - m.c * LUNDBERG_M_MAX / (LUNDBERG_M_MAX - LUNDBERG_M_MIN);
            assert!((m.medial_share(kam_at(LUNDBERG_M_MAX), bw, ht) - expect).abs() < 1e-12);
            let expect_min = m.k - m.c * LUNDBERG_M_MIN / (LUNDBERG_M_MAX - LUNDBERG_M_MIN);
            assert!((m.medial_share(kam_at(LUNDBERG_M_MIN), bw, ht) - expect_min).abs() < 1e-12);
        }
    }

    #[test]
    fn zhao_a3_is_identity_when_a_equals_b_equals_d() {
        let (am, al) = zhao_load_cell_statics(1200.0, 700.0, 0.02, 0.02, 0.02);
        assert!((am - 1200.0).abs() < 1e-9 && (al - 700.0).abs() < 1e-9);
        // Load cells carry the whole load for any geometry.
        let (am, al) = zhao_load_cell_statics(1200.0, 700.0, 0.025, 0.018, 0.01);
        assert!((am + al - 1900.0).abs() < 1e-9);
    }
}
