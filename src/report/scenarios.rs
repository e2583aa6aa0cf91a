//! Scenario results: each scenario's change table in the layout of the paper's Table 2, and for
//! re-simulated scenarios the car–LTV head-on crash pulses beside the baseline's (figures 12–13).

use polars::prelude::DataFrame;

use super::document::{Document, Table};
use super::frame::{count, f64s, pct, signed_count, strs, Res};
use super::sources::Sources;
use crate::chart::{LineChart, Series, SeriesKind};
use crate::harm::{SERIOUS_MIN_AIS, TABLE2_COLUMNS};
use crate::layout;

pub(crate) use crate::harm::compare::{REF_BASELINE, REF_UNMODIFIED};

struct Change {
    reference: String,
    column: String,
    mais: i32,
    change: f64,
    reference_group: f64,
}

fn read_changes(df: &DataFrame) -> Res<Vec<Change>> {
    let r = strs(df, "reference")?;
    let c = strs(df, "column")?;
    let k = f64s(df, "mais")?;
    let ch = f64s(df, "change")?;
    let g = f64s(df, "reference_group_occupants")?;
    Ok((0..df.height())
        .map(|i| Change {
            reference: r[i].clone(),
            column: c[i].clone(),
            mais: k[i].unwrap_or(-1.0) as i32,
            change: ch[i].unwrap_or(f64::NAN),
            reference_group: g[i].unwrap_or(f64::NAN),
        })
        .collect())
}

const COLUMN_TITLES: [&str; 7] = [
    "total",
    "single car",
    "single LTV",
    "car–car",
    "LTV–LTV",
    "car–LTV (car)",
    "LTV–car (LTV)",
];

/// Every scenario under `scenarios/`; returns the finding lines.
pub(crate) fn section(
    doc: &mut Document,
    src: &Sources,
    intervals: &super::uncertainty::Intervals,
) -> Vec<String> {
    doc.h(2, "Scenarios");
    let dirs = src.scenario_dirs();
    if dirs.is_empty() {
        doc.note("No scenario outputs (list scenario pipeline files under `[harm] scenarios`).");
        return Vec::new();
    }
    let mut findings = Vec::new();
    let mut table_no = 2;
    for d in dirs {
        let rel = |f: &str| format!("{}/{d}/{f}", layout::SCENARIOS_DIR);
        let info = intro(doc, src, &d);
        let changes = match src
            .table(&rel(layout::CHANGE))
            .and_then(|df| read_changes(&df))
        {
            Ok(c) => c,
            Err(e) => {
                doc.note(format!("No change table: {e}"));
                continue;
            }
        };
        let reference = if changes.iter().any(|c| c.reference == REF_UNMODIFIED) {
            REF_UNMODIFIED
        } else {
            REF_BASELINE
        };
        let chosen: Vec<&Change> = changes
            .iter()
            .filter(|c| c.reference == reference)
            .collect();
        let get = |col: &str, lo: i32, hi: i32| band_total(&chosen, col, lo, hi);
        let iv = |col: &str, ais: &str| {
            intervals.get("change", &info.name, &[reference, col, ais], "change")
        };
        doc.table(change_table(&info, table_no, reference, &chosen, &iv));
        if !intervals.is_empty() {
            doc.p(format!(
                "Beneath each row: the paired 95% interval of {} survey-design replicates (baseline \
                 and scenario on the same resample); ‡ marks a change not distinguishable from zero \
                 (its interval covers 0).",
                intervals.replicates
            ));
        }
        table_no += 1;
        let serious_iv = |col: &str| {
            iv(col, "3-6").map_or_else(String::new, |i| {
                format!(
                    " (95% interval {} to {}{})",
                    signed_count(i.lo),
                    signed_count(i.hi),
                    if i.lo <= 0.0 && i.hi >= 0.0 {
                        ": not distinguishable from zero"
                    } else {
                        ""
                    }
                )
            })
        };
        if info.resimulated {
            let serious = |c: &str| get(c, SERIOUS_MIN_AIS, 6);
            if let (Some(cl), Some(ll), Some(tot)) =
                (serious("car_ltv"), serious("ltv_ltv"), serious("total"))
            {
                let helps = cl < 0.0 && ll < 0.0;
                findings.push(format!(
                    "Scenario `{}` helping the LTV's partners: {} — AIS 3–6 change {}{} for car occupants hit by LTVs, {}{} in LTV–LTV crashes; {}{} in the whole environment (the paper: reductions in both, −3,476 AIS 3–5 overall).",
                    info.name,
                    if helps { "holds" } else { "does not hold" },
                    signed_count(cl),
                    serious_iv("car_ltv"),
                    signed_count(ll),
                    serious_iv("ltv_ltv"),
                    signed_count(tot),
                    serious_iv("total")
                ));
            }
            pulses(doc, src, &d, &info.name);
        } else if let Some(tot) = get("total", SERIOUS_MIN_AIS, 6) {
            findings.push(format!(
                "Scenario `{}`: AIS 3–6 change {} occupants a year against the baseline{}.",
                info.name,
                signed_count(tot),
                serious_iv("total")
            ));
            if let Some(line) = shift(doc, src, &rel(layout::SHIFT), &info.name) {
                findings.push(line);
            }
        }
    }
    findings
}

/// A scenario's heading, description and what it re-ran, from its `scenario.json` (or its
/// folder's name when that cannot be read).
fn intro(doc: &mut Document, src: &Sources, d: &str) -> layout::ScenarioInfo {
    let info: layout::ScenarioInfo = src
        .text(&format!(
            "{}/{d}/{}",
            layout::SCENARIOS_DIR,
            layout::SCENARIO
        ))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_else(|| layout::ScenarioInfo {
            name: d.to_string(),
            ..Default::default()
        });
    doc.h(3, format!("Scenario `{}`", info.name));
    if !info.description.is_empty() {
        doc.p(info.description.clone());
    }
    doc.p(format!(
        "Pipeline file {}; {}.",
        if info.file.is_empty() {
            "unknown"
        } else {
            info.file.as_str()
        },
        match (info.resimulated, info.reweighted_field) {
            (true, true) => "statistics and vehicle/occupant/injury stages re-run",
            (true, false) =>
                "vehicle, occupant and injury stages re-run; case weights as in the baseline",
            (false, true) => "statistics re-run; harm vectors as in the baseline",
            (false, false) => "case weights changed only; harm vectors as in the baseline",
        }
    ));
    info
}

/// The change of column `col` summed over MAIS `lo..=hi`, when every level has one.
fn band_total(chosen: &[&Change], col: &str, lo: i32, hi: i32) -> Option<f64> {
    let v: Vec<f64> = chosen
        .iter()
        .filter(|c| c.column == col && c.mais >= lo && c.mais <= hi)
        .map(|c| c.change)
        .collect();
    (v.len() == (hi - lo + 1) as usize).then(|| v.iter().sum())
}

/// Table `table_no`: the annual change in occupants by AIS band and crash group (the paper's
/// Table 2 layout), against `reference`.
fn change_table(
    info: &layout::ScenarioInfo,
    table_no: usize,
    reference: &str,
    chosen: &[&Change],
    interval: &dyn Fn(&str, &str) -> Option<super::uncertainty::Iv>,
) -> Table {
    let mut header = vec!["AIS".to_string()];
    for (i, (label, ..)) in TABLE2_COLUMNS.iter().enumerate() {
        let n = chosen
            .iter()
            .find(|c| c.column == *label)
            .map(|c| c.reference_group);
        header.push(format!(
            "{} (n = {})",
            COLUMN_TITLES[i],
            n.map(count).unwrap_or_else(|| "—".into())
        ));
    }
    let mut t = Table {
        caption: format!(
            "Table {table_no}. Annual change in occupants, scenario `{}` minus {}",
            info.name,
            if reference == REF_UNMODIFIED {
                "the unmodified vehicles under the same case weights"
            } else {
                "the baseline"
            }
        ),
        header,
        rows: Vec::new(),
        numeric: (0..=TABLE2_COLUMNS.len()).map(|i| i > 0).collect(),
        flags: Vec::new(),
    };
    let bands: [(&str, i32, i32); 6] = [
        ("0, 1, 2", 0, 2),
        ("3", 3, 3),
        ("4", 4, 4),
        ("5", 5, 5),
        ("6", 6, 6),
        ("3–6", SERIOUS_MIN_AIS, 6),
    ];
    for (label, lo, hi) in bands {
        // The uncertainty stage's name for the row: a level, or the band it sums.
        let ais = match (lo, hi) {
            (l, h) if l == h => l.to_string(),
            (l, h) => format!("{l}-{h}"),
        };
        let mut row = vec![label.to_string()];
        let mut under = vec!["  95% interval".to_string()];
        for (c, ..) in TABLE2_COLUMNS {
            let iv = interval(c, &ais);
            let zero = iv.is_some_and(|i| i.lo <= 0.0 && i.hi >= 0.0);
            row.push(
                band_total(chosen, c, lo, hi)
                    .map(|x| format!("{}{}", signed_count(x), if zero { " ‡" } else { "" }))
                    .unwrap_or_else(|| "—".into()),
            );
            under.push(iv.map_or_else(
                || "—".into(),
                |i| format!("{} to {}", signed_count(i.lo), signed_count(i.hi)),
            ));
        }
        let any = under.iter().skip(1).any(|c| c != "—");
        t.row(row);
        if any {
            t.row(under);
        }
    }
    t
}

/// Where a weights-only scenario moves occupants (`shift.parquet`): the MAIS distribution of
/// the cases that lose weight against those that gain it. Every level that rises is named with
/// the reason the table gives; returns a finding line when a serious level rises.
fn shift(doc: &mut Document, src: &Sources, file: &str, name: &str) -> Option<String> {
    let df = src.table(file).ok()?;
    // (MAIS, moved occupants, share before, share after, change)
    type ShiftRow = (i32, f64, f64, f64, f64);
    let read = || -> Res<Vec<ShiftRow>> {
        let (k, moved, before, after, change) = (
            f64s(&df, "mais")?,
            f64s(&df, "moved_occupants")?,
            f64s(&df, "share_before")?,
            f64s(&df, "share_after")?,
            f64s(&df, "change")?,
        );
        Ok((0..df.height())
            .map(|i| {
                (
                    k[i].unwrap_or(-1.0) as i32,
                    moved[i].unwrap_or(f64::NAN),
                    before[i].unwrap_or(f64::NAN),
                    after[i].unwrap_or(f64::NAN),
                    change[i].unwrap_or(f64::NAN),
                )
            })
            .collect())
    };
    let rows = match read() {
        Ok(r) => r,
        Err(e) => {
            doc.note(format!("{file}: {e}"));
            return None;
        }
    };
    let moved = rows.first().map_or(0.0, |r| r.1);
    let mut t = Table::new(
        format!(
            "Where `{name}` moves occupants: {} occupants a year change case; their MAIS distribution in the cases they leave and in those they join",
            count(moved)
        ),
        &["MAIS", "before (cases losing weight)", "after (cases gaining it)", "change / year"],
    );
    for r in &rows {
        t.row(vec![r.0.to_string(), pct(r.2), pct(r.3), signed_count(r.4)]);
    }
    doc.table(t);
    let risen: Vec<&ShiftRow> = rows.iter().filter(|r| r.4 > 0.5).collect();
    if risen.is_empty() {
        doc.p(format!(
            "`{name}` lowers every MAIS level but 0: the occupants it moves are less often at each injured level afterwards."
        ));
        return None;
    }
    let levels: Vec<String> = risen
        .iter()
        .map(|r| {
            format!(
                "MAIS {} ({} → {}, {})",
                r.0,
                pct(r.2),
                pct(r.3),
                signed_count(r.4)
            )
        })
        .collect();
    doc.p(format!(
        "Why some levels rise: the occupants `{name}` moves end in cases where these levels are more likely than where they came from — {}. A level rises exactly when the share after exceeds the share before; a restraint that turns serious injuries into moderate ones raises the moderate levels while it lowers the serious ones.",
        levels.join("; ")
    ));
    risen.iter().any(|r| r.0 >= SERIOUS_MIN_AIS).then(|| {
        format!(
            "Scenario `{name}` raises a serious level: {} (see its scenario section).",
            levels.join("; ")
        )
    })
}

/// The car's and the LTV's pulses of the car–LTV head-on crash nearest 58 + 58 km/h.
type Points = Vec<(f64, f64)>;

fn pulse_pair(df: &DataFrame) -> Res<(String, Points, Points)> {
    let (m, v, w) = (
        strs(df, "mode")?,
        strs(df, "vehicle")?,
        strs(df, "partner")?,
    );
    let idx = f64s(df, "speed_index")?;
    let t = f64s(df, "t_s")?;
    let a = f64s(df, "accel_g_cfc60").or_else(|_| f64s(df, "accel_g"))?;
    let speed = f64s(df, "impact_speed_kph").ok();
    let rows: Vec<usize> = (0..df.height())
        .filter(|&i| {
            m[i] == "headon"
                && ((v[i] == "car" && w[i] == "ltv") || (v[i] == "ltv" && w[i] == "car"))
        })
        .collect();
    if rows.is_empty() {
        return Err("no car–LTV head-on pulses".into());
    }
    // The paper's figures 12–13: 116 km/h closing speed.
    let chosen = match &speed {
        Some(s) => rows
            .iter()
            .filter_map(|&i| s[i].map(|s| (i, s)))
            .min_by(|a, b| (a.1 - 58.0).abs().total_cmp(&(b.1 - 58.0).abs()))
            .map(|(i, _)| idx[i]),
        None => {
            let mut ids: Vec<i64> = rows
                .iter()
                .filter_map(|&i| idx[i].map(|x| x as i64))
                .collect();
            ids.sort();
            ids.dedup();
            ids.get(ids.len() / 2).map(|&x| Some(x as f64))
        }
    }
    .flatten()
    .ok_or("no speed index")?;
    let label = match &speed {
        Some(s) => rows
            .iter()
            .find(|&&i| idx[i] == Some(chosen))
            .and_then(|&i| s[i])
            .map(|s| format!("{s:.0} + {s:.0} km/h"))
            .unwrap_or_default(),
        None => format!("speed index {chosen}"),
    };
    let series = |veh: &str| -> Vec<(f64, f64)> {
        rows.iter()
            .filter(|&&i| v[i] == veh && idx[i] == Some(chosen))
            .filter_map(|&i| Some((1000.0 * t[i]?, a[i]?)))
            .collect()
    };
    Ok((label, series("car"), series("ltv")))
}

fn pulses(doc: &mut Document, src: &Sources, dir: &str, name: &str) {
    let file = layout::PULSES;
    let base = src.table(file).and_then(|d| pulse_pair(&d));
    let scen = src
        .table(&format!("{}/{dir}/{file}", layout::SCENARIOS_DIR))
        .and_then(|d| pulse_pair(&d));
    for (i, (which, r)) in [("baseline", base), (name, scen)].into_iter().enumerate() {
        let fig = 12 + i;
        // several re-simulated scenarios share one baseline figure
        if i == 0
            && doc
                .svg(&format!("fig{fig}_pulses_{}.svg", slug(which)))
                .is_some()
        {
            continue;
        }
        match r {
            Ok((label, car, ltv)) => {
                let chart = LineChart {
                    title: format!("Figure {fig}. Car–LTV head-on, {label}: {which}"),
                    x_label: "time (ms)".into(),
                    y_label: "acceleration (g, CFC 60)".into(),
                    series: vec![
                        Series::new("car", SeriesKind::Line, car, 0),
                        Series::new("LTV", SeriesKind::Line, ltv, 1),
                    ],
                    ..Default::default()
                };
                let style = crate::chart::Style {
                    trim_quiet_tail: true,
                    note: Some(format!(
                        "{which}; occupant-compartment deceleration, SAE J211 CFC 60"
                    )),
                    ..Default::default()
                };
                match chart.to_svg_styled(760, 400, &style) {
                    Ok(svg) => doc.figure(
                        &format!("fig{fig}_pulses_{}.svg", slug(which)),
                        svg,
                        format!(
                            "Figure {fig}: occupant-compartment pulses of both vehicles, {which}."
                        ),
                    ),
                    Err(e) => doc.note(format!("Figure {fig} could not be drawn: {e}")),
                }
            }
            Err(e) => doc.note(format!("Figure {fig} ({which} pulses): {e}")),
        }
    }
}

fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect()
}
