//! Harm vectors: for every case, CTI from its chest acceleration and deflection, the head and
//! chest AIS probability vectors from the selected risk curves, each scored with the harm
//! weights, and the case's MAIS distribution s_i: by default the maximum over the regions
//! taken as independent given the case (P(MAIS ≤ k) = Π_r P(AIS_r ≤ k)); with
//! `combine = "governing"` the paper's rule, the higher-scoring region's vector (ties go to the
//! head). The per-region vectors stay in the table.

use crate::injury::DataTable;
use polars::prelude::*;
use std::path::Path;

use super::age::AgeTolerance;
use super::kth::KthTolerance;
use super::risk::{CurveSet, Metric, RiskCurveFile, AIS_LEVELS};
use super::{Combine, CtiTable, HarmWeights, HicMetric, InjuryError, InjurySettings};
use crate::domain::{AgeBand, Size};
use crate::table::Columns;

/// The loaded tables of one injury setting.
#[derive(Debug, Clone)]
pub struct HarmModel {
    pub(crate) hic_curves: CurveSet,
    pub(crate) cti_curves: CurveSet,
    pub(crate) weights: HarmWeights,
    pub(crate) kth_curves: CurveSet,
    pub(crate) cti: CtiTable,
    pub(crate) kth: KthTolerance,
    /// The chest's tolerance by age band; `None` leaves the chest curves unscaled (a CTI set)
    /// or read at their reference age (a set with an age term).
    pub(crate) age: Option<AgeTolerance>,
    pub(crate) hic_metric: HicMetric,
    pub(crate) combine: Combine,
}

/// One case's injury outcome.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CaseHarm {
    pub(crate) cti: f64,
    pub(crate) head: [f64; AIS_LEVELS],
    pub(crate) chest: [f64; AIS_LEVELS],
    /// Knee–thigh–hip, from the femur load.
    pub(crate) kth: [f64; AIS_LEVELS],
    pub(crate) head_score: f64,
    pub(crate) chest_score: f64,
    pub(crate) kth_score: f64,
    /// The region whose vector scores the higher harm.
    pub(crate) governing: &'static str,
    /// The harm vector s_i: the case's MAIS distribution.
    pub(crate) s: [f64; AIS_LEVELS],
}

impl CaseHarm {
    /// The harm vector s_i.
    pub(crate) fn s(&self) -> &[f64; AIS_LEVELS] {
        &self.s
    }
}

/// The chest set `name`: a CTI set or a deflection set.
fn chest_set(curves: &RiskCurveFile, name: &str) -> Result<CurveSet, InjuryError> {
    match curves.get(name, Metric::Cti) {
        Err(InjuryError::WrongMetric { .. }) => {
            Ok(curves.get(name, Metric::ChestDeflection)?.clone())
        }
        other => Ok(other?.clone()),
    }
}

/// The distribution of the maximum of independent AIS levels: P(MAIS ≤ k) = Π_r P(AIS_r ≤ k),
/// differenced back into a probability vector.
pub fn combine_max(vectors: &[[f64; AIS_LEVELS]]) -> [f64; AIS_LEVELS] {
    let mut cdf = [1.0; AIS_LEVELS];
    for v in vectors {
        let mut c = 0.0;
        for (k, x) in v.iter().enumerate() {
            c += x;
            cdf[k] *= c.min(1.0);
        }
    }
    let mut out = [0.0; AIS_LEVELS];
    let mut prev = 0.0;
    for k in 0..AIS_LEVELS {
        // the last level takes the rest, so rounding never leaves the vector short of 1
        let c = if k + 1 == AIS_LEVELS { 1.0 } else { cdf[k] };
        out[k] = (c - prev).max(0.0);
        prev = c.max(prev);
    }
    out
}

impl HarmModel {
    /// The names of the chest curve sets (CTI or deflection) of the settings' risk-curve table.
    pub(crate) fn cti_set_names(settings: &InjurySettings) -> Result<Vec<String>, InjuryError> {
        let curves = RiskCurveFile::load_or_embedded(settings.risk_curves.as_deref())?;
        Ok(curves
            .set
            .iter()
            .filter(|s| matches!(s.metric, Metric::Cti | Metric::ChestDeflection))
            .map(|s| s.name.clone())
            .collect())
    }

    /// Load the tables named by (resolved) settings.
    pub(crate) fn load(settings: &InjurySettings) -> Result<Self, InjuryError> {
        let curves = RiskCurveFile::load_or_embedded(settings.risk_curves.as_deref())?;
        Ok(HarmModel {
            hic_curves: curves.get(&settings.hic_curves, Metric::Hic)?.clone(),
            cti_curves: chest_set(&curves, &settings.cti_curves)?,
            kth_curves: curves.get(&settings.kth_curves, Metric::Femur)?.clone(),
            kth: KthTolerance::load_or_embedded(settings.kth_tolerance.as_deref())?,
            age: if settings.chest_age {
                Some(AgeTolerance::load_or_embedded(
                    settings.age_tolerance.as_deref(),
                )?)
            } else {
                None
            },
            weights: HarmWeights::load_or_embedded(settings.harm_weights.as_deref())?,
            cti: CtiTable::load_or_embedded(settings.cti_intercepts.as_deref())?,
            hic_metric: settings.hic_metric,
            combine: settings.combine,
        })
    }

    /// One occupant's region vectors and MAIS distribution from its responses (`femur_kn`: the
    /// peak femur load of one leg); `age` scales the chest metric when the model has an age
    /// table (`None`: the curves' own reference age).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn case(
        &self,
        size: Size,
        age: Option<AgeBand>,
        hic15: f64,
        hic36: f64,
        chest_g: f64,
        chest_d_mm: f64,
        femur_kn: f64,
    ) -> Result<CaseHarm, InjuryError> {
        let hic = match self.hic_metric {
            HicMetric::Hic15 => hic15,
            HicMetric::Hic36 => hic36,
        };
        let cti = self.cti.cti(size, chest_g, chest_d_mm);
        let head = self.hic_curves.ais_vector(hic)?;
        let chest = match self.cti_curves.metric {
            // deflection scaled to the mid-size male's chest; a set with an age term reads the
            // band's age itself
            Metric::ChestDeflection => {
                let d = chest_d_mm * self.cti.get(Size::M50).d_int_mm / self.cti.get(size).d_int_mm;
                let years = match (&self.age, age) {
                    (Some(t), Some(a)) => Some(t.age(a)),
                    _ => None,
                };
                self.cti_curves.ais_vector_at(d, years)?
            }
            _ => {
                let chest_factor = match (&self.age, age) {
                    (Some(t), Some(a)) => t.chest_factor(a),
                    _ => 1.0,
                };
                self.cti_curves.ais_vector(cti * chest_factor)?
            }
        };
        let kth = self
            .kth_curves
            .ais_vector(self.kth.metric(size, femur_kn))?;
        let head_score = self.weights.score(&head);
        let chest_score = self.weights.score(&chest);
        let kth_score = self.weights.score(&kth);
        // the higher-scoring region (ties: head, then chest)
        let (governing, top) = if head_score >= chest_score && head_score >= kth_score {
            ("head", head)
        } else if chest_score >= kth_score {
            ("chest", chest)
        } else {
            ("kth", kth)
        };
        let s = match self.combine {
            Combine::IndependentMax => combine_max(&[head, chest, kth]),
            Combine::Governing => top,
        };
        Ok(CaseHarm {
            cti,
            head,
            chest,
            kth,
            head_score,
            chest_score,
            kth_score,
            governing,
            s,
        })
    }
}

/// The injury stage: `occupant_response` → `harm_vectors` (schema in docs/data-dictionary.md).
pub fn run(
    settings: &InjurySettings,
    occupant_response: &DataFrame,
) -> Result<DataFrame, InjuryError> {
    let model = HarmModel::load(settings)?;
    harm_vectors(&model, occupant_response)
}

/// `harm_vectors` from loaded tables.
pub(crate) fn harm_vectors(
    model: &HarmModel,
    response: &DataFrame,
) -> Result<DataFrame, InjuryError> {
    let path = Path::new("occupant_response.parquet");
    let cols = Columns::new(response, path);
    let sizes: Vec<Size> = cols.label("size")?;
    // Tables from before the age band carry none: the curves' own age.
    let ages: Vec<Option<AgeBand>> = if response.column("age").is_ok() {
        cols.label::<AgeBand>("age")?
            .into_iter()
            .map(Some)
            .collect()
    } else {
        vec![None; response.height()]
    };
    let hic15 = cols.f64_required("hic15")?;
    let hic36 = cols.f64_required("hic36")?;
    let chest_g = cols.f64_required("chest_g")?;
    let chest_d = cols.f64_required("chest_d_mm")?;
    // Tables from before the femur response carry no knee–thigh–hip load.
    let femur = if response.column("femur_kn").is_ok() {
        cols.f64_required("femur_kn")?
    } else {
        vec![0.0; response.height()]
    };

    let n = response.height();
    let mut cti = Vec::with_capacity(n);
    let mut head = vec![Vec::<f64>::new(); AIS_LEVELS];
    let mut chest = vec![Vec::<f64>::new(); AIS_LEVELS];
    let mut kth = vec![Vec::<f64>::new(); AIS_LEVELS];
    let mut s = vec![Vec::<f64>::new(); AIS_LEVELS];
    let (mut head_score, mut chest_score, mut kth_score, mut governing) =
        (vec![], vec![], vec![], vec![]);
    for r in 0..n {
        let h = model
            .case(
                sizes[r], ages[r], hic15[r], hic36[r], chest_g[r], chest_d[r], femur[r],
            )
            .map_err(|e| InjuryError::Row {
                row: r + 1,
                message: e.to_string(),
            })?;
        cti.push(h.cti);
        for k in 0..AIS_LEVELS {
            head[k].push(h.head[k]);
            chest[k].push(h.chest[k]);
            kth[k].push(h.kth[k]);
            s[k].push(h.s()[k]);
        }
        head_score.push(h.head_score);
        chest_score.push(h.chest_score);
        kth_score.push(h.kth_score);
        governing.push(h.governing);
    }

    // case keys carried from `occupant_response` into `harm_vectors`
    let keys = std::iter::once("case_id").chain(crate::domain::CASE_KEY_COLUMNS);
    let mut out = response.select(keys)?;
    let mut add = |c: Column| out.with_column(c).map(|_| ());
    add(Column::new("hic15".into(), hic15))?;
    add(Column::new("hic36".into(), hic36))?;
    add(Column::new("chest_g".into(), chest_g))?;
    add(Column::new("chest_d_mm".into(), chest_d))?;
    add(Column::new("femur_kn".into(), femur))?;
    add(Column::new("cti".into(), cti))?;
    for (prefix, vals) in [
        ("head_p", head),
        ("chest_p", chest),
        ("kth_p", kth),
        ("s", s),
    ] {
        for (k, v) in vals.into_iter().enumerate() {
            add(Column::new(format!("{prefix}{k}").into(), v))?;
        }
    }
    add(Column::new("head_score".into(), head_score))?;
    add(Column::new("chest_score".into(), chest_score))?;
    add(Column::new("kth_score".into(), kth_score))?;
    add(Column::new("governing".into(), governing))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn response(hic36: [f64; 2], chest_g: [f64; 2], chest_d: [f64; 2]) -> DataFrame {
        df!(
            "case_id" => [1u32, 2],
            "mode" => ["single", "headon"],
            "vehicle" => ["car", "ltv"],
            "partner" => ["none", "car"],
            "speed_index" => [0u32, 3],
            "seat" => ["driver", "right_front"],
            "size" => ["m50", "f05"],
            "belt" => ["belted", "unbelted"],
            "airbag" => ["available", "unavailable"],
            "age" => ["13-34", "60+"],
            "hic15" => [hic36[0] * 0.7, hic36[1] * 0.7],
            "hic36" => hic36,
            "chest_g" => chest_g,
            "chest_d_mm" => chest_d,
        )
        .unwrap()
    }

    #[test]
    fn the_higher_scoring_vector_governs() {
        // row 1: a severe head and a mild chest; row 2: a mild head and a severe chest.
        let df = response([1500.0, 150.0], [30.0, 70.0], [20.0, 70.0]);
        let governing = InjurySettings {
            combine: Combine::Governing,
            ..InjurySettings::default()
        };
        let out = run(&governing, &df).unwrap();
        assert_eq!(out.height(), 2);
        let gov: Vec<_> = out
            .column("governing")
            .unwrap()
            .str()
            .unwrap()
            .iter()
            .collect();
        assert_eq!(gov, vec![Some("head"), Some("chest")]);
        let model = HarmModel::load(&governing).unwrap();
        let h = model
            .case(
                Size::F05,
                Some(AgeBand::Older),
                105.0,
                150.0,
                70.0,
                70.0,
                0.0,
            )
            .unwrap();
        // CTI of the 5th female: 70/73 + 70/83
        assert!((h.cti - (70.0 / 73.0 + 70.0 / 83.0)).abs() < 1e-12);
        let cti = out.column("cti").unwrap().f64().unwrap().get(1).unwrap();
        assert_eq!(cti, h.cti);
        for k in 0..AIS_LEVELS {
            let s = out
                .column(&format!("s{k}"))
                .unwrap()
                .f64()
                .unwrap()
                .get(1)
                .unwrap();
            assert_eq!(s, h.chest[k]);
        }
        assert!(h.chest_score > h.head_score);
    }

    #[test]
    fn regions_combine_as_a_maximum_of_independent_levels() {
        // Hand-computed: head P(0..2) = (0.5, 0.3, 0.2), chest (0.6, 0.1, 0.3).
        // CDFs: head 0.5, 0.8, 1; chest 0.6, 0.7, 1 → product 0.30, 0.56, 1
        // → MAIS (0.30, 0.26, 0.44).
        let mut head = [0.0; AIS_LEVELS];
        let mut chest = [0.0; AIS_LEVELS];
        head[..3].copy_from_slice(&[0.5, 0.3, 0.2]);
        chest[..3].copy_from_slice(&[0.6, 0.1, 0.3]);
        let m = combine_max(&[head, chest]);
        for (k, want) in [0.30, 0.26, 0.44, 0.0, 0.0, 0.0, 0.0].iter().enumerate() {
            assert!((m[k] - want).abs() < 1e-12, "level {k}: {} vs {want}", m[k]);
        }
        // One region: itself; a certain MAIS 0 region changes nothing.
        let one = combine_max(&[head]);
        assert!((0..AIS_LEVELS).all(|k| (one[k] - head[k]).abs() < 1e-15));
        let mut zero = [0.0; AIS_LEVELS];
        zero[0] = 1.0;
        let m = combine_max(&[head, zero]);
        for k in 0..AIS_LEVELS {
            assert!((m[k] - head[k]).abs() < 1e-15);
        }
        // The default setting uses it: s is the combination, not either region.
        let df = response([1500.0, 150.0], [30.0, 70.0], [20.0, 70.0]);
        let out = run(&InjurySettings::default(), &df).unwrap();
        let model = HarmModel::load(&InjurySettings::default()).unwrap();
        let h = model
            .case(
                Size::M50,
                Some(AgeBand::Young),
                1500.0 * 0.7,
                1500.0,
                30.0,
                20.0,
                0.0,
            )
            .unwrap();
        let want = combine_max(&[h.head, h.chest, h.kth]);
        for (k, w) in want.iter().enumerate() {
            let s = out
                .column(&format!("s{k}"))
                .unwrap()
                .f64()
                .unwrap()
                .get(0)
                .unwrap();
            assert!((s - w).abs() < 1e-15);
        }
        // Serious injury is at least as likely as in either region alone.
        let ge3 = |v: &[f64; AIS_LEVELS]| v[3..].iter().sum::<f64>();
        assert!(ge3(&h.s) >= ge3(&h.head).max(ge3(&h.chest)) - 1e-15);
    }

    #[test]
    fn a_bad_row_is_named() {
        let df = response([500.0, -3.0], [30.0, 30.0], [20.0, 20.0]);
        let e = run(&InjurySettings::default(), &df)
            .unwrap_err()
            .to_string();
        assert!(e.contains("row 2"), "{e}");
    }
}
