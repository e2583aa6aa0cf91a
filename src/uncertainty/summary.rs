//! From replicate tables to intervals: each table's rows are matched across replicates by their
//! key columns, and every measure column gets the full-sample estimate, the replicates' SE and a
//! percentile interval.
//!
//! The SE is the bootstrap's: the replicates' standard deviation about their mean,
//! √(Σ_r (θ_r − θ̄)² / (R − 1)). The interval is the percentile interval: the α/2 and 1 − α/2
//! quantiles of the replicates (linear interpolation between order statistics, R's type 7).
//! A replicate whose table lacks a row (a group no occupant of the resample falls in), or has
//! it null, does not count for that row: `replicates` says how many did.

use std::collections::HashMap;

use polars::prelude::*;

/// Which table a summary reads: its name in `uncertainty.parquet`, the columns that identify a
/// row, and the measures.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Spec {
    pub(crate) table: &'static str,
    pub(crate) keys: &'static [&'static str],
    pub(crate) measures: &'static [&'static str],
}

/// Every key column any table has, in the order `uncertainty.parquet` carries them.
pub(crate) const KEY_COLUMNS: [&str; 13] = [
    "reference",
    "sample",
    "column",
    "fleet_step",
    "mode",
    "vehicle",
    "partner",
    "band",
    "belt",
    "airbag",
    "outcome",
    "mais",
    "ais",
];

/// The key of every row of `df` as text (one string per key column, `\u{1f}`-joined) and the
/// row's key values.
fn row_keys(df: &DataFrame, keys: &[&str]) -> PolarsResult<Vec<(String, Vec<Option<String>>)>> {
    let cols: Vec<Column> = keys
        .iter()
        .map(|k| df.column(k).and_then(|c| c.cast(&DataType::String)))
        .collect::<PolarsResult<_>>()?;
    let strs: Vec<&StringChunked> = cols.iter().map(|c| c.str()).collect::<PolarsResult<_>>()?;
    Ok((0..df.height())
        .map(|i| {
            let vals: Vec<Option<String>> =
                strs.iter().map(|s| s.get(i).map(str::to_string)).collect();
            let key = vals
                .iter()
                .map(|v| v.as_deref().unwrap_or("\u{0}"))
                .collect::<Vec<_>>()
                .join("\u{1f}");
            (key, vals)
        })
        .collect())
}

/// A measure's values per row of `df`.
fn measure(df: &DataFrame, name: &str) -> PolarsResult<Vec<Option<f64>>> {
    Ok(df
        .column(name)?
        .cast(&DataType::Float64)?
        .f64()?
        .iter()
        .collect())
}

/// One table's full-sample rows, and the replicates' values aligned to them.
pub(crate) struct Aligned {
    pub(crate) spec: Spec,
    pub(crate) scenario: String,
    keys: Vec<Vec<Option<String>>>,
    index: HashMap<String, usize>,
    /// `[measure][row]`
    estimate: Vec<Vec<Option<f64>>>,
    /// `[replicate][measure][row]`
    replicates: Vec<Vec<Vec<Option<f64>>>>,
}

impl Aligned {
    /// The full-sample table `df` of `spec`, for `scenario`.
    pub(crate) fn new(spec: Spec, scenario: &str, df: &DataFrame) -> PolarsResult<Aligned> {
        let rows = row_keys(df, spec.keys).map_err(|e| e.context(spec.table.into()))?;
        let mut index = HashMap::with_capacity(rows.len());
        let mut keys = Vec::with_capacity(rows.len());
        for (i, (k, v)) in rows.into_iter().enumerate() {
            if index.insert(k.clone(), i).is_some() {
                return Err(PolarsError::ComputeError(
                    format!(
                        "{}: two rows share the key {}",
                        spec.table,
                        k.replace('\u{1f}', ", ")
                    )
                    .into(),
                ));
            }
            keys.push(v);
        }
        let estimate = spec
            .measures
            .iter()
            .map(|m| measure(df, m))
            .collect::<PolarsResult<_>>()?;
        Ok(Aligned {
            spec,
            scenario: scenario.to_string(),
            keys,
            index,
            estimate,
            replicates: Vec::new(),
        })
    }

    /// A replicate's values of the measures, in the full-sample table's row order (None for a
    /// row the replicate lacks; rows only the replicate has are dropped).
    pub(crate) fn align(&self, df: &DataFrame) -> PolarsResult<Vec<Vec<Option<f64>>>> {
        let rows = row_keys(df, self.spec.keys)?;
        let mut out = vec![vec![None; self.keys.len()]; self.spec.measures.len()];
        for (m, name) in self.spec.measures.iter().enumerate() {
            let v = measure(df, name)?;
            for ((k, _), x) in rows.iter().zip(v) {
                if let Some(&i) = self.index.get(k) {
                    out[m][i] = x;
                }
            }
        }
        Ok(out)
    }

    /// The full sample's values, `[measure][row]`.
    pub(crate) fn estimates(&self) -> &[Vec<Option<f64>>] {
        &self.estimate
    }

    pub(crate) fn push(&mut self, replicate: Vec<Vec<Option<f64>>>) {
        self.replicates.push(replicate);
    }

    /// One summary per row and measure.
    pub(crate) fn summaries(&self, confidence: f64) -> Vec<Summary> {
        let mut out = Vec::new();
        for (i, key) in self.keys.iter().enumerate() {
            for (m, name) in self.spec.measures.iter().enumerate() {
                let values: Vec<f64> = self
                    .replicates
                    .iter()
                    .filter_map(|r| r[m][i])
                    .filter(|x| x.is_finite())
                    .collect();
                let s = Interval::of(&values, confidence);
                out.push(Summary {
                    table: self.spec.table,
                    scenario: self.scenario.clone(),
                    keys: self
                        .spec
                        .keys
                        .iter()
                        .zip(key)
                        .map(|(k, v)| (*k, v.clone()))
                        .collect(),
                    measure: name,
                    estimate: self.estimate[m][i],
                    interval: s,
                });
            }
        }
        out
    }

    /// The replicate values of one measure and row.
    #[cfg(test)]
    pub(crate) fn values(&self, measure: &str, key: &[&str]) -> Option<Vec<f64>> {
        let m = self.spec.measures.iter().position(|x| *x == measure)?;
        let i = *self.index.get(&key.join("\u{1f}"))?;
        Some(self.replicates.iter().filter_map(|r| r[m][i]).collect())
    }
}

/// The replicates' SE and percentile interval of one value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Interval {
    pub(crate) se: Option<f64>,
    pub(crate) lo: Option<f64>,
    pub(crate) hi: Option<f64>,
    pub(crate) replicates: usize,
}

impl Interval {
    /// From the replicate values (finite ones only).
    pub(crate) fn of(values: &[f64], confidence: f64) -> Interval {
        let n = values.len();
        if n < 2 {
            return Interval {
                se: None,
                lo: None,
                hi: None,
                replicates: n,
            };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let var = values.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let a = (1.0 - confidence) / 2.0;
        Interval {
            se: Some(var.sqrt()),
            lo: Some(quantile(&sorted, a)),
            hi: Some(quantile(&sorted, 1.0 - a)),
            replicates: n,
        }
    }

    /// The interval holds 0 (or there is none): the change cannot be told from no change.
    pub(crate) fn covers_zero(&self) -> Option<bool> {
        Some(self.lo? <= 0.0 && self.hi? >= 0.0)
    }
}

/// The q-quantile of sorted values, linear between order statistics (type 7).
pub(crate) fn quantile(sorted: &[f64], q: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * q;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// One row of `uncertainty.parquet`.
#[derive(Debug, Clone)]
pub(crate) struct Summary {
    pub(crate) table: &'static str,
    pub(crate) scenario: String,
    pub(crate) keys: Vec<(&'static str, Option<String>)>,
    pub(crate) measure: &'static str,
    pub(crate) estimate: Option<f64>,
    pub(crate) interval: Interval,
}

impl Summary {
    pub(crate) fn key(&self, name: &str) -> Option<&str> {
        self.keys
            .iter()
            .find(|(k, _)| *k == name)
            .and_then(|(_, v)| v.as_deref())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_between_order_statistics() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 5.0);
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert!((quantile(&v, 0.1) - 1.4).abs() < 1e-12);
    }

    #[test]
    fn interval_of_known_values() {
        let v: Vec<f64> = (0..=100).map(f64::from).collect();
        let s = Interval::of(&v, 0.95);
        assert!((s.lo.unwrap() - 2.5).abs() < 1e-12);
        assert!((s.hi.unwrap() - 97.5).abs() < 1e-12);
        // sd of 0..=100 with n − 1: sqrt(101·102/12) = 29.3002
        assert!((s.se.unwrap() - (101.0f64 * 102.0 / 12.0).sqrt()).abs() < 1e-9);
        assert_eq!(s.covers_zero(), Some(false));
        assert_eq!(Interval::of(&[1.0], 0.95).se, None);
    }

    #[test]
    fn replicates_align_by_key_whatever_their_row_order() {
        let spec = Spec {
            table: "t",
            keys: &["mode", "mais"],
            measures: &["x"],
        };
        let base =
            df!("mode" => ["a", "a", "b"], "mais" => [0i32, 1, 0], "x" => [1.0, 2.0, 3.0]).unwrap();
        let mut a = Aligned::new(spec, "s", &base).unwrap();
        let r1 = df!("mode" => ["b", "a"], "mais" => [0i32, 1], "x" => [30.0, 20.0]).unwrap();
        let r2 = df!("mode" => ["a", "b", "a", "c"], "mais" => [1i32, 0, 0, 0], "x" => [21.0, 31.0, 11.0, 9.0])
            .unwrap();
        for r in [&r1, &r2] {
            let v = a.align(r).unwrap();
            a.push(v);
        }
        assert_eq!(a.values("x", &["a", "1"]).unwrap(), vec![20.0, 21.0]);
        assert_eq!(a.values("x", &["a", "0"]).unwrap(), vec![11.0]);
        let s = a.summaries(0.95);
        assert_eq!(s.len(), 3);
        assert_eq!(s[0].interval.replicates, 1);
        assert_eq!(s[1].interval.replicates, 2);
        assert_eq!(s[2].key("mode"), Some("b"));
        let dup = df!("mode" => ["a", "a"], "mais" => [0i32, 0], "x" => [1.0, 2.0]).unwrap();
        assert!(Aligned::new(spec, "s", &dup).is_err());
    }
}
