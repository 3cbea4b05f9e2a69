//! `campaign.png`: on the left the touchdown states of a campaign over the funnel, coloured by
//! outcome and decision, with the true region of attraction sampled on a grid behind them; on
//! the right, zoomed on the funnel, where the lost GOs are: every touchdown whose true state is
//! inside the funnel, GO or the reason it was not.
//!
//! Rendering only: every number drawn comes from the funnel, the truth and the flight reports.
//! The picture is written atomically.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;

use perch_shared::funnel::Funnel;
use perch_shared::model::RAD_PER_DEG;

use perch_shared::funnel::file;

use crate::aircraft::FlightReport;
use crate::error::Exit;
use crate::reason;
use crate::report::{Confusion, Window};
use crate::truth::TouchdownTruth;
use crate::wire::{DecisionEvent, Verdict};

static FONT: &[u8] = include_bytes!("../../host/assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The bundled font is known to parse; if it did not, only the text would be missing.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// A rendering failure.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {path}: {message}")]
pub struct PlotError {
    path: String,
    message: String,
}

/// Picture size (px): two panels side by side.
pub const SIZE: (u32, u32) = (1900, 800);
/// Width of the left panel (px).
const LEFT_WIDTH: i32 = 1100;
/// Truth grid resolution per axis behind the points.
pub const TRUTH_GRID: usize = 90;

/// Draws the campaign picture to `path` (PNG).
pub fn campaign_png(
    path: &Path,
    funnel: &Funnel,
    truth: &dyn TouchdownTruth,
    window: Window,
    flights: &[FlightReport],
    confusion: &Confusion,
    title: &str,
) -> Result<(), PlotError> {
    register_font();
    let err = |m: String| PlotError {
        path: path.display().to_string(),
        message: m,
    };
    // The bitmap backend writes its PNG to a path only (it picks the encoder from the
    // extension): it draws to a scratch file beside `path`, whose bytes are read back and
    // written with the one atomic writer (`perch_shared::funnel::file::write_atomic`).
    let dir = path.parent().unwrap_or_else(|| Path::new("."));
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let scratch = dir.join(format!(".{stem}.draw-{}.png", std::process::id()));
    let drawn = draw_campaign(&scratch, funnel, truth, window, flights, confusion, title);
    let bytes = drawn.and_then(|()| std::fs::read(&scratch).map_err(|e| e.to_string()));
    let _ = std::fs::remove_file(&scratch);
    file::write_atomic(path, &bytes.map_err(err)?).map_err(|e| err(e.to_string()))
}

/// Draws the campaign picture as a PNG to `scratch`.
fn draw_campaign(
    scratch: &Path,
    funnel: &Funnel,
    truth: &dyn TouchdownTruth,
    window: Window,
    flights: &[FlightReport],
    confusion: &Confusion,
    title: &str,
) -> Result<(), String> {
    {
        let whole = BitMapBackend::new(scratch, SIZE).into_drawing_area();
        whole.fill(&WHITE).map_err(|e| e.to_string())?;
        let (root, right) = whole.split_horizontally(LEFT_WIDTH);
        lost_go_panel(&right, funnel, flights)?;
        let (x0, x1) = (window.q_a_deg[0], window.q_a_deg[1]);
        let (y0, y1) = (window.q_a_dot_deg_s[0], window.q_a_dot_deg_s[1]);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("touchdown pitch q_A (deg)")
            .y_desc("touchdown pitch rate (deg/s)")
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(|e| e.to_string())?;
        draw_regions(&mut chart, funnel, truth, window)?;
        draw_flights(&mut chart, flights, confusion, window)?;
        legend(&mut chart)?;
        whole.present().map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// The funnel (blue) and the truly safe states outside it (light green), on one grid of the
/// truth over the window, with their legend entries.
fn draw_regions<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    funnel: &Funnel,
    truth: &dyn TouchdownTruth,
    window: Window,
) -> Result<(), String> {
    let (x0, x1) = (window.q_a_deg[0], window.q_a_deg[1]);
    let (y0, y1) = (window.q_a_dot_deg_s[0], window.q_a_dot_deg_s[1]);
    // Truth (light green where it perches) and funnel (blue) on one grid.
    let (dx, dy) = ((x1 - x0) / TRUTH_GRID as f64, (y1 - y0) / TRUTH_GRID as f64);
    let mut cells = Vec::new();
    for i in 0..TRUTH_GRID {
        for j in 0..TRUTH_GRID {
            let (q, qd) = (x0 + (i as f64 + 0.5) * dx, y0 + (j as f64 + 0.5) * dy);
            let x = [q * RAD_PER_DEG, qd * RAD_PER_DEG];
            let safe = truth.simulate(x, &mut |_, _| {}).perched;
            let inside = funnel.inside(x);
            let colour = match (inside, safe) {
                (true, _) => FUNNEL_COLOUR,
                (false, true) => TRULY_SAFE_COLOUR,
                (false, false) => continue,
            };
            cells.push(Rectangle::new(
                [(q - 0.5 * dx, qd - 0.5 * dy), (q + 0.5 * dx, qd + 0.5 * dy)],
                colour.filled(),
            ));
        }
    }
    chart.draw_series(cells).map_err(|e| e.to_string())?;
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(x0, y0), (x0, y0)],
            TRULY_SAFE_COLOUR.filled(),
        )))
        .map_err(|e| e.to_string())?
        .label("truly safe (true ROA)")
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], TRULY_SAFE_COLOUR.filled()));
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(x0, y0), (x0, y0)],
            FUNNEL_COLOUR.filled(),
        )))
        .map_err(|e| e.to_string())?
        .label("funnel")
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], FUNNEL_COLOUR.filled()));
    Ok(())
}

/// Every flight at its actual touchdown state, by verdict and true outcome (a GO filled, a
/// NO-GO outlined; a circle perched, a cross failed), with the counts in the legend.
fn draw_flights<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    flights: &[FlightReport],
    confusion: &Confusion,
    window: Window,
) -> Result<(), String> {
    let (x0, x1) = (window.q_a_deg[0], window.q_a_deg[1]);
    let (y0, y1) = (window.q_a_dot_deg_s[0], window.q_a_dot_deg_s[1]);
    let classes: [(&str, Verdict, bool, RGBColor, u64); 4] = [
        (
            "GO & perched",
            Verdict::Go,
            true,
            RGBColor(20, 140, 40),
            confusion.go_perched,
        ),
        (
            "GO & failed",
            Verdict::Go,
            false,
            RGBColor(220, 0, 0),
            confusion.go_failed,
        ),
        (
            "NO-GO & perched",
            Verdict::NoGo,
            true,
            RGBColor(230, 140, 0),
            confusion.no_go_perched,
        ),
        (
            "NO-GO & failed",
            Verdict::NoGo,
            false,
            RGBColor(90, 90, 90),
            confusion.no_go_failed,
        ),
    ];
    for (name, verdict, perched, colour, count) in classes {
        let pts: Vec<(f64, f64)> = flights
            .iter()
            .filter(|f| f.verdict == verdict && f.outcome.perched == perched)
            .map(|f| {
                (
                    f.actual.q_a_deg.clamp(x0, x1),
                    f.actual.q_a_dot_deg_s.clamp(y0, y1),
                )
            })
            .collect();
        let style = if verdict == Verdict::Go {
            colour.filled()
        } else {
            colour.stroke_width(2)
        };
        chart
            .draw_series(pts.iter().map(|&(x, y)| {
                if perched {
                    Circle::new((x, y), 4, style).into_dyn()
                } else {
                    Cross::new((x, y), 4, style).into_dyn()
                }
            }))
            .map_err(|e| e.to_string())?
            .label(format!("{name}: {count}"))
            .legend(move |(x, y)| {
                let style = if verdict == Verdict::Go {
                    colour.filled()
                } else {
                    colour.stroke_width(2)
                };
                if perched {
                    Circle::new((x + 6, y), 4, style).into_dyn()
                } else {
                    Cross::new((x + 6, y), 4, style).into_dyn()
                }
            });
    }
    Ok(())
}

/// The funnel's cells.
const FUNNEL_COLOUR: RGBColor = RGBColor(150, 185, 235);
/// Truly safe cells outside the funnel.
const TRULY_SAFE_COLOUR: RGBColor = RGBColor(205, 235, 200);

/// The right panel: touchdowns whose true state is inside the funnel, GO (green dots) or
/// coloured by why they were not.
fn lost_go_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    funnel: &Funnel,
    flights: &[FlightReport],
) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    let inside: Vec<&FlightReport> = flights
        .iter()
        .filter(|f| funnel.inside(f.actual.si()))
        .collect();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for f in &inside {
        x0 = x0.min(f.actual.q_a_deg);
        x1 = x1.max(f.actual.q_a_deg);
        y0 = y0.min(f.actual.q_a_dot_deg_s);
        y1 = y1.max(f.actual.q_a_dot_deg_s);
    }
    if inside.is_empty() {
        (x0, x1, y0, y1) = (85.0, 110.0, -120.0, 40.0);
    }
    let (mx, my) = (0.05 * (x1 - x0).max(1.0), 0.05 * (y1 - y0).max(10.0));
    let (x0, x1, y0, y1) = (x0 - mx, x1 + mx, y0 - my, y1 + my);
    let go = inside.iter().filter(|f| f.verdict == Verdict::Go).count();
    let title = format!(
        "true state inside the funnel: {go} GO of {} ({:.1} %)",
        inside.len(),
        100.0 * go as f64 / inside.len().max(1) as f64
    );
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("true touchdown q_A (deg)")
        .y_desc("true touchdown rate (deg/s)")
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(|x| e(&x))?;
    // The funnel's outline: its cells on a fine grid.
    let n = 120;
    let (dx, dy) = ((x1 - x0) / f64::from(n), (y1 - y0) / f64::from(n));
    let mut cells = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let (q, qd) = (
                x0 + (f64::from(i) + 0.5) * dx,
                y0 + (f64::from(j) + 0.5) * dy,
            );
            if funnel.inside([q * RAD_PER_DEG, qd * RAD_PER_DEG]) {
                cells.push(Rectangle::new(
                    [(q - 0.5 * dx, qd - 0.5 * dy), (q + 0.5 * dx, qd + 0.5 * dy)],
                    RGBColor(220, 230, 245).filled(),
                ));
            }
        }
    }
    chart.draw_series(cells).map_err(|x| e(&x))?;
    for class in LostGo::ALL {
        let (name, colour) = (class.name(), class.colour());
        let pts: Vec<(f64, f64)> = inside
            .iter()
            .filter(|f| LostGo::of(f) == class)
            .map(|f| (f.actual.q_a_deg, f.actual.q_a_dot_deg_s))
            .collect();
        let count = pts.len();
        let size = if class == LostGo::Go { 2 } else { 4 };
        chart
            .draw_series(
                pts.into_iter()
                    .map(|p| Circle::new(p, size, colour.filled())),
            )
            .map_err(|x| e(&x))?
            .label(format!("{name}: {count}"))
            .legend(move |(x, y)| Circle::new((x + 6, y), 4, colour.filled()));
    }
    legend(&mut chart)
}

/// Why a touchdown inside the funnel was, or was not, GO: the right panel's classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LostGo {
    Go,
    OutsideLevel,
    Barrier,
    EarlyGoAround,
    SensorMismatch,
    OtherNoGo,
}

impl LostGo {
    /// The classes in legend order.
    const ALL: [LostGo; 6] = [
        LostGo::Go,
        LostGo::OutsideLevel,
        LostGo::Barrier,
        LostGo::EarlyGoAround,
        LostGo::SensorMismatch,
        LostGo::OtherNoGo,
    ];

    /// A flight's class, from its verdict, its decision's kind and its reason code.
    fn of(f: &FlightReport) -> Self {
        match (f.verdict, f.decided_by) {
            (Verdict::Go, _) => LostGo::Go,
            (_, DecisionEvent::EarlyGoAround) => LostGo::EarlyGoAround,
            _ => match f.reason.kind() {
                reason::Kind::OutsideLevel => LostGo::OutsideLevel,
                reason::Kind::Barrier => LostGo::Barrier,
                reason::Kind::SensorMismatch => LostGo::SensorMismatch,
                reason::Kind::Inside | reason::Kind::Other => LostGo::OtherNoGo,
            },
        }
    }

    /// The legend's name.
    fn name(self) -> &'static str {
        match self {
            LostGo::Go => "GO",
            LostGo::OutsideLevel => "box past the V level",
            LostGo::Barrier => "box across a barrier",
            LostGo::EarlyGoAround => "early go-around",
            LostGo::SensorMismatch => "sensor mismatch",
            LostGo::OtherNoGo => "other NO-GO",
        }
    }

    fn colour(self) -> RGBColor {
        match self {
            LostGo::Go => RGBColor(20, 140, 40),
            LostGo::OutsideLevel => RGBColor(230, 140, 0),
            LostGo::Barrier => RGBColor(150, 50, 200),
            LostGo::EarlyGoAround => RGBColor(220, 0, 0),
            LostGo::SensorMismatch => RGBColor(120, 70, 20),
            LostGo::OtherNoGo => RGBColor(90, 90, 90),
        }
    }
}

type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The series legend of a panel, upper right.
fn legend<'a, DB: DrawingBackend + 'a>(chart: &mut Chart<'a, DB>) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|x| x.to_string())
}

impl Exit for PlotError {
    fn is_input(&self) -> bool {
        false
    }
}
