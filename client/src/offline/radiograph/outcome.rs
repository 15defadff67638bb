//! What one `genu radiograph` run computes: every asked model and stance that can run, the
//! ones that cannot and why, and the warnings a clinician must read beside the numbers.
//!
//! Kept apart from the shell so the choices (which model runs when landmarks are missing,
//! when a result needs a warning) are tested without a process.

use super::landmarks::{Mark, Radiograph, RadiographError, require};
use super::models::{GravityLine, Model, ModelResult, Stance, evaluate, table_one_d_m};

/// The hip centres of a typical adult are about this fraction of body height apart (the
/// example legs use it too, `construct`): what Table 1's d is measured against.
const TYPICAL_HIP_SPACING_PER_HEIGHT: f64 = 0.10;

/// A model skipped because the file lacks landmarks it needs (only when several were asked).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NotComputed {
    /// The model.
    pub model: Model,
    /// The landmarks it needs and the file does not give.
    pub missing_landmarks: Vec<&'static str>,
}

impl NotComputed {
    /// "missing landmark T_L" or "missing landmarks C_A, C_B".
    pub fn reason(&self) -> String {
        format!(
            "missing landmark{} {}",
            if self.missing_landmarks.len() > 1 {
                "s"
            } else {
                ""
            },
            self.missing_landmarks.join(", ")
        )
    }
}

/// Something the numbers rest on that the clinician should know.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Warning {
    /// One-leg stance ran with Table 1's d because the file gives no `H_contra`.
    #[error(
        "{path}: no H_contra (the other hip's centre): one-leg stance puts the line of gravity at Table 1's d = {d_mm:.0} mm medial of H, about {beyond_mm:.0} mm beyond the midline of typical hips, so every one-leg load is too high (Maquet by about 60 %); add H_contra, or set parameters.gravity_line_offset_m"
    )]
    GravityLineFromTableOne {
        /// The landmark file.
        path: String,
        /// Table 1's d, mm.
        d_mm: f64,
        /// How far d falls medial of typical hips' midline, mm.
        beyond_mm: f64,
    },
}

impl Warning {
    /// The warning in one short line, without the file: for the diagram's legend.
    pub fn headline(&self) -> String {
        match self {
            Warning::GravityLineFromTableOne { beyond_mm, .. } => format!(
                "Warning: no H_contra, so the one-leg line of gravity is Table 1's d, about {beyond_mm:.0} mm beyond the hips' midline: one-leg loads are too high"
            ),
        }
    }
}

/// Everything one run gives.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Outcome {
    /// The models' answers, in the asked order.
    pub results: Vec<ModelResult>,
    /// Maquet in two-leg stance, asked among others: the model is not defined there.
    pub undefined: Vec<(Model, Stance)>,
    /// Models left out for missing landmarks.
    pub not_computed: Vec<NotComputed>,
    /// Warnings about the results.
    pub warnings: Vec<Warning>,
}

/// Runs `models` in `stances`. With several models, one whose landmarks are missing is left
/// out and named; a single model with missing landmarks, or no model able to run, fails with
/// the one-line error. A model asked alone in a stance it is not defined in fails too.
pub fn run(
    r: &Radiograph,
    models: &[Model],
    stances: &[Stance],
) -> Result<Outcome, RadiographError> {
    let mut out = Outcome::default();
    for &model in models {
        let missing = missing_landmarks(r, model);
        if models.len() > 1 && !missing.is_empty() {
            out.not_computed.push(NotComputed {
                model,
                missing_landmarks: missing,
            });
            continue;
        }
        for &stance in stances {
            if model.defined_in(stance) || (models.len() == 1 && stances.len() == 1) {
                // Asked for exactly this: `evaluate` says why there is nothing.
                out.results.push(evaluate(r, model, stance)?);
            } else {
                out.undefined.push((model, stance));
            }
        }
    }
    if out.results.is_empty()
        && let Some(first) = out.not_computed.first()
    {
        require(r, first.model.name(), first.model.landmarks())?;
    }
    out.warnings = warnings(r, &out.results);
    Ok(out)
}

/// The landmarks `model` needs that the file does not give, by name.
pub fn missing_landmarks(r: &Radiograph, model: Model) -> Vec<&'static str> {
    model
        .landmarks()
        .iter()
        .filter(|m| r.landmarks.get(**m).is_none())
        .map(|m| Mark::name(*m))
        .collect()
}

/// The warnings `results` need: Table 1's d in one-leg stance.
pub fn warnings(r: &Radiograph, results: &[ModelResult]) -> Vec<Warning> {
    let from_table_one = results
        .iter()
        .any(|x| x.gravity_line == Some(GravityLine::TableOneD));
    if !from_table_one {
        return Vec::new();
    }
    let d_m = table_one_d_m(r);
    vec![Warning::GravityLineFromTableOne {
        path: r.source.clone(),
        d_mm: d_m * 1e3,
        beyond_mm: (d_m - TYPICAL_HIP_SPACING_PER_HEIGHT / 2.0 * r.height_m) * 1e3,
    }]
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::offline::radiograph::construct::{LegShape, build};
    use crate::offline::radiograph::landmarks::{Landmarks, Side};

    fn neutral() -> Radiograph {
        build(LegShape {
            side: Side::Right,
            mass_kg: 80.0,
            height_m: 1.75,
            varus_deg: 0.0,
        })
    }

    fn without(mut r: Radiograph, marks: &[Mark]) -> Radiograph {
        let mut l = Landmarks::default();
        for (m, p) in r.landmarks.iter().filter(|(m, _)| !marks.contains(m)) {
            l.set(m, p);
        }
        r.landmarks = l;
        r
    }

    #[test]
    fn without_h_contra_one_leg_stance_warns_and_names_the_file_and_the_fix() {
        let r = without(neutral(), &[Mark::HContra]);
        let out = run(&r, &[Model::Maquet], &[Stance::OneLeg]).unwrap();
        let [w] = out.warnings.as_slice() else {
            panic!("{:?}", out.warnings)
        };
        let text = w.to_string();
        assert!(
            text.starts_with(&r.source) && text.contains("no H_contra"),
            "{text}"
        );
        assert!(text.contains("167 mm") && text.contains("80 mm"), "{text}");
        assert_eq!(out.results[0].gravity_line, Some(GravityLine::TableOneD));
    }

    #[test]
    fn with_h_contra_or_a_set_offset_or_in_two_leg_stance_there_is_no_warning() {
        let full = neutral();
        let mut offset = without(neutral(), &[Mark::HContra]);
        offset.parameters.gravity_line_offset_m = Some(0.09);
        let no_contra = without(neutral(), &[Mark::HContra]);
        for (r, stances) in [
            (&full, &Stance::BOTH[..]),
            (&offset, &Stance::BOTH[..]),
            (&no_contra, &[Stance::TwoLeg][..]),
        ] {
            let out = run(r, &Model::ALL, stances).unwrap();
            assert!(out.warnings.is_empty(), "{:?}", out.warnings);
        }
    }

    #[test]
    fn with_several_models_one_missing_landmarks_is_named_and_the_others_run() {
        let r = without(neutral(), &[Mark::CA, Mark::CB]);
        let out = run(&r, &Model::ALL, &Stance::BOTH).unwrap();
        assert_eq!(
            out.not_computed,
            vec![NotComputed {
                model: Model::Kettelkamp,
                missing_landmarks: vec!["C_A", "C_B"],
            }]
        );
        assert_eq!(out.not_computed[0].reason(), "missing landmarks C_A, C_B");
        let ran: Vec<Model> = out.results.iter().map(|x| x.model).collect();
        assert_eq!(ran, [Model::Maquet, Model::Minns, Model::Minns]);
    }

    #[test]
    fn a_single_model_or_none_able_to_run_fails_with_the_missing_landmark() {
        let r = without(neutral(), &[Mark::CA]);
        let e = run(&r, &[Model::Kettelkamp], &Stance::BOTH).unwrap_err();
        assert!(
            e.to_string().contains("Kettelkamp needs landmark C_A"),
            "{e}"
        );
        let r = without(neutral(), &[Mark::TL]);
        let e = run(&r, &Model::ALL, &Stance::BOTH).unwrap_err();
        assert!(e.to_string().contains("needs landmark T_L"), "{e}");
    }
}
