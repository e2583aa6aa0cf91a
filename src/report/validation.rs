//! Model against field (the paper's figures 5–9), the AIS 3+ summary, and the honest section:
//! what the model is not yet good at, computed from `validation.parquet`.

use polars::prelude::DataFrame;

use super::document::{inside_text, Document, RowFlag, Table};
use super::frame::{bools, count, f64s, opt_pct, pct, strs, Res, Unavailable};
use crate::chart::{BarChart, BarGroup};
use crate::harm::{ALL, SERIOUS_MIN_AIS};

/// One row of the validation table, as the report reads it.
#[derive(Debug, Clone)]
pub(crate) struct Row {
    pub(crate) mode: String,
    pub(crate) vehicle: String,
    pub(crate) partner: String,
    pub(crate) mais: i32,
    pub(crate) model: Option<f64>,
    pub(crate) field: f64,
    pub(crate) se: f64,
    pub(crate) lo: f64,
    pub(crate) hi: f64,
    pub(crate) inside: Option<bool>,
    pub(crate) field_occupants: f64,
    pub(crate) rows: f64,
    pub(crate) unknown: f64,
    /// Field share of MAIS ≥ this level and its own interval (NaN in tables written before
    /// these columns existed).
    pub(crate) at_least: f64,
    pub(crate) at_least_lo: f64,
    pub(crate) at_least_hi: f64,
    /// The model's share of MAIS ≥ this level, as the harm stage computed it.
    pub(crate) model_at_least: Option<f64>,
}

impl Row {
    pub(crate) fn group(&self) -> String {
        group_label(&self.mode, &self.vehicle, &self.partner)
    }
}

/// "all", "single", "head-on car vs LTV", … for a (mode, vehicle, partner) group.
pub(crate) fn group_label(m: &str, v: &str, w: &str) -> String {
    let mode = match m {
        "single" => "single-vehicle",
        "headon" => "head-on",
        _ => "",
    };
    let veh = |x: &str| match x {
        "car" => "car",
        "ltv" => "LTV",
        _ => "",
    };
    let mut parts: Vec<String> = Vec::new();
    if !mode.is_empty() {
        parts.push(mode.into());
    }
    if v != ALL {
        parts.push(format!("{} occupants", veh(v)));
    }
    if w != ALL {
        parts.push(format!("with {} partner", veh(w)));
    }
    if parts.is_empty() {
        "all occupants".into()
    } else {
        parts.join(", ")
    }
}

/// The rows of sample `all` (the run's years) of a validation table; older tables without
/// samples are all one sample.
pub(crate) fn sample_all(df: DataFrame) -> Res<DataFrame> {
    if df.column("sample").is_err() {
        return Ok(df);
    }
    use polars::prelude::*;
    df.lazy()
        .filter(col("sample").eq(lit("all")))
        .collect()
        .map_err(|source| Unavailable::Table {
            table: "validation.parquet",
            source,
        })
}

pub(crate) fn read_rows(df: &DataFrame) -> Res<Vec<Row>> {
    let (m, v, w) = (
        strs(df, "mode")?,
        strs(df, "vehicle")?,
        strs(df, "partner")?,
    );
    let mais = f64s(df, "mais")?;
    let model = f64s(df, "model_share")?;
    let field = f64s(df, "field_share")?;
    let se = f64s(df, "field_se")?;
    let lo = f64s(df, "ci_lo")?;
    let hi = f64s(df, "ci_hi")?;
    let inside = bools(df, "in_interval")?;
    let occ = f64s(df, "field_annual_occupants")?;
    let rows = f64s(df, "field_rows")?;
    let unk = f64s(df, "field_unknown_share")?;
    // optional: older validation tables lack them and get the conservative interval
    let optional = |c: &str| f64s(df, c).unwrap_or_else(|_| vec![None; df.height()]);
    let (ge, ge_lo, ge_hi, model_ge) = (
        optional("field_at_least"),
        optional("at_least_ci_lo"),
        optional("at_least_ci_hi"),
        optional("model_at_least"),
    );
    Ok((0..df.height())
        .map(|i| Row {
            mode: m[i].clone(),
            vehicle: v[i].clone(),
            partner: w[i].clone(),
            mais: mais[i].unwrap_or(-1.0) as i32,
            model: model[i],
            field: field[i].unwrap_or(f64::NAN),
            se: se[i].unwrap_or(f64::NAN),
            lo: lo[i].unwrap_or(f64::NAN),
            hi: hi[i].unwrap_or(f64::NAN),
            inside: inside[i],
            field_occupants: occ[i].unwrap_or(f64::NAN),
            rows: rows[i].unwrap_or(f64::NAN),
            unknown: unk[i].unwrap_or(f64::NAN),
            at_least: ge[i].unwrap_or(f64::NAN),
            at_least_lo: ge_lo[i].unwrap_or(f64::NAN),
            at_least_hi: ge_hi[i].unwrap_or(f64::NAN),
            model_at_least: model_ge[i],
        })
        .collect())
}

/// The groups of figures 5–9: (mode, vehicle, partner, file, title).
pub(crate) const FIGURE_GROUPS: [(&str, &str, &str, &str, &str); 5] = [
    (
        ALL,
        ALL,
        ALL,
        "fig05_all.svg",
        "Figure 5. Subset environment",
    ),
    (
        "single",
        ALL,
        ALL,
        "fig06_single.svg",
        "Figure 6. Single-vehicle fixed-object crashes",
    ),
    (
        "headon",
        ALL,
        ALL,
        "fig07_headon.svg",
        "Figure 7. Two-vehicle head-on crashes",
    ),
    (
        ALL,
        "car",
        ALL,
        "fig08_car.svg",
        "Figure 8. Passenger-car occupants",
    ),
    (ALL, "ltv", ALL, "fig09_ltv.svg", "Figure 9. LTV occupants"),
];

fn of_group<'a>(rows: &'a [Row], m: &str, v: &str, w: &str) -> Vec<&'a Row> {
    let mut g: Vec<&Row> = rows
        .iter()
        .filter(|r| r.mode == m && r.vehicle == v && r.partner == w)
        .collect();
    g.sort_by_key(|r| r.mais);
    g
}

/// AIS 3+ share of a group: model, field, and the field interval.
pub(crate) struct Serious {
    pub(crate) model: Option<f64>,
    pub(crate) field: f64,
    pub(crate) lo: f64,
    pub(crate) hi: f64,
    /// The interval is the conservative bound (an older table without `at_least` columns).
    pub(crate) conservative: bool,
}

/// The field's AIS 3+ share with its design-based interval, estimated as one indicator
/// (`at_least` columns). Tables without them get a conservative interval whose half-width
/// uses Σ SE_k, an upper bound of the SE of the sum, and the levels' own t multiplier.
pub(crate) fn serious(group: &[&Row]) -> Option<Serious> {
    let s: Vec<&&Row> = group.iter().filter(|r| r.mais >= SERIOUS_MIN_AIS).collect();
    if s.is_empty() {
        return None;
    }
    if let Some(r) = s.iter().find(|r| r.mais == SERIOUS_MIN_AIS) {
        if r.at_least.is_finite() && r.at_least_lo.is_finite() && r.at_least_hi.is_finite() {
            return Some(Serious {
                model: r.model_at_least,
                field: r.at_least,
                lo: r.at_least_lo,
                hi: r.at_least_hi,
                conservative: false,
            });
        }
    }
    let field: f64 = s.iter().map(|r| r.field).sum();
    let se_sum: f64 = s.iter().map(|r| r.se).sum();
    let t = s
        .iter()
        .filter(|r| r.se > 0.0)
        .map(|r| (r.hi - r.field) / r.se)
        .fold(f64::NAN, f64::max);
    let half = if t.is_finite() { t * se_sum } else { f64::NAN };
    let model = s
        .iter()
        .map(|r| r.model)
        .try_fold(0.0, |a, m| m.map(|m| a + m));
    Some(Serious {
        model,
        field,
        lo: (field - half).max(0.0),
        hi: field + half,
        conservative: true,
    })
}

/// What the design-based intervals of the field tables are, from `field_design.parquet`'s
/// `all` sample: "Taylor linearisation with … strata …, t intervals with … degrees of freedom".
pub(crate) fn design_text(df: &DataFrame) -> Res<String> {
    let sample = strs(df, "sample")?;
    let i = sample
        .iter()
        .position(|s| s == "all")
        .ok_or("field_design has no `all` sample")?;
    let text = |c: &str| -> Res<String> { Ok(strs(df, c)?[i].clone()) };
    let n = |c: &str| -> Res<f64> {
        f64s(df, c)?[i].ok_or_else(|| Unavailable::from(format!("field_design.{c} is null")))
    };
    let (strata, clusters, psus) = (n("strata")?, n("clusters")?, n("psus")?);
    let (lonely, df_t) = (n("lonely_strata")?, n("df")?);
    let mut out = match text("variance_strata")?.as_str() {
        "year_stratif" => format!(
            "Design-based intervals: Taylor linearisation, with-replacement clusters in {} strata \
             (accident year × OA.STRATIF, the case stratum), each PSU's part in a stratum a cluster \
             of its own ({} clusters from {} (year, PSU)); {} single-cluster strata ({})",
            count(strata),
            count(clusters),
            count(psus),
            count(lonely),
            text("lonely_psu")?
        ),
        "none" => format!(
            "Design-based intervals: Taylor linearisation, {} (year, PSU) clusters in one stratum \
             (`variance_strata = \"none\"`)",
            count(clusters)
        ),
        other => format!("Design-based intervals: strata `{other}`"),
    };
    let unknown = n("unknown_stratif_rows")?;
    if unknown > 0.0 {
        out.push_str(&format!(
            "; {} rows of unknown OA.STRATIF in their year's `unknown` stratum",
            count(unknown)
        ));
    }
    out.push_str(&format!(
        "; t intervals with {} degrees of freedom (clusters − strata; `{}`).",
        count(df_t),
        crate::layout::FIELD_DESIGN
    ));
    Ok(out)
}

/// Figures 5–9 and the tables; returns the AIS 3+ summary lines for the findings. `design`
/// says what the field intervals are ([`design_text`]; `None` for a run without the table).
pub(crate) fn section(
    doc: &mut Document,
    rows: &[Row],
    design: Option<&str>,
    intervals: &super::uncertainty::Intervals,
) -> Vec<String> {
    doc.h(2, "Model against field");
    doc.p(format!(
        "Share of occupants at each maximum AIS level, model (Harm = N Σ p_i s_i) against the weighted \
         field distribution of the same subset environment. Field whiskers are the design-based 95% \
         intervals. Only AIS {SERIOUS_MIN_AIS}–6 are drawn, as in the paper; every level is in the table below."
    ));
    if let Some(d) = design {
        doc.p(d);
    }
    let mut lines = group_figures(doc, rows, intervals);
    lines.extend(vehicle_order(rows));
    serious_table(doc, rows);
    level_table(doc, rows);
    lines
}

/// Whether the model orders car and LTV occupants' AIS 3+ shares as the field does (the
/// restraint issue's target), with whether the field's own intervals separate the two.
fn vehicle_order(rows: &[Row]) -> Option<String> {
    let car = serious(&of_group(rows, ALL, "car", ALL))?;
    let ltv = serious(&of_group(rows, ALL, "ltv", ALL))?;
    let (mc, ml) = (car.model?, ltv.model?);
    let field_sign = (car.field - ltv.field).signum();
    let holds = (mc - ml).signum() == field_sign && mc != ml;
    let separated = car.hi < ltv.lo || ltv.hi < car.lo;
    Some(format!(
        "Car and LTV occupants ordered as in the field (AIS {SERIOUS_MIN_AIS}+): {} — model car {} \
         against LTV {}; field car {} against LTV {} ({}).",
        if holds { "holds" } else { "does not hold" },
        pct(mc),
        pct(ml),
        pct(car.field),
        pct(ltv.field),
        if separated {
            "the field's intervals do not overlap"
        } else {
            "the field's intervals overlap, so the field does not establish the order either"
        }
    ))
}

/// Figures 5–9, one a group: the AIS 3–6 shares of field (with its interval) and model; returns
/// each group's AIS 3+ line for the findings.
fn group_figures(
    doc: &mut Document,
    rows: &[Row],
    intervals: &super::uncertainty::Intervals,
) -> Vec<String> {
    let mut lines = Vec::new();
    for (m, v, w, file, title) in FIGURE_GROUPS {
        let g = of_group(rows, m, v, w);
        let serious_rows: Vec<&&Row> = g.iter().filter(|r| r.mais >= SERIOUS_MIN_AIS).collect();
        if serious_rows.is_empty() {
            doc.note(format!(
                "{title}: the field table has no rows for this group."
            ));
            continue;
        }
        let chart = BarChart {
            title: title.to_string(),
            y_label: "share of occupants (%)".into(),
            categories: serious_rows
                .iter()
                .map(|r| format!("AIS {}", r.mais))
                .collect(),
            groups: vec![
                BarGroup {
                    label: "field".into(),
                    values: serious_rows.iter().map(|r| r.field).collect(),
                    intervals: Some(serious_rows.iter().map(|r| (r.lo, r.hi)).collect()),
                },
                BarGroup {
                    label: "model".into(),
                    values: serious_rows
                        .iter()
                        .map(|r| r.model.unwrap_or(f64::NAN))
                        .collect(),
                    intervals: model_whiskers(&serious_rows, intervals),
                },
            ],
        };
        let n = group_total(&g, |r| r.field_occupants);
        let style = crate::chart::Style {
            y_percent: true,
            note: Some(doc.figure_note(&format!(
                "field n = {} occupants a year; whiskers: design-based 95% interval of the field share{}",
                count(n),
                if intervals.is_empty() {
                    ""
                } else {
                    ", and the model share's replicate interval"
                }
            ))),
            ..Default::default()
        };
        match chart.to_svg_styled(720, 420, &style) {
            Ok(svg) => doc.figure(
                file,
                svg,
                format!("{title}: AIS {SERIOUS_MIN_AIS}–6 shares, field (95% interval) and model; field n = {} occupants a year.", count(n)),
            ),
            Err(e) => doc.note(format!("{title} could not be drawn: {e}")),
        }
        if let Some(s) = serious(&g) {
            let inside = s.model.map(|m| m >= s.lo && m <= s.hi);
            let model_iv = intervals
                .of_run(
                    "validation",
                    &["all", m, v, w, &SERIOUS_MIN_AIS.to_string()],
                    "model_at_least",
                )
                .map_or_else(String::new, |iv| {
                    format!(" (replicates {} – {})", pct(iv.lo), pct(iv.hi))
                });
            lines.push(format!(
                "AIS {SERIOUS_MIN_AIS}+ share, {}: model {}{model_iv} against field {} (interval {} – {}): {}.",
                group_label(m, v, w),
                opt_pct(s.model),
                pct(s.field),
                pct(s.lo),
                pct(s.hi),
                match inside {
                    Some(true) => "inside",
                    Some(false) => "**outside**",
                    None => "no model value",
                }
            ));
        }
    }
    lines
}

/// The model shares' replicate intervals (sample `all`), when the uncertainty stage ran for every
/// level drawn.
fn model_whiskers(
    rows: &[&&Row],
    intervals: &super::uncertainty::Intervals,
) -> Option<Vec<(f64, f64)>> {
    rows.iter()
        .map(|r| {
            let mais = r.mais.to_string();
            intervals
                .of_run(
                    "validation",
                    &["all", &r.mode, &r.vehicle, &r.partner, &mais],
                    "model_share",
                )
                .map(|iv| (iv.lo, iv.hi))
        })
        .collect()
}

/// The AIS 3+ share of every group, those of figures 5–9 first, against the field's interval;
/// and how that interval was estimated.
fn serious_table(doc: &mut Document, rows: &[Row]) {
    let mut summary = Table::new(
        format!("AIS {SERIOUS_MIN_AIS}+ share by group"),
        &[
            "group",
            "model",
            "field",
            "field 95% interval",
            "model vs interval",
            "field occupants / year",
        ],
    );
    let mut conservative = false;
    // Every group of the table, those of figures 5–9 first.
    let mut groups: Vec<(String, String, String)> = FIGURE_GROUPS
        .iter()
        .map(|g| (g.0.to_string(), g.1.to_string(), g.2.to_string()))
        .collect();
    for r in rows {
        let g = (r.mode.clone(), r.vehicle.clone(), r.partner.clone());
        if !groups.contains(&g) {
            groups.push(g);
        }
    }
    let mut outside = 0;
    let mut judged = 0;
    for (m, v, w) in &groups {
        let g = of_group(rows, m, v, w);
        let Some(s) = serious(&g) else {
            continue;
        };
        conservative |= s.conservative;
        let inside = s.model.map(|x| x >= s.lo && x <= s.hi);
        judged += usize::from(inside.is_some());
        outside += usize::from(inside == Some(false));
        summary.row_flagged(
            vec![
                group_label(m, v, w),
                opt_pct(s.model),
                pct(s.field),
                format!("{} – {}", pct(s.lo), pct(s.hi)),
                inside_text(inside),
                count(group_total(&g, |r| r.field_occupants)),
            ],
            RowFlag::of(inside),
        );
    }
    summary.caption = format!(
        "AIS {SERIOUS_MIN_AIS}+ share by group: {outside} of {judged} groups outside the field's 95% interval"
    );
    doc.table(summary);
    if conservative {
        doc.p(
            "The AIS 3+ field interval is conservative: this validation table gives each level's \
             standard error but no \"at least\" columns, so the interval uses the sum of the levels' \
             SEs, an upper bound of the SE of their sum.",
        );
    } else {
        doc.p(format!(
            "The AIS {SERIOUS_MIN_AIS}+ field share and its interval are estimated directly, as the \
             design-based share of occupants with MAIS {SERIOUS_MIN_AIS} or more \
             (`validation.parquet`: field_at_least, at_least_ci_lo, at_least_ci_hi)."
        ));
    }
}

/// Every group and level of `validation.parquet`.
fn level_table(doc: &mut Document, rows: &[Row]) {
    let mut t = Table::new(
        "Every group and level (validation.parquet)",
        &[
            "group",
            "MAIS",
            "model",
            "field",
            "95% interval",
            "difference",
            "z",
            "inside",
        ],
    );
    let outside = rows.iter().filter(|r| r.inside == Some(false)).count();
    let judged = rows.iter().filter(|r| r.inside.is_some()).count();
    t.caption = format!(
        "Every group and level (validation.parquet): {outside} of {judged} outside the field's 95% interval"
    );
    for r in rows {
        t.row_flagged(
            vec![
                r.group(),
                r.mais.to_string(),
                opt_pct(r.model),
                pct(r.field),
                format!("{} – {}", pct(r.lo), pct(r.hi)),
                r.model
                    .map(|m| signed_pct(m - r.field))
                    .unwrap_or_else(|| "—".into()),
                z(r).map(|z| format!("{z:+.2}"))
                    .unwrap_or_else(|| "—".into()),
                inside_text(r.inside),
            ],
            RowFlag::of(r.inside),
        );
    }
    doc.table(t);
}

fn signed_pct(x: f64) -> String {
    format!("{:+.2} pp", 100.0 * x)
}

fn z(r: &Row) -> Option<f64> {
    let m = r.model?;
    (r.se > 0.0).then(|| (m - r.field) / r.se)
}

/// "What the model is not yet good at", from the validation rows.
pub(crate) fn limitations(doc: &mut Document, rows: &[Row]) {
    doc.h(2, "What the model is not yet good at");
    let compared: Vec<&Row> = rows.iter().filter(|r| r.model.is_some()).collect();
    let outside: Vec<&Row> = compared
        .iter()
        .copied()
        .filter(|r| r.inside == Some(false))
        .collect();
    doc.p(format!(
        "{} of {} group × level comparisons lie outside the field's 95% interval (about {} would by chance alone if the model were right).",
        outside.len(),
        compared.len(),
        (0.05 * compared.len() as f64).round()
    ));
    worst_comparisons(doc, &outside);
    largest_serious_differences(doc, rows, &compared);
    paper_diagnosis(doc, &compared);
    data_notes(doc, rows);
}

/// The ten comparisons outside the field's interval by the largest |z|.
fn worst_comparisons(doc: &mut Document, outside: &[&Row]) {
    let mut worst = outside.to_vec();
    worst.sort_by(|a, b| {
        z(b).map(f64::abs)
            .unwrap_or(0.0)
            .total_cmp(&z(a).map(f64::abs).unwrap_or(0.0))
    });
    doc.list(
        worst
            .iter()
            .take(10)
            .map(|r| {
                format!(
                    "{}, MAIS {}: model {} against field {} ({} – {}), z = {}",
                    r.group(),
                    r.mais,
                    opt_pct(r.model),
                    pct(r.field),
                    pct(r.lo),
                    pct(r.hi),
                    z(r).map(|z| format!("{z:+.1}"))
                        .unwrap_or_else(|| "—".into())
                )
            })
            .collect(),
    );
}

/// The five largest absolute differences at AIS 3–6, in occupants a year.
fn largest_serious_differences(doc: &mut Document, rows: &[Row], compared: &[&Row]) {
    let mut serious: Vec<&Row> = compared
        .iter()
        .copied()
        .filter(|r| r.mais >= SERIOUS_MIN_AIS)
        .collect();
    serious.sort_by(|a, b| diff(b).abs().total_cmp(&diff(a).abs()));
    if !serious.is_empty() {
        doc.p(format!(
            "Largest absolute differences at AIS {SERIOUS_MIN_AIS}–6:"
        ));
        doc.list(
            serious
                .iter()
                .take(5)
                .map(|r| {
                    format!(
                        "{}, MAIS {}: {} (model {} vs field {}), about {} occupants a year",
                        r.group(),
                        r.mais,
                        signed_pct(diff(r)),
                        opt_pct(r.model),
                        pct(r.field),
                        count(
                            diff(r).abs()
                                * group_total(
                                    &of_group(rows, &r.mode, &r.vehicle, &r.partner),
                                    |r| r.field_occupants
                                )
                        )
                    )
                })
                .collect(),
        );
    }
}

/// The paper's own diagnosis (moderate injuries over-, severe ones under-estimated) on the
/// groups of figures 5–9.
fn paper_diagnosis(doc: &mut Document, compared: &[&Row]) {
    let main: Vec<&Row> = compared
        .iter()
        .copied()
        .filter(|r| {
            FIGURE_GROUPS
                .iter()
                .any(|g| g.0 == r.mode && g.1 == r.vehicle && g.2 == r.partner)
        })
        .collect();
    let mean = |lo: i32, hi: i32| {
        let v: Vec<f64> = main
            .iter()
            .filter(|r| r.mais >= lo && r.mais <= hi)
            .map(|r| diff(r))
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    if let (Some(a), Some(b)) = (mean(3, 4), mean(5, 6)) {
        doc.p(format!(
            "Across the groups of figures 5–9 the model's mean difference is {} at AIS 3–4 and {} at AIS 5–6 \
             (the paper found its model overestimating moderate and underestimating severe injuries).",
            signed_pct(a),
            signed_pct(b)
        ));
    }
}

/// Notes on the field table: rows without a model counterpart, thin groups, unknown MAIS.
fn data_notes(doc: &mut Document, rows: &[Row]) {
    let missing: Vec<String> = rows
        .iter()
        .filter(|r| r.model.is_none())
        .map(|r| format!("{}, MAIS {}", r.group(), r.mais))
        .collect();
    if !missing.is_empty() {
        doc.note(format!(
            "{} field rows have no model counterpart (the case grid lacks that group): {}.",
            missing.len(),
            missing.join("; ")
        ));
    }
    let thin: Vec<String> = rows
        .iter()
        .filter(|r| r.mais == 0)
        .filter_map(|r| {
            let n = group_total(&of_group(rows, &r.mode, &r.vehicle, &r.partner), |r| r.rows);
            (n.is_finite() && n < 30.0).then(|| format!("{} ({} rows)", r.group(), count(n)))
        })
        .collect();
    if !thin.is_empty() {
        doc.note(format!(
            "Field groups with fewer than 30 occupant rows, whose intervals are rough: {}.",
            thin.join("; ")
        ));
    }
    let unknown: Vec<String> = rows
        .iter()
        .filter(|r| r.mais == 0 && r.unknown.is_finite() && r.unknown > 0.1)
        .map(|r| format!("{} ({})", r.group(), pct(r.unknown)))
        .collect();
    if !unknown.is_empty() {
        doc.note(format!(
            "Field groups where more than 10% of the weighted occupants have unknown MAIS (left out of the shares): {}.",
            unknown.join("; ")
        ));
    }
}

/// A group's total of a per-row count: the field table may give each level's count (sum them) or
/// repeat the group's total on every level (take it once).
pub(crate) fn group_total(g: &[&Row], f: impl Fn(&Row) -> f64) -> f64 {
    let v: Vec<f64> = g.iter().map(|r| f(r)).filter(|x| x.is_finite()).collect();
    let Some(&first) = v.first() else {
        return f64::NAN;
    };
    let repeated = v.len() > 1
        && v.iter()
            .all(|x| (x - first).abs() <= 1e-9 * first.abs().max(1.0));
    if repeated {
        first
    } else {
        v.iter().sum()
    }
}

fn diff(r: &Row) -> f64 {
    r.model.map(|m| m - r.field).unwrap_or(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The order line reads the AIS 3+ rows of the car and LTV groups: it holds only when the
    /// model's order is the field's, and says whether the field's intervals separate them.
    #[test]
    fn the_vehicle_order_line_compares_model_and_field_orders() {
        let row = |vehicle: &str, model: f64, field: f64, lo: f64, hi: f64| Row {
            mode: ALL.into(),
            vehicle: vehicle.into(),
            partner: ALL.into(),
            mais: SERIOUS_MIN_AIS,
            model: Some(model),
            field,
            se: 0.01,
            lo,
            hi,
            inside: None,
            field_occupants: 1000.0,
            rows: 100.0,
            unknown: 0.0,
            at_least: field,
            at_least_lo: lo,
            at_least_hi: hi,
            model_at_least: Some(model),
        };
        let line = |car: (f64, f64, f64, f64), ltv: (f64, f64, f64, f64)| {
            vehicle_order(&[
                row("car", car.0, car.1, car.2, car.3),
                row("ltv", ltv.0, ltv.1, ltv.2, ltv.3),
            ])
            .expect("both groups")
        };
        let l = line(
            (0.0564, 0.0521, 0.043, 0.061),
            (0.0563, 0.0573, 0.042, 0.073),
        );
        assert!(
            l.contains("does not hold") && l.contains("intervals overlap"),
            "{l}"
        );
        let l = line(
            (0.050, 0.0521, 0.043, 0.061),
            (0.0563, 0.0573, 0.042, 0.073),
        );
        assert!(
            l.contains(": holds") && l.contains("model car 5.00%"),
            "{l}"
        );
        let l = line((0.03, 0.03, 0.02, 0.04), (0.08, 0.08, 0.06, 0.10));
        assert!(l.contains(": holds") && l.contains("do not overlap"), "{l}");
        assert!(vehicle_order(&[row("car", 0.05, 0.05, 0.04, 0.06)]).is_none());
    }

    /// The report says the design `field_design.parquet` states, for the `all` sample.
    #[test]
    fn design_text_states_the_strata_clusters_and_df() {
        let df = |strata: &str, n: [i64; 6]| {
            polars::prelude::df!(
                "sample" => ["fit", "all"],
                "years" => ["2005-2009", "2005-2011"],
                "variance_strata" => [strata, strata],
                "lonely_psu" => ["adjust", "adjust"],
                "strata" => [1i64, n[0]],
                "clusters" => [2i64, n[1]],
                "psus" => [2i64, n[2]],
                "lonely_strata" => [0i64, n[3]],
                "unknown_stratif_rows" => [0i64, n[4]],
                "df" => [1i64, n[5]],
            )
            .unwrap()
        };
        let t = design_text(&df("year_stratif", [70, 1380, 177, 2, 0, 1310])).unwrap();
        assert!(
            t.contains("in 70 strata (accident year × OA.STRATIF")
                && t.contains("1,380 clusters from 177 (year, PSU)")
                && t.contains("2 single-cluster strata (adjust)")
                && t.contains("1,310 degrees of freedom")
                && !t.contains("unknown"),
            "{t}"
        );
        let t = design_text(&df("year_stratif", [8, 30, 12, 0, 41, 22])).unwrap();
        assert!(t.contains("41 rows of unknown OA.STRATIF"), "{t}");
        let t = design_text(&df("none", [1, 177, 177, 0, 0, 176])).unwrap();
        assert!(
            t.contains("177 (year, PSU) clusters in one stratum")
                && t.contains("176 degrees of freedom"),
            "{t}"
        );
        let fit_only = df("none", [1, 1, 1, 0, 0, 0]).slice(0, 1);
        assert!(design_text(&fit_only).is_err());
    }

    fn row(mais: i32, field: f64, se: f64, at_least: f64) -> Row {
        Row {
            mode: ALL.into(),
            vehicle: ALL.into(),
            partner: ALL.into(),
            mais,
            model: Some(0.01),
            field,
            se,
            lo: field - 2.0 * se,
            hi: field + 2.0 * se,
            inside: None,
            field_occupants: 1.0,
            rows: 1.0,
            unknown: 0.0,
            at_least,
            at_least_lo: at_least - 0.005,
            at_least_hi: at_least + 0.006,
            model_at_least: at_least.is_finite().then_some(0.04),
        }
    }

    #[test]
    fn serious_uses_the_direct_interval_and_falls_back_to_the_bound() {
        let levels = [
            (3, 0.03, 0.004),
            (4, 0.01, 0.002),
            (5, 0.004, 0.001),
            (6, 0.001, 0.0005),
        ];
        let direct: Vec<Row> = levels.iter().map(|&(k, f, s)| row(k, f, s, 0.05)).collect();
        let s = serious(&direct.iter().collect::<Vec<_>>()).unwrap();
        assert!(!s.conservative);
        assert_eq!(s.field, 0.05);
        assert!((s.lo - 0.045).abs() < 1e-15 && (s.hi - 0.056).abs() < 1e-15);
        assert!((s.model.unwrap() - 0.04).abs() < 1e-15);

        let old: Vec<Row> = levels
            .iter()
            .map(|&(k, f, se)| row(k, f, se, f64::NAN))
            .collect();
        let s = serious(&old.iter().collect::<Vec<_>>()).unwrap();
        assert!(s.conservative);
        // Σ shares ± t · Σ SE with the rows' own t = 2
        assert!((s.field - 0.045).abs() < 1e-15);
        assert!((s.hi - (0.045 + 2.0 * 0.0075)).abs() < 1e-12);
    }
}
