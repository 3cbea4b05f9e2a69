//! Multivariate polynomials with f64 coefficients (filled in by the SOS engine work).
