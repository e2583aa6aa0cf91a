//! Serious injuries against the LTV share of the fleet (the paper's figure 11), from
//! `fleet_mix.parquet`, with the baseline share marked.

use polars::prelude::DataFrame;

use super::document::{Document, Table};
use super::frame::{bools, count, f64s, signed_count, Res};
use super::harm_view::{self, sum_levels};
use crate::chart::{LineChart, Series, SeriesKind};
use crate::harm::{ALL, SERIOUS_MIN_AIS};

/// Figure 11 and its table; returns the finding line.
pub(crate) fn section(
    doc: &mut Document,
    fm: Res<DataFrame>,
    intervals: &super::uncertainty::Intervals,
) -> Option<String> {
    doc.h(2, "Fleet mix");
    let fm = match fm {
        Ok(df) => df,
        Err(e) => {
            doc.note(format!(
                "No fleet-mix sweep: {e} (set `[harm.fleet_mix] ltv_shares`)."
            ));
            return None;
        }
    };
    let steps = match read_steps(&fm) {
        Ok(s) => s,
        Err(e) => {
            doc.note(format!("fleet_mix.parquet: {e}"));
            return None;
        }
    };
    doc.p(
        "Expected annual occupants of the whole subset environment at each serious AIS level as the LTV \
         share of the fleet goes from 0 to 100%. Rule: each class's involvement in a mode keeps its baseline \
         rate relative to its fleet share (odds p(LTV | mode)/p(car | mode) scale with s/(1−s); head-on \
         pairs with the product of the classes' shares); p(mode), the total and all other factors as in \
         the baseline.",
    );
    // The baseline step lies on the curve like any other.
    let sweep: Vec<&Step> = steps.iter().collect();
    let baseline = steps.iter().find(|s| s.is_baseline);
    let mut series = Vec::new();
    for (i, k) in (SERIOUS_MIN_AIS..=6).enumerate() {
        series.push(Series::new(
            format!("AIS {k}"),
            SeriesKind::Line,
            sweep
                .iter()
                .map(|s| (100.0 * s.share, s.by_level[k as usize]))
                .collect(),
            i,
        ));
        series.push(Series::new(
            "",
            SeriesKind::Points,
            sweep
                .iter()
                .map(|s| (100.0 * s.share, s.by_level[k as usize]))
                .collect(),
            i,
        ));
        // The replicate interval of each step, as a dashed band edge below and above.
        let band: Vec<(f64, f64, f64)> = sweep
            .iter()
            .filter_map(|s| {
                let level = k.to_string();
                let keys = |step: &str| {
                    [
                        step.to_string(),
                        "all".into(),
                        "all".into(),
                        "all".into(),
                        level.clone(),
                    ]
                };
                let get = |step: &str| {
                    let k = keys(step);
                    let k: Vec<&str> = k.iter().map(String::as_str).collect();
                    intervals.of_run("fleet_mix", &k, "expected_occupants")
                };
                let iv = get(&format!("{}", s.share))
                    .or_else(|| s.is_baseline.then(|| get("baseline")).flatten())?;
                Some((100.0 * s.share, iv.lo, iv.hi))
            })
            .collect();
        if band.len() == sweep.len() && !band.is_empty() {
            for edge in [1, 2] {
                series.push(Series::new(
                    "",
                    SeriesKind::Dashed,
                    band.iter()
                        .map(|b| (b.0, if edge == 1 { b.1 } else { b.2 }))
                        .collect(),
                    i,
                ));
            }
        }
    }
    let banded = series.iter().any(|s| matches!(s.kind, SeriesKind::Dashed));
    let chart = LineChart {
        title: "Figure 11. Serious injuries as a function of LTV/car fleet mix".into(),
        x_label: "LTV share of the fleet (%)".into(),
        y_label: "occupants a year".into(),
        series,
        markers: baseline
            .map(|b| {
                vec![(
                    100.0 * b.share,
                    format!("baseline ({:.0}% LTV)", 100.0 * b.share),
                )]
            })
            .unwrap_or_default(),
        x_range: Some((0.0, 100.0)),
        y_range: None,
    };
    let style =
        crate::chart::Style {
            note: Some(doc.figure_note(if banded {
                "model; whole subset environment; thin dashed lines: each level's 95% replicate interval; vertical: the baseline's LTV share"
            } else {
                "model; whole subset environment; dashed line: the baseline's LTV share"
            })),
            ..Default::default()
        };
    match chart.to_svg_styled(760, 440, &style) {
        Ok(svg) => doc.figure("fig11_fleet_mix.svg", svg, "Figure 11: AIS 3–6 occupants a year by LTV fleet share; the dashed line marks the baseline environment's share."),
        Err(e) => doc.note(format!("Figure 11 could not be drawn: {e}")),
    }
    let mut t = Table::new(
        "Expected occupants a year by LTV fleet share (whole environment)",
        &["LTV share", "AIS 3", "AIS 4", "AIS 5", "AIS 6", "AIS 3–6"],
    );
    for s in &steps {
        let mut row = vec![format!(
            "{:.1}%{}",
            100.0 * s.share,
            if s.is_baseline { " (baseline)" } else { "" }
        )];
        row.extend((3..=6).map(|k| count(s.by_level[k])));
        row.push(count(s.serious));
        t.row(row);
    }
    doc.table(t);
    let (first, last) = (sweep.first()?, sweep.last()?);
    let rising = sweep.windows(2).all(|w| w[1].serious >= w[0].serious);
    let span = 100.0 * (last.share - first.share);
    Some(format!(
        "AIS {SERIOUS_MIN_AIS}–6 rising with LTV share: {} — {} at {:.0}% LTVs, {} at {:.0}% ({}, {} per 10 points){}.",
        if rising { "holds" } else if last.serious > first.serious { "holds on balance, not at every step" } else { "does not hold" },
        count(first.serious),
        100.0 * first.share,
        count(last.serious),
        100.0 * last.share,
        signed_count(last.serious - first.serious),
        signed_count((last.serious - first.serious) / (span / 10.0).max(1e-9)),
        if rising { ", rising at every step" } else { "" }
    ))
}

struct Step {
    share: f64,
    is_baseline: bool,
    by_level: [f64; 7],
    serious: f64,
}

fn read_steps(df: &DataFrame) -> Res<Vec<Step>> {
    let share = f64s(df, "ltv_share")?;
    let base = bools(df, "is_baseline")?;
    let rows = harm_view::read(df)?;
    let mut out: Vec<Step> = Vec::new();
    let mut i = 0;
    while i < rows.len() {
        let s = share[i].ok_or("null ltv_share")?;
        let is_b = base[i].unwrap_or(false);
        let block: Vec<_> = (i..rows.len())
            .take_while(|&j| share[j] == Some(s) && base[j].unwrap_or(false) == is_b)
            .map(|j| rows[j].clone())
            .collect();
        i += block.len().max(1);
        let mut by_level = [f64::NAN; 7];
        for (k, level) in by_level.iter_mut().enumerate() {
            *level = harm_view::find(&block, ALL, ALL, ALL, k as i32)
                .map(|r| r.occupants)
                .unwrap_or(f64::NAN);
        }
        let serious = sum_levels(&block, ALL, ALL, ALL, SERIOUS_MIN_AIS, 6).unwrap_or(f64::NAN);
        out.push(Step {
            share: s,
            is_baseline: is_b,
            by_level,
            serious,
        });
    }
    Ok(out)
}
