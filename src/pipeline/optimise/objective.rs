//! The objective of `fsm optimise`, a pure function of a case-weight table and the per-case
//! vectors of one evaluated design, so that the same evaluated vectors can be re-scored under
//! any other case weights (a survey replicate's, say) without simulating anything again.
//!
//! The per-case vectors are the harm stage's (`harm_cases.parquet`): `s0..s6` with the
//! unsimulated regions' term combined in and `d0..d6` = P(death | MAIS k), so that the objective
//! under the run's own weights equals the totals of `harm.parquet`. Neither depends on the case
//! weights (the term and the death table are applied per case from its delta-V band fractions),
//! which is what makes the re-scoring exact.
//!
//! With N_i a case's annual occupants (the `annual_occupants` of the weights):
//!
//! | objective | per case | total |
//! |---|---|---|
//! | `harm` | Σ_k s_ik w_k, w the harm weights table (fatal equivalents) | Σ_i N_i Σ_k s_ik w_k |
//! | `ais3plus` | Σ_{k≥3} s_ik | expected MAIS 3+ occupants a year |
//! | `deaths` | Σ_k s_ik d_ik | expected deaths a year |
//!
//! The split: with S the subject class (the class of the first varied factor: LTVs for
//! `ltv_stiffness`), *self-protection* sums the cases whose occupants ride in an S vehicle
//! (single-vehicle and head-on, any partner); *partner protection* sums the occupants of the
//! other class in head-on crashes with an S vehicle. The rest (the other class alone, or against
//! its own class) does not depend on S's stiffness and is the remainder `total − self − partner`.

use std::collections::HashMap;
use std::path::Path;

use polars::prelude::*;

use super::OptimiseError;
use crate::domain::{Mode, Partner, VehicleClass};
use crate::table::{stable_sum, Columns};

/// AIS levels of a vector (0..6).
const LEVELS: usize = 7;
/// "Serious" injury: AIS 3 and above (the paper's Table 2 and figures).
const SERIOUS_MIN_AIS: usize = 3;

/// What the optimiser minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ObjectiveKind {
    /// Weighted harm: expected occupants a year weighted by the harm weights table.
    Harm,
    /// Expected MAIS 3+ occupants a year.
    Ais3Plus,
    /// Expected deaths a year.
    Deaths,
}

impl ObjectiveKind {
    /// The name on the command line and in the tables.
    pub fn name(self) -> &'static str {
        match self {
            ObjectiveKind::Harm => "harm",
            ObjectiveKind::Ais3Plus => "ais3plus",
            ObjectiveKind::Deaths => "deaths",
        }
    }

    /// The unit of its values.
    pub fn unit(self) -> &'static str {
        match self {
            ObjectiveKind::Harm => "fatal equivalents/yr",
            ObjectiveKind::Ais3Plus => "MAIS 3+ occupants/yr",
            ObjectiveKind::Deaths => "deaths/yr",
        }
    }

    fn index(self) -> usize {
        match self {
            ObjectiveKind::Harm => 0,
            ObjectiveKind::Ais3Plus => 1,
            ObjectiveKind::Deaths => 2,
        }
    }
}

/// How the per-case vectors are scored.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectiveSpec {
    pub kind: ObjectiveKind,
    /// Harm weight of each AIS level 0..6 (`pipelines/tables/harm_weights.toml`).
    pub harm_weights: Vec<f64>,
    /// The class whose occupants are "self" (the first varied factor's vehicle).
    pub subject: VehicleClass,
}

/// One measure split by who is protected.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Split {
    pub total: f64,
    /// Occupants of the subject class.
    pub self_protection: f64,
    /// Occupants of the other class in head-on crashes with the subject class.
    pub partner_protection: f64,
}

/// The objective of one evaluated design, and the three totals beside it.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Scores {
    /// The chosen objective, split.
    pub objective: Split,
    /// Weighted harm, fatal equivalents a year.
    pub harm_fatal_equivalents: f64,
    /// Expected MAIS 3+ occupants a year.
    pub mais3plus_occupants: f64,
    /// Expected deaths a year.
    pub expected_deaths: f64,
}

/// Whose protection a case counts towards.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    Own,
    Partner,
    Other,
}

/// The per-case vectors of one design, read once and scored under any weights: per case its
/// side and the value of one annual occupant in each measure (harm, MAIS 3+, deaths).
#[derive(Debug, Clone)]
pub(crate) struct CaseVectors {
    /// Case ids, ascending.
    ids: Vec<i64>,
    side: Vec<Side>,
    per_occupant: Vec<[f64; 3]>,
}

impl CaseVectors {
    /// Read per-case vectors (`case_id`, `mode`, `vehicle`, `partner`, `s0..s6`, `d0..d6`);
    /// `table` names the table in errors.
    pub(crate) fn from_frame(
        df: &DataFrame,
        table: &str,
        spec: &ObjectiveSpec,
    ) -> Result<Self, OptimiseError> {
        if spec.harm_weights.len() != LEVELS {
            return Err(OptimiseError::Settings(format!(
                "{} harm weights, expected one per AIS level 0..6",
                spec.harm_weights.len()
            )));
        }
        let path = Path::new(table);
        let c = Columns::new(df, path);
        let ids = c.i64("case_id")?;
        let mode = c.label::<Mode>("mode")?;
        let vehicle = c.label::<VehicleClass>("vehicle")?;
        let partner = c.label::<Partner>("partner")?;
        let s: Vec<Vec<f64>> = (0..LEVELS)
            .map(|k| c.f64_required(&format!("s{k}")))
            .collect::<Result<_, _>>()?;
        let d: Vec<Vec<f64>> = (0..LEVELS)
            .map(|k| c.f64_required(&format!("d{k}")))
            .collect::<Result<_, _>>()?;
        let subject_partner = Partner::from(spec.subject);
        let mut rows: Vec<(i64, Side, [f64; 3])> = Vec::with_capacity(df.height());
        for r in 0..df.height() {
            let id = ids[r].ok_or_else(|| {
                OptimiseError::input(table, format!("row {}: case_id is null", r + 1))
            })?;
            let side = if vehicle[r] == spec.subject {
                Side::Own
            } else if mode[r] == Mode::HeadOn && partner[r] == subject_partner {
                Side::Partner
            } else {
                Side::Other
            };
            let mut v = [0.0; 3];
            for k in 0..LEVELS {
                let (sk, dk) = (s[k][r], d[k][r]);
                if !(sk.is_finite() && dk.is_finite()) {
                    return Err(OptimiseError::input(
                        table,
                        format!("case {id}: s{k} = {sk}, d{k} = {dk} must be finite"),
                    ));
                }
                v[0] += sk * spec.harm_weights[k];
                if k >= SERIOUS_MIN_AIS {
                    v[1] += sk;
                }
                v[2] += sk * dk;
            }
            rows.push((id, side, v));
        }
        rows.sort_by_key(|r| r.0);
        if let Some(w) = rows.windows(2).find(|w| w[0].0 == w[1].0) {
            return Err(OptimiseError::input(
                table,
                format!("case {} appears twice", w[0].0),
            ));
        }
        Ok(CaseVectors {
            ids: rows.iter().map(|r| r.0).collect(),
            side: rows.iter().map(|r| r.1).collect(),
            per_occupant: rows.iter().map(|r| r.2).collect(),
        })
    }

    /// The scores of these vectors under `weights`, which must hold exactly the same cases.
    pub(crate) fn score(
        &self,
        weights: &CaseWeights,
        kind: ObjectiveKind,
    ) -> Result<Scores, OptimiseError> {
        if weights.occupants.len() != self.ids.len() {
            let extra = weights
                .occupants
                .keys()
                .find(|id| self.ids.binary_search(id).is_err());
            return Err(OptimiseError::input(
                &weights.table,
                format!(
                    "{} cases, but the harm vectors have {}{}",
                    weights.occupants.len(),
                    self.ids.len(),
                    extra.map_or(String::new(), |id| format!(
                        " (case {id} has no harm vector)"
                    ))
                ),
            ));
        }
        let n: Vec<f64> = self
            .ids
            .iter()
            .map(|id| {
                weights.occupants.get(id).copied().ok_or_else(|| {
                    OptimiseError::input(&weights.table, format!("no weight for case {id}"))
                })
            })
            .collect::<Result<_, _>>()?;
        // Compensated sums in case order: the same inputs give the same bits every time.
        let total = |m: usize, keep: &dyn Fn(Side) -> bool| {
            stable_sum(
                n.iter()
                    .zip(&self.per_occupant)
                    .zip(&self.side)
                    .filter(|(_, s)| keep(**s))
                    .map(|((ni, v), _)| ni * v[m]),
            )
        };
        let k = kind.index();
        Ok(Scores {
            objective: Split {
                total: total(k, &|_| true),
                self_protection: total(k, &|s| s == Side::Own),
                partner_protection: total(k, &|s| s == Side::Partner),
            },
            harm_fatal_equivalents: total(0, &|_| true),
            mais3plus_occupants: total(1, &|_| true),
            expected_deaths: total(2, &|_| true),
        })
    }
}

/// A case-weight table read for scoring: annual occupants by case id.
#[derive(Debug, Clone)]
pub(crate) struct CaseWeights {
    table: String,
    occupants: HashMap<i64, f64>,
}

impl CaseWeights {
    /// Read `case_id` and `annual_occupants` (every value finite and ≥ 0, ids unique).
    pub(crate) fn from_frame(df: &DataFrame, table: &str) -> Result<Self, OptimiseError> {
        let c = Columns::new(df, Path::new(table));
        let ids = c.i64("case_id")?;
        let n = c.f64_required("annual_occupants")?;
        let mut occupants = HashMap::with_capacity(ids.len());
        for (r, (id, ni)) in ids.iter().zip(&n).enumerate() {
            let id = id.ok_or_else(|| {
                OptimiseError::input(table, format!("row {}: case_id is null", r + 1))
            })?;
            if !(ni.is_finite() && *ni >= 0.0) {
                return Err(OptimiseError::input(
                    table,
                    format!("case {id}: annual_occupants = {ni} is not a count"),
                ));
            }
            if occupants.insert(id, *ni).is_some() {
                return Err(OptimiseError::input(
                    table,
                    format!("case {id} appears twice"),
                ));
            }
        }
        Ok(CaseWeights {
            table: table.to_string(),
            occupants,
        })
    }
}

/// The objective of one design: `harm_vectors` (the harm stage's per-case vectors, as
/// `harm_cases.parquet`) weighted by `case_weights` (`case_id`, `annual_occupants`), split into
/// self and partner protection (module doc), with the three totals.
pub fn objective(
    case_weights: &DataFrame,
    harm_vectors: &DataFrame,
    spec: &ObjectiveSpec,
) -> Result<Scores, OptimiseError> {
    let v = CaseVectors::from_frame(harm_vectors, "harm vectors", spec)?;
    let w = CaseWeights::from_frame(case_weights, "case weights")?;
    v.score(&w, spec.kind)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Per-case vectors with only s0 and s6 (`s6[i]` of case i), d = `d6` at MAIS 6 and 0.1
    /// at MAIS 3; cases in the order given.
    pub(crate) fn vectors(
        ids: &[i64],
        keys: &[(&str, &str, &str)],
        s: &[[f64; 7]],
        d6: f64,
    ) -> DataFrame {
        let mut cols = vec![
            Column::new("case_id".into(), ids.to_vec()),
            Column::new("mode".into(), keys.iter().map(|k| k.0).collect::<Vec<_>>()),
            Column::new(
                "vehicle".into(),
                keys.iter().map(|k| k.1).collect::<Vec<_>>(),
            ),
            Column::new(
                "partner".into(),
                keys.iter().map(|k| k.2).collect::<Vec<_>>(),
            ),
        ];
        for k in 0..7 {
            cols.push(Column::new(
                format!("s{k}").into(),
                s.iter().map(|v| v[k]).collect::<Vec<_>>(),
            ));
        }
        for k in 0..7 {
            let dk = match k {
                6 => d6,
                3 => 0.1,
                _ => 0.0,
            };
            cols.push(Column::new(format!("d{k}").into(), vec![dk; ids.len()]));
        }
        DataFrame::new_infer_height(cols).unwrap()
    }

    pub(crate) fn weights(ids: &[i64], n: &[f64]) -> DataFrame {
        df!("case_id" => ids.to_vec(), "annual_occupants" => n.to_vec()).unwrap()
    }

    const W: [f64; 7] = [0.0, 0.002, 0.0155, 0.0575, 0.1875, 0.7625, 1.0];

    #[test]
    fn the_objective_is_the_hand_computed_sum() {
        // Three cases: an LTV alone (self), a car struck head-on by an LTV (partner), a car
        // alone (neither).
        let keys = [
            ("single", "ltv", "none"),
            ("headon", "car", "ltv"),
            ("single", "car", "none"),
        ];
        let s = [
            [0.5, 0.2, 0.1, 0.1, 0.05, 0.03, 0.02],
            [0.4, 0.2, 0.2, 0.1, 0.05, 0.03, 0.02],
            [0.9, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0],
        ];
        let hv = vectors(&[3, 1, 2], &keys, &s, 0.9);
        let cw = weights(&[1, 2, 3], &[200.0, 1000.0, 100.0]);
        let spec = ObjectiveSpec {
            kind: ObjectiveKind::Harm,
            harm_weights: W.to_vec(),
            subject: VehicleClass::Ltv,
        };
        let got = objective(&cw, &hv, &spec).unwrap();
        // By hand: harm per occupant of each case.
        let h_ltv =
            0.2 * 0.002 + 0.1 * 0.0155 + 0.1 * 0.0575 + 0.05 * 0.1875 + 0.03 * 0.7625 + 0.02;
        let h_car_ho =
            0.2 * 0.002 + 0.2 * 0.0155 + 0.1 * 0.0575 + 0.05 * 0.1875 + 0.03 * 0.7625 + 0.02;
        let h_car = 0.1 * 0.002;
        let (own, partner, other) = (100.0 * h_ltv, 200.0 * h_car_ho, 1000.0 * h_car);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12 * b.abs().max(1.0);
        assert!(close(got.objective.total, own + partner + other), "{got:?}");
        assert!(close(got.objective.self_protection, own));
        assert!(close(got.objective.partner_protection, partner));
        assert!(close(got.harm_fatal_equivalents, own + partner + other));
        // MAIS 3+: s3 + s4 + s5 + s6.
        let m3 = 100.0 * 0.2 + 200.0 * 0.2 + 0.0;
        assert!(close(got.mais3plus_occupants, m3), "{got:?}");
        // Deaths: s3 × 0.1 + s6 × 0.9.
        let deaths = 100.0 * (0.01 + 0.018) + 200.0 * (0.01 + 0.018);
        assert!(close(got.expected_deaths, deaths));
        // Another objective: the same cases, its own split; a car subject swaps the sides.
        let car = ObjectiveSpec {
            kind: ObjectiveKind::Ais3Plus,
            subject: VehicleClass::Car,
            ..spec.clone()
        };
        let got = objective(&cw, &hv, &car).unwrap();
        assert!(close(got.objective.total, m3));
        assert!(close(got.objective.self_protection, 200.0 * 0.2));
        // No case is a car's partner here: LTV partners of cars are LTV-vs-car head-ons.
        assert_eq!(got.objective.partner_protection, 0.0);
    }

    #[test]
    fn cases_must_match_on_both_sides() {
        let keys = [("single", "ltv", "none"), ("single", "car", "none")];
        let s = [[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]; 2];
        let hv = vectors(&[1, 2], &keys, &s, 1.0);
        let spec = ObjectiveSpec {
            kind: ObjectiveKind::Deaths,
            harm_weights: W.to_vec(),
            subject: VehicleClass::Ltv,
        };
        let e = objective(&weights(&[1], &[5.0]), &hv, &spec).unwrap_err();
        assert!(e.to_string().contains("case weights"), "{e}");
        let e = objective(&weights(&[1, 3], &[5.0, 1.0]), &hv, &spec).unwrap_err();
        assert!(e.to_string().contains("no weight for case 2"), "{e}");
        let e = objective(&weights(&[1, 2], &[5.0, -1.0]), &hv, &spec).unwrap_err();
        assert!(e.to_string().contains("not a count"), "{e}");
    }
}
