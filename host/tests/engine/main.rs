//! The host library's integration tests: truth, SOS engine, ROA algorithms, barriers and the
//! funnel's steps and proof, through the public API. One test binary (one link of clarabel and
//! OpenBLAS) holding a module per former test file.

mod funnel_steps;
mod proof_level_search;
mod quadratic_core;
mod roa_barriers_scaling;
mod roa_known_answers;
mod sos_alternation_shapes;
mod sos_engine;
mod sos_properties;
mod truth_known_answers;
mod truth_robust;
