//! The model file: its serde shape (`genu-muscle-model/2`, and `/1` without physiology) and
//! the checks that turn it into a [`MuscleModel`]. Loading allocates; nothing here runs per
//! frame.

use serde::Deserialize;

use genu_schemas::Leg;

use super::physiology::Thelen2003;
use super::{
    COORDINATE_NAMES, CheckPoint, Fitted, KNEE, KneeLine, MAX_DEGREE, MAX_MONOMIALS,
    MAX_MUSCLES_PER_LEG, ModelError, MonomialStep, Muscle, MuscleGroup, MuscleModel,
    SegmentLengths, Terms,
};
use crate::source_error::SourceError;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawModel {
    format: String,
    provenance: serde_json::Value,
    coordinates: Vec<String>,
    segments: RawSegmentsByLeg,
    muscles: Vec<RawMuscle>,
    #[serde(default)]
    checks: Vec<RawCheck>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSegmentsByLeg {
    right: SegmentLengths,
    left: SegmentLengths,
}
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMuscle {
    name: String,
    leg: String,
    group: MuscleGroup,
    max_isometric_force_n: f64,
    crosses: Vec<String>,
    moment_arms: std::collections::BTreeMap<String, RawPoly>,
    knee_line: Option<RawKneeLine>,
    /// `/2` only.
    #[serde(default)]
    thelen2003: Option<Thelen2003>,
    /// `/2` only.
    #[serde(default)]
    musculotendon_length_m: Option<RawPoly>,
    #[serde(default)]
    fit: serde_json::Value,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawKneeLine {
    medial_offset_m: RawPoly,
    axial_cosine: RawPoly,
    frontal_moment_arm_m: RawPoly,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPoly {
    vars: Vec<String>,
    center: Vec<f64>,
    half_range: Vec<f64>,
    exponents: Vec<Vec<u8>>,
    coefficients: Vec<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCheck {
    leg: String,
    q_rad: Vec<f64>,
    muscles: std::collections::BTreeMap<String, RawCheckMuscle>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCheckMuscle {
    moment_arms_m: std::collections::BTreeMap<String, f64>,
    medial_offset_m: Option<f64>,
    axial_cosine: Option<f64>,
    /// `/2` only.
    #[serde(default)]
    musculotendon_length_m: Option<f64>,
}

fn leg_from(name: &str) -> Option<Leg> {
    match name {
        "right" => Some(Leg::Right),
        "left" => Some(Leg::Left),
        _ => None,
    }
}

fn coordinate_index(name: &str) -> Option<usize> {
    COORDINATE_NAMES.iter().position(|c| *c == name)
}

/// Builds the monomial table while fitted quantities are converted.
struct MonomialTable {
    exponents: Vec<[u8; 5]>,
    index: std::collections::HashMap<[u8; 5], u16>,
}

impl MonomialTable {
    fn new() -> Self {
        let mut t = MonomialTable {
            exponents: vec![[0; 5]],
            index: std::collections::HashMap::new(),
        };
        t.index.insert([0; 5], 0);
        t
    }

    /// Index of a monomial, adding it and every lower monomial it is built from.
    fn intern(&mut self, e: [u8; 5]) -> Result<u16, String> {
        if let Some(&i) = self.index.get(&e) {
            return Ok(i);
        }
        // Parent: the same exponents with one power of the first used variable removed.
        let var = e.iter().position(|&p| p > 0).unwrap_or(0);
        let mut parent = e;
        parent[var] -= 1;
        self.intern(parent)?;
        if self.exponents.len() >= MAX_MONOMIALS {
            return Err(format!("more than {MAX_MONOMIALS} distinct monomials"));
        }
        let i = self.exponents.len() as u16;
        self.exponents.push(e);
        self.index.insert(e, i);
        Ok(i)
    }

    fn steps(&self) -> Vec<MonomialStep> {
        self.exponents
            .iter()
            .map(|e| match e.iter().position(|&p| p > 0) {
                None => MonomialStep { parent: 0, var: 0 },
                Some(var) => {
                    let mut parent = *e;
                    parent[var] -= 1;
                    MonomialStep {
                        parent: self.index[&parent],
                        var: var as u8,
                    }
                }
            })
            .collect()
    }
}

/// The format this loader writes about; `/1` files (no physiology) still load.
pub(super) const FORMAT_V2: &str = "genu-muscle-model/2";
const FORMAT_V1: &str = "genu-muscle-model/1";

/// Builds the error for one file.
struct Origin<'a>(&'a str);

impl Origin<'_> {
    fn bad(&self, what: &str, message: String) -> ModelError {
        ModelError::Invalid {
            origin: self.0.to_string(),
            what: what.to_string(),
            message,
        }
    }
}

/// State shared while a file's polynomials are converted: one monomial table and one
/// normalisation per coordinate for the whole model, the terms per leg.
struct Builder {
    table: MonomialTable,
    normalisation: [Option<(f64, f64)>; 5],
    terms: [Terms; 2],
}

impl MuscleModel {
    /// Reads and validates a model file.
    pub fn from_file(path: &std::path::Path) -> Result<MuscleModel, ModelError> {
        let text = SourceError::read_to_string(path, "muscle model")?;
        MuscleModel::from_json(&text, &path.display().to_string())
    }

    /// Parses and validates a model. `origin` names it in errors.
    ///
    /// `genu-muscle-model/2` files must give every muscle its Thelen 2003 parameters and its
    /// musculotendon length; `/1` files (from before) must not, and load with physiology
    /// unavailable ([`MuscleModel::has_physiology`] false, lengths NaN).
    pub fn from_json(text: &str, origin: &str) -> Result<MuscleModel, ModelError> {
        let raw: RawModel =
            serde_json::from_str(text).map_err(|e| SourceError::parse(origin, e.to_string()))?;
        let origin = Origin(origin);
        let physiology = check_header(&raw, &origin)?;
        let segments = [raw.segments.right, raw.segments.left];
        let mut builder = Builder {
            table: MonomialTable::new(),
            normalisation: [None; 5],
            terms: Default::default(),
        };
        let mut legs: [Vec<Muscle>; 2] = [Vec::new(), Vec::new()];
        for m in &raw.muscles {
            let (leg, muscle) = builder.muscle(m, physiology, &origin)?;
            let list = &mut legs[leg.index()];
            if list.iter().any(|x| x.name == m.name) {
                return Err(origin.bad(&format!("muscle {}: name", m.name), "appears twice".into()));
            }
            if list.len() == MAX_MUSCLES_PER_LEG {
                return Err(origin.bad(
                    &format!("muscle {}: leg", m.name),
                    format!("more than {MAX_MUSCLES_PER_LEG} muscles"),
                ));
            }
            list.push(muscle);
        }
        for leg in Leg::BOTH {
            if legs[leg.index()].is_empty() {
                return Err(origin.bad("muscles", format!("no muscles for the {} leg", leg.name())));
            }
        }
        let mut center = [0.0; 5];
        let mut half_range = [1.0; 5];
        for (j, n) in builder.normalisation.iter().enumerate() {
            if let Some((c, h)) = n {
                center[j] = *c;
                half_range[j] = *h;
            }
        }
        let checks = convert_checks(&raw.checks, &legs, &origin)?;
        Ok(MuscleModel {
            legs,
            terms: builder.terms,
            segments,
            center,
            half_range,
            steps: builder.table.steps(),
            checks,
            provenance: raw.provenance,
            physiology,
        })
    }
}

/// Format, coordinates and segments; returns whether the format carries physiology.
fn check_header(raw: &RawModel, origin: &Origin) -> Result<bool, ModelError> {
    let physiology = match raw.format.as_str() {
        FORMAT_V2 => true,
        FORMAT_V1 => false,
        other => {
            return Err(origin.bad(
                "format",
                format!("expected \"{FORMAT_V2}\" (or the older \"{FORMAT_V1}\"), found {other:?}"),
            ));
        }
    };
    if raw.coordinates != COORDINATE_NAMES {
        return Err(origin.bad(
            "coordinates",
            format!("expected {COORDINATE_NAMES:?}, found {:?}", raw.coordinates),
        ));
    }
    for s in [&raw.segments.right, &raw.segments.left] {
        for (what, v) in [
            ("thigh_length_m", s.thigh_length_m),
            ("shank_length_m", s.shank_length_m),
        ] {
            if !(v.is_finite() && (0.1..=1.0).contains(&v)) {
                return Err(origin.bad(
                    &format!("segments.{what}"),
                    format!("must be 0.1–1 m, got {v}"),
                ));
            }
        }
    }
    Ok(physiology)
}

/// One muscle being converted: what its errors name, and what its polynomials may use.
struct MuscleContext<'a> {
    m: &'a RawMuscle,
    origin: &'a Origin<'a>,
    crosses_mask: u8,
    leg: Leg,
}

impl MuscleContext<'_> {
    fn bad(&self, field: &str, message: String) -> ModelError {
        self.origin
            .bad(&format!("muscle {}: {field}", self.m.name), message)
    }
}

impl Builder {
    /// One muscle: leg, force, crossings, moment arms, knee line and physiology.
    fn muscle(
        &mut self,
        m: &RawMuscle,
        physiology: bool,
        origin: &Origin,
    ) -> Result<(Leg, Muscle), ModelError> {
        let what = |field: &str| format!("muscle {}: {field}", m.name);
        let leg = leg_from(&m.leg).ok_or_else(|| {
            origin.bad(
                &what("leg"),
                format!("must be right or left, got {:?}", m.leg),
            )
        })?;
        if !(m.max_isometric_force_n.is_finite() && m.max_isometric_force_n > 0.0) {
            return Err(origin.bad(
                &what("max_isometric_force_n"),
                format!("must be > 0, got {}", m.max_isometric_force_n),
            ));
        }
        let crosses_mask = crosses_mask(m).map_err(|msg| origin.bad(&what("crosses"), msg))?;
        let ctx = MuscleContext {
            m,
            origin,
            crosses_mask,
            leg,
        };
        let moment_arms = self.moment_arms(&ctx)?;
        let knee_line = self.knee_line(&ctx)?;
        let (thelen2003, musculotendon_length) = self.physiology(&ctx, physiology)?;
        let muscle = Muscle {
            name: m.name.clone(),
            group: m.group,
            max_isometric_force_n: m.max_isometric_force_n,
            crosses_mask,
            fit: m.fit.clone(),
            thelen2003,
            moment_arms,
            knee_line,
            musculotendon_length,
        };
        Ok((leg, muscle))
    }

    fn convert(
        &mut self,
        ctx: &MuscleContext,
        field: &str,
        p: &RawPoly,
    ) -> Result<Fitted, ModelError> {
        self.poly(p, ctx.crosses_mask, ctx.leg)
            .map_err(|msg| ctx.bad(field, msg))
    }

    /// One polynomial per crossed coordinate, none for the others.
    fn moment_arms(&mut self, ctx: &MuscleContext) -> Result<[Option<Fitted>; 5], ModelError> {
        let mut moment_arms: [Option<Fitted>; 5] = Default::default();
        for (coord, poly) in &ctx.m.moment_arms {
            let j = coordinate_index(coord)
                .filter(|j| ctx.crosses_mask & (1 << j) != 0)
                .ok_or_else(|| {
                    ctx.bad(
                        "moment_arms",
                        format!("{coord:?} is not a coordinate it crosses"),
                    )
                })?;
            moment_arms[j] = Some(self.convert(ctx, &format!("moment_arms.{coord}"), poly)?);
        }
        for (j, name) in COORDINATE_NAMES.iter().enumerate() {
            if ctx.crosses_mask & (1 << j) != 0 && moment_arms[j].is_none() {
                return Err(ctx.bad("moment_arms", format!("missing {name}")));
            }
        }
        Ok(moment_arms)
    }

    /// Present exactly for knee-crossing muscles.
    fn knee_line(&mut self, ctx: &MuscleContext) -> Result<Option<KneeLine>, ModelError> {
        match (&ctx.m.knee_line, ctx.crosses_mask & (1 << KNEE) != 0) {
            (Some(line), true) => Ok(Some(KneeLine {
                medial_offset: self.convert(
                    ctx,
                    "knee_line.medial_offset_m",
                    &line.medial_offset_m,
                )?,
                axial_cosine: self.convert(ctx, "knee_line.axial_cosine", &line.axial_cosine)?,
                frontal_moment_arm: self.convert(
                    ctx,
                    "knee_line.frontal_moment_arm_m",
                    &line.frontal_moment_arm_m,
                )?,
            })),
            (None, false) => Ok(None),
            (Some(_), false) => Err(ctx.bad(
                "knee_line",
                "given, but the muscle does not cross the knee".into(),
            )),
            (None, true) => Err(ctx.bad("knee_line", "missing for a knee-crossing muscle".into())),
        }
    }

    /// Thelen parameters and the length polynomial: both in a `/2` file, neither in a `/1`.
    fn physiology(
        &mut self,
        ctx: &MuscleContext,
        physiology: bool,
    ) -> Result<(Option<Thelen2003>, Option<Fitted>), ModelError> {
        let missing = |field: &str| {
            ctx.bad(
                field,
                format!(
                    "missing; {FORMAT_V2} requires it for every muscle \
                     (re-export with models/export_gait2392.py)"
                ),
            )
        };
        match (physiology, &ctx.m.thelen2003, &ctx.m.musculotendon_length_m) {
            (true, Some(t), Some(l)) => {
                t.validate().map_err(|msg| ctx.bad("thelen2003", msg))?;
                Ok((
                    Some(*t),
                    Some(self.convert(ctx, "musculotendon_length_m", l)?),
                ))
            }
            (true, None, _) => Err(missing("thelen2003")),
            (true, _, None) => Err(missing("musculotendon_length_m")),
            (false, None, None) => Ok((None, None)),
            (false, _, _) => Err(ctx.bad(
                "thelen2003 / musculotendon_length_m",
                format!("are {FORMAT_V2} fields; set \"format\" to \"{FORMAT_V2}\""),
            )),
        }
    }

    fn poly(&mut self, p: &RawPoly, crosses_mask: u8, leg: Leg) -> Result<Fitted, String> {
        convert_poly(
            p,
            crosses_mask,
            &mut self.normalisation,
            &mut self.table,
            &mut self.terms[leg.index()],
        )
    }
}

fn crosses_mask(m: &RawMuscle) -> Result<u8, String> {
    let mut mask = 0u8;
    for c in &m.crosses {
        let j = coordinate_index(c).ok_or_else(|| format!("unknown coordinate {c:?}"))?;
        mask |= 1 << j;
    }
    if mask == 0 {
        return Err("crosses no coordinate".into());
    }
    Ok(mask)
}

fn convert_checks(
    raw: &[RawCheck],
    legs: &[Vec<Muscle>; 2],
    origin: &Origin,
) -> Result<Vec<CheckPoint>, ModelError> {
    let mut checks = Vec::with_capacity(raw.len());
    for (k, c) in raw.iter().enumerate() {
        let what = format!("checks[{k}]");
        let leg = leg_from(&c.leg).ok_or_else(|| origin.bad(&what, format!("leg {:?}", c.leg)))?;
        let q_rad: [f64; 5] = c.q_rad.as_slice().try_into().map_err(|_| {
            origin.bad(
                &what,
                format!("q_rad needs 5 values, has {}", c.q_rad.len()),
            )
        })?;
        let mut values = Vec::with_capacity(c.muscles.len());
        let mut musculotendon_length_m = Vec::with_capacity(c.muscles.len());
        for (name, v) in &c.muscles {
            let i = legs[leg.index()]
                .iter()
                .position(|m| &m.name == name)
                .ok_or_else(|| origin.bad(&what, format!("unknown muscle {name:?}")))?;
            let mut arms = [f64::NAN; 5];
            for (coord, r) in &v.moment_arms_m {
                let j = coordinate_index(coord)
                    .ok_or_else(|| origin.bad(&what, format!("unknown coordinate {coord:?}")))?;
                arms[j] = *r;
            }
            values.push((
                i,
                arms,
                v.medial_offset_m.unwrap_or(f64::NAN),
                v.axial_cosine.unwrap_or(f64::NAN),
            ));
            musculotendon_length_m.push(v.musculotendon_length_m.unwrap_or(f64::NAN));
        }
        checks.push(CheckPoint {
            leg,
            q_rad,
            values,
            musculotendon_length_m,
        });
    }
    Ok(checks)
}

fn convert_poly(
    p: &RawPoly,
    crosses_mask: u8,
    normalisation: &mut [Option<(f64, f64)>; 5],
    table: &mut MonomialTable,
    terms: &mut Terms,
) -> Result<Fitted, String> {
    let n = p.vars.len();
    if p.center.len() != n || p.half_range.len() != n {
        return Err(format!(
            "vars, center and half_range differ in length ({n}, {}, {})",
            p.center.len(),
            p.half_range.len()
        ));
    }
    if p.exponents.len() != p.coefficients.len() {
        return Err(format!(
            "{} exponent rows for {} coefficients",
            p.exponents.len(),
            p.coefficients.len()
        ));
    }
    if p.coefficients.is_empty() {
        return Err("no terms".into());
    }
    let mut var_index = Vec::with_capacity(n);
    for (k, v) in p.vars.iter().enumerate() {
        let j = coordinate_index(v).ok_or_else(|| format!("unknown variable {v:?}"))?;
        if crosses_mask & (1 << j) == 0 {
            return Err(format!("depends on {v}, which the muscle does not cross"));
        }
        let (c, h) = (p.center[k], p.half_range[k]);
        if !(c.is_finite() && h.is_finite() && h > 0.0) {
            return Err(format!(
                "bad normalisation for {v}: center {c}, half_range {h}"
            ));
        }
        match normalisation[j] {
            None => normalisation[j] = Some((c, h)),
            Some((c0, h0)) if (c0 - c).abs() > 1e-12 || (h0 - h).abs() > 1e-12 => {
                return Err(format!(
                    "normalisation of {v} ({c}, {h}) differs from the rest of the model ({c0}, {h0})"
                ));
            }
            Some(_) => {}
        }
        var_index.push(j);
    }
    let mut converted = Vec::with_capacity(p.coefficients.len());
    for (row, &coef) in p.exponents.iter().zip(p.coefficients.iter()) {
        if row.len() != n {
            return Err(format!(
                "exponent row {row:?} has {} entries for {n} vars",
                row.len()
            ));
        }
        if !coef.is_finite() {
            return Err("non-finite coefficient".into());
        }
        let degree: u32 = row.iter().map(|&e| u32::from(e)).sum();
        if degree > u32::from(MAX_DEGREE) {
            return Err(format!("degree {degree} exceeds {MAX_DEGREE}"));
        }
        let mut e = [0u8; 5];
        for (k, &j) in var_index.iter().enumerate() {
            e[j] = row[k];
        }
        converted.push((table.intern(e)?, coef));
    }
    let too_many = || format!("more than {} fitted terms in one leg", u32::MAX);
    let start = u32::try_from(terms.monomial.len()).map_err(|_| too_many())?;
    for (i, c) in converted {
        terms.monomial.push(i);
        terms.coefficient.push(c);
    }
    let end = u32::try_from(terms.monomial.len()).map_err(|_| too_many())?;
    Ok(Fitted { start, end })
}
