//! The three static frontal-plane knee models, each the equilibrium of one free body
//! (`docs/radiograph.md` derives them and names every assumption's source):
//!
//! - **Maquet** (one-leg stance): the body above the knee carries the partial body weight P
//!   on the line of gravity and the lateral muscles' pull L along the iliotibial tract; the
//!   joint reaction R passes through the knee centre G, so P·b = L·a and R = P + L.
//! - **Kettelkamp** (both stances): the leg below the knee carries the ground reaction, its
//!   weight, the lateral (F1) and medial (F2) contact forces along the lines from each
//!   condyle's centre of curvature through its contact point, and a collateral ligament on
//!   the side that lifts off.
//! - **Minns** (both stances): the same free body with the contact forces normal to the
//!   plateau under each femoral condyle's centre, collaterals along their attachments, and
//!   the patellar tendon's pull from the sagittal view.
//!
//! Pure: landmarks and parameters in, forces out.

use super::landmarks::{Mark, Radiograph, RadiographError, require};
use super::plane::{Force, P2, intersect, net, project, solve3};

/// The stance the radiograph is read as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Stance {
    /// Standing on this leg alone.
    OneLeg,
    /// Standing on both legs, each carrying half.
    TwoLeg,
}

impl Stance {
    /// Both stances.
    pub const BOTH: [Stance; 2] = [Stance::OneLeg, Stance::TwoLeg];

    /// "one-leg" or "two-leg".
    pub fn name(self) -> &'static str {
        match self {
            Stance::OneLeg => "one-leg",
            Stance::TwoLeg => "two-leg",
        }
    }
}

/// One of the three models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    /// Maquet 1976: one-leg stance resultant and lateral muscle force.
    Maquet,
    /// Kettelkamp & Chao 1972: medial and lateral contact forces.
    Kettelkamp,
    /// Minns 1981: medial and lateral contact forces with the patellar tendon.
    Minns,
}

impl Model {
    /// All three, in the study's order.
    pub const ALL: [Model; 3] = [Model::Maquet, Model::Kettelkamp, Model::Minns];

    /// The model's name.
    pub fn name(self) -> &'static str {
        match self {
            Model::Maquet => "Maquet",
            Model::Kettelkamp => "Kettelkamp",
            Model::Minns => "Minns",
        }
    }

    /// The landmarks the model needs (the study's Table 3).
    pub fn landmarks(self) -> &'static [Mark] {
        match self {
            Model::Maquet => &[Mark::CL, Mark::CM, Mark::G, Mark::H, Mark::TL, Mark::TM],
            Model::Kettelkamp => &[
                Mark::CL,
                Mark::CM,
                Mark::G,
                Mark::H,
                Mark::CA,
                Mark::CB,
                Mark::A,
                Mark::B,
                Mark::PTM,
                Mark::PTL,
                Mark::TL,
                Mark::TM,
            ],
            Model::Minns => &[
                Mark::CL,
                Mark::CM,
                Mark::G,
                Mark::H,
                Mark::PTM,
                Mark::PTL,
                Mark::PFL,
                Mark::PFM,
                Mark::TL,
                Mark::TM,
            ],
        }
    }

    /// Whether the model is defined in `stance`: Maquet's is one-leg stance by construction
    /// (the study left it out of two-leg stance for that reason).
    pub fn defined_in(self, stance: Stance) -> bool {
        !(self == Model::Maquet && stance == Stance::TwoLeg)
    }
}

/// Which body a model balances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum FreeBody {
    /// The body above the knee (Maquet): its joint force is the tibia's reaction.
    #[serde(rename = "above the knee")]
    AboveKnee,
    /// The leg below the knee (Kettelkamp, Minns): its joint forces are the contacts.
    #[serde(rename = "below the knee")]
    BelowKnee,
}

/// A named force on the model's free body, for equilibrium checks, the JSON and the plot.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct NamedForce {
    /// Short label as the study's Fig 1 writes it (R, W, P, L, F1, …).
    pub label: &'static str,
    /// What it is.
    pub what: &'static str,
    /// The force and a point on its line.
    pub force: Force,
}

/// One compartment's contact force on the tibia.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CompartmentLoad {
    /// Magnitude, N (0 when the compartment lifts off).
    pub force_n: f64,
    /// Magnitude, % body weight.
    pub force_bw_pct: f64,
    /// The compartment carries no load: its side opened and its collateral ligament holds it.
    pub lift_off: bool,
    /// The collateral ligament's tension on this side, N (0 unless the side lifted off).
    pub ligament_n: f64,
    /// Where the force acts and its direction (unit, into the tibia).
    pub at: P2,
    /// The force's line direction, unit, pointing into the tibia.
    pub direction: P2,
}

/// A model's answer for one stance.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ModelResult {
    /// Which model.
    pub model: Model,
    /// Which stance.
    pub stance: Stance,
    /// The lateral compartment (Kettelkamp's F1), `None` for Maquet.
    pub lateral: Option<CompartmentLoad>,
    /// The medial compartment (Kettelkamp's F2), `None` for Maquet.
    pub medial: Option<CompartmentLoad>,
    /// The tibiofemoral resultant on the tibia, N.
    pub resultant_n: f64,
    /// The resultant, % body weight.
    pub resultant_bw_pct: f64,
    /// Where the resultant's line crosses the plateau line (T_L–T_M).
    pub resultant_at: P2,
    /// The resultant's direction on the tibia, unit.
    pub resultant_direction: P2,
    /// The resultant's inclination from vertical, deg (positive: its lower end medial).
    pub resultant_from_vertical_deg: f64,
    /// Medial force / (medial + lateral), % (the study's medial force ratio).
    pub medial_ratio_pct: Option<f64>,
    /// Every force on the free body (they balance: forces and moments sum to zero).
    pub free_body: Vec<NamedForce>,
    /// Which body `free_body` acts on.
    pub free_body_is: FreeBody,
    /// Where the line of gravity came from, in one-leg stance (`None` in two-leg stance).
    pub gravity_line: Option<GravityLine>,
}

/// Where the one-leg line of gravity comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum GravityLine {
    /// `parameters.gravity_line_offset_m` medial of H.
    Parameter,
    /// The body's midline, between H and `H_contra`.
    Midline,
    /// Table 1's d = 0.191/2 · body height medial of H: the file gives neither of the above.
    /// It overshoots the midline of typical hips, so every one-leg load comes out too high.
    TableOneD,
}

/// Where the one-leg line of gravity comes from for `r`.
pub fn gravity_line_source(r: &Radiograph) -> GravityLine {
    match (
        r.parameters.gravity_line_offset_m,
        r.landmarks.get(Mark::HContra),
    ) {
        (Some(_), _) => GravityLine::Parameter,
        (None, Some(_)) => GravityLine::Midline,
        (None, None) => GravityLine::TableOneD,
    }
}

/// Table 1's d, m: half the hip breadth of Drillis & Contini (0.191 · body height).
pub fn table_one_d_m(r: &Radiograph) -> f64 {
    0.191 / 2.0 * r.height_m
}

/// The derived geometry every model shares.
struct Frame {
    g: P2,
    h: P2,
    ankle: P2,
    /// T_L, on the plateau line.
    plateau_at: P2,
    /// Along the plateau, lateral → medial, unit.
    plateau: P2,
    /// The plateau's proximal normal, unit.
    normal: P2,
    /// The knee centre's foot on the plateau line.
    centre: P2,
    /// Ankle → knee, unit.
    tibial_axis: P2,
    bw_n: f64,
}

fn geometry_error(r: &Radiograph, model: Model, message: String) -> RadiographError {
    RadiographError::Geometry {
        path: r.source.clone(),
        model: model.name(),
        message,
    }
}

fn point(r: &Radiograph, mark: Mark) -> P2 {
    // `require` has run for every model's landmarks before any `point` call.
    r.landmarks.get(mark).unwrap_or_default()
}

fn frame(r: &Radiograph, model: Model) -> Result<Frame, RadiographError> {
    require(r, model.name(), model.landmarks())?;
    let (g, h) = (point(r, Mark::G), point(r, Mark::H));
    let ankle = point(r, Mark::CL).mid(point(r, Mark::CM));
    let (tl, tm) = (point(r, Mark::TL), point(r, Mark::TM));
    let plateau = (tm - tl).unit().ok_or_else(|| {
        geometry_error(
            r,
            model,
            "T_L and T_M coincide: the plateau line is undefined".into(),
        )
    })?;
    if plateau.u < 0.5 {
        return Err(geometry_error(
            r,
            model,
            format!(
                "the plateau line T_L–T_M is {:.0}° from horizontal; a standing knee's is within 60°",
                plateau.z.atan2(plateau.u).to_degrees().abs()
            ),
        ));
    }
    let tibial_axis = (g - ankle)
        .unit()
        .ok_or_else(|| geometry_error(r, model, "G coincides with the ankle centre".into()))?;
    Ok(Frame {
        g,
        h,
        ankle,
        plateau_at: tl,
        plateau,
        normal: plateau.perp(),
        centre: project(g, tl, plateau),
        tibial_axis,
        bw_n: r.body_weight_n(),
    })
}

/// The horizontal position of the line of gravity in one-leg stance, m: the midline between
/// both hips when the file gives the other hip, else `d` medial of this hip (Table 1).
pub fn gravity_line_u(r: &Radiograph) -> f64 {
    let h = r.landmarks.get(Mark::H).unwrap_or_default();
    match (
        r.parameters.gravity_line_offset_m,
        r.landmarks.get(Mark::HContra),
    ) {
        (Some(d), _) => h.u + d,
        (None, Some(other)) => h.mid(other).u,
        (None, None) => h.u + table_one_d_m(r),
    }
}

/// The ground reaction on the leg: vertical, under the ankle in two-leg stance, on the line
/// of gravity in one-leg stance.
fn ground_reaction(r: &Radiograph, f: &Frame, stance: Stance) -> NamedForce {
    let (bw, u) = match stance {
        Stance::OneLeg => (r.parameters.grf_one_leg_bw, gravity_line_u(r)),
        Stance::TwoLeg => (r.parameters.grf_two_leg_bw, f.ankle.u),
    };
    NamedForce {
        label: "R",
        what: "ground reaction",
        force: Force {
            at: P2::new(u, f.ankle.z),
            vector_n: P2::UP * (bw * f.bw_n),
        },
    }
}

/// The leg-and-foot's weight at its mass centre on the knee–ankle line.
fn leg_weight(r: &Radiograph, f: &Frame, weight_bw: f64) -> NamedForce {
    NamedForce {
        label: "W",
        what: "weight of the leg below the knee",
        force: Force {
            at: f.g + (f.ankle - f.g) * r.parameters.leg_mass_centre_fraction,
            vector_n: P2::UP * (-weight_bw * f.bw_n),
        },
    }
}

/// Evaluates one model in one stance.
pub fn evaluate(
    r: &Radiograph,
    model: Model,
    stance: Stance,
) -> Result<ModelResult, RadiographError> {
    if !model.defined_in(stance) {
        return Err(geometry_error(
            r,
            model,
            "defined for one-leg stance only (the study left it out of two-leg stance)".into(),
        ));
    }
    let f = frame(r, model)?;
    match model {
        Model::Maquet => maquet(r, &f),
        Model::Kettelkamp => kettelkamp(r, &f, stance),
        Model::Minns => minns(r, &f, stance),
    }
}

/// Maquet: moments about G on the body above the knee give L; R = P + L (Maquet 1976, as
/// the study's Fig 1A draws it).
fn maquet(r: &Radiograph, f: &Frame) -> Result<ModelResult, RadiographError> {
    let p = NamedForce {
        label: "P",
        what: "partial body weight on the line of gravity",
        force: Force {
            at: P2::new(gravity_line_u(r), f.g.z),
            vector_n: P2::UP * (-r.parameters.maquet_partial_body_weight_bw * f.bw_n),
        },
    };
    // The lateral muscles (tensor fasciae latae and gluteus maximus through the iliotibial
    // tract, and biceps) insert at the lateral tibial condyle and run along the thigh: their
    // pull on the body above the knee is down the femur's mechanical axis, through T_L.
    let thigh_down = (f.g - f.h)
        .unit()
        .ok_or_else(|| geometry_error(r, Model::Maquet, "H coincides with G".into()))?;
    let tract_at = point(r, Mark::TL);
    let unit_moment = Force {
        at: tract_at,
        vector_n: thigh_down,
    }
    .moment_about(f.g);
    let p_moment = p.force.moment_about(f.g);
    let l_n = -p_moment / unit_moment;
    if !(unit_moment.abs() > 1e-4 && l_n > 0.0) {
        return Err(geometry_error(
            r,
            Model::Maquet,
            format!(
                "the line of gravity passes {:.0} mm lateral of G, so no lateral muscle force balances it; check H_contra or parameters.gravity_line_offset_m",
                (f.g.u - p.force.at.u) * 1e3
            ),
        ));
    }
    let l = NamedForce {
        label: "L",
        what: "lateral muscles (iliotibial tract)",
        force: Force {
            at: tract_at,
            vector_n: thigh_down * l_n,
        },
    };
    let on_tibia = p.force.vector_n + l.force.vector_n;
    let reaction = NamedForce {
        label: "R",
        what: "joint reaction from the tibia",
        force: Force {
            at: f.g,
            vector_n: -on_tibia,
        },
    };
    let direction = on_tibia.unit().unwrap_or(-P2::UP);
    let crossing = intersect(f.g, direction, f.plateau_at, f.plateau).unwrap_or(f.centre);
    Ok(result(
        r,
        Model::Maquet,
        Stance::OneLeg,
        None,
        None,
        on_tibia,
        crossing,
        vec![p, l, reaction],
        FreeBody::AboveKnee,
    ))
}

/// A contact line: where a compartment's force acts and its direction into the tibia.
struct Contact {
    at: P2,
    into_tibia: P2,
}

/// A collateral ligament: its tibial attachment and the direction it pulls the tibia.
struct Ligament {
    at: P2,
    pull: P2,
}

/// Kettelkamp: each contact force along the line from its condyle's centre of curvature
/// through its contact point (Kettelkamp & Chao 1972, as the study's Fig 1B and Table 3 give
/// it); collaterals at the plateau's edges along the tibial axis.
fn kettelkamp(r: &Radiograph, f: &Frame, stance: Stance) -> Result<ModelResult, RadiographError> {
    let contact = |centre: Mark, at: Mark| -> Result<Contact, RadiographError> {
        let (c, p) = (point(r, centre), point(r, at));
        let into_tibia = (p - c).unit().filter(|d| d.dot(f.normal) < -0.5).ok_or_else(|| {
            geometry_error(
                r,
                Model::Kettelkamp,
                format!(
                    "{} must lie proximal of {} (a condyle's centre of curvature is above its contact point)",
                    centre.name(),
                    at.name()
                ),
            )
        })?;
        Ok(Contact { at: p, into_tibia })
    };
    let lateral = contact(Mark::CA, Mark::A)?;
    let medial = contact(Mark::CB, Mark::B)?;
    let ligaments = [
        Ligament {
            at: point(r, Mark::PTL),
            pull: f.tibial_axis,
        },
        Ligament {
            at: point(r, Mark::PTM),
            pull: f.tibial_axis,
        },
    ];
    let known = vec![
        ground_reaction(r, f, stance),
        leg_weight(r, f, r.parameters.kettelkamp_leg_weight_bw),
    ];
    tibial_model(
        r,
        f,
        Model::Kettelkamp,
        stance,
        known,
        [lateral, medial],
        ligaments,
    )
}

/// Minns: contact forces normal to the plateau (Θ = 0) under each femoral condyle's centre,
/// collaterals along their femoral-to-tibial attachments (β = 0), and the patellar tendon
/// PT's frontal component (Minns 1981, as the study's Fig 1C–D and Table 1 give it).
fn minns(r: &Radiograph, f: &Frame, stance: Stance) -> Result<ModelResult, RadiographError> {
    let p = &r.parameters;
    let under_condyle = |extreme: Mark| Contact {
        at: project(point(r, extreme).mid(f.g), f.plateau_at, f.plateau),
        into_tibia: -f.normal,
    };
    let ligament = |femoral: Mark, tibial: Mark| -> Result<Ligament, RadiographError> {
        let at = point(r, tibial);
        let pull = (point(r, femoral) - at)
            .unit()
            .filter(|d| d.dot(f.normal) > 0.5)
            .ok_or_else(|| {
                geometry_error(
                    r,
                    Model::Minns,
                    format!(
                        "{} must lie proximal of {} (the collateral runs from femur down to tibia)",
                        femoral.name(),
                        tibial.name()
                    ),
                )
            })?;
        Ok(Ligament { at, pull })
    };
    let ligaments = [
        ligament(Mark::PFL, Mark::PTL)?,
        ligament(Mark::PFM, Mark::PTM)?,
    ];
    let grf = ground_reaction(r, f, stance);
    let (psi_deg, depth_m) = match r.sagittal {
        Some(s) => (s.patellar_tendon_angle_deg, s.tuberosity_depth_m),
        None => (p.minns_psi_deg, p.minns_tuberosity_depth_m),
    };
    // PT pulls the tuberosity up the tibia, tilted φ laterally (−u) in the frontal plane;
    // the sagittal tilt ψ takes PT·sin ψ out of the frontal plane.
    let tendon_n = p.minns_patellar_tendon_per_grf * grf.force.vector_n.norm();
    let tendon = NamedForce {
        label: "PT",
        what: "patellar tendon (frontal component)",
        force: Force {
            at: f.centre - f.tibial_axis * depth_m,
            vector_n: f.tibial_axis.rotated(p.minns_phi_deg.to_radians())
                * (tendon_n * psi_deg.to_radians().cos()),
        },
    };
    let known = vec![grf, leg_weight(r, f, p.minns_leg_weight_bw), tendon];
    let contacts = [under_condyle(Mark::PFL), under_condyle(Mark::PFM)];
    tibial_model(r, f, Model::Minns, stance, known, contacts, ligaments)
}

/// The leg below the knee in equilibrium: the known loads, both contact forces (or one and
/// the opposite collateral when a side lifts off) and the joint shear along the plateau,
/// which the frontal models leave to the tibial eminence and cruciates (or an implant's
/// congruent insert).
fn tibial_model(
    r: &Radiograph,
    f: &Frame,
    model: Model,
    stance: Stance,
    known: Vec<NamedForce>,
    [lateral, medial]: [Contact; 2],
    [lateral_ligament, medial_ligament]: [Ligament; 2],
) -> Result<ModelResult, RadiographError> {
    let contacts = [&lateral, &medial];
    let ligaments = [&lateral_ligament, &medial_ligament];
    let solved = tibial_equilibrium(r, f, model, &known, contacts, ligaments)?;
    let free_body = tibial_free_body(known, f, contacts, ligaments, &solved);
    let TibialForces {
        f_lat,
        f_med,
        t_lat,
        t_med,
        ..
    } = solved;
    let (on_tibia, crossing) = contact_resultant(f, contacts, f_lat, f_med);
    let bw = f.bw_n;
    let compartment = |c: &Contact, force_n: f64, ligament_n: f64| CompartmentLoad {
        force_n,
        force_bw_pct: 100.0 * force_n / bw,
        lift_off: force_n <= 0.0,
        ligament_n,
        at: c.at,
        direction: c.into_tibia,
    };
    Ok(result(
        r,
        model,
        stance,
        Some(compartment(&lateral, f_lat, t_lat)),
        Some(compartment(&medial, f_med, t_med)),
        on_tibia,
        crossing,
        free_body,
        FreeBody::BelowKnee,
    ))
}

/// The magnitudes, N, that hold the leg below the knee in equilibrium: the lateral and medial
/// contact forces F1 and F2, the lateral and medial collateral tensions P and Q (non-zero only
/// on a side whose compartment lifted off), and the joint shear S along the plateau.
struct TibialForces {
    f_lat: f64,
    f_med: f64,
    t_lat: f64,
    t_med: f64,
    s: f64,
}

/// Solves the tibia's equilibrium under the `known` loads for both contact forces and the
/// shear; when one compartment would pull rather than push, solves again with that side's
/// collateral in its place. Fails on degenerate lines or when no solution is compressive.
fn tibial_equilibrium(
    r: &Radiograph,
    f: &Frame,
    model: Model,
    known: &[NamedForce],
    [lateral, medial]: [&Contact; 2],
    [lateral_ligament, medial_ligament]: [&Ligament; 2],
) -> Result<TibialForces, RadiographError> {
    let forces: Vec<Force> = known.iter().map(|k| k.force).collect();
    let (load, load_moment) = net(&forces, f.centre);
    let column = |at: P2, d: P2| [d.u, d.z, (at - f.centre).cross(d)];
    let shear = column(f.centre, f.plateau);
    let solve = |a: [f64; 3], b: [f64; 3]| {
        let m = [
            [a[0], b[0], shear[0]],
            [a[1], b[1], shear[1]],
            [a[2], b[2], shear[2]],
        ];
        solve3(m, [-load.u, -load.z, -load_moment])
    };
    let singular = || {
        geometry_error(
            r,
            model,
            "the contact and ligament lines are degenerate (coincident or parallel landmarks)"
                .into(),
        )
    };
    let lat_col = column(lateral.at, lateral.into_tibia);
    let med_col = column(medial.at, medial.into_tibia);
    let both = solve(lat_col, med_col).ok_or_else(singular)?;
    // A compartment that would pull rather than push lifts off; its collateral then holds the
    // joint and the other compartment takes the load (the study's lift-off, Tables 4–5).
    let (f_lat, f_med, t_lat, t_med, s) = if both[0] < 0.0 && both[1] >= 0.0 {
        let x = solve(column(lateral_ligament.at, lateral_ligament.pull), med_col)
            .ok_or_else(singular)?;
        (0.0, x[1], x[0], 0.0, x[2])
    } else if both[1] < 0.0 && both[0] >= 0.0 {
        let x = solve(lat_col, column(medial_ligament.at, medial_ligament.pull))
            .ok_or_else(singular)?;
        (x[0], 0.0, 0.0, x[1], x[2])
    } else {
        (both[0], both[1], 0.0, 0.0, both[2])
    };
    if f_lat < 0.0 || f_med < 0.0 || t_lat < 0.0 || t_med < 0.0 {
        return Err(geometry_error(
            r,
            model,
            "the loads pull the joint apart (no compressive solution): check the stance loads and the landmarks' sides".into(),
        ));
    }
    Ok(TibialForces {
        f_lat,
        f_med,
        t_lat,
        t_med,
        s,
    })
}

/// The tibia's free body: the `known` loads, then F1, F2, the collaterals that carry a
/// tension and the shear S.
fn tibial_free_body(
    known: Vec<NamedForce>,
    f: &Frame,
    [lateral, medial]: [&Contact; 2],
    [lateral_ligament, medial_ligament]: [&Ligament; 2],
    x: &TibialForces,
) -> Vec<NamedForce> {
    let mut free_body = known;
    let mut push = |label, what, at: P2, vector_n: P2| {
        free_body.push(NamedForce {
            label,
            what,
            force: Force { at, vector_n },
        })
    };
    push(
        "F1",
        "lateral contact force",
        lateral.at,
        lateral.into_tibia * x.f_lat,
    );
    push(
        "F2",
        "medial contact force",
        medial.at,
        medial.into_tibia * x.f_med,
    );
    if x.t_lat > 0.0 {
        push(
            "P",
            "lateral collateral ligament",
            lateral_ligament.at,
            lateral_ligament.pull * x.t_lat,
        );
    }
    if x.t_med > 0.0 {
        push(
            "Q",
            "medial collateral ligament",
            medial_ligament.at,
            medial_ligament.pull * x.t_med,
        );
    }
    push(
        "S",
        "joint shear along the plateau",
        f.centre,
        f.plateau * x.s,
    );
    free_body
}

/// The two contact forces' resultant on the tibia and the point where its line crosses the
/// plateau (the centre when the resultant runs along the plateau).
fn contact_resultant(
    f: &Frame,
    [lateral, medial]: [&Contact; 2],
    f_lat: f64,
    f_med: f64,
) -> (P2, P2) {
    let on_tibia = lateral.into_tibia * f_lat + medial.into_tibia * f_med;
    let contact_moment = Force {
        at: lateral.at,
        vector_n: lateral.into_tibia * f_lat,
    }
    .moment_about(f.centre)
        + Force {
            at: medial.at,
            vector_n: medial.into_tibia * f_med,
        }
        .moment_about(f.centre);
    // The resultant's line meets the plateau where its moment about the centre equals the two
    // contact forces' moment.
    let along = f.plateau.cross(on_tibia);
    let crossing = if along.abs() > 1e-9 {
        f.centre + f.plateau * (contact_moment / along)
    } else {
        f.centre
    };
    (on_tibia, crossing)
}

#[allow(clippy::too_many_arguments)] // one constructor for all three models' answers
fn result(
    r: &Radiograph,
    model: Model,
    stance: Stance,
    lateral: Option<CompartmentLoad>,
    medial: Option<CompartmentLoad>,
    on_tibia: P2,
    crossing: P2,
    free_body: Vec<NamedForce>,
    free_body_is: FreeBody,
) -> ModelResult {
    let bw = r.body_weight_n();
    let direction = on_tibia.unit().unwrap_or(-P2::UP);
    let medial_ratio_pct = lateral.zip(medial).and_then(|(l, m)| {
        let sum = l.force_n + m.force_n;
        (sum > 0.0).then(|| 100.0 * m.force_n / sum)
    });
    ModelResult {
        model,
        stance,
        lateral,
        medial,
        resultant_n: on_tibia.norm(),
        resultant_bw_pct: 100.0 * on_tibia.norm() / bw,
        resultant_at: crossing,
        resultant_direction: direction,
        resultant_from_vertical_deg: direction.u.atan2(-direction.z).to_degrees(),
        medial_ratio_pct,
        free_body,
        free_body_is,
        gravity_line: (stance == Stance::OneLeg).then(|| gravity_line_source(r)),
    }
}

/// The mechanical tibiofemoral (hip–knee–ankle) angle, deg: positive varus (the knee lateral
/// of the hip–ankle line), negative valgus.
pub fn varus_deg(r: &Radiograph) -> Option<f64> {
    let l = &r.landmarks;
    let (h, g) = (l.get(Mark::H)?, l.get(Mark::G)?);
    let ankle = l.get(Mark::CL)?.mid(l.get(Mark::CM)?);
    let (femur, tibia) = ((g - h).unit()?, (ankle - g).unit()?);
    Some(femur.cross(tibia).atan2(femur.dot(tibia)).to_degrees())
}

/// The anatomical tibiofemoral angle, deg: the femur's anatomical axis (F → G, down the
/// distal shaft) against the tibia's mechanical axis (G → ankle), positive varus, negative
/// valgus. A typical knee reads about 5–7° more valgus than its mechanical angle.
pub fn anatomical_varus_deg(r: &Radiograph) -> Option<f64> {
    let l = &r.landmarks;
    let (f, g) = (l.get(Mark::F)?, l.get(Mark::G)?);
    let ankle = l.get(Mark::CL)?.mid(l.get(Mark::CM)?);
    let (femur, tibia) = ((g - f).unit()?, (ankle - g).unit()?);
    Some(femur.cross(tibia).atan2(femur.dot(tibia)).to_degrees())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::offline::radiograph::construct::{LegShape, build};
    use crate::offline::radiograph::landmarks::Side;
    use proptest::prelude::*;

    fn shape() -> impl Strategy<Value = (LegShape, [f64; 4])> {
        (
            prop_oneof![Just(Side::Right), Just(Side::Left)],
            40.0..150.0f64,
            1.45..2.0f64,
            -8.0..8.0f64,
            // Landmark jitter: contact points, condyle centres and plateau tilt, m.
            proptest::array::uniform4(-0.004..0.004f64),
        )
            .prop_map(|(side, mass_kg, height_m, varus_deg, jitter)| {
                (
                    LegShape {
                        side,
                        mass_kg,
                        height_m,
                        varus_deg,
                    },
                    jitter,
                )
            })
    }

    fn jittered(shape: LegShape, j: [f64; 4]) -> Radiograph {
        let mut r = build(shape);
        let l = &mut r.landmarks;
        let moved = |l: &Landmarks, m: Mark, d: P2| l.get(m).unwrap_or_default() + d;
        let (a, b, ca, tm) = (
            moved(l, Mark::A, P2::new(j[0], 0.0)),
            moved(l, Mark::B, P2::new(j[1], 0.0)),
            moved(l, Mark::CA, P2::new(j[2], 0.0)),
            moved(l, Mark::TM, P2::new(0.0, j[3])),
        );
        l.set(Mark::A, a);
        l.set(Mark::B, b);
        l.set(Mark::CA, ca);
        l.set(Mark::TM, tm);
        r
    }

    use crate::offline::radiograph::landmarks::Landmarks;

    proptest! {
        /// Every model's free body balances: forces and moments (about the knee and about a
        /// far point) sum to zero to rounding, and no compartment pulls.
        #[test]
        fn every_model_is_in_equilibrium((shape, jitter) in shape()) {
            let r = jittered(shape, jitter);
            let bw = r.body_weight_n();
            for model in Model::ALL {
                for stance in Stance::BOTH.into_iter().filter(|s| model.defined_in(*s)) {
                    let x = evaluate(&r, model, stance).unwrap();
                    let forces: Vec<Force> = x.free_body.iter().map(|f| f.force).collect();
                    for about in [r.landmarks.get(Mark::G).unwrap(), P2::new(3.0, -2.0)] {
                        let (f, m) = net(&forces, about);
                        prop_assert!(f.norm() < 1e-9 * bw, "{model:?} {stance:?}: net force {f:?}");
                        prop_assert!(m.abs() < 1e-9 * bw, "{model:?} {stance:?}: net moment {m}");
                    }
                    for c in [x.lateral, x.medial].into_iter().flatten() {
                        prop_assert!(c.force_n >= 0.0 && c.ligament_n >= 0.0);
                        prop_assert!(c.lift_off == (c.force_n <= 0.0));
                    }
                }
            }
        }

        /// A left leg mirrored into a right leg (the film flipped left to right, the side
        /// swapped) gives the same forces.
        #[test]
        fn a_mirrored_leg_gives_the_same_forces((shape, jitter) in shape()) {
            let left = jittered(LegShape { side: Side::Left, ..shape }, jitter);
            let text = crate::offline::radiograph::construct::to_toml(&left, 0.2, "left");
            let mut mirrored = String::new();
            for line in text.lines() {
                // `NAME = [x, y]` lines: x → 20000 − x.
                match line.split_once(" = [").and_then(|(name, rest)| {
                    let (x, y) = rest.trim_end_matches(']').split_once(", ")?;
                    Some((name, 20000.0 - x.parse::<f64>().ok()?, y))
                }) {
                    Some((name, x, y)) => mirrored.push_str(&format!("{name} = [{x}, {y}]\n")),
                    None => mirrored.push_str(&format!("{}\n", line.replace("side = \"left\"", "side = \"right\""))),
                }
            }
            let a = crate::offline::radiograph::landmarks::parse(&text, "left").unwrap();
            let b = crate::offline::radiograph::landmarks::parse(&mirrored, "right").unwrap();
            prop_assert_eq!(b.side, Side::Right);
            for model in Model::ALL {
                for stance in Stance::BOTH.into_iter().filter(|s| model.defined_in(*s)) {
                    let (x, y) = (evaluate(&a, model, stance).unwrap(), evaluate(&b, model, stance).unwrap());
                    let tolerance = 1e-6 * x.resultant_n.max(1.0);
                    prop_assert!((x.resultant_n - y.resultant_n).abs() < tolerance);
                    for (p, q) in [(x.medial, y.medial), (x.lateral, y.lateral)] {
                        if let (Some(p), Some(q)) = (p, q) {
                            prop_assert!((p.force_n - q.force_n).abs() < tolerance);
                            prop_assert_eq!(p.lift_off, q.lift_off);
                        }
                    }
                }
            }
        }
    }
}
