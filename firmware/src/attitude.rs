//! Touchdown state `(q_A, q̇_A)` from the attitude quaternion and the configured wall heading.
//!
//! Never from Euler pitch: Euler pitch is singular at 90° and wraps beyond it (a 105° perch
//! reads as 75° with roll and yaw flipped). Here the nose direction `n` (body x-axis in NED) is
//! taken from the quaternion and projected onto the vertical plane containing the horizontal
//! wall normal `w = (cos ψ_w, sin ψ_w, 0)`:
//!
//! `a = n · w`, `b = n · up = −n_D`, `q_A = atan2(b, a)`,
//!
//! so q_A = 0 is nose into the wall, 90° nose straight up, and beyond 90° the nose tips back
//! away from the wall, continuously, up to ±180°. The rate follows from the body rates
//! `ω = (p, q, r)` (FRD): `ṅ = R (ω × e_x) = R (0, r, −q)`, `q̇_A = (a ḃ − b ȧ) / (a² + b²)`.
//!
//! The projection loses meaning when the nose leaves the plane (`a² + b²` small): such an
//! attitude is refused ([`AttitudeError::OutOfPlane`]). Non-finite or non-unit quaternions and
//! implausible rates are refused too. Never panics; all maths in f64 via `libm`-free
//! operations except `atan2`/`sqrt`, taken from `libm`.

use core::fmt;

/// Why an attitude sample could not give a trusted touchdown state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AttitudeError {
    /// A quaternion component or body rate is NaN or infinite.
    NonFinite,
    /// The quaternion norm is off 1 by more than the configured tolerance.
    NotUnit,
    /// A body rate exceeds the configured plausibility bound.
    RateImplausible,
    /// The nose is too far out of the wall-normal vertical plane for q_A to mean anything.
    OutOfPlane,
}

impl fmt::Display for AttitudeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::NonFinite => "attitude quaternion or body rate not finite",
            Self::NotUnit => "attitude quaternion not of unit norm",
            Self::RateImplausible => "body rate beyond plausibility bound",
            Self::OutOfPlane => "nose out of the wall-normal vertical plane",
        })
    }
}

/// Limits an attitude sample must satisfy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeLimits {
    /// Allowed |‖q‖ − 1|.
    pub quaternion_norm_tolerance: f64,
    /// Largest plausible |p|, |q|, |r| (rad/s).
    pub max_body_rate_rad_s: f64,
    /// Largest angle of the nose out of the wall-normal vertical plane (rad), < 90°.
    pub max_out_of_plane_rad: f64,
}

/// The touchdown state measured from one attitude sample (SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TouchdownState {
    /// q_A (rad), in (−π, π].
    pub q_a_rad: f64,
    /// q̇_A (rad/s).
    pub q_a_dot_rad_s: f64,
    /// Angle of the nose out of the wall-normal vertical plane (rad).
    pub out_of_plane_rad: f64,
}

/// q_A and q̇_A from the MAVLink quaternion `[w, x, y, z]` (body FRD → NED, as in
/// ATTITUDE_QUATERNION q1..q4) and body rates `[p, q, r]` (rad/s), for a wall whose inward
/// normal has NED heading `wall_heading_rad`.
pub fn touchdown_state(
    quaternion: [f64; 4],
    body_rates_rad_s: [f64; 3],
    wall_heading_rad: f64,
    limits: &AttitudeLimits,
) -> Result<TouchdownState, AttitudeError> {
    let [w, x, y, z] = quaternion;
    let [_p, q, r] = body_rates_rad_s;
    if !(quaternion
        .iter()
        .chain(body_rates_rad_s.iter())
        .all(|v| v.is_finite())
        && wall_heading_rad.is_finite())
    {
        return Err(AttitudeError::NonFinite);
    }
    let norm = libm::sqrt(w * w + x * x + y * y + z * z);
    if !((norm - 1.0).abs() <= limits.quaternion_norm_tolerance) || norm == 0.0 {
        return Err(AttitudeError::NotUnit);
    }
    if body_rates_rad_s
        .iter()
        .any(|v| !(v.abs() <= limits.max_body_rate_rad_s))
    {
        return Err(AttitudeError::RateImplausible);
    }
    let (w, x, y, z) = (w / norm, x / norm, y / norm, z / norm);
    // Columns of the rotation matrix R(q), body → NED.
    let c1 = [
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y + w * z),
        2.0 * (x * z - w * y),
    ];
    let c2 = [
        2.0 * (x * y - w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z + w * x),
    ];
    let c3 = [
        2.0 * (x * z + w * y),
        2.0 * (y * z - w * x),
        1.0 - 2.0 * (x * x + y * y),
    ];
    let (sin_w, cos_w) = (libm::sin(wall_heading_rad), libm::cos(wall_heading_rad));
    // Nose n = c1; its rate ṅ = r c2 − q c3.
    let n = c1;
    let nd = [
        r * c2[0] - q * c3[0],
        r * c2[1] - q * c3[1],
        r * c2[2] - q * c3[2],
    ];
    let a = n[0] * cos_w + n[1] * sin_w;
    let b = -n[2];
    let a_dot = nd[0] * cos_w + nd[1] * sin_w;
    let b_dot = -nd[2];
    let s2 = a * a + b * b;
    let in_plane = libm::sqrt(s2).min(1.0);
    let out_of_plane = libm::acos(in_plane);
    if !(out_of_plane <= limits.max_out_of_plane_rad) {
        return Err(AttitudeError::OutOfPlane);
    }
    let q_a = libm::atan2(b, a);
    let q_a_dot = (a * b_dot - b * a_dot) / s2;
    if !(q_a.is_finite() && q_a_dot.is_finite()) {
        return Err(AttitudeError::NonFinite);
    }
    Ok(TouchdownState {
        q_a_rad: q_a,
        q_a_dot_rad_s: q_a_dot,
        out_of_plane_rad: out_of_plane,
    })
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use core::f64::consts::PI;

    const DEG: f64 = PI / 180.0;

    fn limits() -> AttitudeLimits {
        AttitudeLimits {
            quaternion_norm_tolerance: 1e-3,
            max_body_rate_rad_s: 35.0,
            max_out_of_plane_rad: 60.0 * DEG,
        }
    }

    // --- An independent model: Hamilton quaternion products and q v q*, no rotation matrix.
    type Q = [f64; 4];
    fn mul(a: Q, b: Q) -> Q {
        [
            a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
        ]
    }
    fn axis(angle: f64, ax: usize) -> Q {
        let mut q = [(angle / 2.0).cos(), 0.0, 0.0, 0.0];
        q[ax] = (angle / 2.0).sin();
        q
    }
    fn rotate(q: Q, v: [f64; 3]) -> [f64; 3] {
        let r = mul(mul(q, [0.0, v[0], v[1], v[2]]), [q[0], -q[1], -q[2], -q[3]]);
        [r[1], r[2], r[3]]
    }
    /// Yaw ψ about down, then pitch θ about the new y, then roll φ about the new x; θ may go
    /// beyond 90° (a rotation, not an Euler decomposition).
    fn ypr(yaw: f64, pitch: f64, roll: f64) -> Q {
        mul(mul(axis(yaw, 3), axis(pitch, 2)), axis(roll, 1))
    }
    /// q_A of the independent model: the angle of the rotated nose in the (w, up) plane.
    fn q_a_reference(q: Q, wall: f64) -> f64 {
        let n = rotate(q, [1.0, 0.0, 0.0]);
        (-n[2]).atan2(n[0] * wall.cos() + n[1] * wall.sin())
    }

    #[test]
    fn pitch_60_to_120_any_wall_heading_roll_pm20() {
        let mut count = 0;
        for wall_deg in (-180..180).step_by(30) {
            let wall = f64::from(wall_deg) * DEG;
            for pitch_deg in (60..=120).step_by(5) {
                for roll_deg in [-20.0, -7.0, 0.0, 13.0, 20.0] {
                    // Heading into the wall: yaw = wall heading; the nose stays in the plane
                    // for any roll, so q_A must equal the applied pitch exactly (to 1e-9 rad).
                    let q = ypr(wall, f64::from(pitch_deg) * DEG, roll_deg * DEG);
                    let s = touchdown_state(q, [0.0; 3], wall, &limits()).unwrap();
                    assert!(
                        (s.q_a_rad - f64::from(pitch_deg) * DEG).abs() < 1e-9,
                        "wall {wall_deg} pitch {pitch_deg} roll {roll_deg}: {}",
                        s.q_a_rad / DEG
                    );
                    // With a yaw offset of 15° the nose leaves the plane; compare with the
                    // independent projection.
                    let q2 = ypr(
                        wall + 15.0 * DEG,
                        f64::from(pitch_deg) * DEG,
                        roll_deg * DEG,
                    );
                    let s2 = touchdown_state(q2, [0.0; 3], wall, &limits()).unwrap();
                    assert!((s2.q_a_rad - q_a_reference(q2, wall)).abs() < 1e-9);
                    count += 1;
                }
            }
        }
        assert_eq!(count, 12 * 13 * 5);
    }

    #[test]
    fn euler_pitch_would_be_wrong_beyond_90() {
        // A 105° perch: the quaternion's Euler pitch (asin of −n_D) would read 75°.
        let q = ypr(0.0, 105.0 * DEG, 0.0);
        let n = rotate(q, [1.0, 0.0, 0.0]);
        let euler_pitch = (-n[2]).asin();
        assert!((euler_pitch - 75.0 * DEG).abs() < 1e-9);
        let s = touchdown_state(q, [0.0; 3], 0.0, &limits()).unwrap();
        assert!((s.q_a_rad - 105.0 * DEG).abs() < 1e-9);
    }

    #[test]
    fn rate_matches_finite_difference_of_the_independent_model() {
        for (pitch, roll, yaw_off) in [
            (70.0, 0.0, 0.0),
            (95.0, 15.0, 0.0),
            (110.0, -20.0, 10.0),
            (88.0, 5.0, -12.0),
        ] {
            let wall = 40.0 * DEG;
            let q0 = ypr(wall + yaw_off * DEG, pitch * DEG, roll * DEG);
            let rates: [f64; 3] = [0.3, -1.7, 0.4];
            // Body-rate kinematics: q(t+h) = q(t) ⊗ exp(ω h / 2).
            let h = 1e-6;
            let wn = (rates[0] * rates[0] + rates[1] * rates[1] + rates[2] * rates[2]).sqrt();
            let half = wn * h / 2.0;
            let dq = [
                half.cos(),
                half.sin() * rates[0] / wn,
                half.sin() * rates[1] / wn,
                half.sin() * rates[2] / wn,
            ];
            let q1 = mul(q0, dq);
            let fd = (q_a_reference(q1, wall) - q_a_reference(q0, wall)) / h;
            let s = touchdown_state(q0, rates, wall, &limits()).unwrap();
            // Finite difference error O(h·q̈) ≈ 1e-6 rad/s; tolerance 1e-4 rad/s.
            assert!(
                (s.q_a_dot_rad_s - fd).abs() < 1e-4,
                "pitch {pitch}: {} vs {fd}",
                s.q_a_dot_rad_s
            );
        }
        // Pure pitch rate at level flight into the wall: q̇_A = q.
        let s = touchdown_state([1.0, 0.0, 0.0, 0.0], [0.0, 2.0, 0.0], 0.0, &limits()).unwrap();
        assert!((s.q_a_dot_rad_s - 2.0).abs() < 1e-12);
    }

    #[test]
    fn refuses_untrustworthy_samples() {
        let l = limits();
        assert_eq!(
            touchdown_state([f64::NAN, 0.0, 0.0, 0.0], [0.0; 3], 0.0, &l),
            Err(AttitudeError::NonFinite)
        );
        assert_eq!(
            touchdown_state([1.0, 0.0, 0.0, 0.0], [0.0, f64::INFINITY, 0.0], 0.0, &l),
            Err(AttitudeError::NonFinite)
        );
        assert_eq!(
            touchdown_state([0.0; 4], [0.0; 3], 0.0, &l),
            Err(AttitudeError::NotUnit)
        );
        assert_eq!(
            touchdown_state([1.1, 0.0, 0.0, 0.0], [0.0; 3], 0.0, &l),
            Err(AttitudeError::NotUnit)
        );
        assert_eq!(
            touchdown_state([1.0, 0.0, 0.0, 0.0], [0.0, 40.0, 0.0], 0.0, &l),
            Err(AttitudeError::RateImplausible)
        );
        // Nose pointing east along a north-facing wall: out of plane.
        let q = ypr(90.0 * DEG, 0.0, 0.0);
        assert_eq!(
            touchdown_state(q, [0.0; 3], 0.0, &l),
            Err(AttitudeError::OutOfPlane)
        );
    }
}
