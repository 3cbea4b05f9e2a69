//! `perch-sitl`: software in the loop for the perch touchdown supervisor (see `perch-sitl --help`
//! and docs/sitl.md).
fn main() -> std::process::ExitCode {
    perch_hil::cli::main()
}
