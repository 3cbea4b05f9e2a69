//! Design sweeps and design optimisation: many airframes through the funnel pipeline.
//!
//! - [`spec`]: which designs (grid, Latin hypercube, list), their order, shards;
//! - [`run`]: each design through the pipeline, rayon over designs, the resumable journal;
//! - [`rows`]: the row schema and the sweep's files (`sweep.csv`, `sweep.jsonl`);
//! - [`merge`]: shard directories into one sweep;
//! - [`plot`]: `sweep.png` / `sweep.svg`;
//! - [`optimize`]: Nelder–Mead over bounds, every evaluation a sweep row.
//!
//! Uses the pipeline only through its public API
//! (`funnel::pipeline::generate_noting_truth`); never changes what a single design computes
//! at the resolution `full`.

pub mod merge;
pub mod optimize;
pub mod plot;
pub mod rows;
pub mod run;
pub mod spec;
