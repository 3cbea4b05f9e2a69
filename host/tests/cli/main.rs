//! The `perch` command line as a user runs it: one test binary (one link of clarabel and
//! OpenBLAS) holding a module per subcommand or concern. Each module spawns the built `perch`
//! binary and reads what it writes.

mod cli_funnel;
mod cli_hardening;
mod cli_output_sets;
mod cli_signing;
mod cli_stdout;
mod cli_truth;
mod cli_verify;
mod roa_cli;
mod sweep_cli;
