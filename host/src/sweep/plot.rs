//! The sweep picture (`sweep.png`, `sweep.svg`): heat maps of the true area, the certified
//! area and the coverage for two varied keys; curves of both areas for one; a small-multiples
//! panel (both areas against each key) for more. Failed designs are marked with a cross.
//!
//! A log-spaced axis is drawn in log10 of its values, labelled in the values themselves.
//! Draws only: the rows come from the sweep's tables; written through the one picture writer.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::rows::Row;
use super::spec::{Plan, SweepSpec};
use crate::plot::{Picture, PlotError, TRUE_ROA_GREEN, write_picture};

/// Writes `sweep.png` and `sweep.svg` of `rows` into `dir`.
pub fn write_sweep_picture(spec: &SweepSpec, rows: &[Row], dir: &Path) -> Result<(), PlotError> {
    write_picture(
        &SweepPicture { spec, rows },
        &dir.join("sweep.png"),
        &dir.join("sweep.svg"),
    )
}

struct SweepPicture<'a> {
    spec: &'a SweepSpec,
    rows: &'a [Row],
}

/// One axis of the picture: its key, whether it is drawn in log10, its grid values if any.
struct PlotAxis {
    key: String,
    log: bool,
    grid: Option<Vec<f64>>,
}

impl PlotAxis {
    fn to_plot(&self, v: f64) -> f64 {
        if self.log { v.log10() } else { v }
    }

    fn label(&self, p: f64) -> String {
        let v = if self.log { 10f64.powf(p) } else { p };
        format!("{v:.2e}")
    }

    /// The plotted range, padded by half a grid step (or 5 %). With no finite value (a shard
    /// with no design, a failed row without its parameter) it is the grid's, or [0, 1]: never
    /// the empty (+inf, −inf) a chart's ticks would loop over.
    fn range(&self, values: &[f64]) -> (f64, f64) {
        let mut ps: Vec<f64> = values
            .iter()
            .map(|&v| self.to_plot(v))
            .filter(|p| p.is_finite())
            .collect();
        if ps.is_empty() {
            ps = self
                .grid
                .iter()
                .flatten()
                .map(|&v| self.to_plot(v))
                .filter(|p| p.is_finite())
                .collect();
        }
        if ps.is_empty() {
            ps = vec![0.0, 1.0];
        }
        let (lo, hi) = ps
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &p| {
                (a.min(p), b.max(p))
            });
        let pad = match &self.grid {
            Some(g) if g.len() > 1 => 0.5 * (hi - lo) / (g.len() - 1) as f64,
            _ => 0.05 * (hi - lo),
        };
        if hi > lo {
            (lo - pad, hi + pad)
        } else {
            (lo - 1.0, hi + 1.0)
        }
    }

    /// The plotted cell of a grid value: midway to each neighbour.
    fn cell(&self, v: f64) -> (f64, f64) {
        let p = self.to_plot(v);
        let Some(g) = &self.grid else {
            return (p, p);
        };
        let ps: Vec<f64> = g.iter().map(|&x| self.to_plot(x)).collect();
        let step = if ps.len() > 1 { ps[1] - ps[0] } else { 1.0 };
        let i = ps
            .iter()
            .position(|&x| (x - p).abs() <= 1e-9 * (1.0 + x.abs()))
            .unwrap_or(0);
        let left = if i > 0 {
            0.5 * (ps[i - 1] + p)
        } else {
            p - 0.5 * step
        };
        let right = if i + 1 < ps.len() {
            0.5 * (ps[i + 1] + p)
        } else {
            p + 0.5 * step
        };
        (left, right)
    }
}

fn axes(spec: &SweepSpec) -> Vec<PlotAxis> {
    match &spec.plan {
        Plan::Grid(axes) => axes
            .iter()
            .map(|a| PlotAxis {
                key: a.key.clone(),
                log: a.log,
                grid: Some(a.values()),
            })
            .collect(),
        _ => spec
            .keys()
            .into_iter()
            .map(|key| PlotAxis {
                key,
                log: false,
                grid: None,
            })
            .collect(),
    }
}

/// A viridis-like colour for t in [0, 1].
fn colour(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |p: f64, q: f64| (p + (q - p) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

type Metric = fn(&Row) -> Option<f64>;

const METRICS: [(&str, Metric); 4] = [
    ("true area (deg²/s)", |r| r.true_area_deg2_s),
    ("certified F ∪ basin (deg²/s)", |r| {
        r.certified_area_deg2_s
    }),
    ("coverage of F ∪ basin (%)", |r| {
        r.coverage.map(|c| 100.0 * c)
    }),
    ("proved funnel F alone (deg²/s)", |r| r.funnel_area_deg2_s),
];

/// The base airframe's value of a key, in its unit.
fn base_value(spec: &SweepSpec, key: &str) -> f64 {
    perch_shared::model::AirframeField::by_key(key).map_or(f64::NAN, |f| f.user_value(&spec.base))
}

fn value_of(row: &Row, key: &str) -> f64 {
    row.params.get(key).copied().unwrap_or(f64::NAN)
}

impl Picture for SweepPicture<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let err = |e| PlotError::new("sweep.png", e);
        root.fill(&WHITE).map_err(err)?;
        let axes = axes(self.spec);
        match axes.as_slice() {
            [a] => self.curves(&root, a),
            [a, b] => self.heat_maps(&root, a, b),
            many => self.small_multiples(&root, many),
        }?;
        root.present().map_err(err)
    }
}

impl SweepPicture<'_> {
    fn heat_maps<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        a: &PlotAxis,
        b: &PlotAxis,
    ) -> Result<(), PlotError> {
        let err = |e| PlotError::new("sweep.png", e);
        let xs: Vec<f64> = self.rows.iter().map(|r| value_of(r, &a.key)).collect();
        let ys: Vec<f64> = self.rows.iter().map(|r| value_of(r, &b.key)).collect();
        let (xr, yr) = (a.range(&xs), b.range(&ys));
        // The four maps, and the legend in a column beside them.
        let (maps, side) = root.split_horizontally(root.dim_in_pixel().0 * 18 / 25);
        let panels = maps.split_evenly((2, 2));
        for (panel, (name, metric)) in panels.iter().zip(METRICS) {
            let vals: Vec<f64> = self.rows.iter().filter_map(metric).collect();
            let (lo, hi) = vals
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
                    (l.min(v), h.max(v))
                });
            let mut chart = ChartBuilder::on(panel)
                .caption(format!("{name}: {lo:.0} to {hi:.0}"), ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(34)
                .y_label_area_size(64)
                .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
                .map_err(err)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(a.key.as_str())
                .y_desc(b.key.as_str())
                .x_labels(5)
                .y_labels(5)
                .x_label_formatter(&|v| a.label(*v))
                .y_label_formatter(&|v| b.label(*v))
                .label_style(("sans-serif", 11))
                .axis_desc_style(("sans-serif", 13))
                .draw()
                .map_err(err)?;
            let span = if hi > lo { hi - lo } else { 1.0 };
            for r in self.rows {
                let (x, y) = (value_of(r, &a.key), value_of(r, &b.key));
                let ((x0, x1), (y0, y1)) = (a.cell(x), b.cell(y));
                let (px, py) = (a.to_plot(x), b.to_plot(y));
                match metric(r) {
                    Some(v) if a.grid.is_some() && b.grid.is_some() => chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(x0, y0), (x1, y1)],
                            colour((v - lo) / span).filled(),
                        )))
                        .map(|_| ())
                        .map_err(err)?,
                    Some(v) => chart
                        .draw_series(std::iter::once(Circle::new(
                            (px, py),
                            6,
                            colour((v - lo) / span).filled(),
                        )))
                        .map(|_| ())
                        .map_err(err)?,
                    None => chart
                        .draw_series(std::iter::once(Cross::new(
                            (px, py),
                            5,
                            RED.stroke_width(2),
                        )))
                        .map(|_| ())
                        .map_err(err)?,
                }
            }
            // The base airframe, if inside the plotted box.
            let base = (base_value(self.spec, &a.key), base_value(self.spec, &b.key));
            let at = (a.to_plot(base.0), b.to_plot(base.1));
            if (xr.0..=xr.1).contains(&at.0) && (yr.0..=yr.1).contains(&at.1) {
                chart
                    .draw_series(std::iter::once(
                        EmptyElement::at(at)
                            + PathElement::new(vec![(-7, 0), (7, 0)], WHITE.stroke_width(2))
                            + PathElement::new(vec![(0, -7), (0, 7)], WHITE.stroke_width(2)),
                    ))
                    .map_err(err)?;
            }
            // The best design of this metric, ringed.
            if let Some(best) = self
                .rows
                .iter()
                .filter(|r| metric(r).is_some())
                .max_by(|p, q| {
                    metric(p)
                        .unwrap_or(0.0)
                        .total_cmp(&metric(q).unwrap_or(0.0))
                })
            {
                let at = (
                    a.to_plot(value_of(best, &a.key)),
                    b.to_plot(value_of(best, &b.key)),
                );
                chart
                    .draw_series(std::iter::once(Circle::new(at, 7, WHITE.stroke_width(2))))
                    .map_err(err)?;
            }
        }
        self.legend(&side)
    }

    /// The column beside the maps: the colour scale, the markers and the best designs.
    fn legend<DB: DrawingBackend>(&self, panel: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let err = |e| PlotError::new("sweep.png", e);
        let (w, _) = panel.dim_in_pixel();
        let font = ("sans-serif", 15).into_font();
        let x0 = 12i32;
        let bar = (w as i32 - 2 * x0).max(50);
        for k in 0..bar {
            let c = colour(k as f64 / bar as f64);
            panel
                .draw(&Rectangle::new(
                    [(x0 + k, 40), (x0 + k + 1, 64)],
                    c.filled(),
                ))
                .map_err(err)?;
        }
        for (text, y) in [
            ("low  ←  colour  →  high", 72),
            ("(each panel's own range)", 92),
        ] {
            panel
                .draw(&Text::new(text, (x0, y), font.clone()))
                .map_err(err)?;
        }
        panel
            .draw(&Cross::new((x0 + 6, 132), 5, RED.stroke_width(2)))
            .map_err(err)?;
        panel
            .draw(&Circle::new((x0 + 6, 162), 7, BLACK.stroke_width(2)))
            .map_err(err)?;
        for (text, y) in [
            ("failed design (no funnel)", 124),
            ("best of the panel (white ring)", 154),
        ] {
            panel
                .draw(&Text::new(text, (x0 + 20, y), font.clone()))
                .map_err(err)?;
        }
        let failed = self.rows.iter().filter(|r| r.failed_in.is_some()).count();
        let mut y = 196;
        let mut lines = vec![
            format!("{} designs, {failed} failed", self.rows.len()),
            "+ the base airframe".to_string(),
            "   (Table I unless --set)".to_string(),
        ];
        lines.extend(best_lines(self.rows, "largest certified", |r| {
            r.certified_area_deg2_s
        }));
        lines.extend(best_lines(self.rows, "largest true", |r| {
            r.true_area_deg2_s
        }));
        for line in lines {
            panel
                .draw(&Text::new(line, (x0, y), font.clone()))
                .map_err(err)?;
            y += 24;
        }
        Ok(())
    }

    fn curves<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        a: &PlotAxis,
    ) -> Result<(), PlotError> {
        self.against(root, a, true)
    }

    fn small_multiples<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        axes: &[PlotAxis],
    ) -> Result<(), PlotError> {
        let n = axes.len().min(6);
        let cols = if n <= 4 { 2 } else { 3 };
        let panels = root.split_evenly((n.div_ceil(cols), cols));
        for (panel, a) in panels.iter().zip(axes) {
            self.against(panel, a, false)?;
        }
        Ok(())
    }

    /// Both areas against one key: lines through the designs in order of the key (`lines`)
    /// or points.
    fn against<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        a: &PlotAxis,
        lines: bool,
    ) -> Result<(), PlotError> {
        let err = |e| PlotError::new("sweep.png", e);
        let mut rows: Vec<&Row> = self.rows.iter().collect();
        rows.sort_by(|p, q| value_of(p, &a.key).total_cmp(&value_of(q, &a.key)));
        let xs: Vec<f64> = rows.iter().map(|r| value_of(r, &a.key)).collect();
        let xr = a.range(&xs);
        let top = rows
            .iter()
            .filter_map(|r| r.true_area_deg2_s.or(r.certified_area_deg2_s))
            .fold(1.0f64, f64::max);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("areas against {}", a.key), ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(xr.0..xr.1, 0.0..1.1 * top)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(a.key.as_str())
            .y_desc("area (deg²/s)")
            .x_labels(6)
            .x_label_formatter(&|v| a.label(*v))
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(err)?;
        let blue = RGBColor(30, 90, 200);
        for (name, metric, c) in [
            ("true area", METRICS[0].1, TRUE_ROA_GREEN),
            ("certified F ∪ basin", METRICS[1].1, blue),
            ("F alone", METRICS[3].1, RGBColor(140, 140, 140)),
        ] {
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .filter_map(|r| metric(r).map(|v| (a.to_plot(value_of(r, &a.key)), v)))
                .collect();
            if lines {
                chart
                    .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                    .map_err(err)?;
            }
            chart
                .draw_series(pts.into_iter().map(|p| Circle::new(p, 3, c.filled())))
                .map_err(err)?
                .label(name)
                .legend(move |(x, y)| Circle::new((x + 9, y), 4, c.filled()));
        }
        let failed: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.failed_in.is_some())
            .map(|r| (a.to_plot(value_of(r, &a.key)), 0.0))
            .collect();
        chart
            .draw_series(
                failed
                    .into_iter()
                    .map(|p| Cross::new(p, 5, RED.stroke_width(2))),
            )
            .map_err(err)?
            .label("failed design")
            .legend(|(x, y)| Cross::new((x + 9, y), 4, RED.stroke_width(2)));
        crate::plot::draw_legend(&mut chart, "sweep.png")
    }
}

/// The best design of a metric, as legend lines: the value, then one line per key.
fn best_lines(rows: &[Row], what: &str, metric: Metric) -> Vec<String> {
    rows.iter()
        .filter_map(|r| metric(r).map(|v| (v, r)))
        .max_by(|p, q| p.0.total_cmp(&q.0))
        .map_or(vec![format!("{what}: none")], |(v, r)| {
            let mut lines = vec![format!("{what}: {v:.0} deg²/s at")];
            lines.extend(r.params.iter().map(|(k, x)| format!("  {k} = {x:.3e}")));
            lines
        })
}
