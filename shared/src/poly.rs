//! Fixed-capacity dense polynomials in the state variables (graded lexicographic order).
