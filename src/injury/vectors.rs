//! Harm vectors: for every case, CTI from its chest acceleration and deflection, the head and
//! chest AIS probability vectors from the selected risk curves, each scored with the harm
//! weights; the higher-scoring vector is the case's s_i (ties go to the head).

use crate::injury::DataTable;
use polars::prelude::*;
use std::path::Path;

use super::risk::{CurveSet, Metric, RiskCurveFile, AIS_LEVELS};
use super::{CtiTable, HarmWeights, HicMetric, InjuryError, InjurySettings};
use crate::domain::Size;
use crate::table::Columns;

/// The loaded tables of one injury setting.
#[derive(Debug, Clone)]
pub struct HarmModel {
    pub hic_curves: CurveSet,
    pub cti_curves: CurveSet,
    pub weights: HarmWeights,
    pub cti: CtiTable,
    pub hic_metric: HicMetric,
}

/// One case's injury outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseHarm {
    pub cti: f64,
    pub head: [f64; AIS_LEVELS],
    pub chest: [f64; AIS_LEVELS],
    pub head_score: f64,
    pub chest_score: f64,
    pub governing: &'static str,
}

impl CaseHarm {
    /// The harm vector s_i.
    pub fn s(&self) -> &[f64; AIS_LEVELS] {
        if self.governing == "head" {
            &self.head
        } else {
            &self.chest
        }
    }
}

impl HarmModel {
    /// Load the tables named by (resolved) settings.
    pub fn load(settings: &InjurySettings) -> Result<Self, InjuryError> {
        let curves = RiskCurveFile::load_or_embedded(settings.risk_curves.as_deref())?;
        Ok(HarmModel {
            hic_curves: curves.get(&settings.hic_curves, Metric::Hic)?.clone(),
            cti_curves: curves.get(&settings.cti_curves, Metric::Cti)?.clone(),
            weights: HarmWeights::load_or_embedded(settings.harm_weights.as_deref())?,
            cti: CtiTable::load_or_embedded(settings.cti_intercepts.as_deref())?,
            hic_metric: settings.hic_metric,
        })
    }

    pub fn case(
        &self,
        size: Size,
        hic15: f64,
        hic36: f64,
        chest_g: f64,
        chest_d_mm: f64,
    ) -> Result<CaseHarm, InjuryError> {
        let hic = match self.hic_metric {
            HicMetric::Hic15 => hic15,
            HicMetric::Hic36 => hic36,
        };
        let cti = self.cti.cti(size, chest_g, chest_d_mm);
        let head = self.hic_curves.ais_vector(hic)?;
        let chest = self.cti_curves.ais_vector(cti)?;
        let head_score = self.weights.score(&head);
        let chest_score = self.weights.score(&chest);
        Ok(CaseHarm {
            cti,
            head,
            chest,
            head_score,
            chest_score,
            governing: if head_score >= chest_score {
                "head"
            } else {
                "chest"
            },
        })
    }
}

/// The injury stage: `occupant_response` → `harm_vectors` (schema in README's data dictionary).
pub fn run(
    settings: &InjurySettings,
    occupant_response: &DataFrame,
) -> Result<DataFrame, InjuryError> {
    let model = HarmModel::load(settings)?;
    harm_vectors(&model, occupant_response)
}

/// `harm_vectors` from loaded tables.
pub fn harm_vectors(model: &HarmModel, response: &DataFrame) -> Result<DataFrame, InjuryError> {
    let path = Path::new("occupant_response.parquet");
    let cols = Columns::new(response, path);
    let sizes: Vec<Size> = cols.label("size")?;
    let hic15 = cols.f64_required("hic15")?;
    let hic36 = cols.f64_required("hic36")?;
    let chest_g = cols.f64_required("chest_g")?;
    let chest_d = cols.f64_required("chest_d_mm")?;

    let n = response.height();
    let mut cti = Vec::with_capacity(n);
    let mut head = vec![Vec::<f64>::new(); AIS_LEVELS];
    let mut chest = vec![Vec::<f64>::new(); AIS_LEVELS];
    let mut s = vec![Vec::<f64>::new(); AIS_LEVELS];
    let (mut head_score, mut chest_score, mut governing) = (vec![], vec![], vec![]);
    for r in 0..n {
        let h = model
            .case(sizes[r], hic15[r], hic36[r], chest_g[r], chest_d[r])
            .map_err(|e| InjuryError::Row {
                row: r + 1,
                message: e.to_string(),
            })?;
        cti.push(h.cti);
        for k in 0..AIS_LEVELS {
            head[k].push(h.head[k]);
            chest[k].push(h.chest[k]);
            s[k].push(h.s()[k]);
        }
        head_score.push(h.head_score);
        chest_score.push(h.chest_score);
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
    add(Column::new("cti".into(), cti))?;
    for (prefix, vals) in [("head_p", head), ("chest_p", chest), ("s", s)] {
        for (k, v) in vals.into_iter().enumerate() {
            add(Column::new(format!("{prefix}{k}").into(), v))?;
        }
    }
    add(Column::new("head_score".into(), head_score))?;
    add(Column::new("chest_score".into(), chest_score))?;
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
        let out = run(&InjurySettings::default(), &df).unwrap();
        assert_eq!(out.height(), 2);
        let gov: Vec<_> = out
            .column("governing")
            .unwrap()
            .str()
            .unwrap()
            .iter()
            .collect();
        assert_eq!(gov, vec![Some("head"), Some("chest")]);
        let model = HarmModel::load(&InjurySettings::default()).unwrap();
        let h = model.case(Size::F05, 105.0, 150.0, 70.0, 70.0).unwrap();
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
    fn a_bad_row_is_named() {
        let df = response([500.0, -3.0], [30.0, 30.0], [20.0, 20.0]);
        let e = run(&InjurySettings::default(), &df)
            .unwrap_err()
            .to_string();
        assert!(e.contains("row 2"), "{e}");
    }
}
