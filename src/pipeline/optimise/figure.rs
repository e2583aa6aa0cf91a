//! `figures/optimise.svg`: the objective against the varied factor(s), as the change from the
//! baseline design (the curves of a few-percent effect are invisible on an axis from zero), with
//! the self-protection and partner-protection parts beside the total and the optimum marked.
//! 1-D: three curves through every evaluated point ([`crate::chart::LineChart`]). 2-D: three
//! heat grids of the grid points (total, self, partner), the optimiser's path as dots and the
//! optimum as a cross.

use plotters::prelude::*;

use super::objective::{ObjectiveKind, Split};
use super::OptimiseError;
use crate::chart::{LineChart, Series, SeriesKind, Style};

/// One evaluated point as the figure draws it.
#[derive(Debug, Clone)]
pub(crate) struct FigurePoint {
    pub(crate) x: Vec<f64>,
    /// The objective's split minus the baseline's.
    pub(crate) change: Split,
    pub(crate) on_grid: bool,
}

/// What the figure shows.
pub(crate) struct FigureInput<'a> {
    pub(crate) factors: &'a [&'a str],
    pub(crate) kind: ObjectiveKind,
    pub(crate) points: &'a [FigurePoint],
    pub(crate) optimum: &'a [f64],
    /// A line under the plot (pipeline, years, baseline value).
    pub(crate) note: String,
}

/// One part of the split, read from a [`Split`].
type Part = fn(&Split) -> f64;

const WIDTH: u32 = 900;
const HEIGHT: u32 = 560;

fn chart_err(e: impl std::fmt::Display) -> OptimiseError {
    OptimiseError::Figure(e.to_string())
}

/// The figure's SVG.
pub(crate) fn figure(input: &FigureInput) -> Result<String, OptimiseError> {
    match input.factors.len() {
        1 => curve(input),
        _ => surface(input),
    }
}

fn curve(input: &FigureInput) -> Result<String, OptimiseError> {
    let mut pts: Vec<&FigurePoint> = input.points.iter().collect();
    pts.sort_by(|a, b| a.x[0].total_cmp(&b.x[0]));
    pts.dedup_by(|a, b| (a.x[0] - b.x[0]).abs() < super::search::QUANTUM / 2.0);
    let line = |f: &dyn Fn(&Split) -> f64| -> Vec<(f64, f64)> {
        pts.iter().map(|p| (p.x[0], f(&p.change))).collect()
    };
    let grid: Vec<(f64, f64)> = pts
        .iter()
        .filter(|p| p.on_grid)
        .map(|p| (p.x[0], p.change.total))
        .collect();
    let chart = LineChart {
        title: format!("{} against {}", input.kind.name(), input.factors[0]),
        x_label: input.factors[0].to_string(),
        y_label: format!("change from baseline, {}", input.kind.unit()),
        series: vec![
            Series::new("total", SeriesKind::Line, line(&|s| s.total), 0),
            Series::new("grid points", SeriesKind::Points, grid, 0),
            Series::new(
                "self-protection (own occupants)",
                SeriesKind::Dashed,
                line(&|s| s.self_protection),
                1,
            ),
            Series::new(
                "partner protection (the other class's occupants)",
                SeriesKind::Dashed,
                line(&|s| s.partner_protection),
                2,
            ),
        ],
        markers: vec![(
            input.optimum[0],
            format!("optimum {} = {:.4}", input.factors[0], input.optimum[0]),
        )],
        x_range: None,
        y_range: None,
    };
    let style = Style {
        note: Some(input.note.clone()),
        ..Style::default()
    };
    chart
        .to_svg_styled(WIDTH, HEIGHT, &style)
        .map_err(chart_err)
}

/// A sequential colour from light (low) to dark (high).
fn shade(t: f64) -> RGBColor {
    // light yellow → orange → dark red: a change below zero (less harm) reads light.
    const STOPS: [(f64, (u8, u8, u8)); 3] = [
        (0.0, (255, 247, 188)),
        (0.5, (254, 153, 41)),
        (1.0, (153, 52, 4)),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let i = if t <= 0.5 { 0 } else { 1 };
    let (t0, a) = STOPS[i];
    let (t1, b) = STOPS[i + 1];
    let u = (t - t0) / (t1 - t0);
    let mix = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * u).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

fn surface(input: &FigureInput) -> Result<String, OptimiseError> {
    let grid: Vec<&FigurePoint> = input.points.iter().filter(|p| p.on_grid).collect();
    let axis = |i: usize| -> Vec<f64> {
        let mut v: Vec<f64> = grid.iter().map(|p| p.x[i]).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    };
    let (xs, ys) = (axis(0), axis(1));
    if xs.len() < 2 || ys.len() < 2 {
        return Err(OptimiseError::Figure("a surface needs a grid".into()));
    }
    let half = |v: &[f64], i: usize| -> (f64, f64) {
        let lo = if i == 0 {
            v[0] - (v[1] - v[0]) / 2.0
        } else {
            (v[i - 1] + v[i]) / 2.0
        };
        let n = v.len();
        let hi = if i == n - 1 {
            v[n - 1] + (v[n - 1] - v[n - 2]) / 2.0
        } else {
            (v[i] + v[i + 1]) / 2.0
        };
        (lo, hi)
    };
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (WIDTH + 300, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(chart_err)?;
        let (top, bottom) = root.split_vertically(HEIGHT - 30);
        bottom
            .draw_text(
                &input.note,
                &("sans-serif", 13).into_font().color(&BLACK),
                (12, 8),
            )
            .map_err(chart_err)?;
        let panels = top.split_evenly((1, 3));
        let parts: [(&str, Part); 3] = [
            ("total", |s| s.total),
            ("self-protection", |s| s.self_protection),
            ("partner protection", |s| s.partner_protection),
        ];
        for (panel, (name, part)) in panels.iter().zip(parts) {
            let values: Vec<f64> = grid.iter().map(|p| part(&p.change)).collect();
            let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let span = if hi > lo { hi - lo } else { 1.0 };
            let (x0, x1) = (half(&xs, 0).0, half(&xs, xs.len() - 1).1);
            let (y0, y1) = (half(&ys, 0).0, half(&ys, ys.len() - 1).1);
            let mut chart = ChartBuilder::on(panel)
                .caption(
                    format!("{name}: {:.3} to {:.3}", lo, hi),
                    ("sans-serif", 15),
                )
                .margin(10)
                .x_label_area_size(36)
                .y_label_area_size(48)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(chart_err)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(input.factors[0])
                .y_desc(input.factors[1])
                .draw()
                .map_err(chart_err)?;
            for (p, v) in grid.iter().zip(&values) {
                let i = xs.iter().position(|x| *x == p.x[0]).unwrap_or(0);
                let j = ys.iter().position(|y| *y == p.x[1]).unwrap_or(0);
                let ((a, b), (c, d)) = (half(&xs, i), half(&ys, j));
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(a, c), (b, d)],
                        shade((v - lo) / span).filled(),
                    )))
                    .map_err(chart_err)?;
            }
            chart
                .draw_series(
                    input
                        .points
                        .iter()
                        .filter(|p| !p.on_grid)
                        .map(|p| Circle::new((p.x[0], p.x[1]), 2, BLACK.filled())),
                )
                .map_err(chart_err)?;
            chart
                .draw_series(std::iter::once(Cross::new(
                    (input.optimum[0], input.optimum[1]),
                    7,
                    BLUE.stroke_width(3),
                )))
                .map_err(chart_err)?;
        }
        root.present().map_err(chart_err)?;
    }
    Ok(buf)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(x: Vec<f64>, t: f64, on_grid: bool) -> FigurePoint {
        FigurePoint {
            x,
            change: Split {
                total: t,
                self_protection: t / 2.0,
                partner_protection: t / 4.0,
            },
            on_grid,
        }
    }

    #[test]
    fn both_figures_draw_their_parts() {
        let pts = vec![
            point(vec![0.6], 3.0, true),
            point(vec![1.0], 0.0, true),
            point(vec![1.4], 2.0, true),
            point(vec![1.05], -0.1, false),
        ];
        let svg = figure(&FigureInput {
            factors: &["ltv_stiffness"],
            kind: ObjectiveKind::Harm,
            points: &pts,
            optimum: &[1.05],
            note: "planted".into(),
        })
        .unwrap();
        assert!(crate::chart::svg_has_text(
            &svg,
            "self-protection (own occupants)"
        ));
        assert!(crate::chart::svg_has_text(
            &svg,
            "optimum ltv_stiffness = 1.0500"
        ));
        let grid: Vec<FigurePoint> = super::super::search::grid_points(
            &[
                super::super::search::Bounds { lo: 0.6, hi: 1.4 },
                super::super::search::Bounds { lo: 0.8, hi: 1.2 },
            ],
            3,
        )
        .into_iter()
        .map(|x| {
            let t = (x[0] - 1.0).powi(2) + (x[1] - 1.0).powi(2);
            point(x, t, true)
        })
        .collect();
        let svg = figure(&FigureInput {
            factors: &["ltv_stiffness", "car_stiffness"],
            kind: ObjectiveKind::Deaths,
            points: &grid,
            optimum: &[1.0, 1.0],
            note: "planted".into(),
        })
        .unwrap();
        // The panel captions carry each part's range.
        for part in ["total: ", "self-protection: ", "partner protection: "] {
            assert!(svg.contains(part), "{part}");
        }
    }
}
