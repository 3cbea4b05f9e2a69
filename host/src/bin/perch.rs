//! The `perch` command line; all logic lives in `perch_host::cli`.
use clap::Parser;

fn main() {
    let cli = perch_host::cli::Cli::parse();
    if let Err(err) = perch_host::cli::run(cli) {
        eprintln!("perch: {err}");
        std::process::exit(err.exit_code());
    }
}
