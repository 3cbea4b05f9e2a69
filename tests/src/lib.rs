//! perch-tests: cross-crate end-to-end tests live in `tests/tests/`.
