//! The post-touchdown perching model (paper Section III, Tables I and II).
//!
//! One degree of freedom: the foot is pinned at the wall, the massless leg of length `l_f` is
//! joined to the airframe at the hip through a linear spring and damper, and the tail slides on
//! the wall without friction. The tail constraint makes the hip angle a function of the pitch,
//! so the state is `(q_A, q̇_A)` in rad and rad/s. Everything is generic over [`Scalar`] so the
//! same equations run on f64 and on Taylor jets. See `docs/model.md` for the derivation.
//!
//! Never allocates, never panics: invalid states come back as `None` or typed errors.

use serde::{Deserialize, Serialize};

/// Radians per degree.
pub const RAD_PER_DEG: f64 = core::f64::consts::PI / 180.0;

/// Physical parameters of an airframe and its landing gear, all in SI units.
///
/// Table I gives the hip damping and stiffness per degree; they are converted to per-radian
/// here, once, and nowhere else.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Airframe {
    /// Airplane mass m_A (kg).
    pub mass_kg: f64,
    /// Moment of inertia about the centre of mass, I_Azz (kg m²).
    pub inertia_kgm2: f64,
    /// Hip damping b_h (N m s / rad).
    pub damping_nms_per_rad: f64,
    /// Hip stiffness k_h (N m / rad).
    pub stiffness_nm_per_rad: f64,
    /// Leg length l_f, hip to foot (m).
    pub leg_length_m: f64,
    /// Signed hip-to-centre-of-mass offset l_h along x_A (m): COM = hip + l_h x̂_A (eq. 1).
    pub hip_offset_m: f64,
    /// Distance l_t from the centre of mass to the tail along −x̂_A (m).
    pub tail_length_m: f64,
    /// Gravitational acceleration g (m/s²).
    pub gravity_mps2: f64,
    /// Natural (unloaded) hip angle q_h0 (rad).
    pub hip_rest_rad: f64,
    /// Spine adhesion limit α (dimensionless): −f_n ≤ α f_s.
    pub adhesion_alpha: f64,
    /// Static friction coefficient μ: −f_s ≤ μ f_n.
    pub friction_mu: f64,
    /// Max-force ellipse axis ratio c: √((f_n/c)² + f_s²) ≤ f_max.
    pub max_force_c: f64,
    /// Max-force ellipse bound f_max (N).
    pub max_force_n: f64,
}

impl Airframe {
    /// Table I of the paper: the 400 g baseline airframe.
    pub const fn nominal() -> Self {
        Self {
            mass_kg: 0.4,
            inertia_kgm2: 0.0164,
            damping_nms_per_rad: 0.0012 / RAD_PER_DEG,
            stiffness_nm_per_rad: 0.0041 / RAD_PER_DEG,
            leg_length_m: 0.15,
            hip_offset_m: -0.03,
            tail_length_m: 0.57,
            gravity_mps2: 9.81,
            hip_rest_rad: 45.0 * RAD_PER_DEG,
            adhesion_alpha: 1.0,
            friction_mu: 0.3,
            max_force_c: 1.0,
            max_force_n: 100.0,
        }
    }
}
