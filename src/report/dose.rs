//! Dose-response (does injury rise with crash severity and fall with restraint use as in the
//! field?), read from `dose_response.parquet`; how much of the field's injury the simulated
//! regions explain (`region_coverage.parquet`); and the speed-grid convergence table
//! (`convergence.parquet`, when `fsm converge` wrote one).

use polars::prelude::DataFrame;

use super::document::{Document, Table};
use super::frame::{bools, count, f64s, opt_pct, pct, strs, Res};
use super::sources::Sources;
use crate::chart::{BarChart, BarGroup};
use crate::harm::ALL;
use crate::layout;

/// Cells with fewer field rows than this are shown but not counted in the verdicts.
pub(crate) const MIN_ROWS: f64 = 100.0;

/// One row of the dose-response table, as the report reads it.
#[derive(Debug, Clone)]
pub(crate) struct Row {
    pub(crate) sample: String,
    pub(crate) years: String,
    pub(crate) relation: String,
    pub(crate) band: String,
    pub(crate) belt: String,
    pub(crate) airbag: String,
    pub(crate) vehicle: String,
    pub(crate) outcome: String,
    pub(crate) model: Option<f64>,
    pub(crate) model_occupants: Option<f64>,
    pub(crate) field: Option<f64>,
    pub(crate) lo: Option<f64>,
    pub(crate) hi: Option<f64>,
    pub(crate) inside: Option<bool>,
    pub(crate) rows: f64,
    pub(crate) events: f64,
    pub(crate) field_occupants: f64,
}

pub(crate) fn read(df: &DataFrame) -> Res<Vec<Row>> {
    let s = |c: &str| strs(df, c);
    let f = |c: &str| f64s(df, c);
    let (sample, years, rel, band) = (s("sample")?, s("years")?, s("fit_relation")?, s("band")?);
    let (belt, bag, veh, outcome) = (s("belt")?, s("airbag")?, s("vehicle")?, s("outcome")?);
    let (model, model_occ, field) = (f("model_share")?, f("model_occupants")?, f("field_share")?);
    let (lo, hi, rows, events, occ) = (
        f("ci_lo")?,
        f("ci_hi")?,
        f("field_rows")?,
        f("field_events")?,
        f("field_annual_occupants")?,
    );
    let inside = bools(df, "in_interval")?;
    Ok((0..df.height())
        .map(|i| Row {
            sample: sample[i].clone(),
            years: years[i].clone(),
            relation: rel[i].clone(),
            band: band[i].clone(),
            belt: belt[i].clone(),
            airbag: bag[i].clone(),
            vehicle: veh[i].clone(),
            outcome: outcome[i].clone(),
            model: model[i],
            model_occupants: model_occ[i],
            field: field[i],
            lo: lo[i],
            hi: hi[i],
            inside: inside[i],
            rows: rows[i].unwrap_or(0.0),
            events: events[i].unwrap_or(0.0),
            field_occupants: occ[i].unwrap_or(f64::NAN),
        })
        .collect())
}

/// The inside/outside cell, as every table of the report writes it.
fn yes_no(b: Option<bool>) -> String {
    super::document::inside_text(b)
}

fn interval(r: &Row) -> String {
    match (r.lo, r.hi) {
        (Some(a), Some(b)) => format!("{} – {}", pct(a), pct(b)),
        _ => "—".into(),
    }
}

fn relation_label(r: &str) -> &'static str {
    match r {
        "in_sample" => "in sample",
        "out_of_sample" => "out of sample",
        _ => "partly in sample",
    }
}

/// Band labels in table order (the `all` margin last).
fn bands(rows: &[Row]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for r in rows {
        if r.band != ALL && !out.contains(&r.band) {
            out.push(r.band.clone());
        }
    }
    out.push(ALL.into());
    out
}

fn samples(rows: &[Row]) -> Vec<(String, String, String)> {
    let mut out: Vec<(String, String, String)> = Vec::new();
    for r in rows {
        if !out.iter().any(|s| s.0 == r.sample) {
            out.push((r.sample.clone(), r.years.clone(), r.relation.clone()));
        }
    }
    out
}

fn find<'a>(
    rows: &'a [Row],
    sample: &str,
    band: &str,
    belt: &str,
    outcome: &str,
) -> Option<&'a Row> {
    rows.iter().find(|r| {
        r.sample == sample
            && r.band == band
            && r.belt == belt
            && r.airbag == ALL
            && r.vehicle == ALL
            && r.outcome == outcome
    })
}

/// The counts of cells inside their interval: (inside, judged) over the rows `keep` selects
/// with at least [`MIN_ROWS`] field rows.
pub(crate) fn inside_count(rows: &[Row], keep: impl Fn(&Row) -> bool) -> (usize, usize) {
    let judged: Vec<&Row> = rows
        .iter()
        .filter(|r| keep(r) && r.rows >= MIN_ROWS && r.inside.is_some())
        .collect();
    (
        judged.iter().filter(|r| r.inside == Some(true)).count(),
        judged.len(),
    )
}

/// The dose-response section; returns lines for the findings.
pub(crate) fn section(doc: &mut Document, src: &Sources) -> Vec<String> {
    doc.h(2, "Dose-response: injury by crash severity and restraint");
    let rows = match src.table(layout::DOSE_RESPONSE).and_then(|df| read(&df)) {
        Ok(r) => r,
        Err(e) => {
            doc.note(format!("No dose-response table: {e}"));
            return Vec::new();
        }
    };
    doc.p(
        "Share of occupants with MAIS ≥ k and of deaths in each GV.DVTOTAL band, by belt use, air \
         bag availability and vehicle class: the field's design-weighted share with its 95% \
         design-based interval (the design is stated under the model-against-field section), \
         against the model's share from the cases whose severity interval overlaps the band, each weighted by the part of its probability inside the band \
         (the fitted delta-V PDF integrated over the overlap). A case's severity is its \
         crash-phase velocity change, the quantity DVTOTAL reconstructs. Deaths: the model's MAIS \
         distribution times P(death | MAIS, band) fitted on the fit years. Each sample is marked \
         in or out of sample with respect to the fit years of the field-fitted quantities.",
    );
    let samples = samples(&rows);
    let bands = bands(&rows);
    let mut findings = verdict_counts(doc, &rows, &samples);
    mais3_figures(doc, &rows, &samples, &bands);
    mais3_table(doc, &rows, &samples, &bands);
    findings.extend(belt_ratio_table(doc, &rows, &samples, &bands));
    deaths_table(doc, &rows, &samples, &bands);
    doc.p(format!(
        "`dose_response.parquet` holds every cell (band × belt × air bag × vehicle, with `all` \
         margins) and outcome (MAIS 1+ … 6+, death) for each sample; verdicts count cells with at \
         least {MIN_ROWS} field rows."
    ));
    findings
}

/// The verdict counts of each sample (cells inside the field's interval); the findings' lines.
fn verdict_counts(
    doc: &mut Document,
    rows: &[Row],
    samples: &[(String, String, String)],
) -> Vec<String> {
    let mut findings = Vec::new();
    let mut t = Table::new(
        format!(
            "Cells inside the field's 95% interval (cells with at least {} field rows)",
            MIN_ROWS
        ),
        &[
            "sample",
            "years",
            "MAIS 3+ by band × belt",
            "every MAIS k+ cell",
            "deaths by band",
        ],
    );
    for (s, y, rel) in samples {
        let mais3 = inside_count(rows, |r| {
            r.sample == *s
                && r.outcome == "mais3plus"
                && r.band != ALL
                && r.belt != ALL
                && r.airbag == ALL
                && r.vehicle == ALL
        });
        let every = inside_count(rows, |r| r.sample == *s && r.outcome.starts_with("mais"));
        let deaths = inside_count(rows, |r| {
            r.sample == *s
                && r.outcome == "death"
                && r.band != ALL
                && r.belt == ALL
                && r.airbag == ALL
                && r.vehicle == ALL
        });
        let frac = |(a, b): (usize, usize)| format!("{a} of {b}");
        t.row(vec![
            format!("{s} ({})", relation_label(rel)),
            y.clone(),
            frac(mais3),
            frac(every),
            frac(deaths),
        ]);
        findings.push(format!(
            "Dose-response, {s} years {y} ({}): MAIS 3+ inside the field interval in {} of {} band × belt cells; {} of {} MAIS k+ cells overall.",
            relation_label(rel),
            mais3.0,
            mais3.1,
            every.0,
            every.1
        ));
    }
    doc.table(t);

    findings
}

/// One figure a sample: MAIS 3+ by band × belt, field with its interval against model.
fn mais3_figures(
    doc: &mut Document,
    rows: &[Row],
    samples: &[(String, String, String)],
    bands: &[String],
) {
    for (s, y, rel) in samples {
        let mut cats = Vec::new();
        let (mut field, mut iv, mut model) = (Vec::new(), Vec::new(), Vec::new());
        for b in bands {
            for belt in ["belted", "unbelted"] {
                if let Some(r) = find(rows, s, b, belt, "mais3plus") {
                    cats.push(format!("{b} {belt}"));
                    field.push(r.field.unwrap_or(f64::NAN));
                    iv.push((r.lo.unwrap_or(f64::NAN), r.hi.unwrap_or(f64::NAN)));
                    model.push(r.model.unwrap_or(f64::NAN));
                }
            }
        }
        if cats.is_empty() {
            continue;
        }
        let chart = BarChart {
            title: format!("MAIS 3+ by delta-V band and belt use, {s} years {y}"),
            y_label: "share of occupants (%)".into(),
            categories: cats,
            groups: vec![
                BarGroup {
                    label: "field".into(),
                    values: field,
                    intervals: Some(iv),
                },
                BarGroup {
                    label: "model".into(),
                    values: model,
                    intervals: None,
                },
            ],
        };
        let file = format!("fig_dose_mais3_{s}.svg");
        let style = crate::chart::Style {
            y_percent: true,
            note: Some(doc.figure_note(&format!(
                "sample {s} ({y}); bands of GV.DVTOTAL km/h; whiskers: design-based 95% interval"
            ))),
            ..Default::default()
        };
        match chart.to_svg_styled(900, 440, &style) {
            Ok(svg) => doc.figure(
                &file,
                svg,
                format!(
                    "MAIS 3+ share by GV.DVTOTAL band (km/h) and belt use, {s} years {y} ({}): field with its 95% interval, and model.",
                    relation_label(rel)
                ),
            ),
            Err(e) => doc.note(format!("{file} could not be drawn: {e}")),
        }
    }
}

/// The MAIS 3+ share by band and belt use, every sample.
fn mais3_table(
    doc: &mut Document,
    rows: &[Row],
    samples: &[(String, String, String)],
    bands: &[String],
) {
    let mut t = Table::new(
        "MAIS 3+ share by band and belt use (all air bag states and vehicles)",
        &[
            "sample",
            "band km/h",
            "belt",
            "model",
            "field",
            "95% interval",
            "inside",
            "field rows",
        ],
    );
    for (s, _, _) in samples {
        for b in bands {
            for belt in ["belted", "unbelted", ALL] {
                if let Some(r) = find(rows, s, b, belt, "mais3plus") {
                    t.row_flagged(
                        vec![
                            s.clone(),
                            b.clone(),
                            belt.into(),
                            opt_pct(r.model),
                            opt_pct(r.field),
                            interval(r),
                            yes_no(r.inside),
                            count(r.rows),
                        ],
                        super::document::RowFlag::of(r.inside),
                    );
                }
            }
        }
    }
    doc.table(t);
}

/// The unbelted / belted MAIS 3+ ratio by band; the finding of all years and bands.
fn belt_ratio_table(
    doc: &mut Document,
    rows: &[Row],
    samples: &[(String, String, String)],
    bands: &[String],
) -> Vec<String> {
    let mut findings = Vec::new();
    let mut t = Table::new(
        "Unbelted / belted MAIS 3+ ratio",
        &["sample", "band km/h", "model", "field"],
    );
    for (s, _, _) in samples {
        for b in bands {
            let ratio = |f: &dyn Fn(&Row) -> Option<f64>| {
                let u = find(rows, s, b, "unbelted", "mais3plus").and_then(f)?;
                let k = find(rows, s, b, "belted", "mais3plus").and_then(f)?;
                (k > 0.0).then(|| u / k)
            };
            let m = ratio(&|r| r.model);
            let f = ratio(&|r| r.field);
            if m.is_some() || f.is_some() {
                let x = |v: Option<f64>| v.map_or("—".into(), |v| format!("{v:.2}×"));
                t.row(vec![s.clone(), b.clone(), x(m), x(f)]);
                if s == "all" && b == ALL {
                    findings.push(format!(
                        "Belts: unbelted occupants have {} the MAIS 3+ share of belted ones in the model, {} in the field.",
                        x(m),
                        x(f)
                    ));
                }
            }
        }
    }
    doc.table(t);

    findings
}

/// Deaths a year by band: the model's expected deaths against the field's.
fn deaths_table(
    doc: &mut Document,
    rows: &[Row],
    samples: &[(String, String, String)],
    bands: &[String],
) {
    let mut t = Table::new(
        "Deaths a year by band (all occupants): model (MAIS distribution × P(death | MAIS, band)) against field (OA.DEATH 1–95)",
        &["sample", "band km/h", "model deaths", "field deaths", "model / field", "field death rows", "inside"],
    );
    for (s, _, _) in samples {
        for b in bands {
            if let Some(r) = find(rows, s, b, ALL, "death") {
                let fd = r.field.map(|f| f * r.field_occupants);
                let ratio = match (r.model_occupants, fd) {
                    (Some(m), Some(f)) if f > 0.0 => format!("{:.2}", m / f),
                    _ => "—".into(),
                };
                t.row_flagged(
                    vec![
                        s.clone(),
                        b.clone(),
                        r.model_occupants.map_or("—".into(), count),
                        fd.map_or("—".into(), count),
                        ratio,
                        count(r.events),
                        yes_no(r.inside),
                    ],
                    super::document::RowFlag::of(r.inside),
                );
            }
        }
    }
    doc.table(t);
}

/// How much of the field's MAIS k+ the simulated regions explain, and how much the
/// unsimulated regions' field-fitted term adds.
pub(crate) fn regions_section(doc: &mut Document, src: &Sources) {
    doc.h(2, "What the simulated body regions account for");
    let df = match src.table(layout::REGION_COVERAGE) {
        Ok(df) => df,
        Err(e) => {
            doc.note(format!("No region coverage table: {e}"));
            return;
        }
    };
    let read = || -> Res<(Table, bool)> {
        let (region, mais) = (strs(&df, "region")?, f64s(&df, "mais")?);
        let (model, field) = (f64s(&df, "model_share")?, f64s(&df, "field_share")?);
        let mut names: Vec<String> = Vec::new();
        for r in &region {
            if !names.contains(r) {
                names.push(r.clone());
            }
        }
        let has_term = names.iter().any(|n| n == "other");
        let label = |n: &str| match n {
            "kth" => "knee–thigh–hip".to_string(),
            "simulated" => "simulated regions (physics)".to_string(),
            "other" => "unsimulated regions (field term)".to_string(),
            "mais" => "MAIS (model)".to_string(),
            n => n.to_string(),
        };
        let mut header: Vec<String> = vec!["level".into(), "field MAIS ≥ k".into()];
        header.extend(names.iter().map(|n| label(n)));
        if has_term {
            header.push("physics / field".into());
            header.push("term adds".into());
        }
        let header_refs: Vec<&str> = header.iter().map(String::as_str).collect();
        let mut t = Table::new(
            "Share of all occupants with AIS ≥ k in each region and in their combination, against the field's MAIS ≥ k",
            &header_refs,
        );
        let at = |n: &str, k: i32| {
            (0..df.height()).find(|&i| region[i] == n && mais[i] == Some(f64::from(k)))
        };
        for k in 1..=6 {
            let f = at("mais", k).and_then(|i| field[i]);
            let mut row = vec![format!("{k}+"), opt_pct(f)];
            for n in &names {
                row.push(opt_pct(at(n, k).and_then(|i| model[i])));
            }
            if has_term {
                let phys = at("simulated", k).and_then(|i| model[i]);
                let all = at("mais", k).and_then(|i| model[i]);
                row.push(match (phys, f) {
                    (Some(p), Some(f)) if f > 0.0 => format!("{:.0}%", 100.0 * p / f),
                    _ => "—".into(),
                });
                row.push(match (phys, all) {
                    (Some(p), Some(a)) => format!("+{:.2} pts", 100.0 * (a - p)),
                    _ => "—".into(),
                });
            }
            t.row(row);
        }
        Ok((t, has_term))
    };
    match read() {
        Ok((t, has_term)) => {
            doc.p(
                "The field's MAIS is the maximum over all body regions; the model simulates head, \
                 chest and knee–thigh–hip. Each region's column is the share of occupants the model \
                 gives AIS ≥ k in that region alone; the simulated regions combine as a maximum of \
                 independent levels.",
            );
            if has_term {
                doc.p(
                    "The unsimulated regions (abdomen, spine, pelvis, upper and lower extremities \
                     below the knee, face) enter as one more independent region whose serious-injury \
                     probability by delta-V band and belt, and minor-injury probability by crash \
                     mode, were fitted on the fit years (`fsm calibrate`, see the field-fitted \
                     parameters below). `physics / field` \
                     is how much of the field's MAIS k+ the simulated regions explain alone; \
                     `term adds` what the field-fitted term adds on top.",
                );
            }
            doc.table(t);
        }
        Err(e) => doc.note(format!("region_coverage.parquet: {e}")),
    }
}

/// Every parameter fitted to field injury data that the run applied, with its fit years.
pub(crate) fn field_terms_section(doc: &mut Document, src: &Sources) {
    let Ok(df) = src.table(layout::FIELD_TERMS) else {
        return;
    };
    doc.h(2, "Parameters fitted to field injury data");
    let read = || -> Res<Table> {
        let (quantity, band, belt) = (
            strs(&df, "quantity")?,
            strs(&df, "band")?,
            strs(&df, "belt")?,
        );
        let (mais, value, rows, fit) = (
            f64s(&df, "mais")?,
            f64s(&df, "value")?,
            f64s(&df, "field_rows")?,
            strs(&df, "fit_years")?,
        );
        let pooled = bools(&df, "pooled")?;
        // a run written before the minor-injury part has no `mode` column
        let mode = strs(&df, "mode").unwrap_or_else(|_| vec![String::new(); df.height()]);
        let mut t = Table::new(
            "Field-fitted parameters applied by this run (pipelines/tables/field_calibration.toml, written by `fsm calibrate`)",
            &["parameter", "band", "belt", "mode", "MAIS", "value", "field rows", "fitted on"],
        );
        for i in 0..df.height() {
            let what = match quantity[i].as_str() {
                "death" => "P(death | MAIS, band)",
                "other_regions_q" => "P(serious unsimulated-region injury | band, belt)",
                "other_regions_given_serious" => "P(AIS ≥ k | serious), unsimulated regions",
                "other_regions_minor" => "P(minor unsimulated-region injury | crash mode)",
                "unknown_delta_v_scale" => "severity scale of the crashes without a delta-V",
                q => q,
            };
            let v = value[i].unwrap_or(f64::NAN);
            t.row(vec![
                what.into(),
                band[i].clone(),
                belt[i].clone(),
                mode[i].clone(),
                mais[i].map_or(String::new(), |m| format!("{m:.0}")),
                format!("{:.4}", v),
                rows[i].map_or(String::new(), |r| {
                    format!(
                        "{r:.0}{}",
                        if pooled[i] == Some(true) {
                            " (pooled)"
                        } else {
                            ""
                        }
                    )
                }),
                fit[i].clone(),
            ]);
        }
        Ok(t)
    };
    match read() {
        Ok(t) => {
            doc.p(
                "Everything here was estimated from NASS CDS injury outcomes of the fit years only, \
                 never from the run's own years; the physics (vehicle, occupant, injury risk curves) \
                 is calibrated to dummy tests and published curves instead. A run on other accident \
                 years applies these values unchanged.",
            );
            doc.table(t);
            let (quantity, mode) = (
                strs(&df, "quantity").unwrap_or_default(),
                strs(&df, "mode").unwrap_or_default(),
            );
            let minor_modes: Vec<String> = quantity
                .iter()
                .zip(&mode)
                .filter(|(q, _)| q.as_str() == "other_regions_minor")
                .map(|(_, m)| m.clone())
                .collect();
            if !minor_modes.is_empty() {
                minor_by_sample(doc, src, &minor_modes);
            }
        }
        Err(e) => doc.note(format!("field_terms.parquet: {e}")),
    }
}

/// The quantity the minor-injury part is fitted to, each mode's MAIS 1+ share of all its
/// occupants, in every sample of the run: in sample (the fit years, where it holds by
/// construction) beside out of sample (the check years).
fn minor_by_sample(doc: &mut Document, src: &Sources, modes: &[String]) {
    let Ok(v) = src.table(layout::VALIDATION) else {
        return;
    };
    let read = || -> Res<Table> {
        let (sample, years, rel) = (
            strs(&v, "sample")?,
            strs(&v, "years")?,
            strs(&v, "fit_relation")?,
        );
        let (mode, vehicle, partner) = (
            strs(&v, "mode")?,
            strs(&v, "vehicle")?,
            strs(&v, "partner")?,
        );
        let mais = f64s(&v, "mais")?;
        let (model, field, lo, hi) = (
            f64s(&v, "model_at_least")?,
            f64s(&v, "field_at_least")?,
            f64s(&v, "at_least_ci_lo")?,
            f64s(&v, "at_least_ci_hi")?,
        );
        let inside = bools(&v, "at_least_in_interval")?;
        let mut t = Table::new(
            "MAIS 1+ share by crash mode, the quantity the minor-injury part is fitted to on the fit years: every sample of the run",
            &["sample", "years", "mode", "model", "field", "95% interval", "inside"],
        );
        for i in 0..v.height() {
            if mais[i] != Some(1.0)
                || !modes.contains(&mode[i])
                || vehicle[i] != ALL
                || partner[i] != ALL
            {
                continue;
            }
            let interval = match (lo[i], hi[i]) {
                (Some(a), Some(b)) => format!("{} – {}", pct(a), pct(b)),
                _ => "—".into(),
            };
            t.row(vec![
                format!("{} ({})", sample[i], relation_label(&rel[i])),
                years[i].clone(),
                mode[i].clone(),
                opt_pct(model[i]),
                opt_pct(field[i]),
                interval,
                match inside[i] {
                    Some(true) => "✓ inside".into(),
                    Some(false) => "**✗ OUTSIDE**".into(),
                    None => "—".into(),
                },
            ]);
        }
        Ok(t)
    };
    match read() {
        Ok(t) => doc.table(t),
        Err(e) => doc.note(format!("validation.parquet: {e}")),
    }
}

/// The unbelted/belted ratios, model against the field's design-based interval.
pub(crate) fn belt_ratio_section(doc: &mut Document, src: &Sources) -> Vec<String> {
    let Ok(df) = src.table(layout::BELT_RATIO) else {
        return Vec::new();
    };
    doc.h(2, "Belts: the unbelted / belted ratio");
    let mut findings = Vec::new();
    let read = |findings: &mut Vec<String>| -> Res<Table> {
        let (sample, years, rel, band, outcome) = (
            strs(&df, "sample")?,
            strs(&df, "years")?,
            strs(&df, "fit_relation")?,
            strs(&df, "band")?,
            strs(&df, "outcome")?,
        );
        let (model, field, lo, hi) = (
            f64s(&df, "model_ratio")?,
            f64s(&df, "field_ratio")?,
            f64s(&df, "ci_lo")?,
            f64s(&df, "ci_hi")?,
        );
        let (ru, rb) = (f64s(&df, "rows_unbelted")?, f64s(&df, "rows_belted")?);
        let inside = bools(&df, "in_interval")?;
        let mut t = Table::new(
            "Unbelted / belted ratio of the MAIS 3+ share and of the death share: model against the field (95% design-based interval, the two shares' covariance counted)",
            &["sample", "years", "band", "outcome", "model", "field", "95% interval", "rows unbelted / belted", "inside"],
        );
        let x = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:.2}×"));
        for i in 0..df.height() {
            if band[i] == ALL && outcome[i] == "mais3plus" {
                findings.push(format!(
                    "Unbelted / belted MAIS 3+, {} years {} ({}): model {} against the field's {} [{}–{}]{}.",
                    sample[i],
                    years[i],
                    relation_label(&rel[i]),
                    x(model[i]),
                    x(field[i]),
                    x(lo[i]),
                    x(hi[i]),
                    match inside[i] {
                        Some(true) => ", inside",
                        Some(false) => ", OUTSIDE",
                        None => "",
                    }
                ));
            }
            t.row_flagged(
                vec![
                    format!("{} ({})", sample[i], relation_label(&rel[i])),
                    years[i].clone(),
                    band[i].clone(),
                    if outcome[i] == "death" {
                        "death".into()
                    } else {
                        "MAIS 3+".into()
                    },
                    x(model[i]),
                    x(field[i]),
                    format!("{}–{}", x(lo[i]), x(hi[i])),
                    format!(
                        "{} / {}",
                        ru[i].map_or(0.0, |v| v),
                        rb[i].map_or(0.0, |v| v)
                    ),
                    super::document::inside_text(inside[i]),
                ],
                super::document::RowFlag::of(inside[i]),
            );
        }
        Ok(t)
    };
    match read(&mut findings) {
        Ok(t) => {
            doc.p(
                "Within a delta-V band the ratio is the belt's effect at a given severity, the \
                 comparison a physical model should approach; over all bands the field's ratio \
                 also carries confounding (unbelted occupants are in more severe crashes, and \
                 differ in age and alcohol), which the model's independent belt factor \
                 p(belt | seat) does not reproduce.",
            );
            doc.table(t);
        }
        Err(e) => doc.note(format!("belt_ratio.parquet: {e}")),
    }
    findings
}

/// The speed-grid convergence table, when `fsm converge` has written one.
pub(crate) fn convergence_section(doc: &mut Document, src: &Sources) {
    let Ok(df) = src.table(layout::CONVERGENCE) else {
        return;
    };
    doc.h(2, "Speed-grid convergence");
    let read = || -> Res<Table> {
        let (grid, n, mais) = (
            strs(&df, "grid")?,
            f64s(&df, "n_speeds")?,
            f64s(&df, "mais")?,
        );
        let (occ, share, deaths) = (
            f64s(&df, "expected_occupants")?,
            f64s(&df, "share")?,
            f64s(&df, "expected_deaths")?,
        );
        let mut labels: Vec<(String, f64)> = Vec::new();
        for i in 0..df.height() {
            if !labels.iter().any(|l| l.0 == grid[i]) {
                labels.push((grid[i].clone(), n[i].unwrap_or(0.0)));
            }
        }
        let mut t = Table::new(
            "Harm totals with the run's speed grid and with evenly spaced grids over its range",
            &[
                "grid",
                "speeds",
                "MAIS 0",
                "MAIS 1",
                "MAIS 2",
                "MAIS 3",
                "MAIS 4",
                "MAIS 5",
                "MAIS 6",
                "AIS 3–6 / year",
                "deaths / year",
            ],
        );
        for (g, ns) in &labels {
            let at =
                |k: i32| (0..df.height()).find(|&i| grid[i] == *g && mais[i] == Some(f64::from(k)));
            let mut cells = vec![g.clone(), format!("{ns}")];
            for k in 0..=6 {
                cells.push(
                    at(k)
                        .and_then(|i| share[i])
                        .map_or("—".into(), |s| format!("{:.2}%", 100.0 * s)),
                );
            }
            let serious: f64 = (3..=6).filter_map(at).filter_map(|i| occ[i]).sum();
            let d: f64 = (0..=6).filter_map(at).filter_map(|i| deaths[i]).sum();
            cells.push(count(serious));
            cells.push(count(d));
            t.row(cells);
        }
        Ok(t)
    };
    match read() {
        Ok(t) => {
            doc.p(
                "`fsm converge`: the same run (occupants, approximating functions, calibration) \
                 recomputed with evenly spaced impact-speed grids of 7 to 20 speeds over the run's \
                 speed range. Totals that no longer move as speeds are added show the grid is fine \
                 enough.",
            );
            doc.table(t);
        }
        Err(e) => doc.note(format!("convergence.parquet: {e}")),
    }
}
