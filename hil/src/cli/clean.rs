//! `perch-sitl clean`: removes everything dead runs left in shared memory and in iceoryx2's
//! directories, and nothing of live runs (the work is `crate::domain::clean`).

use clap::Args;

use super::error::CliError;

/// `perch-sitl clean`.
#[derive(Debug, Clone, Args)]
pub struct CleanArgs {}

/// Runs `perch-sitl clean`.
pub fn run(_: &CleanArgs) -> Result<(), CliError> {
    let report = crate::domain::clean()?;
    for p in &report.removed {
        println!("clean: removed the domain of dead run {p}");
    }
    for p in &report.live {
        println!("clean: kept {p} (a run or a node of it is alive)");
    }
    println!(
        "clean: {} domains removed, {} kept, {} dead nodes cleaned",
        report.removed.len(),
        report.live.len(),
        report.dead_nodes
    );
    Ok(())
}
