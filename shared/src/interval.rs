//! Interval arithmetic for robust (box) membership.
