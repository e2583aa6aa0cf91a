//! SVG charts for the report and the stages' figures, drawn with plotters' SVG backend (no font
//! files needed: text is emitted as SVG `<text>`).
//!
//! Two chart kinds cover the report: [`LineChart`] (lines, steps, points, vertical markers) and
//! [`BarChart`] (grouped bars with optional interval whiskers).

use plotters::prelude::*;

/// Errors drawing a chart.
#[derive(Debug, thiserror::Error)]
#[error("chart `{title}`: {message}")]
pub struct ChartError {
    pub(crate) title: String,
    pub(crate) message: String,
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum SeriesKind {
    Line,
    /// Dashed line.
    Dashed,
    /// Markers only.
    Points,
    /// A histogram outline: `points` are (left edge, height) with a final (right edge, _).
    Steps,
}

#[derive(Debug, Clone)]
pub(crate) struct Series {
    pub(crate) label: String,
    pub(crate) kind: SeriesKind,
    pub(crate) points: Vec<(f64, f64)>,
    /// Index into the palette; series with the same colour read as one family.
    pub(crate) color: usize,
}

impl Series {
    pub(crate) fn new(
        label: impl Into<String>,
        kind: SeriesKind,
        points: Vec<(f64, f64)>,
        color: usize,
    ) -> Self {
        Series {
            label: label.into(),
            kind,
            points,
            color,
        }
    }
}

/// An x–y chart.
#[derive(Debug, Clone, Default)]
pub(crate) struct LineChart {
    pub(crate) title: String,
    pub(crate) x_label: String,
    pub(crate) y_label: String,
    pub(crate) series: Vec<Series>,
    /// Vertical reference lines with a caption (e.g. the baseline fleet share).
    pub(crate) markers: Vec<(f64, String)>,
    pub(crate) x_range: Option<(f64, f64)>,
    pub(crate) y_range: Option<(f64, f64)>,
}

/// One group of bars (e.g. "field" or "model") over the chart's categories.
#[derive(Debug, Clone)]
pub(crate) struct BarGroup {
    pub(crate) label: String,
    pub(crate) values: Vec<f64>,
    /// Optional (low, high) whisker per category.
    pub(crate) intervals: Option<Vec<(f64, f64)>>,
}

/// Grouped bars over named categories.
#[derive(Debug, Clone, Default)]
pub(crate) struct BarChart {
    pub(crate) title: String,
    pub(crate) y_label: String,
    pub(crate) categories: Vec<String>,
    pub(crate) groups: Vec<BarGroup>,
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(127, 127, 127),
];

fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

fn err(title: &str, e: impl std::fmt::Display) -> ChartError {
    ChartError {
        title: title.to_string(),
        message: e.to_string(),
    }
}

fn padded(lo: f64, hi: f64, from_zero: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (lo, hi);
    if from_zero {
        lo = lo.min(0.0);
        hi = hi.max(0.0);
    }
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        hi = lo + 1.0;
    }
    let pad = 0.05 * (hi - lo);
    (
        if from_zero && lo == 0.0 {
            0.0
        } else {
            lo - pad
        },
        hi + pad,
    )
}

/// How a chart is drawn beyond its data: the y axis as percentages of fractions, a note under
/// the plot (n, years, what the whiskers are), and the x axis cut where every series has gone
/// quiet (a pulse ends long before its record does).
#[derive(Debug, Clone, Default)]
pub(crate) struct Style {
    /// The y values are fractions; label the axis in percent.
    pub(crate) y_percent: bool,
    /// A line under the plot, so a standalone SVG says what it shows.
    pub(crate) note: Option<String>,
    /// End the x axis shortly after the last point where any series exceeds 2% of its peak.
    pub(crate) trim_quiet_tail: bool,
}

/// A tick label: decimals from the axis span (no `20000.0`), thousands separated, `%` for
/// percent axes (`value` then a fraction).
pub(crate) fn tick_label(value: f64, span: f64, percent: bool) -> String {
    let (v, span) = if percent {
        (100.0 * value, 100.0 * span)
    } else {
        (value, span)
    };
    let step = span.abs() / 6.0;
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10().floor()).clamp(0.0, 6.0) as usize
    } else {
        0
    };
    let text = if decimals == 0 {
        count(v)
    } else {
        let t = format!("{v:.decimals$}");
        if t.starts_with('-') && t[1..].chars().all(|c| c == '0' || c == '.') {
            t[1..].to_string()
        } else {
            t
        }
    };
    if percent {
        format!("{text}%")
    } else {
        text
    }
}

/// `1,234,567` (rounded to a whole number).
pub(crate) fn count(x: f64) -> String {
    if !x.is_finite() {
        return x.to_string();
    }
    let r = x.round();
    let neg = r < 0.0;
    let digits = format!("{:.0}", r.abs());
    let mut out = String::new();
    for (i, ch) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(ch);
    }
    if neg && out != "0" {
        format!("−{out}")
    } else {
        out
    }
}

/// Where the x axis of quiet-tailed series ends: 10% past the last point where any series
/// exceeds 2% of the largest |y| (the whole range if it never goes quiet).
fn quiet_end(series: &[Series]) -> Option<f64> {
    let peak = series
        .iter()
        .flat_map(|s| s.points.iter())
        .map(|p| p.1.abs())
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    if peak <= 0.0 {
        return None;
    }
    let last = series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| p.1.abs() > 0.02 * peak && p.0.is_finite())
        .map(|p| p.0)
        .fold(f64::NEG_INFINITY, f64::max);
    let first = series
        .iter()
        .flat_map(|s| s.points.iter())
        .map(|p| p.0)
        .filter(|x| x.is_finite())
        .fold(f64::INFINITY, f64::min);
    (last > first).then_some(last + 0.1 * (last - first))
}

/// One legend entry: what its sample glyph looks like.
#[derive(Clone, Copy)]
enum Glyph {
    Line(RGBColor),
    Dashed(RGBColor),
    Point(RGBColor),
    Bar(RGBColor),
    Marker,
}

/// Width of the legend panel right of the plot, from its longest label.
fn legend_width(labels: &[&str], width: u32) -> u32 {
    let longest = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0) as u32;
    (34 + 7 * longest).clamp(90, width * 2 / 5)
}

/// Draw the legend in its own panel, so it never covers data; dashed series get dashed samples.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    entries: &[(String, Glyph)],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let style = ("sans-serif", 13).into_font().color(&BLACK);
    for (i, (label, glyph)) in entries.iter().enumerate() {
        let y = 44 + 20 * i as i32;
        let x = 6;
        match *glyph {
            Glyph::Line(c) => area.draw(&PathElement::new(
                vec![(x, y), (x + 22, y)],
                c.stroke_width(2),
            ))?,
            Glyph::Dashed(c) => {
                for k in 0..3 {
                    let a = x + 9 * k;
                    area.draw(&PathElement::new(
                        vec![(a, y), (a + 5, y)],
                        c.stroke_width(2),
                    ))?;
                }
            }
            Glyph::Point(c) => area.draw(&Circle::new((x + 11, y), 3, c.filled()))?,
            Glyph::Bar(c) => area.draw(&Rectangle::new(
                [(x + 5, y - 5), (x + 17, y + 5)],
                c.mix(0.75).filled(),
            ))?,
            Glyph::Marker => {
                for k in 0..3 {
                    let a = x + 9 * k;
                    area.draw(&PathElement::new(
                        vec![(a, y), (a + 4, y)],
                        BLACK.stroke_width(1),
                    ))?;
                }
            }
        }
        area.draw(&Text::new(label.clone(), (x + 30, y - 7), style.clone()))?;
    }
    Ok(())
}

/// Split off the note strip at the bottom and the legend panel at the right.
type Areas<'a> = (
    DrawingArea<SVGBackend<'a>, plotters::coord::Shift>,
    Option<DrawingArea<SVGBackend<'a>, plotters::coord::Shift>>,
);

fn layout<'a>(
    root: &DrawingArea<SVGBackend<'a>, plotters::coord::Shift>,
    width: u32,
    height: u32,
    legend: &[(String, Glyph)],
    note: Option<&str>,
) -> Areas<'a> {
    let body = match note {
        Some(n) => {
            let (top, bottom) = root.split_vertically(height.saturating_sub(22));
            let _ = bottom.draw(&Text::new(
                n.to_string(),
                (12, 4),
                ("sans-serif", 12).into_font().color(&RGBColor(70, 70, 70)),
            ));
            top
        }
        None => root.clone(),
    };
    if legend.is_empty() {
        return (body, None);
    }
    let labels: Vec<&str> = legend.iter().map(|(l, _)| l.as_str()).collect();
    let lw = legend_width(&labels, width);
    let (plot, side) = body.split_horizontally(width.saturating_sub(lw));
    (plot, Some(side))
}

impl LineChart {
    /// The legend's entries: every labelled series with its glyph, then the markers.
    fn legend(&self) -> Vec<(String, Glyph)> {
        let mut legend: Vec<(String, Glyph)> = self
            .series
            .iter()
            .filter(|s| !s.label.is_empty())
            .map(|s| {
                let c = color(s.color);
                let g = match s.kind {
                    SeriesKind::Line | SeriesKind::Steps => Glyph::Line(c),
                    SeriesKind::Dashed => Glyph::Dashed(c),
                    SeriesKind::Points => Glyph::Point(c),
                };
                (s.label.clone(), g)
            })
            .collect();
        legend.extend(self.markers.iter().map(|(_, c)| (c.clone(), Glyph::Marker)));
        legend
    }

    /// Render as an SVG document.
    pub(crate) fn to_svg(&self, width: u32, height: u32) -> Result<String, ChartError> {
        self.to_svg_styled(width, height, &Style::default())
    }

    /// Render as an SVG document with a [`Style`].
    pub(crate) fn to_svg_styled(
        &self,
        width: u32,
        height: u32,
        style: &Style,
    ) -> Result<String, ChartError> {
        let t = &self.title;
        let all = || {
            self.series
                .iter()
                .flat_map(|s| s.points.iter())
                .filter(|p| p.0.is_finite() && p.1.is_finite())
        };
        if all().next().is_none() {
            return Err(err(t, "no finite points to draw"));
        }
        let (x0, mut x1) = self.x_range.unwrap_or_else(|| {
            let lo = all().map(|p| p.0).fold(f64::INFINITY, f64::min);
            let hi = all().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
            if hi > lo {
                (lo, hi)
            } else {
                (lo - 0.5, lo + 0.5)
            }
        });
        if style.trim_quiet_tail {
            if let Some(end) = quiet_end(&self.series) {
                x1 = x1.min(end.max(x0 + 1e-9));
            }
        }
        let (y0, y1) = self.y_range.unwrap_or_else(|| {
            let lo = all().map(|p| p.1).fold(f64::INFINITY, f64::min);
            let hi = all().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
            padded(lo, hi, lo >= 0.0)
        });
        let legend = self.legend();
        let (xspan, yspan) = (x1 - x0, y1 - y0);
        let mut buf = String::new();
        {
            let root = SVGBackend::with_string(&mut buf, (width, height)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| err(t, e))?;
            let (plot, side) = layout(&root, width, height, &legend, style.note.as_deref());
            let mut chart = ChartBuilder::on(&plot)
                .caption(t, ("sans-serif", 18))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(64)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| err(t, e))?;
            let yp = style.y_percent;
            chart
                .configure_mesh()
                .x_desc(self.x_label.as_str())
                .y_desc(self.y_label.as_str())
                .x_label_formatter(&|v| tick_label(*v, xspan, false))
                .y_label_formatter(&|v| tick_label(*v, yspan, yp))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(|e| err(t, e))?;
            for s in &self.series {
                let c = color(s.color);
                let pts: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .copied()
                    .filter(|p| p.0.is_finite() && p.1.is_finite() && p.0 <= x1)
                    .collect();
                match s.kind {
                    SeriesKind::Line => chart
                        .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                        .map(|_| ()),
                    SeriesKind::Dashed => chart
                        .draw_series(DashedLineSeries::new(pts, 6, 4, c.stroke_width(2)))
                        .map(|_| ()),
                    SeriesKind::Points => chart
                        .draw_series(pts.into_iter().map(|p| Circle::new(p, 3, c.filled())))
                        .map(|_| ()),
                    SeriesKind::Steps => {
                        let mut step = Vec::with_capacity(pts.len() * 2);
                        for w in pts.windows(2) {
                            step.push((w[0].0, w[0].1));
                            step.push((w[1].0, w[0].1));
                        }
                        chart
                            .draw_series(LineSeries::new(step, c.mix(0.8).stroke_width(1)))
                            .map(|_| ())
                    }
                }
                .map_err(|e| err(t, e))?;
            }
            for (x, _) in &self.markers {
                chart
                    .draw_series(DashedLineSeries::new(
                        vec![(*x, y0), (*x, y1)],
                        4,
                        4,
                        BLACK.stroke_width(1),
                    ))
                    .map_err(|e| err(t, e))?;
            }
            if let Some(side) = side {
                draw_legend(&side, &legend).map_err(|e| err(t, e))?;
            }
            root.present().map_err(|e| err(t, e))?;
        }
        Ok(buf)
    }
}

impl BarChart {
    /// Render as an SVG document (the tests' default style).
    #[cfg(test)]
    fn to_svg(&self, width: u32, height: u32) -> Result<String, ChartError> {
        self.to_svg_styled(width, height, &Style::default())
    }

    /// Render as an SVG document with a [`Style`].
    pub(crate) fn to_svg_styled(
        &self,
        width: u32,
        height: u32,
        style: &Style,
    ) -> Result<String, ChartError> {
        let t = &self.title;
        let n = self.categories.len();
        if n == 0 || self.groups.is_empty() {
            return Err(err(t, "no categories or groups"));
        }
        if let Some(g) = self.groups.iter().find(|g| g.values.len() != n) {
            return Err(err(
                t,
                format!(
                    "group `{}` has {} values for {n} categories",
                    g.label,
                    g.values.len()
                ),
            ));
        }
        let top = self
            .groups
            .iter()
            .flat_map(|g| {
                g.values
                    .iter()
                    .copied()
                    .chain(g.intervals.iter().flatten().map(|iv| iv.1))
            })
            .filter(|v| v.is_finite())
            .fold(0.0f64, f64::max);
        let (_, y1) = padded(0.0, top, true);
        let k = self.groups.len() as f64;
        let width_per = 0.8 / k;
        let mut legend: Vec<(String, Glyph)> = self
            .groups
            .iter()
            .enumerate()
            .map(|(i, g)| (g.label.clone(), Glyph::Bar(color(i))))
            .collect();
        if self.groups.iter().any(|g| g.intervals.is_some()) {
            legend.push(("95% interval".into(), Glyph::Line(BLACK)));
        }
        let mut buf = String::new();
        {
            let root = SVGBackend::with_string(&mut buf, (width, height)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| err(t, e))?;
            let (plot, side) = layout(&root, width, height, &legend, style.note.as_deref());
            let cats = self.categories.clone();
            let mut chart = ChartBuilder::on(&plot)
                .caption(t, ("sans-serif", 18))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(64)
                .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), 0.0..y1)
                .map_err(|e| err(t, e))?;
            let yp = style.y_percent;
            chart
                .configure_mesh()
                .disable_x_mesh()
                .x_labels(n)
                .x_label_formatter(&|x| {
                    let i = x.round();
                    if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < cats.len() {
                        cats[i as usize].clone()
                    } else {
                        String::new()
                    }
                })
                .y_label_formatter(&|v| tick_label(*v, y1, yp))
                .y_desc(self.y_label.as_str())
                .draw()
                .map_err(|e| err(t, e))?;
            for (gi, g) in self.groups.iter().enumerate() {
                let c = color(gi);
                let offset = -0.4 + width_per * gi as f64;
                chart
                    .draw_series(g.values.iter().enumerate().map(|(i, &v)| {
                        let x = i as f64 + offset;
                        Rectangle::new(
                            [(x, 0.0), (x + width_per * 0.92, v.max(0.0))],
                            c.mix(0.75).filled(),
                        )
                    }))
                    .map_err(|e| err(t, e))?;
                if let Some(iv) = &g.intervals {
                    chart
                        .draw_series(iv.iter().enumerate().map(|(i, &(lo, hi))| {
                            let x = i as f64 + offset + width_per * 0.46;
                            ErrorBar::new_vertical(
                                x,
                                lo.max(0.0),
                                (lo.max(0.0) + hi) / 2.0,
                                hi,
                                BLACK.stroke_width(1),
                                6,
                            )
                        }))
                        .map_err(|e| err(t, e))?;
                }
            }
            if let Some(side) = side {
                draw_legend(&side, &legend).map_err(|e| err(t, e))?;
            }
            root.present().map_err(|e| err(t, e))?;
        }
        Ok(buf)
    }
}

/// Whether an SVG drawn here shows `text` as one of its text elements (tests and the report use it).
pub fn svg_has_text(svg: &str, text: &str) -> bool {
    svg.contains(&format!(">\n{text}\n</text>"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_chart_draws_every_series_and_marker() {
        let c = LineChart {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            series: vec![
                Series::new("a", SeriesKind::Line, vec![(0.0, 0.0), (1.0, 1.0)], 0),
                Series::new(
                    "b",
                    SeriesKind::Steps,
                    vec![(0.0, 0.5), (0.5, 0.2), (1.0, 0.0)],
                    1,
                ),
            ],
            markers: vec![(0.3, "baseline".into())],
            ..Default::default()
        };
        let svg = c.to_svg(400, 300).unwrap();
        assert!(svg.starts_with("<svg"));
        for label in ["a", "b", "baseline"] {
            assert!(svg_has_text(&svg, label), "legend {label} missing");
        }
        let empty = LineChart {
            title: "e".into(),
            ..Default::default()
        };
        assert!(empty.to_svg(100, 100).is_err());
    }

    #[test]
    fn ticks_read_as_numbers_and_percent() {
        assert_eq!(tick_label(20000.0, 60000.0, false), "20,000");
        assert_eq!(tick_label(0.05, 0.2, true), "5%");
        assert_eq!(tick_label(0.045, 0.03, true), "4.5%");
        assert_eq!(tick_label(2.5, 3.0, false), "2.5");
        assert_eq!(tick_label(-0.0, 1.0, false), "0.0");
        // Ticks as plotters' mesh places them (at most 10 labels, steps of 1, 2 or 5 × 10^k)
        // read back distinct and within half a step of their value.
        let spans = [
            0.2f64, 0.03, 0.12, 0.5, 0.7, 1.0, 1.5, 2.5, 4.0, 6.0, 8.0, 60000.0,
        ];
        for (span, percent) in spans.iter().flat_map(|&s| [(s, false), (s, true)]) {
            let raw = span / 10.0;
            let mag = 10f64.powf(raw.log10().floor());
            let step = [1.0, 2.0, 5.0, 10.0]
                .iter()
                .map(|m| m * mag)
                .find(|s| *s >= raw)
                .unwrap();
            let labels: Vec<String> = (0..=(span / step).round() as usize)
                .map(|k| tick_label(k as f64 * step, span, percent))
                .collect();
            for (k, l) in labels.iter().enumerate() {
                let back: f64 = l.trim_end_matches('%').replace(',', "").parse().unwrap();
                let back = if percent { back / 100.0 } else { back };
                assert!(
                    (back - k as f64 * step).abs() <= 0.5 * step,
                    "{l} for {}",
                    k as f64 * step
                );
            }
            let distinct: std::collections::BTreeSet<&String> = labels.iter().collect();
            assert_eq!(distinct.len(), labels.len(), "{labels:?}");
        }
    }

    #[test]
    fn legends_sit_beside_the_plot_and_dashes_stay_dashed() {
        let c = LineChart {
            title: "t".into(),
            series: vec![
                Series::new("solid", SeriesKind::Line, vec![(0.0, 0.0), (10.0, 1.0)], 0),
                Series::new(
                    "dashed",
                    SeriesKind::Dashed,
                    vec![(0.0, 1.0), (10.0, 0.0)],
                    1,
                ),
            ],
            ..Default::default()
        };
        let svg = c.to_svg(600, 400).unwrap();
        // the legend's text lies right of the plot area (x beyond the plot's width)
        let x_of = |label: &str| -> f64 {
            let i = svg.find(&format!(">\n{label}\n</text>")).unwrap();
            let open = svg[..i].rfind("<text").unwrap();
            let tag = &svg[open..i];
            let x = tag.split("x=\"").nth(1).unwrap().split('"').next().unwrap();
            x.parse().unwrap()
        };
        let plot_right = 600.0 - legend_width(&["solid", "dashed"], 600) as f64;
        assert!(x_of("solid") > plot_right && x_of("dashed") > plot_right);
        // three short segments sample the dashed series, one the solid
        let red = "stroke=\"#D62728\"";
        assert!(svg.matches(red).count() > 3, "dashed legend sample missing");
        // a quiet tail is cut: pulse ends at 10 of 100
        let mut pts: Vec<(f64, f64)> = (0..=100).map(|i| (i as f64, 0.0)).collect();
        for p in pts.iter_mut().take(11) {
            p.1 = 5.0;
        }
        assert_eq!(
            quiet_end(&[Series::new("p", SeriesKind::Line, pts, 0)]),
            Some(11.0)
        );
    }

    #[test]
    fn bar_chart_checks_group_lengths() {
        let mut c = BarChart {
            title: "ais".into(),
            y_label: "share".into(),
            categories: vec!["3".into(), "4".into()],
            groups: vec![BarGroup {
                label: "field".into(),
                values: vec![0.03, 0.01],
                intervals: Some(vec![(0.02, 0.04), (0.0, 0.02)]),
            }],
        };
        assert!(svg_has_text(&c.to_svg(400, 300).unwrap(), "field"));
        c.groups[0].values.pop();
        assert!(c.to_svg(400, 300).is_err());
    }
}
