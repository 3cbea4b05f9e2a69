//! `campaign.png`: the touchdown states of a campaign over the funnel, coloured by outcome and
//! decision, with the true region of attraction sampled on a grid behind them.
//!
//! Rendering only: every number drawn comes from the funnel, the truth and the flight reports.
//! The picture is written atomically.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;

use perch_shared::funnel::Funnel;
use perch_shared::model::RAD_PER_DEG;

use crate::aircraft::{FlightReport, TouchdownTruth};
use crate::campaign::{Confusion, Window};
use crate::wire::Verdict;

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

/// Picture size (px).
pub const SIZE: (u32, u32) = (1100, 800);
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
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial.png");
    let tmp = std::path::PathBuf::from(tmp);
    {
        let root = BitMapBackend::new(&tmp, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        let (x0, x1) = (window.q_a_deg[0], window.q_a_deg[1]);
        let (y0, y1) = (window.q_a_dot_deg_s[0], window.q_a_dot_deg_s[1]);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| err(e.to_string()))?;
        chart
            .configure_mesh()
            .x_desc("touchdown pitch q_A (deg)")
            .y_desc("touchdown pitch rate (deg/s)")
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(|e| err(e.to_string()))?;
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
                    (true, _) => RGBColor(150, 185, 235),
                    (false, true) => RGBColor(205, 235, 200),
                    (false, false) => continue,
                };
                cells.push(Rectangle::new(
                    [(q - 0.5 * dx, qd - 0.5 * dy), (q + 0.5 * dx, qd + 0.5 * dy)],
                    colour.filled(),
                ));
            }
        }
        chart.draw_series(cells).map_err(|e| err(e.to_string()))?;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x0, y0), (x0, y0)],
                RGBColor(205, 235, 200).filled(),
            )))
            .map_err(|e| err(e.to_string()))?
            .label("truly safe (true ROA)")
            .legend(|(x, y)| {
                Rectangle::new(
                    [(x, y - 5), (x + 12, y + 5)],
                    RGBColor(205, 235, 200).filled(),
                )
            });
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x0, y0), (x0, y0)],
                RGBColor(150, 185, 235).filled(),
            )))
            .map_err(|e| err(e.to_string()))?
            .label("funnel")
            .legend(|(x, y)| {
                Rectangle::new(
                    [(x, y - 5), (x + 12, y + 5)],
                    RGBColor(150, 185, 235).filled(),
                )
            });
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
                .map_err(|e| err(e.to_string()))?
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
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| err(e.to_string()))?;
        root.present().map_err(|e| err(e.to_string()))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| err(e.to_string()))
}
