//! `summary.json`: the run's verdicts and headline figures for machines (CI gates, dashboards),
//! written by the report stage beside `report.html` from the same tables. The schema is
//! versioned (`schema_version`); each field is documented below (docs/runs.md says what the
//! document is for). Nothing in it changes between a run and a cached rerun of the same inputs.

use serde::{Deserialize, Serialize};

use super::harm_view::{self, sum_levels, HarmRow};
use super::sources::Sources;
use super::verdict::{Status, Verdict};
use crate::harm::{ALL, SERIOUS_MIN_AIS};
use crate::layout;

/// Identifies the document type.
pub(crate) const SCHEMA: &str = "fsm.summary";
/// Bumped on any change a reader could notice (a field renamed, removed or retyped).
pub(crate) const SCHEMA_VERSION: u32 = 1;

/// The whole document.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub(crate) schema: String,
    pub(crate) schema_version: u32,
    /// The pipeline's name, its report title and accident years.
    pub(crate) pipeline: String,
    pub(crate) title: String,
    pub(crate) years: String,
    /// The run read the synthetic sample (`fsm synth`), not NASS CDS data.
    pub(crate) synthetic: bool,
    /// `pass` when every required criterion passes, else `fail`.
    pub verdict: String,
    /// Names of the required criteria that did not pass.
    pub required_failed: Vec<String>,
    pub criteria: Vec<Verdict>,
    /// Whole-environment figures of the run (null where a table is missing).
    pub(crate) headline: Headline,
    /// One entry per scenario folder.
    pub(crate) scenarios: Vec<ScenarioHeadline>,
    /// Files of the report, relative to the output folder.
    pub(crate) outputs: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub(crate) struct Headline {
    /// Occupants a year in the subset environment (N).
    pub(crate) annual_occupants: Option<f64>,
    /// Expected occupants a year with MAIS 3+ (the model).
    pub(crate) mais3plus_occupants: Option<f64>,
    pub(crate) mais3plus_share: Option<f64>,
    /// The field's MAIS 3+ share and its 95% interval (sample `all`).
    pub(crate) field_mais3plus_share: Option<f64>,
    pub(crate) field_mais3plus_interval: Option<[f64; 2]>,
    /// Expected deaths a year.
    pub(crate) expected_deaths: Option<f64>,
    /// Harm in fatal equivalents a year (Σ expected occupants × harm weight).
    pub(crate) harm_fatal_equivalents: Option<f64>,
    /// The same by Table 2 column (total, single_car, …, ltv_car).
    pub(crate) groups: Vec<GroupHeadline>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct GroupHeadline {
    pub(crate) column: String,
    pub(crate) mode: String,
    pub(crate) vehicle: String,
    pub(crate) partner: String,
    pub(crate) annual_occupants: f64,
    pub(crate) mais3plus_occupants: Option<f64>,
    pub(crate) expected_deaths: Option<f64>,
    pub(crate) harm_fatal_equivalents: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct ScenarioHeadline {
    pub(crate) name: String,
    pub(crate) description: String,
    pub(crate) resimulated: bool,
    /// Scenario − baseline, a year, whole environment.
    pub(crate) mais3plus_change: Option<f64>,
    pub(crate) expected_deaths_change: Option<f64>,
    pub(crate) harm_fatal_equivalents_change: Option<f64>,
}

impl Summary {
    /// Whether the run fails its check (a required criterion did not pass).
    pub(crate) fn fails_check(&self) -> bool {
        !self.required_failed.is_empty()
    }
}

/// Per-level sums of a harm table's `expected_deaths` and `harm_fatal_equivalents` columns.
struct Extra {
    deaths: Vec<Option<f64>>,
    fe: Vec<Option<f64>>,
}

fn extra(df: &polars::prelude::DataFrame) -> Extra {
    let opt = |c: &str| super::frame::f64s(df, c).unwrap_or_else(|_| vec![None; df.height()]);
    Extra {
        deaths: opt("expected_deaths"),
        fe: opt(crate::harm::outputs::FATAL_EQUIVALENTS),
    }
}

/// Σ of an extra column over a group's levels (None if any is missing).
fn group_sum(rows: &[HarmRow], x: &[Option<f64>], m: &str, v: &str, w: &str) -> Option<f64> {
    let mut sum = 0.0;
    let mut any = false;
    for (r, val) in rows.iter().zip(x) {
        if r.mode == m && r.vehicle == v && r.partner == w {
            sum += (*val)?;
            any = true;
        }
    }
    any.then_some(sum)
}

fn headline_of(src: &Sources, dir: &str) -> Option<(Vec<HarmRow>, Extra)> {
    let df = src.table(&format!("{dir}{}", layout::HARM)).ok()?;
    let rows = harm_view::read(&df).ok()?;
    Some((rows, extra(&df)))
}

fn headline(src: &Sources) -> Headline {
    let mut h = Headline::default();
    if let Some((rows, x)) = headline_of(src, "") {
        if let Some(r0) = harm_view::find(&rows, ALL, ALL, ALL, 0) {
            h.annual_occupants = Some(r0.group_occupants);
        }
        h.mais3plus_occupants = sum_levels(&rows, ALL, ALL, ALL, SERIOUS_MIN_AIS, 6);
        h.mais3plus_share = match (h.mais3plus_occupants, h.annual_occupants) {
            (Some(a), Some(n)) if n > 0.0 => Some(a / n),
            _ => None,
        };
        h.expected_deaths = group_sum(&rows, &x.deaths, ALL, ALL, ALL);
        h.harm_fatal_equivalents = group_sum(&rows, &x.fe, ALL, ALL, ALL);
        for (column, m, v, w) in crate::harm::TABLE2_COLUMNS {
            let Some(r0) = harm_view::find(&rows, m, v, w, 0) else {
                continue;
            };
            h.groups.push(GroupHeadline {
                column: column.into(),
                mode: m.into(),
                vehicle: v.into(),
                partner: w.into(),
                annual_occupants: r0.group_occupants,
                mais3plus_occupants: sum_levels(&rows, m, v, w, SERIOUS_MIN_AIS, 6),
                expected_deaths: group_sum(&rows, &x.deaths, m, v, w),
                harm_fatal_equivalents: group_sum(&rows, &x.fe, m, v, w),
            });
        }
    }
    if let Ok(rows) = src
        .table(layout::VALIDATION)
        .and_then(|df| super::validation::read_rows(&super::validation::sample_all(df)?))
    {
        if let Some(r) = rows.iter().find(|r| {
            r.mode == ALL && r.vehicle == ALL && r.partner == ALL && r.mais == SERIOUS_MIN_AIS
        }) {
            if r.at_least.is_finite() {
                h.field_mais3plus_share = Some(r.at_least);
                h.field_mais3plus_interval = Some([r.at_least_lo, r.at_least_hi]);
            }
        }
    }
    h
}

fn scenarios(src: &Sources, base: &Headline) -> Vec<ScenarioHeadline> {
    let mut out = Vec::new();
    for d in src.scenario_dirs() {
        let rel = format!("{}/{d}/", layout::SCENARIOS_DIR);
        let info: layout::ScenarioInfo = src
            .text(&format!("{rel}{}", layout::SCENARIO))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default();
        let (s3, sd, sfe) = match headline_of(src, &rel) {
            Some((rows, x)) => (
                sum_levels(&rows, ALL, ALL, ALL, SERIOUS_MIN_AIS, 6),
                group_sum(&rows, &x.deaths, ALL, ALL, ALL),
                group_sum(&rows, &x.fe, ALL, ALL, ALL),
            ),
            None => (None, None, None),
        };
        let diff = |a: Option<f64>, b: Option<f64>| Some(a? - b?);
        out.push(ScenarioHeadline {
            name: if info.name.is_empty() {
                d.clone()
            } else {
                info.name
            },
            description: info.description,
            resimulated: info.resimulated,
            mais3plus_change: diff(s3, base.mais3plus_occupants),
            expected_deaths_change: diff(sd, base.expected_deaths),
            harm_fatal_equivalents_change: diff(sfe, base.harm_fatal_equivalents),
        });
    }
    out
}

/// The summary of the run folder `src` with its verdicts.
pub(crate) fn build(
    src: &Sources,
    ctx: &super::ReportContext,
    verdicts: Vec<Verdict>,
    outputs: Vec<String>,
) -> Summary {
    let required_failed: Vec<String> = verdicts
        .iter()
        .filter(|v| v.fails_check())
        .map(|v| v.name.clone())
        .collect();
    let headline = headline(src);
    let scenarios = scenarios(src, &headline);
    Summary {
        schema: SCHEMA.into(),
        schema_version: SCHEMA_VERSION,
        pipeline: ctx.pipeline.clone(),
        title: ctx.title.clone(),
        years: ctx.years.clone(),
        synthetic: ctx.synthetic,
        verdict: if required_failed.is_empty() {
            Status::Pass.as_str().into()
        } else {
            Status::Fail.as_str().into()
        },
        required_failed,
        criteria: verdicts,
        headline,
        scenarios,
        outputs,
    }
}

/// Read a `summary.json`.
pub fn read(path: &std::path::Path) -> Result<Summary, super::ReportError> {
    use super::ReportError;
    let text = std::fs::read_to_string(path).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let s: Summary = serde_json::from_str(&text).map_err(|source| ReportError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    if s.schema != SCHEMA || s.schema_version != SCHEMA_VERSION {
        return Err(ReportError::Schema {
            path: path.to_path_buf(),
            schema: s.schema,
            version: s.schema_version,
        });
    }
    Ok(s)
}
