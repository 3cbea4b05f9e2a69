//! Fuzz the sweep journal parser (`sweep.jsonl`, what a resume and a merge read) and the
//! check of its rows against the spec (`parse_journal`, `check_rows`).
//!
//! The input is the journal's bytes. Invariants: never panic; every parsed row carries the
//! number of a line that exists; rows that pass the check are distinct designs of the spec
//! (each below its design count, in the shard) with the spec's values, so a merge can never
//! count more designs than the sweep has.
#![no_main]

use std::collections::BTreeSet;
use std::path::Path;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use perch_host::sweep::rows::{check_rows, parse_journal};
use perch_host::sweep::spec::{Plan, Resolution, Shard, SweepSpec, parse_axis};
use perch_shared::model::Airframe;

/// Four designs over the mass, as `perch sweep --grid mass_kg=0.3:0.6:4` builds them.
fn spec() -> &'static SweepSpec {
    static SPEC: OnceLock<SweepSpec> = OnceLock::new();
    SPEC.get_or_init(|| SweepSpec {
        base: Airframe::nominal(),
        plan: Plan::Grid(vec![
            parse_axis("mass_kg=0.3:0.6:4").unwrap_or_else(|e| panic!("{e}")),
        ]),
        resolution: Resolution::Fast,
        basin: true,
    })
}

fuzz_target!(|data: &[u8]| {
    let path = Path::new("sweep.jsonl");
    let Ok(rows) = parse_journal(data, path) else {
        return;
    };
    let lines = data.split(|&b| b == b'\n').count();
    assert!(rows.iter().all(|(n, _)| (1..=lines).contains(n)));
    for shard in [Shard::ALL, Shard { index: 1, count: 2 }] {
        if check_rows(&rows, path, spec(), shard).is_ok() {
            let designs: BTreeSet<usize> = rows.iter().map(|(_, r)| r.design).collect();
            assert_eq!(designs.len(), rows.len());
            assert!(designs.iter().all(|&d| d < spec().len() && shard.contains(d)));
        }
    }
});
