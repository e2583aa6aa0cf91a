//! Verdicts: the pipeline's validation criteria (`[verdict]`), each judged on the run's own
//! tables — which groups and levels of `validation.parquet`, which cells of
//! `dose_response.parquet` must lie inside the field's interval, and whether the occupant
//! surrogate meets its targets. A criterion passes when at least `min_share` of the comparisons
//! it judges are inside; one that cannot be judged (a missing table, nothing to compare) is
//! `unavailable`, which a required criterion counts as failing. The report opens with them,
//! `summary.json` holds them, and `fsm run --check` exits non-zero when a required one fails.

use polars::prelude::DataFrame;
use serde::{Deserialize, Serialize};

pub use super::document::Status;
use super::frame::{bools, f64s, strs, Res};
use super::sources::Sources;
use crate::harm::ALL;
use crate::layout;

/// `[verdict]` settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct VerdictSettings {
    /// Exit non-zero when a required criterion fails, as `fsm run --check` does.
    pub(crate) check: bool,
    /// The criteria, in the order the report shows them.
    pub(crate) criteria: Vec<Criterion>,
}

impl Default for VerdictSettings {
    fn default() -> Self {
        VerdictSettings {
            check: false,
            criteria: default_criteria(),
        }
    }
}

/// Which table a criterion judges.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum CriterionTable {
    /// `validation.parquet`: model share against the field's interval per group and level.
    Validation,
    /// `dose_response.parquet`: model against field per delta-V band, belt, air bag, vehicle.
    DoseResponse,
    /// `occupant_checks.parquet`: the surrogate against its plausibility targets.
    OccupantChecks,
}

impl CriterionTable {
    fn file(self) -> &'static str {
        match self {
            CriterionTable::Validation => layout::VALIDATION,
            CriterionTable::DoseResponse => layout::DOSE_RESPONSE,
            CriterionTable::OccupantChecks => layout::OCCUPANT_CHECKS,
        }
    }
}

/// One `[[verdict.criteria]]` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Criterion {
    /// Short identifier (unique), e.g. `ais3plus-groups`.
    pub(crate) name: String,
    /// What the report says it checks.
    pub(crate) title: String,
    pub(crate) table: CriterionTable,
    /// A failing required criterion fails `fsm run --check`.
    #[serde(default)]
    pub(crate) required: bool,
    /// Share of the judged comparisons that must lie inside (1 = every one).
    #[serde(default = "one")]
    pub(crate) min_share: f64,
    /// Sample of the validation / dose-response rows: `all`, `fit` or `check`.
    #[serde(default = "sample_all")]
    pub(crate) sample: String,
    /// validation: groups, each `all`, a mode (`single`, `headon`), a vehicle (`car`, `ltv`),
    /// `<mode> <vehicle>`, `headon <vehicle> <partner>`, or `*` for every group of the table.
    #[serde(default)]
    pub(crate) groups: Vec<String>,
    /// validation: levels, `k` (the share at MAIS k), `k+` (the share at MAIS ≥ k) or `*`
    /// (every level's share).
    #[serde(default)]
    pub(crate) levels: Vec<String>,
    /// dose_response: outcomes (`mais1plus` … `mais6plus`, `death`).
    #[serde(default)]
    pub(crate) outcomes: Vec<String>,
    /// dose_response: bands, belt, air bag and vehicle levels judged: `each` (every level but
    /// the `all` margin), `all` (the margin) or a list of levels.
    #[serde(default = "each")]
    pub(crate) bands: Levels,
    #[serde(default = "margin")]
    pub(crate) belt: Levels,
    #[serde(default = "margin")]
    pub(crate) airbag: Levels,
    #[serde(default = "margin")]
    pub(crate) vehicle: Levels,
    /// dose_response: cells with fewer field rows are shown but not judged.
    #[serde(default = "hundred")]
    pub(crate) min_rows: f64,
    /// dose_response: cells with fewer field events (rows with the outcome) are not judged.
    #[serde(default)]
    pub(crate) min_events: f64,
    /// dose_response: judge the model against [field / f, field × f] instead of the field's
    /// interval (a target stated as a ratio, such as deaths within a factor of 2).
    #[serde(default)]
    pub(crate) within_factor: Option<f64>,
}

fn one() -> f64 {
    1.0
}
fn hundred() -> f64 {
    100.0
}
fn sample_all() -> String {
    ALL.into()
}
fn each() -> Levels {
    Levels::Keyword("each".into())
}
fn margin() -> Levels {
    Levels::Keyword(ALL.into())
}

/// Levels of a dose-response margin: `each`, `all`, or a list.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub(crate) enum Levels {
    Keyword(String),
    List(Vec<String>),
}

impl Levels {
    fn admits(&self, v: &str) -> bool {
        match self {
            Levels::Keyword(k) if k == "each" => v != ALL,
            Levels::Keyword(k) => v == k,
            Levels::List(l) => l.iter().any(|x| x == v),
        }
    }
}

const FIGURE_GROUPS: [&str; 5] = ["all", "single", "headon", "car", "ltv"];

fn default_criteria() -> Vec<Criterion> {
    let base = |name: &str, title: &str, table| Criterion {
        name: name.into(),
        title: title.into(),
        table,
        required: false,
        min_share: 1.0,
        sample: ALL.into(),
        groups: Vec::new(),
        levels: Vec::new(),
        outcomes: Vec::new(),
        bands: each(),
        belt: margin(),
        airbag: margin(),
        vehicle: margin(),
        min_rows: 100.0,
        min_events: 0.0,
        within_factor: None,
    };
    vec![
        Criterion {
            required: true,
            groups: FIGURE_GROUPS.iter().map(|g| g.to_string()).collect(),
            levels: vec!["3+".into()],
            ..base(
                "ais3plus-groups",
                "AIS 3+ share inside the field's 95% interval: all occupants, by mode, by vehicle (figures 5–9)",
                CriterionTable::Validation,
            )
        },
        Criterion {
            required: true,
            ..base(
                "occupant-surrogate",
                "Occupant surrogate inside every plausibility target",
                CriterionTable::OccupantChecks,
            )
        },
        Criterion {
            min_share: 0.95,
            groups: vec!["*".into()],
            levels: vec!["*".into()],
            ..base(
                "every-group-level",
                "At least 95% of group × MAIS level shares inside the field's 95% interval",
                CriterionTable::Validation,
            )
        },
        Criterion {
            sample: "check".into(),
            groups: FIGURE_GROUPS.iter().map(|g| g.to_string()).collect(),
            levels: vec!["3+".into()],
            ..base(
                "ais3plus-out-of-sample",
                "AIS 3+ share inside the field's interval on the check years (out of sample)",
                CriterionTable::Validation,
            )
        },
        Criterion {
            outcomes: vec!["mais3plus".into()],
            belt: each(),
            ..base(
                "dose-mais3-band-belt",
                "MAIS 3+ share inside the field's interval in every delta-V band × belt cell (≥ 100 field rows)",
                CriterionTable::DoseResponse,
            )
        },
        Criterion {
            outcomes: vec!["death".into()],
            ..base(
                "deaths-by-band",
                "Death share inside the field's interval in every delta-V band (≥ 100 field rows)",
                CriterionTable::DoseResponse,
            )
        },
        Criterion {
            outcomes: vec!["death".into()],
            min_events: 20.0,
            within_factor: Some(2.0),
            ..base(
                "deaths-within-factor-2",
                "Deaths within a factor of 2 of the field's in every delta-V band with ≥ 20 field deaths",
                CriterionTable::DoseResponse,
            )
        },
    ]
}

pub(crate) use super::frame::InvalidCriterion;

/// A validation group: mode, vehicle, partner (`all` for a marginalised column).
type Group = (String, String, String);

/// Parse a group spec (see [`Criterion::groups`]); `None` for `*`.
fn parse_group(spec: &str) -> Result<Option<Group>, InvalidCriterion> {
    let spec = spec.trim();
    if spec == "*" {
        return Ok(None);
    }
    let (mut mode, mut vehicle, mut partner) = (ALL.to_string(), ALL.to_string(), ALL.to_string());
    let mut vehicles = 0;
    for t in spec.split_whitespace() {
        match t {
            "all" => {}
            "single" | "headon" if mode == ALL && vehicles == 0 => mode = t.into(),
            "car" | "ltv" if vehicles == 0 => {
                vehicle = t.into();
                vehicles = 1;
            }
            "car" | "ltv" if vehicles == 1 && mode == "headon" => {
                partner = t.into();
                vehicles = 2;
            }
            _ => {
                return Err(InvalidCriterion(format!(
                "group `{spec}`: expected `all`, a mode (single, headon), a vehicle (car, ltv), \
                     `<mode> <vehicle>`, `headon <vehicle> <partner>` or `*`"
            )))
            }
        }
    }
    Ok(Some((mode, vehicle, partner)))
}

/// A validation level: MAIS k exactly, or MAIS ≥ k; `None` for `*` (every exact level).
fn parse_level(spec: &str) -> Result<Option<(i32, bool)>, InvalidCriterion> {
    let s = spec.trim();
    if s == "*" {
        return Ok(None);
    }
    let (num, at_least) = match s.strip_suffix('+') {
        Some(n) => (n, true),
        None => (s, false),
    };
    match num.parse::<i32>() {
        Ok(k) if (0..=6).contains(&k) => Ok(Some((k, at_least))),
        _ => Err(InvalidCriterion(format!(
            "level `{spec}`: expected k or k+ with k in 0..6, or `*`"
        ))),
    }
}

const OUTCOMES: [&str; 7] = [
    "mais1plus",
    "mais2plus",
    "mais3plus",
    "mais4plus",
    "mais5plus",
    "mais6plus",
    "death",
];

impl VerdictSettings {
    /// Names unique, specs that parse, shares in [0, 1]: checked when the pipeline loads.
    pub(crate) fn validate(&self) -> Result<(), InvalidCriterion> {
        for (i, c) in self.criteria.iter().enumerate() {
            let at =
                |m: String| InvalidCriterion(format!("[[verdict.criteria]] `{}`: {m}", c.name));
            if c.name.trim().is_empty() {
                return Err(InvalidCriterion(format!(
                    "[[verdict.criteria]] number {} has no name",
                    i + 1
                )));
            }
            if self.criteria[..i].iter().any(|o| o.name == c.name) {
                return Err(at("the name is used twice".into()));
            }
            if !(0.0..=1.0).contains(&c.min_share) {
                return Err(at(format!("min_share = {} is not in [0, 1]", c.min_share)));
            }
            if !matches!(c.sample.as_str(), "all" | "fit" | "check") {
                return Err(at(format!(
                    "sample `{}`: expected all, fit or check",
                    c.sample
                )));
            }
            match c.table {
                CriterionTable::Validation => {
                    if c.groups.is_empty() || c.levels.is_empty() {
                        return Err(at(
                            "a validation criterion needs `groups` and `levels`".into()
                        ));
                    }
                    for g in &c.groups {
                        parse_group(g).map_err(|e| at(e.0))?;
                    }
                    for l in &c.levels {
                        parse_level(l).map_err(|e| at(e.0))?;
                    }
                }
                CriterionTable::DoseResponse => {
                    if c.outcomes.is_empty() {
                        return Err(at("a dose_response criterion needs `outcomes`".into()));
                    }
                    if let Some(o) = c.outcomes.iter().find(|o| !OUTCOMES.contains(&o.as_str())) {
                        return Err(at(format!(
                            "outcome `{o}`: expected one of {}",
                            OUTCOMES.join(", ")
                        )));
                    }
                    for (k, l) in [
                        ("bands", &c.bands),
                        ("belt", &c.belt),
                        ("airbag", &c.airbag),
                        ("vehicle", &c.vehicle),
                    ] {
                        if let Levels::Keyword(w) = l {
                            if w != "each" && w != ALL {
                                return Err(at(format!(
                                    "{k} = \"{w}\": expected \"each\", \"all\" or a list of levels"
                                )));
                            }
                        }
                    }
                    if let Some(f) = c.within_factor {
                        if !(f.is_finite() && f > 1.0) {
                            return Err(at(format!("within_factor = {f} must be above 1")));
                        }
                    }
                    if !(c.min_events.is_finite() && c.min_events >= 0.0) {
                        return Err(at(format!("min_events = {} must be ≥ 0", c.min_events)));
                    }
                }
                CriterionTable::OccupantChecks => {}
            }
            if c.table != CriterionTable::DoseResponse
                && (c.within_factor.is_some() || c.min_events != 0.0)
            {
                return Err(at(
                    "within_factor and min_events apply to dose_response criteria only".into(),
                ));
            }
        }
        Ok(())
    }
}

/// One judged comparison: a model value against the field's interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Comparison {
    pub(crate) label: String,
    pub(crate) model: Option<f64>,
    pub(crate) field: Option<f64>,
    pub(crate) lo: Option<f64>,
    pub(crate) hi: Option<f64>,
    pub(crate) inside: bool,
}

/// A criterion's verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub name: String,
    pub title: String,
    pub(crate) table: String,
    pub(crate) sample: String,
    pub(crate) required: bool,
    pub status: Status,
    /// Comparisons inside their interval, of those judged.
    pub(crate) inside: usize,
    pub judged: usize,
    pub(crate) min_share: f64,
    /// Why it could not be judged (unavailable), or a caveat.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) note: Option<String>,
    /// The comparisons outside their interval (all of them).
    pub(crate) outside: Vec<Comparison>,
}

impl Verdict {
    /// Whether this verdict fails the run's check (a required criterion that did not pass).
    pub(crate) fn fails_check(&self) -> bool {
        self.required && self.status != Status::Pass
    }
    /// `3 of 5 inside (60%; needs 100%)`.
    pub(crate) fn counts(&self) -> String {
        if self.judged == 0 {
            return "nothing to judge".into();
        }
        format!(
            "{} of {} inside ({:.0}%; needs {:.0}%)",
            self.inside,
            self.judged,
            100.0 * self.inside as f64 / self.judged as f64,
            100.0 * self.min_share
        )
    }
}

/// Judge every criterion on the tables of the run folder `src`.
pub(crate) fn evaluate(settings: &VerdictSettings, src: &Sources) -> Vec<Verdict> {
    settings
        .criteria
        .iter()
        .map(|c| judge(c, src.table(c.table.file())))
        .collect()
}

/// Judge one criterion on its table (or the reason it is not available).
pub(crate) fn judge(c: &Criterion, table: Res<DataFrame>) -> Verdict {
    let result = table.and_then(|df| match c.table {
        CriterionTable::Validation => validation_comparisons(c, &df),
        CriterionTable::DoseResponse => dose_comparisons(c, &df),
        CriterionTable::OccupantChecks => check_comparisons(&df),
    });
    let mut v = Verdict {
        name: c.name.clone(),
        title: c.title.clone(),
        table: c.table.file().to_string(),
        sample: match c.table {
            CriterionTable::OccupantChecks => String::new(),
            _ => c.sample.clone(),
        },
        required: c.required,
        status: Status::Unavailable,
        inside: 0,
        judged: 0,
        min_share: c.min_share,
        note: None,
        outside: Vec::new(),
    };
    match result {
        Err(e) => v.note = Some(e.to_string()),
        Ok(comps) if comps.is_empty() => {
            v.note = Some(format!(
                "{} has no comparison this criterion selects",
                c.table.file()
            ))
        }
        Ok(comps) => {
            v.judged = comps.len();
            v.inside = comps.iter().filter(|x| x.inside).count();
            v.outside = comps.into_iter().filter(|x| !x.inside).collect();
            // a share compared with a tolerance: k of n ≥ min_share · n, exactly in integers
            let needed = (c.min_share * v.judged as f64 - 1e-9).ceil().max(0.0) as usize;
            v.status = if v.inside >= needed {
                Status::Pass
            } else {
                Status::Fail
            };
        }
    }
    v
}

fn group_label(m: &str, v: &str, w: &str) -> String {
    super::validation::group_label(m, v, w)
}

/// Which rows of a table are the criterion's sample. A run of the check years alone (or of
/// the fit years alone) has only the sample `all`; its rows say how they stand to the fit
/// (`fit_relation`), so there `check` selects the `all` rows that are out of sample and `fit`
/// those in sample.
fn in_sample(c: &Criterion, df: &DataFrame) -> Res<Vec<bool>> {
    let sample = if df.column("sample").is_ok() {
        strs(df, "sample")?
    } else {
        vec![ALL.to_string(); df.height()]
    };
    let relation = if df.column("fit_relation").is_ok() {
        strs(df, "fit_relation")?
    } else {
        vec![String::new(); df.height()]
    };
    let by_relation = match c.sample.as_str() {
        "check" => Some("out_of_sample"),
        "fit" => Some("in_sample"),
        _ => None,
    }
    .filter(|_| !sample.contains(&c.sample));
    Ok((0..df.height())
        .map(|i| match by_relation {
            Some(r) => sample[i] == ALL && relation[i] == r,
            None => sample[i] == c.sample,
        })
        .collect())
}

fn validation_comparisons(c: &Criterion, df: &DataFrame) -> Res<Vec<Comparison>> {
    let chosen = in_sample(c, df)?;
    let (m, v, w) = (
        strs(df, "mode")?,
        strs(df, "vehicle")?,
        strs(df, "partner")?,
    );
    let mais = f64s(df, "mais")?;
    let exact = (
        f64s(df, "model_share")?,
        f64s(df, "field_share")?,
        f64s(df, "ci_lo")?,
        f64s(df, "ci_hi")?,
        bools(df, "in_interval")?,
    );
    let ge = (
        f64s(df, "model_at_least")?,
        f64s(df, "field_at_least")?,
        f64s(df, "at_least_ci_lo")?,
        f64s(df, "at_least_ci_hi")?,
        bools(df, "at_least_in_interval")?,
    );
    let groups: Vec<Option<Group>> = c
        .groups
        .iter()
        .map(|g| parse_group(g))
        .collect::<Result<_, _>>()?;
    let levels: Vec<Option<(i32, bool)>> = c
        .levels
        .iter()
        .map(|l| parse_level(l))
        .collect::<Result<_, _>>()?;
    let mut out = Vec::new();
    // in the criterion's group order, then level order (as the report lists them)
    let mut seen = std::collections::HashSet::new();
    for g in &groups {
        for l in &levels {
            for i in 0..df.height() {
                if !chosen[i] {
                    continue;
                }
                if let Some((gm, gv, gw)) = g {
                    if (&m[i], &v[i], &w[i]) != (gm, gv, gw) {
                        continue;
                    }
                }
                let k = mais[i].map(|x| x as i32);
                let (cols, at_least) = match l {
                    Some((lk, true)) if k == Some(*lk) => (&ge, true),
                    Some((lk, false)) if k == Some(*lk) => (&exact, false),
                    None => (&exact, false),
                    _ => continue,
                };
                // a model value is needed to judge (groups the grid lacks are not judged)
                let Some(model) = cols.0[i] else {
                    continue;
                };
                if !seen.insert((i, at_least)) {
                    continue;
                }
                out.push(Comparison {
                    label: format!(
                        "{}, MAIS {}{}",
                        group_label(&m[i], &v[i], &w[i]),
                        k.unwrap_or(-1),
                        if at_least { "+" } else { "" }
                    ),
                    model: Some(model),
                    field: cols.1[i],
                    lo: cols.2[i],
                    hi: cols.3[i],
                    inside: cols.4[i] == Some(true),
                });
            }
        }
    }
    Ok(out)
}

fn dose_comparisons(c: &Criterion, df: &DataFrame) -> Res<Vec<Comparison>> {
    let s = |n: &str| strs(df, n);
    let chosen = in_sample(c, df)?;
    let (band, belt, bag, veh, outcome) = (
        s("band")?,
        s("belt")?,
        s("airbag")?,
        s("vehicle")?,
        s("outcome")?,
    );
    let (model, field, lo, hi, rows) = (
        f64s(df, "model_share")?,
        f64s(df, "field_share")?,
        f64s(df, "ci_lo")?,
        f64s(df, "ci_hi")?,
        f64s(df, "field_rows")?,
    );
    let inside = bools(df, "in_interval")?;
    let events = f64s(df, "field_events")?;
    let mut out = Vec::new();
    for o in &c.outcomes {
        for i in 0..df.height() {
            let keep = chosen[i]
                && outcome[i] == *o
                && c.bands.admits(&band[i])
                && c.belt.admits(&belt[i])
                && c.airbag.admits(&bag[i])
                && c.vehicle.admits(&veh[i])
                && rows[i].unwrap_or(0.0) >= c.min_rows
                && events[i].unwrap_or(0.0) >= c.min_events;
            let Some(m) = model[i].filter(|_| keep) else {
                continue;
            };
            // a ratio target: the band [field / f, field × f] in place of the interval
            let (lo, hi, inside) = match (c.within_factor, field[i]) {
                (Some(f), Some(x)) => {
                    let (a, b) = (x / f, x * f);
                    (Some(a), Some(b), x > 0.0 && (a..=b).contains(&m))
                }
                (Some(_), None) => (None, None, false),
                (None, _) => (lo[i], hi[i], inside[i] == Some(true)),
            };
            let mut cell: Vec<String> = vec![format!("{o}, band {} km/h", band[i])];
            for (name, x) in [
                ("belt", &belt[i]),
                ("air bag", &bag[i]),
                ("vehicle", &veh[i]),
            ] {
                if x != ALL {
                    cell.push(format!("{name} {x}"));
                }
            }
            out.push(Comparison {
                label: cell.join(", "),
                model: Some(m),
                field: field[i],
                lo,
                hi,
                inside,
            });
        }
    }
    Ok(out)
}

fn check_comparisons(df: &DataFrame) -> Res<Vec<Comparison>> {
    let (check, cond) = (strs(df, "check")?, strs(df, "condition")?);
    let (value, lo, hi) = (
        f64s(df, "surrogate")?,
        f64s(df, "target_low")?,
        f64s(df, "target_high")?,
    );
    let pass = bools(df, "pass")?;
    // A miss the calibration table declares (with its reason) still fails the check; the
    // label says it was declared, so the panel does not read as a new regression.
    let declared = strs(df, "known_miss").unwrap_or_default();
    Ok((0..df.height())
        .map(|i| Comparison {
            label: match declared.get(i).filter(|r| !r.is_empty()) {
                Some(_) => format!("{}: {} (declared miss)", check[i], cond[i]),
                None => format!("{}: {}", check[i], cond[i]),
            },
            model: value[i],
            field: None,
            lo: lo[i],
            hi: hi[i],
            inside: pass[i] == Some(true),
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use polars::prelude::*;

    #[test]
    fn the_baseline_pipeline_lists_the_default_criteria() {
        let text = include_str!("../../pipelines/baseline.toml");
        let v: toml::Table = toml::from_str(text).unwrap();
        let listed: VerdictSettings = v["verdict"].clone().try_into().unwrap();
        assert_eq!(listed, VerdictSettings::default());
    }

    #[test]
    fn specs_parse_and_bad_ones_are_named() {
        assert_eq!(
            parse_group("headon car ltv").unwrap(),
            Some(("headon".into(), "car".into(), "ltv".into()))
        );
        assert_eq!(
            parse_group("ltv").unwrap(),
            Some(("all".into(), "ltv".into(), "all".into()))
        );
        assert_eq!(parse_group("*").unwrap(), None);
        assert!(parse_group("single car ltv").is_err());
        assert!(parse_group("truck").is_err());
        assert_eq!(parse_level("3+").unwrap(), Some((3, true)));
        assert_eq!(parse_level("0").unwrap(), Some((0, false)));
        assert!(parse_level("7").is_err());
        assert!(VerdictSettings::default().validate().is_ok());
        let mut s = VerdictSettings::default();
        s.criteria[1].name = s.criteria[0].name.clone();
        assert!(s.validate().unwrap_err().0.contains("used twice"));
    }

    fn validation_table(model: [f64; 2]) -> DataFrame {
        df!(
            "sample" => ["all", "all"],
            "mode" => ["all", "single"],
            "vehicle" => ["all", "all"],
            "partner" => ["all", "all"],
            "mais" => [3i32, 3],
            "model_share" => [0.01, 0.01],
            "field_share" => [0.01, 0.01],
            "ci_lo" => [0.0, 0.0],
            "ci_hi" => [0.02, 0.02],
            "in_interval" => [true, true],
            "model_at_least" => model,
            "field_at_least" => [0.05, 0.05],
            "at_least_ci_lo" => [0.04, 0.04],
            "at_least_ci_hi" => [0.06, 0.06],
            "at_least_in_interval" => model.map(|m| (0.04..=0.06).contains(&m)),
        )
        .unwrap()
    }

    fn death_table(model: [f64; 3], events: [i64; 3]) -> DataFrame {
        df!(
            "sample" => ["all", "all", "all"],
            "band" => ["0-24", "25-39", "55+"],
            "belt" => ["all", "all", "all"],
            "airbag" => ["all", "all", "all"],
            "vehicle" => ["all", "all", "all"],
            "outcome" => ["death", "death", "death"],
            "model_share" => model,
            "field_share" => [0.001, 0.003, 0.07],
            "ci_lo" => [0.0009, 0.0029, 0.069],
            "ci_hi" => [0.0011, 0.0031, 0.071],
            "in_interval" => [false, false, false],
            "field_rows" => [2000i64, 1700, 480],
            "field_events" => events,
        )
        .unwrap()
    }

    #[test]
    fn a_ratio_target_judges_the_factor_band_of_cells_with_enough_events() {
        let c = default_criteria()
            .into_iter()
            .find(|c| c.name == "deaths-within-factor-2")
            .unwrap();
        // 0-24 has 15 deaths: not judged, however far off; 25-39 at ×1.9 and 55+ at ×0.6 inside
        let v = judge(&c, Ok(death_table([0.01, 0.0057, 0.042], [15, 34, 64])));
        assert_eq!((v.status, v.inside, v.judged), (Status::Pass, 2, 2));
        // 25-39 at ×2.1: outside, and the band shown is [field / 2, field × 2]
        let v = judge(&c, Ok(death_table([0.01, 0.0063, 0.042], [15, 34, 64])));
        assert_eq!((v.status, v.inside, v.judged), (Status::Fail, 1, 2));
        let o = &v.outside[0];
        assert!(o.label.contains("25-39"), "{o:?}");
        assert!((o.lo.unwrap() - 0.0015).abs() < 1e-15 && (o.hi.unwrap() - 0.006).abs() < 1e-15);
        // with 20 deaths in 0-24 too, its ×10 counts
        let v = judge(&c, Ok(death_table([0.01, 0.0057, 0.042], [20, 34, 64])));
        assert_eq!((v.inside, v.judged), (2, 3));
        let mut s = VerdictSettings::default();
        s.criteria.last_mut().unwrap().within_factor = Some(1.0);
        assert!(s.validate().unwrap_err().0.contains("within_factor"));
        let mut s = VerdictSettings::default();
        s.criteria[0].min_events = 5.0;
        assert!(s
            .validate()
            .unwrap_err()
            .0
            .contains("dose_response criteria only"));
    }

    #[test]
    fn a_criterion_passes_only_with_enough_comparisons_inside() {
        let c = &default_criteria()[0];
        let v = judge(c, Ok(validation_table([0.05, 0.05])));
        assert_eq!((v.status, v.inside, v.judged), (Status::Pass, 2, 2));
        let v = judge(c, Ok(validation_table([0.05, 0.09])));
        assert_eq!((v.status, v.inside, v.judged), (Status::Fail, 1, 2));
        assert_eq!(v.outside.len(), 1);
        assert!(
            v.outside[0].label.contains("single-vehicle, MAIS 3+"),
            "{:?}",
            v.outside
        );
        assert!(v.fails_check());
        let mut half = c.clone();
        half.min_share = 0.5;
        assert_eq!(
            judge(&half, Ok(validation_table([0.05, 0.09]))).status,
            Status::Pass
        );
        // a missing table: unavailable, which a required criterion counts as failing
        let v = judge(
            c,
            Err(crate::report::frame::Unavailable::Note(
                "`validation.parquet` is not in out".into(),
            )),
        );
        assert_eq!(v.status, Status::Unavailable);
        assert!(v.fails_check());
        // nothing selected is unavailable, not a pass
        let mut other = c.clone();
        other.sample = "check".into();
        assert_eq!(
            judge(&other, Ok(validation_table([0.05, 0.05]))).status,
            Status::Unavailable
        );
        // a run of the check years alone: its `all` rows out of sample are the check sample
        let mut alone = validation_table([0.05, 0.09]);
        alone
            .with_column(Column::new(
                "fit_relation".into(),
                ["out_of_sample", "out_of_sample"],
            ))
            .unwrap();
        let v = judge(&other, Ok(alone.clone()));
        assert_eq!((v.status, v.inside, v.judged), (Status::Fail, 1, 2));
        let mut fit = other.clone();
        fit.sample = "fit".into();
        assert_eq!(judge(&fit, Ok(alone)).status, Status::Unavailable);
    }
}
