//! The phase portrait of the true ROA in the style of the paper's Fig. 5 (left): vector
//! field, every constraint boundary labelled, the ROA shaded with its area in the legend,
//! the equilibrium and the backward trajectory from (90°, 0). With uncertain parameters the
//! robust true ROA is drawn over it ([`draw_robust_roa`], which the funnel picture uses too).
//!
//! Rendering only; it computes nothing the truth does not already hold except the constraint
//! contours, which it samples from the model. What every picture shares (font, writer,
//! colours, contours, arrows) is [`crate::plot`]'s; the files are written atomically there.

use std::path::Path;

use perch_shared::model::{self, Airframe, Constraint, Margins, RAD_PER_DEG};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::robust::RobustTruth;
use super::{CellLabel, Painted, Truth};
use crate::plot::{
    Chart, Picture, PlotError, TRUE_ROA_GREEN, constraint_colour, draw_legend, flow_arrows,
    write_picture, zero_contour,
};

/// The zero contour of one constraint's margin over a box in (deg, deg/s).
pub fn constraint_contour(
    af: &Airframe,
    c: Constraint,
    x: (f64, f64),
    y: (f64, f64),
) -> Vec<[(f64, f64); 2]> {
    if c == Constraint::Nose {
        // q_A = 90° while q̇_A ≤ 0.
        return vec![[(90.0, y.0), (90.0, y.1.min(0.0))]];
    }
    let f = |q: f64, r: f64| {
        Margins::at(af, q * RAD_PER_DEG, r * RAD_PER_DEG)
            .ok()
            .map(|m| m.get(c))
    };
    zero_contour(&f, x, y, 240)
}

/// Vertical runs of successful cells at the finest resolution, as rectangles (deg, deg/s).
pub(crate) fn success_runs(truth: &Truth) -> Vec<[(f64, f64); 2]> {
    let p = Painted::new(&truth.cells, truth.grid.base_cells, truth.grid.levels);
    let (dq, dr) = truth.grid.finest_cell;
    let (q0, r0) = (truth.grid.q_a_deg.0, truth.grid.q_a_dot_deg_s.0);
    let mut rects = Vec::new();
    for i in 0..p.n as i64 {
        let mut j = 0i64;
        while j < p.n as i64 {
            if p.get(i, j) == Some(CellLabel::Success) {
                let start = j;
                while p.get(i, j) == Some(CellLabel::Success) {
                    j += 1;
                }
                let x = q0 + i as f64 * dq;
                rects.push([(x, r0 + start as f64 * dr), (x + dq, r0 + j as f64 * dr)]);
            } else {
                j += 1;
            }
        }
    }
    rects
}

/// Fills the successful cells of `truth`, with a legend entry when `label` is given.
fn shade_success<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    truth: &Truth,
    colour: RGBAColor,
    label: Option<String>,
) -> Result<(), PlotError> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::new("true ROA", e);
    let series = chart
        .draw_series(
            success_runs(truth)
                .into_iter()
                .map(|r| Rectangle::new(r, colour.filled())),
        )
        .map_err(err)?;
    if let Some(label) = label {
        series
            .label(label)
            .legend(move |(a, b)| Rectangle::new([(a, b - 6), (a + 18, b + 6)], colour.filled()));
    }
    Ok(())
}

/// The plot box: the pitch range and the pitch-rate extent of the ROA with a margin.
pub fn view_box(truth: &Truth) -> ((f64, f64), (f64, f64)) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for c in truth.cells.iter().filter(|c| c.label == CellLabel::Success) {
        let (_, r) = truth.grid.centre(c.level, c.i, c.j);
        lo = lo.min(r);
        hi = hi.max(r);
    }
    let pad = 0.25 * (hi - lo).max(10.0);
    let y = (
        (lo - pad).max(truth.grid.q_a_dot_deg_s.0),
        (hi + pad).min(truth.grid.q_a_dot_deg_s.1),
    );
    ((truth.grid.q_a_deg.0 - 1.0, truth.grid.q_a_deg.1 + 0.5), y)
}

/// Draws the layers of the true ROA onto a chart: the shaded ROA, the vector field, the
/// constraint boundaries (labelled), the backward trajectory and the equilibrium.
pub fn draw_truth_layers<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    truth: &Truth,
    view: ((f64, f64), (f64, f64)),
    shade_roa: bool,
) -> Result<(), PlotError> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::new("phase portrait", e);
    let (x, y) = view;
    let af = &truth.airframe;
    if shade_roa {
        let label = format!("true ROA: {:.0} deg²/s", truth.area_deg2_per_s);
        shade_success(chart, truth, TRUE_ROA_GREEN.mix(0.45), Some(label))?;
    }
    // Vector field: short arrows of the flow direction, scaled to the picture.
    let arrows = flow_arrows(view, &|q, r| {
        let f = model::vector_field(af, &[q * RAD_PER_DEG, r * RAD_PER_DEG]).ok()?;
        Some((f[0] / RAD_PER_DEG, f[1] / RAD_PER_DEG))
    });
    chart.draw_series(arrows).map_err(err)?;
    for c in Constraint::ALL {
        let segments = constraint_contour(af, c, x, y);
        if segments.is_empty() {
            continue;
        }
        let colour = constraint_colour(c);
        let label = segments[segments.len() / 2][0];
        chart
            .draw_series(
                segments
                    .into_iter()
                    .map(move |s| PathElement::new(s.to_vec(), colour.stroke_width(2))),
            )
            .map_err(err)?
            .label(format!("{} constraint", c.label()))
            .legend(move |(a, b)| {
                PathElement::new(vec![(a, b), (a + 18, b)], colour.stroke_width(2))
            });
        chart
            .draw_series(std::iter::once(Text::new(
                c.label().to_string(),
                label,
                ("sans-serif", 15).into_font().color(&colour),
            )))
            .map_err(err)?;
    }
    let back: Vec<(f64, f64)> = truth.backward.iter().map(|p| (p[0], p[1])).collect();
    chart
        .draw_series(std::iter::once(PathElement::new(
            back,
            BLACK.stroke_width(2),
        )))
        .map_err(err)?
        .label("backward trajectory from (90°, 0)")
        .legend(|(a, b)| PathElement::new(vec![(a, b), (a + 18, b)], BLACK.stroke_width(2)));
    let eq = (truth.equilibrium.q_a_rad / RAD_PER_DEG, 0.0);
    chart
        .draw_series(std::iter::once(Circle::new(eq, 5, RED.filled())))
        .map_err(err)?
        .label(format!("equilibrium ({:.2}°, 0)", eq.0))
        .legend(|(a, b)| Circle::new((a + 9, b), 5, RED.filled()));
    Ok(())
}

/// The colour of the robust true ROA (its outline; its fill, lighter).
pub const ROBUST_ROA_CYAN: RGBColor = RGBColor(0, 130, 160);

/// The outline of the successful cells at the finest resolution: every edge between a
/// successful cell and one that is not (or the grid's edge), as segments (deg, deg/s).
pub(crate) fn success_outline(truth: &Truth) -> Vec<[(f64, f64); 2]> {
    let p = Painted::new(&truth.cells, truth.grid.base_cells, truth.grid.levels);
    let (dq, dr) = truth.grid.finest_cell;
    let (q0, r0) = (truth.grid.q_a_deg.0, truth.grid.q_a_dot_deg_s.0);
    let inside = |i: i64, j: i64| p.get(i, j) == Some(CellLabel::Success);
    let at = |i: i64, j: i64| (q0 + i as f64 * dq, r0 + j as f64 * dr);
    let mut edges = Vec::new();
    for i in 0..p.n as i64 {
        for j in 0..p.n as i64 {
            if !inside(i, j) {
                continue;
            }
            if !inside(i - 1, j) {
                edges.push([at(i, j), at(i, j + 1)]);
            }
            if !inside(i + 1, j) {
                edges.push([at(i + 1, j), at(i + 1, j + 1)]);
            }
            if !inside(i, j - 1) {
                edges.push([at(i, j), at(i + 1, j)]);
            }
            if !inside(i, j + 1) {
                edges.push([at(i, j + 1), at(i + 1, j + 1)]);
            }
        }
    }
    edges
}

/// Draws the robust true ROA onto a chart drawn over the nominal one: its outline, and its
/// region lightly filled when `fill`, with one legend entry naming its area, the nominal area
/// and the number of parameter samples.
pub fn draw_robust_roa<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    robust: &RobustTruth,
    fill: bool,
) -> Result<(), PlotError> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::new("robust true ROA", e);
    let truth = robust.truth();
    if fill {
        shade_success(chart, truth, ROBUST_ROA_CYAN.mix(0.35), None)?;
    }
    let line = ROBUST_ROA_CYAN.stroke_width(3);
    chart
        .draw_series(
            success_outline(truth)
                .into_iter()
                .map(move |s| PathElement::new(s.to_vec(), line)),
        )
        .map_err(err)?
        .label(format!(
            "robust true ROA: {:.0} deg²/s ({:.0} % of nominal, {} parameter samples)",
            robust.area(),
            100.0 * robust.area() / robust.nominal_area_deg2_per_s.max(f64::MIN_POSITIVE),
            robust.samples.len()
        ))
        .legend(move |(a, b)| {
            Rectangle::new(
                [(a, b - 6), (a + 18, b + 6)],
                ROBUST_ROA_CYAN.stroke_width(3),
            )
        });
    Ok(())
}

/// A chart of the phase plane (q_A °, q̇_A °/s) over `view`, captioned, with its mesh and
/// axis labels drawn: the frame of the truth's and the funnel's pictures (`what` names the
/// picture in an error).
pub(crate) fn phase_chart<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
    caption: &str,
    caption_size: u32,
    view: ((f64, f64), (f64, f64)),
    what: &str,
) -> Result<
    ChartContext<
        'a,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    PlotError,
> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::new(what, e);
    let mut chart = ChartBuilder::on(root)
        .caption(caption, ("sans-serif", caption_size))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d(view.0.0..view.0.1, view.1.0..view.1.1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .x_desc("q_A (deg)")
        .y_desc("dq_A/dt (deg/s)")
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(err)?;
    Ok(chart)
}

fn draw_phase<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    truth: &Truth,
    robust: Option<&RobustTruth>,
) -> Result<(), PlotError> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::new("phase portrait", e);
    root.fill(&WHITE).map_err(err)?;
    let view = view_box(truth);
    let caption = match robust {
        None => format!(
            "True region of attraction, m_A = {:.3} kg",
            truth.airframe.mass_kg
        ),
        Some(r) => format!(
            "Robust true ROA over {} parameter samples, nominal m_A = {:.3} kg",
            r.samples.len(),
            truth.airframe.mass_kg
        ),
    };
    let mut chart = phase_chart(&root, &caption, 24, view, "phase portrait")?;
    match robust {
        None => draw_truth_layers(&mut chart, truth, view, true)?,
        Some(r) => {
            let label = format!("nominal true ROA: {:.0} deg²/s", truth.area_deg2_per_s);
            shade_success(&mut chart, truth, TRUE_ROA_GREEN.mix(0.45), Some(label))?;
            draw_truth_layers(&mut chart, truth, view, false)?;
            draw_robust_roa(&mut chart, r, true)?;
        }
    }
    draw_legend(&mut chart, "phase portrait")?;
    root.present().map_err(err)?;
    Ok(())
}

struct PhasePicture<'a>(&'a Truth, Option<&'a RobustTruth>);

impl Picture for PhasePicture<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        draw_phase(root, self.0, self.1)
    }
}

/// Writes `phase.png` and `phase.svg` for a truth.
pub fn write_phase(truth: &Truth, png: &Path, svg: &Path) -> Result<(), PlotError> {
    write_picture(&PhasePicture(truth, None), png, svg)
}

/// Writes `phase.png` and `phase.svg` for the nominal truth with the robust ROA over it.
pub fn write_phase_robust(
    nominal: &Truth,
    robust: &RobustTruth,
    png: &Path,
    svg: &Path,
) -> Result<(), PlotError> {
    write_picture(&PhasePicture(nominal, Some(robust)), png, svg)
}
