//! The plan of one touchdown attempt: the approach toward the wall, the pitch-up manoeuvre
//! that ends at the commanded touchdown state, and the smooth gusts that make the actual
//! touchdown differ from the command. Everything here is a pure function of the command, the
//! approach settings and a seed.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::approach::ApproachConfig;
use crate::telemetry::DEG_PER_RAD;
use crate::truth::TouchdownState;

/// Where a commanded state was drawn from.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Stratum {
    /// Inside the funnel.
    Inside,
    /// Outside, within the boundary band.
    Near,
    /// Outside the funnel, truly safe.
    SafeOutside,
    /// Uniform over the window.
    Uniform,
}

/// One commanded touchdown.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Command {
    /// Flight id.
    pub flight_id: u32,
    /// The commanded state.
    pub state: TouchdownState,
    /// Its stratum.
    pub stratum: Stratum,
}

/// Number of sinusoids in each gust signal.
const GUST_TERMS: usize = 3;
/// Gust frequencies are drawn in this band (Hz).
/// With the default 0.3° RMS this bounds the gust's pitch acceleration by about 3 rad/s²
/// (three terms at most 0.37° each at 2 Hz), inside the firmware's default bound of 5 rad/s².
const GUST_BAND_HZ: (f64, f64) = (0.3, 2.0);

/// A smooth random signal: a sum of sinusoids with random frequencies and phases, scaled to a
/// given RMS, shifted to be zero at t = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Gust {
    amp: [f64; GUST_TERMS],
    omega: [f64; GUST_TERMS],
    phase: [f64; GUST_TERMS],
}

impl Gust {
    fn new(rms: f64, rng: &mut ChaCha8Rng) -> Self {
        use rand::RngExt;
        let mut g = Self {
            amp: [0.0; GUST_TERMS],
            omega: [0.0; GUST_TERMS],
            phase: [0.0; GUST_TERMS],
        };
        // equal power per term: RMS of a sinusoid is amp/√2
        let amp = rms * (2.0 / GUST_TERMS as f64).sqrt();
        for i in 0..GUST_TERMS {
            g.amp[i] = amp * (0.5 + rng.random::<f64>());
            g.omega[i] =
                2.0 * core::f64::consts::PI * rng.random_range(GUST_BAND_HZ.0..GUST_BAND_HZ.1);
            g.phase[i] = 2.0 * core::f64::consts::PI * rng.random::<f64>();
        }
        g
    }

    /// Value at `t`.
    fn at(&self, t: f64) -> f64 {
        (0..GUST_TERMS)
            .map(|i| {
                self.amp[i] * ((self.omega[i] * t + self.phase[i]).sin() - self.phase[i].sin())
            })
            .sum()
    }

    /// Derivative at `t`.
    fn rate(&self, t: f64) -> f64 {
        (0..GUST_TERMS)
            .map(|i| self.amp[i] * self.omega[i] * (self.omega[i] * t + self.phase[i]).cos())
            .sum()
    }

    /// Integral from 0 to `t`.
    fn integral(&self, t: f64) -> f64 {
        (0..GUST_TERMS)
            .map(|i| {
                let (a, w, p) = (self.amp[i], self.omega[i], self.phase[i]);
                a * ((p.cos() - (w * t + p).cos()) / w - t * p.sin())
            })
            .sum()
    }
}

/// Quintic from rest (q, q̇, q̈ = 0) at s = 0 to (q1, v1, q̈ = 0) at s = T; value and derivative
/// at s (clamped to [0, T]). Zero acceleration at both ends: no jump in pitch acceleration.
fn quintic(q1: f64, v1: f64, duration: f64, s: f64) -> (f64, f64) {
    let u = (s / duration).clamp(0.0, 1.0);
    let vt = v1 * duration;
    let (b3, b4, b5) = (
        10.0 * q1 - 4.0 * vt,
        7.0 * vt - 15.0 * q1,
        6.0 * q1 - 3.0 * vt,
    );
    let q = u * u * u * (b3 + u * (b4 + u * b5));
    let dq = u * u * (3.0 * b3 + u * (4.0 * b4 + u * 5.0 * b5)) / duration;
    (q, dq)
}

/// One touchdown attempt, fully determined by its command, the approach settings and a seed.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightPlan {
    /// Flight id (also on the wire).
    pub flight_id: u32,
    /// Commanded touchdown state.
    pub command: TouchdownState,
    /// Approach settings.
    pub approach: ApproachConfig,
    speed_gust: Gust,
    pitch_gust: Gust,
}

impl FlightPlan {
    /// A plan; the disturbances are drawn from `seed`.
    pub fn new(
        flight_id: u32,
        command: TouchdownState,
        approach: ApproachConfig,
        seed: u64,
    ) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let speed_gust = Gust::new(approach.gust_speed_mps, &mut rng);
        let pitch_gust = Gust::new(approach.gust_pitch_deg / DEG_PER_RAD, &mut rng);
        Self {
            flight_id,
            command,
            approach,
            speed_gust,
            pitch_gust,
        }
    }

    /// Range to the wall at `t` on the approach (m; negative past the wall).
    pub fn range_m(&self, t: f64) -> f64 {
        self.approach.start_range_m
            - self.approach.closing_speed_mps * t
            - self.speed_gust.integral(t)
    }

    /// Closing speed at `t` (m/s).
    pub fn closing_speed_mps(&self, t: f64) -> f64 {
        self.approach.closing_speed_mps + self.speed_gust.at(t)
    }

    /// True pitch and rate at `t` (rad, rad/s): level flight, the manoeuvre, the glide at the
    /// commanded rate (continued past the planned contact if the wall comes late), plus the
    /// disturbance.
    pub fn pitch(&self, t: f64) -> (f64, f64) {
        let planned = self.approach.planned_contact_s();
        let glide_start = planned - self.approach.glide_s;
        let start = glide_start - self.approach.manoeuvre_s;
        let [q1, v1] = self.command.si();
        let q_glide = q1 - v1 * self.approach.glide_s;
        let (q, v) = if t < start {
            (0.0, 0.0)
        } else if t < glide_start {
            quintic(q_glide, v1, self.approach.manoeuvre_s, t - start)
        } else {
            (q1 + v1 * (t - planned), v1)
        };
        (q + self.pitch_gust.at(t), v + self.pitch_gust.rate(t))
    }

    /// True pitch acceleration at `t` (rad/s², central difference of the rate; for tests and
    /// for sizing the supervisor's acceleration bound).
    pub fn pitch_acceleration(&self, t: f64) -> f64 {
        let h = 1e-5;
        (self.pitch(t + h).1 - self.pitch(t - h).1) / (2.0 * h)
    }

    /// Actual contact time (s): the range reaches zero (bisection to 1 ns).
    pub fn contact_s(&self) -> f64 {
        let (mut lo, mut hi) = (0.0, 2.0 * self.approach.planned_contact_s());
        // The speed never drops below 80 % of nominal (validated), so the root is bracketed.
        for _ in 0..64 {
            let mid = 0.5 * (lo + hi);
            if self.range_m(mid) > 0.0 {
                lo = mid
            } else {
                hi = mid
            }
            if hi - lo < 1e-9 {
                break;
            }
        }
        hi
    }

    /// The actual touchdown state (rad, rad/s).
    pub fn touchdown_si(&self) -> [f64; 2] {
        let (q, v) = self.pitch(self.contact_s());
        [q, v]
    }

    /// The actual touchdown state in degrees.
    pub fn touchdown(&self) -> TouchdownState {
        let [q, v] = self.touchdown_si();
        TouchdownState {
            q_a_deg: q * DEG_PER_RAD,
            q_a_dot_deg_s: v * DEG_PER_RAD,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(q: f64, qd: f64, gusts: bool) -> FlightPlan {
        let mut a = ApproachConfig::default();
        if !gusts {
            a.gust_pitch_deg = 0.0;
            a.gust_speed_mps = 0.0;
        }
        FlightPlan::new(
            3,
            TouchdownState {
                q_a_deg: q,
                q_a_dot_deg_s: qd,
            },
            a,
            11,
        )
    }

    #[test]
    fn without_gusts_the_touchdown_state_is_the_command() {
        let p = plan(97.0, -30.0, false);
        assert!((p.contact_s() - 2.0).abs() < 1e-8);
        let td = p.touchdown();
        assert!((td.q_a_deg - 97.0).abs() < 1e-6, "{td:?}");
        assert!((td.q_a_dot_deg_s + 30.0).abs() < 1e-5, "{td:?}");
        // level before the manoeuvre, continuous through its start and end
        assert_eq!(p.pitch(1.0), (0.0, 0.0));
        let a = p.approach;
        let start = a.planned_contact_s() - a.glide_s - a.manoeuvre_s;
        let end = start + a.manoeuvre_s;
        for t in [start, end] {
            let (l, r) = (p.pitch(t - 1e-9), p.pitch(t + 1e-9));
            assert!(
                (l.0 - r.0).abs() < 1e-6 && (l.1 - r.1).abs() < 1e-5,
                "jump at {t}"
            );
        }
        // no pitch acceleration during the glide: a prediction can extrapolate linearly
        for t in [end + 0.01, 1.9, 1.99] {
            assert!(
                p.pitch_acceleration(t).abs() < 1e-3,
                "t {t}: {}",
                p.pitch_acceleration(t)
            );
        }
    }

    #[test]
    fn gusts_are_smooth_small_and_seeded() {
        let p = plan(97.0, -30.0, true);
        let q = plan(97.0, -30.0, true);
        assert_eq!(p, q);
        let td = p.touchdown();
        // 0.3° RMS pitch gust: stay within 5σ of the command; rate within 5σ of ω_max · amp
        assert!((td.q_a_deg - 97.0).abs() < 1.5, "{td:?}");
        assert!((p.contact_s() - 2.0).abs() < 0.1);
        // the pitch rate is the derivative of the pitch (central difference, 1e-6 s)
        for t in [1.6, 1.8, 1.95, 2.05] {
            let h = 1e-6;
            let num = (p.pitch(t + h).0 - p.pitch(t - h).0) / (2.0 * h);
            assert!(
                (num - p.pitch(t).1).abs() < 1e-4,
                "t {t}: {num} vs {}",
                p.pitch(t).1
            );
        }
        // the range's derivative is minus the closing speed
        let h = 1e-6;
        let num = (p.range_m(1.0 + h) - p.range_m(1.0 - h)) / (2.0 * h);
        assert!((num + p.closing_speed_mps(1.0)).abs() < 1e-5);
    }

    #[test]
    fn gust_pitch_acceleration_stays_inside_the_firmware_bound() {
        // The documented bound: about 3 rad/s² for the default 0.3° RMS (firmware default 5).
        let mut worst: f64 = 0.0;
        for seed in 0..200 {
            let p = FlightPlan::new(
                0,
                TouchdownState {
                    q_a_deg: 96.0,
                    q_a_dot_deg_s: -35.0,
                },
                ApproachConfig::default(),
                seed,
            );
            for k in 0..40 {
                let t = 1.8 + 0.2 * f64::from(k) / 40.0; // the glide
                worst = worst.max(p.pitch_acceleration(t).abs());
            }
        }
        assert!(worst < 3.2, "gust pitch acceleration {worst} rad/s²");
        assert!(worst > 0.1, "gusts had no effect");
    }
}
