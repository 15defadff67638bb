//! Plate-to-leg assignment (docs/signals.md).
//!
//! Owns which leg each plate's load belongs to in each frame. A fixed mapping is a lookup.
//! `auto` decides each loading of each plate at its onset, giving the load to the foot whose
//! ankle centre is nearest the COP in the horizontal plane, and keeps that decision until the
//! plate unloads: the hysteresis that stops a load flickering between feet in double support.
//! It holds for any number of plates, and a foot that rolls from one plate onto the next is
//! nearest to both. A foot counts only within `cop_foot_max_m` of the COP: when the one foot
//! whose position is known is far from a loading (the other foot's pose is missing), the
//! loading stays undecided, frame by frame, until a foot is near it, rather than going to the
//! only foot there is. While one foot's pose is lost, the other owns a loading only within
//! [`LONE_FOOT_REACH_M`] of its ankle: the reach of its own sole, short of where the other
//! foot stands a step away. A foot's position is its ankle centre, from the foot's own pose:
//! a lost thigh does not lose the foot.

use genu_schemas::{Leg, MAX_PLATES};

use crate::config::{PlateMapping, PlateTarget};

/// How far from its ankle centre a foot's own load may lie when it is the only foot whose
/// pose is known, m (horizontal). A COP stays under the sole: from the heel, some 0.05–0.08 m
/// behind the ankle centre, to the toes, 0.15–0.20 m ahead of it for a foot 0.15 × body height
/// long (0.27 m at 1.8 m), and within the foot's half-width either side; a loading is decided
/// at its onset, at the heel. The other foot stands a step away: its heel strikes a step
/// length ahead of this ankle (0.5–0.8 m in walking, 0.35 m in a short shuffling step), its
/// toe-off lies that far behind. 0.25 m takes the whole sole and leaves the other foot's
/// loadings undecided (`plate_unassigned`) rather than given to the wrong leg, as the right
/// foot took both left plates when the left thigh's pose was lost.
pub const LONE_FOOT_REACH_M: f64 = 0.25;

/// Per-plate assignment state.
#[derive(Debug, Clone, Copy)]
pub struct PlateAssigner {
    fixed: Option<[Option<Leg>; MAX_PLATES]>,
    current: [Option<Leg>; MAX_PLATES],
    /// Farthest a foot's ankle may be from a loading's COP to own it, m.
    max_distance_m: f64,
}

impl PlateAssigner {
    /// From `[plates] mapping`; `max_distance_m` is how far from a COP a foot may own it
    /// (`[plates] cop_foot_max_m`).
    pub fn new(mapping: &PlateMapping, max_distance_m: f64) -> Self {
        let fixed = match mapping {
            PlateMapping::Auto => None,
            PlateMapping::Fixed(list) => {
                let mut m = [None; MAX_PLATES];
                for (slot, target) in m.iter_mut().zip(list.iter()) {
                    *slot = match target {
                        PlateTarget::Right => Some(Leg::Right),
                        PlateTarget::Left => Some(Leg::Left),
                        PlateTarget::None => None,
                    };
                }
                Some(m)
            }
        };
        PlateAssigner {
            fixed,
            current: [None; MAX_PLATES],
            max_distance_m,
        }
    }

    /// True for `auto`: a plate's owner can then be unknown (no kinematics yet).
    pub fn is_auto(&self) -> bool {
        self.fixed.is_none()
    }

    /// Forgets every current owner, at a restart of the plate stream: the next loading of
    /// each plate is decided afresh.
    pub fn forget(&mut self) {
        self.current = [None; MAX_PLATES];
    }

    /// The leg plate `plate` loads in this frame. `loaded` is the conditioned plate state,
    /// `cop_xy` its COP, and `ankles_xy[leg.index()]` each computed leg's ankle centre when
    /// its kinematics are valid.
    pub fn assign(
        &mut self,
        plate: usize,
        loaded: bool,
        cop_xy: [f64; 2],
        ankles_xy: [Option<[f64; 2]>; 2],
    ) -> Option<Leg> {
        if plate >= MAX_PLATES {
            return None;
        }
        if let Some(fixed) = &self.fixed {
            return fixed[plate];
        }
        if !loaded {
            self.current[plate] = None;
            return None;
        }
        if self.current[plate].is_none() {
            self.current[plate] = nearest_leg(cop_xy, ankles_xy, self.max_distance_m);
        }
        self.current[plate]
    }
}

fn nearest_leg(
    cop_xy: [f64; 2],
    ankles_xy: [Option<[f64; 2]>; 2],
    max_distance_m: f64,
) -> Option<Leg> {
    let distance = |a: [f64; 2]| (a[0] - cop_xy[0]).hypot(a[1] - cop_xy[1]);
    // A foot farther than the limit is no candidate (a NaN distance is none either).
    let within = |a: [f64; 2], limit: f64| Some(distance(a)).filter(|d| *d <= limit);
    match ankles_xy {
        [Some(r), Some(l)] => match (within(r, max_distance_m), within(l, max_distance_m)) {
            (Some(r), Some(l)) => Some(if r <= l { Leg::Right } else { Leg::Left }),
            (Some(_), None) => Some(Leg::Right),
            (None, Some(_)) => Some(Leg::Left),
            (None, None) => None,
        },
        // The other foot could be anywhere: only a load under this foot's sole is its own.
        [Some(r), None] => within(r, max_distance_m.min(LONE_FOOT_REACH_M)).map(|_| Leg::Right),
        [None, Some(l)] => within(l, max_distance_m.min(LONE_FOOT_REACH_M)).map(|_| Leg::Left),
        [None, None] => None,
    }
}

/// The legs that might own a loading `auto` left undecided, `[right, left]`: those whose
/// foot's pose is unknown, or both when both are known and neither is near it. Their stance
/// detection must not take the unknown load for swing.
pub fn possible_owners(ankles_xy: [Option<[f64; 2]>; 2]) -> [bool; 2] {
    match ankles_xy {
        [Some(_), Some(_)] => [true, true],
        [r, l] => [r.is_none(), l.is_none()],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_mapping_is_a_lookup() {
        let mut a = PlateAssigner::new(
            &PlateMapping::Fixed(vec![PlateTarget::Left, PlateTarget::None]),
            0.6,
        );
        assert_eq!(a.assign(0, false, [0.0; 2], [None, None]), Some(Leg::Left));
        assert_eq!(a.assign(1, true, [0.0; 2], [None, None]), None);
        assert_eq!(a.assign(2, true, [0.0; 2], [None, None]), None);
    }

    #[test]
    fn auto_picks_the_nearest_foot_and_holds_it_while_loaded() {
        let mut a = PlateAssigner::new(&PlateMapping::Auto, 0.6);
        let feet = [Some([0.0, -0.1]), Some([0.0, 0.1])];
        assert_eq!(a.assign(0, true, [0.05, -0.08], feet), Some(Leg::Right));
        // The other foot passes closer during the same loading: no flicker.
        let swapped = [Some([0.0, -0.5]), Some([0.05, -0.08])];
        assert_eq!(a.assign(0, true, [0.05, -0.08], swapped), Some(Leg::Right));
        // Unload, reload: decided again.
        assert_eq!(a.assign(0, false, [0.0; 2], swapped), None);
        assert_eq!(a.assign(0, true, [0.05, -0.08], swapped), Some(Leg::Left));
        // No kinematics: no decision yet.
        let mut b = PlateAssigner::new(&PlateMapping::Auto, 0.6);
        assert_eq!(b.assign(1, true, [0.0; 2], [None, None]), None);
    }

    #[test]
    fn a_loading_far_from_the_only_known_foot_waits_for_its_own() {
        // Left foot unknown (its pose missing), the right foot 1.2 m back: the loading is
        // not the right foot's. Once the left foot is known beside it, it is the left's.
        let mut a = PlateAssigner::new(&PlateMapping::Auto, 0.6);
        let cop = [1.2, 0.1];
        assert_eq!(a.assign(2, true, cop, [Some([0.0, -0.1]), None]), None);
        assert_eq!(a.assign(2, true, cop, [Some([0.0, -0.1]), None]), None);
        let both = [Some([0.0, -0.1]), Some([1.15, 0.1])];
        assert_eq!(a.assign(2, true, cop, both), Some(Leg::Left));
        // Under its own sole, the only known foot does own it.
        let mut b = PlateAssigner::new(&PlateMapping::Auto, 0.6);
        assert_eq!(
            b.assign(0, true, [0.1, -0.1], [Some([0.0, -0.1]), None]),
            Some(Leg::Right)
        );
    }

    #[test]
    fn a_lost_foot_s_loading_a_step_away_is_not_given_to_the_other_foot() {
        // The Grand Challenge case: the left foot's pose lost, the left heel strikes 0.45 m
        // ahead of the right ankle and 0.2 m across. Within cop_foot_max_m of the right
        // foot, but not under its sole: undecided, until the left foot is seen.
        let mut a = PlateAssigner::new(&PlateMapping::Auto, 0.6);
        let cop = [0.45, 0.1];
        let right_only = [Some([0.0, -0.1]), None];
        assert_eq!(a.assign(0, true, cop, right_only), None);
        assert_eq!(possible_owners(right_only), [false, true]);
        let both = [Some([0.0, -0.1]), Some([0.5, 0.1])];
        assert_eq!(a.assign(0, true, cop, both), Some(Leg::Left));
        assert_eq!(possible_owners([None, None]), [true, true]);
        assert_eq!(possible_owners(both), [true, true]);
    }

    #[test]
    fn three_plates_in_a_walkways_strike_order_go_to_the_striking_foot() {
        // Plate 1 (index 1) by the right foot, then plate 0 by the left in double support,
        // then plate 2 by the right while plate 0 is still loaded.
        let mut a = PlateAssigner::new(&PlateMapping::Auto, 0.6);
        let (p1, p0, p2) = ([0.3, -0.1], [0.95, 0.1], [1.6, -0.1]);
        let r_on_1 = [Some([0.32, -0.1]), Some([-0.3, 0.1])];
        assert_eq!(a.assign(1, true, p1, r_on_1), Some(Leg::Right));
        let l_strikes_0 = [Some([0.33, -0.1]), Some([0.9, 0.1])];
        assert_eq!(a.assign(1, true, p1, l_strikes_0), Some(Leg::Right));
        assert_eq!(a.assign(0, true, p0, l_strikes_0), Some(Leg::Left));
        let r_strikes_2 = [Some([1.55, -0.1]), Some([0.97, 0.1])];
        assert_eq!(a.assign(1, false, p1, r_strikes_2), None);
        assert_eq!(a.assign(0, true, p0, r_strikes_2), Some(Leg::Left));
        assert_eq!(a.assign(2, true, p2, r_strikes_2), Some(Leg::Right));
    }
}
