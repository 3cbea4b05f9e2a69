//! Fuzz the sweep-spec parsers of `perch sweep`: `--grid` axes (`parse_axis`), `--vary`
//! ranges (`parse_range`), the checked size parser (`parse_count`), `--shard` (`Shard::parse`),
//! the Slurm array environment (`Shard::from_slurm_env`) and TOML sweep files
//! (`parse_spec_file`, then the spec's `check`).
//!
//! The first byte picks the parser; the rest is its text. Invariants: never panic, never
//! allocate for a size the checks refuse; an accepted size is from 1 to `MAX_DESIGNS`; an
//! accepted shard has index < count; a spec that passes `check` has from 1 to `MAX_DESIGNS`
//! designs, and a small one lays out exactly `len()` designs with their own indices.
#![no_main]

use libfuzzer_sys::fuzz_target;
use perch_host::sweep::spec::{
    self, MAX_DESIGNS, Plan, Resolution, Shard, SweepSpec, parse_axis, parse_count, parse_range,
};
use perch_shared::model::Airframe;

/// The largest spec whose designs the target lays out (each is an airframe check).
const LAYOUT_MAX: usize = 256;

fn check_spec(plan: Plan) {
    let s = SweepSpec {
        base: Airframe::nominal(),
        plan,
        resolution: Resolution::Fast,
        basin: true,
    };
    if s.check().is_ok() {
        let n = s.len();
        assert!((1..=MAX_DESIGNS).contains(&n), "{n} designs passed the check");
        if n <= LAYOUT_MAX
            && let Ok(d) = s.designs()
        {
            assert_eq!(d.len(), n);
            assert!(d.iter().enumerate().all(|(i, x)| x.index == i));
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(rest) else {
        return;
    };
    match mode % 6 {
        0 => {
            if let Ok(a) = parse_axis(text) {
                check_spec(Plan::Grid(vec![a]));
            }
        }
        1 => {
            // several axes, one per line: their product is checked, never allocated
            let axes: Result<Vec<_>, _> = text.lines().map(parse_axis).collect();
            if let Ok(axes) = axes {
                check_spec(Plan::Grid(axes));
            }
        }
        2 => {
            let mut lines = text.lines();
            let n = lines.next().map(|l| parse_count(l, "--lhs"));
            let vary: Result<Vec<_>, _> = lines.map(parse_range).collect();
            if let (Some(Ok(n)), Ok(vary)) = (n, vary) {
                assert!((1..=MAX_DESIGNS).contains(&n));
                check_spec(Plan::Lhs { n, seed: 7, vary });
            }
        }
        3 => {
            if let Ok(s) = Shard::parse(text) {
                assert!(s.index < s.count);
            }
        }
        4 => {
            // `NAME=VALUE` lines as the environment
            let vars: Vec<(&str, &str)> = text.lines().filter_map(|l| l.split_once('=')).collect();
            let get = |k: &str| {
                vars.iter()
                    .rev()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| (*v).to_string())
            };
            if let Ok(Some(s)) = Shard::from_slurm_env(get) {
                assert!(s.index < s.count);
            }
        }
        _ => {
            if let Ok(f) = spec::parse_spec_file(text)
                && let Ok(plan) = f.plan()
            {
                check_spec(plan);
            }
        }
    }
});
