//! Where and when the touchdown will be: the time to contact from range and closing speed,
//! and the boxes of the estimated pitch state over a span of possible contact times.
//!
//! Pure functions of the configuration, the samples and the estimate, in outward-rounded
//! interval arithmetic, so a box here always contains every state the bounds allow. They never
//! keep state, never judge the funnel (the supervisor does) and never panic: a prediction that
//! cannot be made is `None`.

use perch_shared::interval::Interval;

use crate::config::SupervisorConfig;
use crate::estimator::{PitchEstimate, piece_end};

pub use crate::estimator::TIME_PIECES;

/// Age at `now_us` of something that happened at `since_us`, µs (0 if `now_us` is earlier).
pub fn age_us(since_us: u64, now_us: u64) -> u64 {
    now_us.saturating_sub(since_us)
}

/// The durations since a sample taken at `sample_us`, at `now_us`: `[0, age]` (s), the upper
/// end rounded up; [`Interval::ENTIRE`] if that is no interval.
pub fn since_sample(sample_us: u64, now_us: u64) -> Interval {
    let age_s = age_us(sample_us, now_us) as f64 * 1e-6;
    Interval::new(0.0, age_s.next_up()).unwrap_or(Interval::ENTIRE)
}

/// Time to contact from `now_us`, as an interval (s): (range − travelled since it was
/// measured) ÷ closing speed, both with their declared uncertainty (k·σ + bias bound).
/// `range` is (time measured, µs; forward range, m), `closing_speed` is (time measured, µs;
/// speed into the wall, m/s). None if either is stale or the closing speed is too low.
pub fn time_to_contact(
    config: &SupervisorConfig,
    k_sigma: f64,
    range: (u64, f64),
    closing_speed: (u64, f64),
    now_us: u64,
) -> Option<Interval> {
    let (t_r, r) = range;
    let (t_v, v) = closing_speed;
    let c = config;
    if age_us(t_r, now_us) > c.prediction_stale_us || age_us(t_v, now_us) > c.prediction_stale_us {
        return None;
    }
    if !(v >= c.min_closing_speed_mps) {
        return None;
    }
    let speed = Interval::around(v, c.sensors.closing_speed_half_width_mps(k_sigma));
    if !(speed.lo() > 0.0) {
        return None;
    }
    let range_age_s = age_us(t_r, now_us) as f64 * 1e-6;
    let range_now = Interval::around(r, c.sensors.range_half_width_m(k_sigma))
        - speed * Interval::point(range_age_s);
    let lo = if range_now.lo() > 0.0 {
        (range_now.lo() / speed.hi()).next_down().max(0.0)
    } else {
        0.0
    };
    let hi = (range_now.hi().max(0.0) / speed.lo()).next_up();
    Interval::new(lo, hi)
}

/// Piece `i` of [`TIME_PIECES`] of the estimate's span: offsets τ (s) from its reference.
pub fn time_piece(est: &PitchEstimate, i: usize) -> Interval {
    let h = est.span_s;
    let (lo, hi) = (piece_end(h, i), piece_end(h, i + 1));
    Interval::new(lo.next_down(), hi.next_up()).unwrap_or(Interval::around(0.0, h.next_up()))
}

/// The box of the state at any offset τ within time piece `i` of the estimate's span: the
/// estimated polynomials over the piece, widened by that piece's half-widths.
pub fn state_box(est: &PitchEstimate, i: usize) -> [Interval; 2] {
    let tau = time_piece(est, i);
    let [q, qd, qdd] = est.q_axis;
    let centre_q = Interval::point(q)
        + Interval::point(qd) * tau
        + (Interval::point(qdd) * tau.powi(2)).scale(0.5);
    let [_, rd, rdd] = est.state;
    let centre_qd = Interval::point(rd) + Interval::point(rdd) * tau;
    let [wq, wqd] = est
        .piece_half_widths
        .get(i)
        .copied()
        .unwrap_or([est.q_a_half_width_rad, est.q_a_dot_half_width_rad_s]);
    [
        centre_q + Interval::around(0.0, wq),
        centre_qd + Interval::around(0.0, wqd),
    ]
}
