//! A leg's solve that fell back or failed, kept so it can be solved again: the copy the hot
//! thread takes (`FailingFrame`, fixed size, no heap) and its JSON file form
//! (`genu-failing-frame/1`), which genud writes under `--dump-failing DIR` and
//! `genu bench qp --replay FILE` reads back.
//!
//! Every real number is written as a JSON string in Rust's shortest round-trip form ("0.25",
//! "-1e-7", "inf", "-inf", "NaN"): a failing problem may hold infinities or NaN, which JSON
//! numbers cannot, and a parsed string gives back the very bits that were written, so the
//! replayed problem is the dumped one exactly.

use serde::{Deserialize, Serialize};

use genu_schemas::Leg;

use super::{LegLoadInput, SolvePath};
use crate::emg::{EmgActivations, MAX_EMG_CHANNELS};
use crate::muscles::SegmentLengths;
use crate::qp::QpProblem;

/// The file format's name and version, the first key of every file.
pub const FAILING_FRAME_FORMAT: &str = "genu-failing-frame/1";

/// One leg's solve that did not end warm: the problem as filled, the load it was filled
/// from, and what the chain did with it.
#[derive(Debug, Clone, PartialEq)]
pub struct FailingFrame {
    /// The plate frame's seq.
    pub seq: u64,
    /// The plate frame's time stamp (`t_source_ns`), ns.
    pub t_ns: u64,
    /// The leg solved.
    pub leg: Leg,
    /// The path the fallback chain took (anything but [`SolvePath::Warm`]).
    pub path: SolvePath,
    /// The accepted solve's iterations (0 when held or failed).
    pub iterations: u32,
    /// The leg's load as static optimisation took it.
    pub input: LegLoadInput,
    /// The QP as filled for this frame.
    pub problem: QpProblem,
}

/// Why a failing-frame file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum FailingFrameError {
    /// Not JSON of this format's shape.
    #[error("not a {FAILING_FRAME_FORMAT} file: {0}")]
    Json(#[from] serde_json::Error),
    /// Another format or version.
    #[error("format is {found:?}, expected {FAILING_FRAME_FORMAT:?}")]
    Format {
        /// The file's `format` key.
        found: String,
    },
    /// A value that is not a real number, or a field of the wrong length.
    #[error("{field}: {problem}")]
    Field {
        /// The field's JSON key.
        field: &'static str,
        /// What is wrong with it.
        problem: String,
    },
    /// The problem's dimensions exceed the solver's capacity.
    #[error(transparent)]
    Qp(#[from] crate::qp::QpError),
}

/// A real number as its shortest round-trip decimal string.
#[derive(Debug, Clone, Copy)]
struct Real(f64);

impl Serialize for Real {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(&self.0)
    }
}

impl<'de> Deserialize<'de> for Real {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        text.parse::<f64>()
            .map(Real)
            .map_err(|_| serde::de::Error::custom(format!("{text:?} is not a real number")))
    }
}

fn reals(values: &[f64]) -> Vec<Real> {
    values.iter().copied().map(Real).collect()
}

/// `values` into `out`, which must be exactly as long.
fn fill(out: &mut [f64], values: &[Real], field: &'static str) -> Result<(), FailingFrameError> {
    if out.len() != values.len() {
        return Err(FailingFrameError::Field {
            field,
            problem: format!("{} values, expected {}", values.len(), out.len()),
        });
    }
    for (o, v) in out.iter_mut().zip(values) {
        *o = v.0;
    }
    Ok(())
}

#[derive(Serialize, Deserialize)]
struct ProblemFile {
    n: usize,
    m_eq: usize,
    m_in: usize,
    hessian_diag: Vec<Real>,
    linear: Vec<Real>,
    a_eq: Vec<Vec<Real>>,
    b_eq: Vec<Real>,
    a_in: Vec<Vec<Real>>,
    b_in: Vec<Real>,
    lower: Vec<Real>,
    upper: Vec<Real>,
}

#[derive(Serialize, Deserialize)]
struct InputFile {
    q_rad: Vec<Real>,
    external_moments_nm: Vec<Real>,
    external_axial_n: Real,
    kam_nm: Real,
    thigh_length_m: Real,
    shank_length_m: Real,
    emg_activation: Vec<Real>,
    emg_valid: u32,
    q_dot_rad_per_s: Vec<Real>,
}

#[derive(Serialize, Deserialize)]
struct FrameFile {
    format: String,
    seq: u64,
    t_ns: u64,
    leg: String,
    path: String,
    iterations: u32,
    input: InputFile,
    problem: ProblemFile,
}

impl ProblemFile {
    fn of(p: &QpProblem) -> ProblemFile {
        ProblemFile {
            n: p.n(),
            m_eq: p.m_eq(),
            m_in: p.m_in(),
            hessian_diag: reals(p.hessian_diag()),
            linear: reals(p.linear()),
            a_eq: (0..p.m_eq()).map(|j| reals(p.eq_row(j))).collect(),
            b_eq: reals(p.b_eq()),
            a_in: (0..p.m_in()).map(|j| reals(p.in_row(j))).collect(),
            b_in: reals(p.b_in()),
            lower: reals(p.lower()),
            upper: reals(p.upper()),
        }
    }

    fn problem(&self) -> Result<QpProblem, FailingFrameError> {
        let mut p = QpProblem::new(self.n, self.m_eq, self.m_in)?;
        for (field, rows, count) in [
            ("a_eq", &self.a_eq, self.m_eq),
            ("a_in", &self.a_in, self.m_in),
        ] {
            if rows.len() != count {
                return Err(FailingFrameError::Field {
                    field,
                    problem: format!("{} rows, expected {count}", rows.len()),
                });
            }
        }
        fill(p.hessian_diag_mut(), &self.hessian_diag, "hessian_diag")?;
        fill(p.linear_mut(), &self.linear, "linear")?;
        for (j, row) in self.a_eq.iter().enumerate() {
            fill(p.eq_row_mut(j), row, "a_eq")?;
        }
        fill(p.b_eq_mut(), &self.b_eq, "b_eq")?;
        for (j, row) in self.a_in.iter().enumerate() {
            fill(p.in_row_mut(j), row, "a_in")?;
        }
        fill(p.b_in_mut(), &self.b_in, "b_in")?;
        fill(p.lower_mut(), &self.lower, "lower")?;
        fill(p.upper_mut(), &self.upper, "upper")?;
        Ok(p)
    }
}

impl InputFile {
    fn of(input: &LegLoadInput) -> InputFile {
        InputFile {
            q_rad: reals(&input.q_rad),
            external_moments_nm: reals(&input.external_moments_nm),
            external_axial_n: Real(input.external_axial_n),
            kam_nm: Real(input.kam_nm),
            thigh_length_m: Real(input.segment_lengths.thigh_length_m),
            shank_length_m: Real(input.segment_lengths.shank_length_m),
            emg_activation: reals(&input.emg.activation),
            emg_valid: input.emg.valid,
            q_dot_rad_per_s: reals(&input.q_dot_rad_per_s),
        }
    }

    fn input(&self) -> Result<LegLoadInput, FailingFrameError> {
        let mut input = LegLoadInput {
            q_rad: [0.0; 5],
            external_moments_nm: [0.0; 5],
            external_axial_n: self.external_axial_n.0,
            kam_nm: self.kam_nm.0,
            segment_lengths: SegmentLengths {
                thigh_length_m: self.thigh_length_m.0,
                shank_length_m: self.shank_length_m.0,
            },
            emg: EmgActivations {
                activation: [0.0; MAX_EMG_CHANNELS],
                valid: self.emg_valid,
            },
            q_dot_rad_per_s: [0.0; 5],
        };
        fill(&mut input.q_rad, &self.q_rad, "q_rad")?;
        fill(
            &mut input.external_moments_nm,
            &self.external_moments_nm,
            "external_moments_nm",
        )?;
        fill(
            &mut input.emg.activation,
            &self.emg_activation,
            "emg_activation",
        )?;
        fill(
            &mut input.q_dot_rad_per_s,
            &self.q_dot_rad_per_s,
            "q_dot_rad_per_s",
        )?;
        Ok(input)
    }
}

impl FailingFrame {
    /// The file form, pretty-printed JSON.
    pub fn to_json(&self) -> String {
        let file = FrameFile {
            format: FAILING_FRAME_FORMAT.to_string(),
            seq: self.seq,
            t_ns: self.t_ns,
            leg: match self.leg {
                Leg::Right => "right",
                Leg::Left => "left",
            }
            .to_string(),
            path: self.path.name().to_string(),
            iterations: self.iterations,
            input: InputFile::of(&self.input),
            problem: ProblemFile::of(&self.problem),
        };
        // Strings, numbers and arrays only: serialising cannot fail.
        serde_json::to_string_pretty(&file).unwrap_or_default()
    }

    /// Reads the file form back, to the bit.
    pub fn from_json(text: &str) -> Result<FailingFrame, FailingFrameError> {
        let file: FrameFile = serde_json::from_str(text)?;
        if file.format != FAILING_FRAME_FORMAT {
            return Err(FailingFrameError::Format { found: file.format });
        }
        let bad = |field: &'static str, value: &str| FailingFrameError::Field {
            field,
            problem: format!("unknown value {value:?}"),
        };
        let leg = match file.leg.as_str() {
            "right" => Leg::Right,
            "left" => Leg::Left,
            other => return Err(bad("leg", other)),
        };
        let path = SolvePath::from_name(&file.path).ok_or_else(|| bad("path", &file.path))?;
        Ok(FailingFrame {
            seq: file.seq,
            t_ns: file.t_ns,
            leg,
            path,
            iterations: file.iterations,
            input: file.input.input()?,
            problem: file.problem.problem()?,
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::qp::ActiveSetSolver;
    use crate::qp::clarabel::ClarabelQp;
    use crate::static_opt::fallback_chain;

    /// x₀ + x₁ = 3 with both in [0, 1]: no solver can meet it.
    fn infeasible() -> QpProblem {
        let mut p = QpProblem::new(2, 1, 0).unwrap();
        p.eq_row_mut(0).copy_from_slice(&[1.0, 1.0]);
        p.b_eq_mut()[0] = 3.0;
        p.set_bounds(0, 0.0, 1.0);
        p.set_bounds(1, 0.0, 1.0);
        p.linear_mut()[0] = 0.1 + 0.2;
        p
    }

    fn frame(problem: QpProblem, path: SolvePath) -> FailingFrame {
        FailingFrame {
            seq: 7,
            t_ns: 1_234,
            leg: Leg::Left,
            path,
            iterations: 0,
            input: LegLoadInput {
                q_rad: [0.1, -0.2, 0.0, f64::NAN, 1e-300],
                external_moments_nm: [1.0, 2.0, 3.0, 4.0, f64::NEG_INFINITY],
                external_axial_n: 800.0,
                kam_nm: 30.5,
                segment_lengths: SegmentLengths {
                    thigh_length_m: 0.41,
                    shank_length_m: 0.39,
                },
                emg: EmgActivations {
                    activation: [0.125; MAX_EMG_CHANNELS],
                    valid: 3,
                },
                q_dot_rad_per_s: [0.0; 5],
            },
            problem,
        }
    }

    #[test]
    fn a_failing_frame_reads_back_to_the_bit() {
        let f = frame(infeasible(), SolvePath::Failed);
        let back = FailingFrame::from_json(&f.to_json()).unwrap();
        assert_eq!(back.problem, f.problem);
        assert_eq!(back.input.q_rad[3].to_bits(), f64::NAN.to_bits());
        assert_eq!(back.input.q_rad[4], 1e-300);
        assert_eq!(back.input.external_moments_nm[4], f64::NEG_INFINITY);
        assert_eq!(
            (back.seq, back.t_ns, back.leg, back.path),
            (7, 1_234, Leg::Left, SolvePath::Failed)
        );
    }

    #[test]
    fn a_replayed_infeasible_problem_fails_the_same_way() {
        let f = frame(infeasible(), SolvePath::Failed);
        let back = FailingFrame::from_json(&f.to_json()).unwrap();
        let mut clarabel = ClarabelQp::new(&back.problem).ok();
        let (path, _) = fallback_chain(
            &back.problem,
            &mut ActiveSetSolver::new(),
            clarabel.as_mut(),
            false,
            &mut || false,
        );
        assert_eq!(path, SolvePath::Failed);
    }

    #[test]
    fn a_file_of_another_format_or_shape_is_refused() {
        let text = frame(infeasible(), SolvePath::Cold).to_json();
        let other = text.replace(FAILING_FRAME_FORMAT, "genu-failing-frame/9");
        assert!(matches!(
            FailingFrame::from_json(&other),
            Err(FailingFrameError::Format { .. })
        ));
        let short = text.replacen("\"n\": 2", "\"n\": 3", 1);
        assert!(matches!(
            FailingFrame::from_json(&short),
            Err(FailingFrameError::Field {
                field: "hessian_diag",
                ..
            })
        ));
        assert!(FailingFrame::from_json("{").is_err());
    }
}
