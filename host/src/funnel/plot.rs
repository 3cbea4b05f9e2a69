//! `funnel.png` / `funnel.svg` in the style of the paper's Fig. 5 (right): the polynomial
//! dynamics, the approximated constraints, the certified region, the true ROA's outline and
//! the fixed-centre ellipse of the naive method (Algorithm 1's level set) for comparison.
//!
//! Rendering only; the generic parts and the atomic writer are [`crate::plot`]'s.

use std::path::Path;

use perch_shared::model::RAD_PER_DEG;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::pipeline::FunnelOutcome;
use crate::plot::{
    Chart, Picture, PlotError, TRUE_ROA_GREEN, constraint_colour, draw_legend, flow_arrows,
    write_picture, zero_contour,
};
use crate::truth::plot::{draw_robust_roa, phase_chart, success_runs, view_box};

/// The picture's axes: (q_A (deg), q̇_A (deg/s)) ranges.
type View = ((f64, f64), (f64, f64));

/// z of a plotted point (deg, deg/s); `None` where the coordinates cannot take it (beyond the
/// straight leg), so contours and arrows stop there.
fn plotted_z(o: &FunnelOutcome, q: f64, r: f64) -> Option<[f64; 2]> {
    let z = o.scaling.to_z(&[q * RAD_PER_DEG, r * RAD_PER_DEG]);
    z.iter().all(|v| v.is_finite()).then_some(z)
}

/// The title: the certified area, the airframe's mass and the coverage of the (robust) true
/// ROA.
fn caption(o: &FunnelOutcome) -> String {
    let summary = o.funnel.data().summary;
    format!(
        "Certified (F ∪ basin), m_A = {:.3} kg{}: {:.0} deg²/s, {:.0} % of the {}true ROA",
        o.truth.airframe.mass_kg,
        if o.robust.is_some() {
            " (box centre)"
        } else {
            ""
        },
        summary.certified_area_deg2_s,
        100.0 * summary.coverage.unwrap_or(0.0),
        if o.robust.is_some() { "robust " } else { "" }
    )
}

/// The true ROA, lightly, (a robust funnel's robust true ROA beside it) and the polynomial
/// vector field's arrows.
fn draw_truth_and_flow<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    o: &FunnelOutcome,
    (x, y): View,
) -> Result<(), PlotError> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::new("funnel picture", e);
    let light = TRUE_ROA_GREEN.mix(0.15);
    chart
        .draw_series(
            success_runs(&o.truth)
                .into_iter()
                .map(|r| Rectangle::new(r, light.filled())),
        )
        .map_err(err)?
        .label(format!("true ROA: {:.0} deg²/s", o.truth.area_deg2_per_s))
        .legend(move |(a, b)| Rectangle::new([(a, b - 6), (a + 18, b + 6)], light.filled()));
    if let Some(r) = &o.robust {
        draw_robust_roa(chart, &r.truth, true)?;
    }
    let s = &o.scaling;
    let arrows = flow_arrows((x, y), &|q, r| {
        let z = plotted_z(o, q, r)?;
        let zd = [o.dynamics[0].eval(&z), o.dynamics[1].eval(&z)];
        let xd = s.z_field_to_x(&[q * RAD_PER_DEG, r * RAD_PER_DEG], &zd)?;
        Some((xd[0] / RAD_PER_DEG, xd[1] / RAD_PER_DEG))
    });
    chart.draw_series(arrows).map_err(err)?;
    Ok(())
}

/// The certified set on a fine grid, as vertical runs: the proved funnel F, the proved
/// basin, and the true ROA that neither certifies.
fn draw_certified<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    o: &FunnelOutcome,
    (x, y): View,
) -> Result<(), PlotError> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::new("funnel picture", e);
    let summary = o.funnel.data().summary;
    let grid = ((x, y), (360usize, 360usize));
    let f_runs = runs_where(grid, &|q, r| {
        o.funnel.inside_funnel([q * RAD_PER_DEG, r * RAD_PER_DEG])
    });
    let green = RGBColor(40, 150, 60).mix(0.55);
    chart
        .draw_series(
            f_runs
                .into_iter()
                .map(|r| Rectangle::new(r, green.filled())),
        )
        .map_err(err)?
        .label(format!(
            "proved {}F: {:.0} deg²/s",
            if o.core.is_some() {
                "quadratic core "
            } else {
                "funnel "
            },
            summary.funnel_area_deg2_s
        ))
        .legend(move |(a, b)| Rectangle::new([(a, b - 6), (a + 18, b + 6)], green.filled()));
    if o.funnel.data().basin.is_empty() {
        return Ok(());
    }
    let basin_runs = runs_where(grid, &|q, r| {
        o.funnel.evaluate([q * RAD_PER_DEG, r * RAD_PER_DEG]).part()
            == perch_shared::funnel::Part::Basin
    });
    let blue = RGBColor(40, 90, 200).mix(0.45);
    chart
        .draw_series(
            basin_runs
                .into_iter()
                .map(|r| Rectangle::new(r, blue.filled())),
        )
        .map_err(err)?
        .label(format!(
            "proved basin (reaches F): F ∪ basin {:.0} deg²/s",
            summary.certified_area_deg2_s
        ))
        .legend(move |(a, b)| Rectangle::new([(a, b - 6), (a + 18, b + 6)], blue.filled()));
    let truth = crate::basin::TruthLookup::new(&o.truth);
    let missed = runs_where(grid, &|q, r| {
        truth.label(q, r) == Some(crate::truth::CellLabel::Success)
            && !o.funnel.inside([q * RAD_PER_DEG, r * RAD_PER_DEG])
    });
    let orange = RGBColor(230, 140, 30).mix(0.55);
    chart
        .draw_series(
            missed
                .into_iter()
                .map(|r| Rectangle::new(r, orange.filled())),
        )
        .map_err(err)?
        .label("true ROA not certified")
        .legend(move |(a, b)| Rectangle::new([(a, b - 6), (a + 18, b + 6)], orange.filled()));
    Ok(())
}

/// The proved funnel's V = level line (green), and the approximated barriers' zero sets,
/// each named where its contour's middle segment starts.
fn draw_level_and_barriers<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    o: &FunnelOutcome,
    (x, y): View,
) -> Result<(), PlotError> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::new("funnel picture", e);
    let v = o.funnel.data().v.clone();
    let proved_level = o.funnel.data().level;
    let level_fn = |q: f64, r: f64| {
        let z = plotted_z(o, q, r)?;
        Some(v.eval(z[0], z[1]) - proved_level)
    };
    let dark = RGBColor(20, 110, 40);
    chart
        .draw_series(
            zero_contour(&level_fn, x, y, 240)
                .into_iter()
                .map(move |sg| PathElement::new(sg.to_vec(), dark.stroke_width(2))),
        )
        .map_err(err)?
        .label(format!("V = {proved_level:.4} (proved level)"))
        .legend(move |(a, b)| PathElement::new(vec![(a, b), (a + 18, b)], dark.stroke_width(2)));
    for b in &o.barriers {
        let f = |q: f64, r: f64| Some(b.poly.eval(&plotted_z(o, q, r)?));
        let colour = constraint_colour(b.constraint);
        let segments = zero_contour(&f, x, y, 240);
        if segments.is_empty() {
            continue;
        }
        let at = segments[segments.len() / 2][0];
        chart
            .draw_series(
                segments
                    .into_iter()
                    .map(move |sg| PathElement::new(sg.to_vec(), colour.stroke_width(2))),
            )
            .map_err(err)?
            .label(format!(
                "B_{} = 0{}",
                b.constraint.label(),
                if b.exact { " (exact)" } else { "" }
            ))
            .legend(move |(a, bb)| {
                PathElement::new(vec![(a, bb), (a + 18, bb)], colour.stroke_width(2))
            });
        chart
            .draw_series(std::iter::once(Text::new(
                b.constraint.label().to_string(),
                at,
                ("sans-serif", 15).into_font().color(&colour),
            )))
            .map_err(err)?;
    }
    Ok(())
}

/// The naive method: Algorithm 1's fixed-centre ellipse V₀ = 1, limited by the barriers; and
/// the equilibrium.
fn draw_naive_and_equilibrium<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    o: &FunnelOutcome,
    (x, y): View,
) -> Result<(), PlotError> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::new("funnel picture", e);
    // A quadratic core ran no Algorithm 1: there is no naive ellipse to compare with.
    if o.core.is_none() {
        let v0 = o.algorithm.initial.v.clone();
        let naive = |q: f64, r: f64| Some(v0.eval(&plotted_z(o, q, r)?) - 1.0);
        let blue = RGBColor(0, 0, 0);
        chart
            .draw_series(
                zero_contour(&naive, x, y, 240)
                    .into_iter()
                    .map(move |sg| PathElement::new(sg.to_vec(), blue.stroke_width(2))),
            )
            .map_err(err)?
            .label("fixed-centre ellipse (Algorithm 1)")
            .legend(move |(a, b)| {
                PathElement::new(vec![(a, b), (a + 18, b)], blue.stroke_width(2))
            });
    }
    let eq = (o.truth.equilibrium.q_a_rad / RAD_PER_DEG, 0.0);
    chart
        .draw_series(std::iter::once(Circle::new(eq, 5, RED.filled())))
        .map_err(err)?;
    Ok(())
}

/// The picture, layer by layer from the back: the true ROA and the flow, the certified
/// set, the level line and the barriers, the naive ellipse and the equilibrium; the legend.
fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    o: &FunnelOutcome,
) -> Result<(), PlotError> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::new("funnel picture", e);
    root.fill(&WHITE).map_err(err)?;
    let view = view_box(&o.truth);
    let mut chart = phase_chart(&root, &caption(o), 22, view, "funnel picture")?;
    draw_truth_and_flow(&mut chart, o, view)?;
    draw_certified(&mut chart, o, view)?;
    draw_level_and_barriers(&mut chart, o, view)?;
    draw_naive_and_equilibrium(&mut chart, o, view)?;
    draw_legend(&mut chart, "funnel picture")?;
    root.present().map_err(err)?;
    Ok(())
}

struct FunnelPicture<'a>(&'a FunnelOutcome);

impl Picture for FunnelPicture<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        draw(root, self.0)
    }
}

/// Writes `funnel.png` and `funnel.svg`, both atomically.
pub fn write_pictures(o: &FunnelOutcome, png: &Path, svg: &Path) -> Result<(), PlotError> {
    write_picture(&FunnelPicture(o), png, svg)
}

/// The points of an `n × m` grid over `(x, y)` where `inside(q °, q̇ °/s)` holds, as vertical
/// runs of cells.
type Grid = (((f64, f64), (f64, f64)), (usize, usize));

fn runs_where(((x, y), (n, m)): Grid, inside: &dyn Fn(f64, f64) -> bool) -> Vec<[(f64, f64); 2]> {
    let (dq, dr) = ((x.1 - x.0) / n as f64, (y.1 - y.0) / m as f64);
    let mut runs = Vec::new();
    for i in 0..n {
        let q = x.0 + (i as f64 + 0.5) * dq;
        let mut start: Option<usize> = None;
        for j in 0..=m {
            let hit = j < m && inside(q, y.0 + (j as f64 + 0.5) * dr);
            match (hit, start) {
                (true, None) => start = Some(j),
                (false, Some(j0)) => {
                    runs.push([
                        (q - 0.5 * dq, y.0 + j0 as f64 * dr),
                        (q + 0.5 * dq, y.0 + j as f64 * dr),
                    ]);
                    start = None;
                }
                _ => {}
            }
        }
    }
    runs
}
