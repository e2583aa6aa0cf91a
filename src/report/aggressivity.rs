//! Car against LTV occupants in car–LTV head-on crashes (the paper's figure 10): the share of all
//! occupants of those crashes at each serious AIS level, by subject vehicle.

use super::document::{Document, Table};
use super::frame::{count, pct};
use super::harm_view::{find, sum_levels, HarmRow};
use crate::chart::{BarChart, BarGroup};
use crate::harm::SERIOUS_MIN_AIS;

/// Figure 10 and its table; returns the finding line.
pub(crate) fn section(doc: &mut Document, harm: &[HarmRow]) -> Option<String> {
    doc.h(2, "Car and LTV occupants in car–LTV head-on crashes");
    let car = |k| find(harm, "headon", "car", "ltv", k);
    let ltv = |k| find(harm, "headon", "ltv", "car", k);
    let (Some(c0), Some(l0)) = (car(0), ltv(0)) else {
        doc.note(
            "harm.parquet has no car–LTV head-on groups (is the grid without one of the classes?).",
        );
        return None;
    };
    let n = c0.group_occupants + l0.group_occupants;
    if n.is_nan() || n <= 0.0 {
        doc.note("No occupants in car–LTV head-on crashes.");
        return None;
    }
    let levels: Vec<i32> = (SERIOUS_MIN_AIS..=6).collect();
    let val = |r: Option<&HarmRow>| r.map(|r| r.occupants / n).unwrap_or(f64::NAN);
    let chart = BarChart {
        title: "Figure 10. Serious injuries in car–LTV head-on crashes, by subject vehicle".into(),
        y_label: "share of occupants of car–LTV crashes (%)".into(),
        categories: levels.iter().map(|k| format!("AIS {k}")).collect(),
        groups: vec![
            BarGroup {
                label: "car occupants".into(),
                values: levels.iter().map(|&k| val(car(k))).collect(),
                intervals: None,
            },
            BarGroup {
                label: "LTV occupants".into(),
                values: levels.iter().map(|&k| val(ltv(k))).collect(),
                intervals: None,
            },
        ],
    };
    let style = crate::chart::Style {
        y_percent: true,
        note: Some(doc.figure_note(&format!(
            "model; 100% = {} occupants a year of car–LTV head-on crashes",
            count(n)
        ))),
        ..Default::default()
    };
    match chart.to_svg_styled(720, 420, &style) {
        Ok(svg) => doc.figure(
            "fig10_car_ltv.svg",
            svg,
            format!(
                "Figure 10: 100% = all {} occupants a year of car–LTV head-on crashes (both vehicles).",
                count(n)
            ),
        ),
        Err(e) => doc.note(format!("Figure 10 could not be drawn: {e}")),
    }
    let mut t = Table::new(
        "Expected occupants a year in car–LTV head-on crashes",
        &["MAIS", "car occupants", "LTV occupants", "car : LTV"],
    );
    for &k in &levels {
        let (a, b) = (car(k).map(|r| r.occupants), ltv(k).map(|r| r.occupants));
        t.row(vec![
            k.to_string(),
            a.map(count).unwrap_or_default(),
            b.map(count).unwrap_or_default(),
            ratio(a, b),
        ]);
    }
    let a = sum_levels(harm, "headon", "car", "ltv", SERIOUS_MIN_AIS, 6);
    let b = sum_levels(harm, "headon", "ltv", "car", SERIOUS_MIN_AIS, 6);
    t.row(vec![
        format!("{SERIOUS_MIN_AIS}–6"),
        a.map(count).unwrap_or_default(),
        b.map(count).unwrap_or_default(),
        ratio(a, b),
    ]);
    doc.table(t);
    let (a, b) = (a?, b?);
    let share = |x: f64, g: f64| if g > 0.0 { pct(x / g) } else { "—".into() };
    let holds = a > b;
    Some(format!(
        "Car occupants worse off than LTV occupants in car–LTV head-on crashes: {} — AIS {SERIOUS_MIN_AIS}–6 {} car occupants ({} of car occupants) against {} LTV occupants ({}), ratio {} (the paper: about 2:1 at AIS 3, 3:1 at AIS 4).",
        if holds { "holds" } else { "does not hold" },
        count(a),
        share(a, c0.group_occupants),
        count(b),
        share(b, l0.group_occupants),
        ratio(Some(a), Some(b))
    ))
}

fn ratio(a: Option<f64>, b: Option<f64>) -> String {
    match (a, b) {
        (Some(a), Some(b)) if b > 0.0 => format!("{:.2} : 1", a / b),
        _ => "—".into(),
    }
}
