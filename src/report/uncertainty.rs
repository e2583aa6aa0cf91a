//! The report's reading of the uncertainty stage: the replicate interval of any figure
//! (`uncertainty.parquet`, looked up by table, scenario, key columns and measure) for the other
//! sections' whiskers and tables, and its own section: how the replicates were drawn, the
//! headline totals with their intervals, and the replicate SEs of the field shares against the
//! linearised ones.

use std::collections::HashMap;

use polars::prelude::*;

use super::document::{Document, Table};
use super::frame::{count, pct};
use super::sources::Sources;
use crate::layout;

/// An interval of the replicates: (lo, hi, se).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Iv {
    pub(crate) lo: f64,
    pub(crate) hi: f64,
    pub(crate) se: f64,
}

/// Every interval of `uncertainty.parquet`, by table, scenario, key values and measure.
#[derive(Debug, Default)]
pub(crate) struct Intervals {
    by: HashMap<String, Iv>,
    /// The estimate of each figure (for the checks against the linearised SEs).
    estimate: HashMap<String, f64>,
    pub(crate) replicates: usize,
    /// The run's own name (the `scenario` of its harm rows).
    pub(crate) run: String,
}

/// The lookup key: table, scenario, `key=value` pairs in the given order, measure.
fn key(table: &str, scenario: &str, keys: &[(&str, &str)], measure: &str) -> String {
    let mut k = format!("{table}|{scenario}");
    for (c, v) in keys {
        k.push_str(&format!("|{c}={v}"));
    }
    k.push('|');
    k.push_str(measure);
    k
}

impl Intervals {
    /// The run's intervals; empty when the stage did not run (no `uncertainty.parquet`). A file
    /// that is there but cannot be read, or lacks the stage's columns, is an error naming it:
    /// a report silently without its intervals would read as a run without the stage.
    pub(crate) fn read(src: &Sources) -> Result<Intervals, crate::table::TableError> {
        let path = src.dir.join(layout::UNCERTAINTY);
        match src.table(layout::UNCERTAINTY) {
            Err(super::frame::Unavailable::Missing { .. }) => Ok(Intervals::default()),
            Err(super::frame::Unavailable::Unreadable { source, .. }) => Err(source),
            Err(other) => Err(crate::table::TableError::Column {
                path,
                column: String::new(),
                problem: other.to_string(),
            }),
            Ok(df) => {
                Intervals::from_frame(&df).map_err(|e| crate::table::TableError::polars(path, e))
            }
        }
    }

    fn from_frame(df: &DataFrame) -> PolarsResult<Intervals> {
        let s = |c: &str| -> PolarsResult<Vec<Option<String>>> {
            Ok(df
                .column(c)?
                .cast(&DataType::String)?
                .str()?
                .iter()
                .map(|v| v.map(str::to_string))
                .collect())
        };
        let f = |c: &str| -> PolarsResult<Vec<Option<f64>>> {
            Ok(df.column(c)?.f64()?.iter().collect())
        };
        let (table, scenario, measure) = (s("table")?, s("scenario")?, s("measure")?);
        let (lo, hi, se, est) = (f("lo")?, f("hi")?, f("se")?, f("estimate")?);
        let reps: Vec<Option<i64>> = df.column("replicates")?.i64()?.iter().collect();
        let mut cols: HashMap<&str, Vec<Option<String>>> = HashMap::new();
        for c in crate::uncertainty::KEY_COLUMNS {
            cols.insert(c, s(c)?);
        }
        let mut out = Intervals::default();
        for i in 0..df.height() {
            let (Some(t), Some(sc), Some(m)) = (&table[i], &scenario[i], &measure[i]) else {
                continue;
            };
            let kv: Vec<(&str, &str)> = crate::uncertainty::key_columns(t)
                .iter()
                .map(|c| (*c, cols[c][i].as_deref().unwrap_or("")))
                .collect();
            if t == "harm" && out.run.is_empty() {
                out.run = sc.clone();
            }
            let k = key(t, sc, &kv, m);
            if let Some(e) = est[i] {
                out.estimate.insert(k.clone(), e);
            }
            if let (Some(lo), Some(hi), Some(se)) = (lo[i], hi[i], se[i]) {
                out.by.insert(k, Iv { lo, hi, se });
            }
            out.replicates = out.replicates.max(reps[i].unwrap_or(0) as usize);
        }
        Ok(out)
    }

    pub(crate) fn is_empty(&self) -> bool {
        self.by.is_empty()
    }

    /// The interval of `measure` in the row of `table` (for `scenario`) with the key values
    /// `keys`, given in the table's key column order.
    pub(crate) fn get(
        &self,
        table: &str,
        scenario: &str,
        keys: &[&str],
        measure: &str,
    ) -> Option<Iv> {
        let kv: Vec<(&str, &str)> = crate::uncertainty::key_columns(table)
            .iter()
            .copied()
            .zip(keys.iter().copied())
            .collect();
        self.by.get(&key(table, scenario, &kv, measure)).copied()
    }

    /// [`Intervals::get`] for the run's own tables.
    pub(crate) fn of_run(&self, table: &str, keys: &[&str], measure: &str) -> Option<Iv> {
        self.get(table, &self.run, keys, measure)
    }

    fn estimate(&self, table: &str, scenario: &str, keys: &[&str], measure: &str) -> Option<f64> {
        let kv: Vec<(&str, &str)> = crate::uncertainty::key_columns(table)
            .iter()
            .copied()
            .zip(keys.iter().copied())
            .collect();
        self.estimate
            .get(&key(table, scenario, &kv, measure))
            .copied()
    }
}

/// `(lo – hi)` in counts.
pub(crate) fn count_interval(iv: Option<Iv>) -> String {
    iv.map_or_else(
        || "—".into(),
        |iv| format!("{} – {}", count(iv.lo), count(iv.hi)),
    )
}

/// The design of the replicates, from `uncertainty.json`.
fn design(src: &Sources) -> Option<crate::uncertainty::Design> {
    src.text(layout::UNCERTAINTY_JSON)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
}

/// The headline groups of the totals table: (label, mode, vehicle, partner).
const TOTAL_GROUPS: [(&str, &str, &str, &str); 5] = [
    ("all occupants", "all", "all", "all"),
    ("single vehicle", "single", "all", "all"),
    ("head-on", "headon", "all", "all"),
    ("car occupants", "all", "car", "all"),
    ("LTV occupants", "all", "ltv", "all"),
];

/// The section; returns its finding lines.
pub(crate) fn section(doc: &mut Document, src: &Sources, iv: &Intervals) -> Vec<String> {
    let run_name = iv.run.as_str();
    doc.h(2, "Uncertainty from the survey design");
    let Some(d) = design(src) else {
        doc.note(
            "No replicate intervals: the uncertainty stage did not run (`[uncertainty] replicates = 0` \
             or `fsm run --replicates 0`).",
        );
        return Vec::new();
    };
    doc.p(format!(
        "{} Rao–Wu bootstrap replicates of the NASS CDS design ({} clusters in {} strata of accident \
         year × OA.STRATIF{}; seed {}): each replicate draws n_h − 1 clusters with replacement in \
         every stratum, rescales the weights, and re-runs the statistics stage (CPTs, delta-V and \
         stature fits, case weights, field tables) and the harm stage with the harm vectors \
         unchanged. Intervals are the replicates' {:.0}% percentile intervals; scenario changes are \
         paired (baseline and scenario on the same replicate). Held fixed: {}.",
        d.replicates,
        count(d.clusters as f64),
        d.strata,
        if d.lonely_strata > 0 {
            format!("; {} single-cluster strata keep factor 1", d.lonely_strata)
        } else {
            String::new()
        },
        d.seed,
        100.0 * d.confidence,
        d.held_fixed
    ));
    if d.replicates_without_fleet_mix > 0 {
        doc.note(format!(
            "{} of {} replicates have no fleet-mix sweep: their resample has no occupant in a \
             vehicle pairing the sweep reweights; the fleet-mix intervals use the others.",
            d.replicates_without_fleet_mix, d.replicates
        ));
    }
    let mut t = Table::new(
        "Annual totals with their replicate intervals",
        &[
            "group",
            "MAIS 3+ occupants",
            "95% interval",
            "deaths",
            "95% interval",
            "fatal equivalents",
            "95% interval",
        ],
    );
    let mut findings = Vec::new();
    for (label, m, v, w) in TOTAL_GROUPS {
        let keys = [m, v, w];
        let get = |measure: &str| {
            (
                iv.estimate("harm_totals", run_name, &keys, measure),
                iv.get("harm_totals", run_name, &keys, measure),
            )
        };
        let (a, ai) = get("mais3plus_occupants");
        let (dd, di) = get("expected_deaths");
        let (f, fi) = get("harm_fatal_equivalents");
        let c = |x: Option<f64>| x.map_or_else(|| "—".into(), count);
        if label == "all occupants" {
            if let (Some(a), Some(ai), Some(dd), Some(di)) = (a, ai, dd, di) {
                findings.push(format!(
                    "Sampling uncertainty ({} survey-design replicates): {} MAIS 3+ occupants a year (95% interval {} – {}) and {} deaths ({} – {}).",
                    d.replicates,
                    count(a),
                    count(ai.lo),
                    count(ai.hi),
                    count(dd),
                    count(di.lo),
                    count(di.hi)
                ));
            }
        }
        t.row(vec![
            label.to_string(),
            c(a),
            count_interval(ai),
            c(dd),
            count_interval(di),
            c(f),
            count_interval(fi),
        ]);
    }
    doc.table(t);
    se_check(doc, src, iv);
    findings
}

/// A group (mode, vehicle, partner) with its field MAIS 3+ share and linearised SE.
type FieldSe = (String, String, String, f64, f64);

/// The field's MAIS 3+ shares: the replicates' SE against the linearised (Taylor) SE of
/// `validation.parquet`, which should agree within about 10% when there are enough replicates.
fn se_check(doc: &mut Document, src: &Sources, iv: &Intervals) {
    let Ok(v) = src.table(layout::VALIDATION) else {
        return;
    };
    let rows = (|| -> PolarsResult<Vec<FieldSe>> {
        let f = v
            .clone()
            .lazy()
            .filter(
                col("sample")
                    .eq(lit("all"))
                    .and(col("mais").eq(lit(crate::harm::SERIOUS_MIN_AIS))),
            )
            .select([
                col("mode"),
                col("vehicle"),
                col("partner"),
                col("field_at_least"),
                col("field_at_least_se"),
            ])
            .collect()?;
        let s = |c: &str| -> PolarsResult<Vec<String>> {
            Ok(f.column(c)?
                .str()?
                .iter()
                .map(|x| x.unwrap_or("").to_string())
                .collect())
        };
        let (m, ve, p) = (s("mode")?, s("vehicle")?, s("partner")?);
        let share: Vec<Option<f64>> = f.column("field_at_least")?.f64()?.iter().collect();
        let se: Vec<Option<f64>> = f.column("field_at_least_se")?.f64()?.iter().collect();
        Ok((0..f.height())
            .filter_map(|i| Some((m[i].clone(), ve[i].clone(), p[i].clone(), share[i]?, se[i]?)))
            .collect())
    })();
    let Ok(rows) = rows else { return };
    let mut t = Table::new(
        "Field MAIS 3+ shares (all years): replicate SE against the linearised SE",
        &[
            "group",
            "field share",
            "linearised SE",
            "replicate SE",
            "ratio",
        ],
    );
    let mut within = (0, 0);
    for (m, ve, p, share, lin) in rows {
        let Some(r) = iv.of_run("validation", &["all", &m, &ve, &p, "3"], "field_at_least") else {
            continue;
        };
        let ratio = r.se / lin;
        within.1 += 1;
        if (ratio - 1.0).abs() <= 0.10 {
            within.0 += 1;
        }
        t.row(vec![
            super::validation::group_label(&m, &ve, &p),
            pct(share),
            pct(lin),
            pct(r.se),
            format!("{ratio:.3}"),
        ]);
    }
    if within.1 > 0 {
        doc.table(t);
        doc.p(format!(
            "{} of {} groups have the two SEs within 10% of each other.",
            within.0, within.1
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_table_means_no_intervals_and_a_corrupt_one_is_an_error_naming_it() {
        let d = tempfile::tempdir().unwrap();
        let src = Sources::new(d.path());
        assert!(Intervals::read(&src).unwrap().is_empty());
        // Present but not Parquet.
        std::fs::write(d.path().join(layout::UNCERTAINTY), b"not a parquet file").unwrap();
        let e = Intervals::read(&src).unwrap_err().to_string();
        assert!(e.contains(layout::UNCERTAINTY), "{e}");
        // Parquet, but without the stage's columns.
        let mut df = df!("table" => ["harm"], "estimate" => [1.0]).unwrap();
        crate::table::write_parquet(d.path().join(layout::UNCERTAINTY), &mut df).unwrap();
        let e = Intervals::read(&src).unwrap_err().to_string();
        assert!(e.contains(layout::UNCERTAINTY), "{e}");
    }
}
