//! Plate-to-leg assignment (DESIGN §5.4).
//!
//! Owns which leg each plate's load belongs to in each frame. A fixed mapping is a lookup.
//! `auto` decides at the moment a plate becomes loaded, giving the load to the foot whose
//! ankle centre is nearest the COP in the horizontal plane, and keeps that decision until the
//! plate unloads: the hysteresis that stops a load flickering between feet in double support.

use genu_schemas::{Leg, MAX_PLATES};

use crate::config::{PlateMapping, PlateTarget};

/// Per-plate assignment state.
#[derive(Debug, Clone, Copy)]
pub struct PlateAssigner {
    fixed: Option<[Option<Leg>; MAX_PLATES]>,
    current: [Option<Leg>; MAX_PLATES],
}

impl PlateAssigner {
    /// From `[plates] mapping`.
    pub fn new(mapping: &PlateMapping) -> Self {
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
            self.current[plate] = nearest_leg(cop_xy, ankles_xy);
        }
        self.current[plate]
    }
}

fn nearest_leg(cop_xy: [f64; 2], ankles_xy: [Option<[f64; 2]>; 2]) -> Option<Leg> {
    let distance = |a: Option<[f64; 2]>| a.map(|p| (p[0] - cop_xy[0]).hypot(p[1] - cop_xy[1]));
    match (distance(ankles_xy[0]), distance(ankles_xy[1])) {
        (Some(r), Some(l)) => Some(if r <= l { Leg::Right } else { Leg::Left }),
        (Some(_), None) => Some(Leg::Right),
        (None, Some(_)) => Some(Leg::Left),
        (None, None) => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_mapping_is_a_lookup() {
        let mut a = PlateAssigner::new(&PlateMapping::Fixed(vec![
            PlateTarget::Left,
            PlateTarget::None,
        ]));
        assert_eq!(a.assign(0, false, [0.0; 2], [None, None]), Some(Leg::Left));
        assert_eq!(a.assign(1, true, [0.0; 2], [None, None]), None);
        assert_eq!(a.assign(2, true, [0.0; 2], [None, None]), None);
    }

    #[test]
    fn auto_picks_the_nearest_foot_and_holds_it_while_loaded() {
        let mut a = PlateAssigner::new(&PlateMapping::Auto);
        let feet = [Some([0.0, -0.1]), Some([0.0, 0.1])];
        assert_eq!(a.assign(0, true, [0.05, -0.08], feet), Some(Leg::Right));
        // The other foot passes closer during the same loading: no flicker.
        let swapped = [Some([0.0, -0.5]), Some([0.05, -0.08])];
        assert_eq!(a.assign(0, true, [0.05, -0.08], swapped), Some(Leg::Right));
        // Unload, reload: decided again.
        assert_eq!(a.assign(0, false, [0.0; 2], swapped), None);
        assert_eq!(a.assign(0, true, [0.05, -0.08], swapped), Some(Leg::Left));
        // No kinematics: no decision yet.
        let mut b = PlateAssigner::new(&PlateMapping::Auto);
        assert_eq!(b.assign(1, true, [0.0; 2], [None, None]), None);
    }
}
