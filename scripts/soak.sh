#!/usr/bin/env bash
# The soak: the long kill loops, 10^5-touchdown campaigns (nominal, 200 g) and a fuzz smoke,
# kept out of the default `cargo test` run (`scripts/test.sh`, which runs a few kills of each loop instead).
# `.ci/run` runs it after the test suite. Every step must pass; a missing tool (nightly,
# cargo-fuzz) is a failure, never a skip.
#
#   PERCH_SOAK_FLIGHTS   touchdowns of each campaign (default 100000)
#   PERCH_FUZZ_SECONDS   seconds per fuzz target (default 20)
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
target="${CARGO_TARGET_DIR:-target}"
flights="${PERCH_SOAK_FLIGHTS:-100000}"
fuzz_seconds="${PERCH_FUZZ_SECONDS:-20}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
step() { echo "soak: $*" >&2; }

step "50 SIGKILLs of perch funnel into one output set"
cargo test --release -p perch-host --test cli -- --ignored --exact \
  cli_output_sets::fifty_sigkills_at_random_moments_leave_a_whole_old_or_new_set

step "50 SIGKILLs of a SITL campaign"
cargo test --release -p perch-tests --test sitl_e2e -- --ignored --exact \
  fifty_killed_campaigns_leave_a_whole_set_no_process_and_nothing_in_shared_memory

# Fails the soak unless campaign.json says go_failed 0.
no_go_that_fails() {
  if grep -qE '"go_failed": [1-9]' "$1" || ! grep -q '"go_failed": 0' "$1"; then
    grep '"go_failed"' "$1" >&2 || true
    echo "soak: the campaign of $1 has a GO that failed (or no go_failed field)" >&2
    exit 1
  fi
}

step "a campaign of $flights touchdowns with the certified nominal funnel: no GO that fails"
cargo build --release -p perch-host --bin perch -p perch-hil --bin perch-sitl
"$target/release/perch" keygen --out "$work/perch.key"
"$target/release/perch" funnel --out "$work/funnel" --sign "$work/perch.key"
"$target/release/perch-sitl" campaign --funnel "$work/funnel/funnel.bin" \
  --public-key "$work/perch.key.pub" --n "$flights" --seed 1 --in-process --out "$work/campaign"
no_go_that_fails "$work/campaign/campaign.json"

step "a campaign of $flights touchdowns with the certified 200 g funnel: no GO that fails"
"$target/release/perch" funnel --set mass_kg=0.2 --out "$work/funnel-200g" --sign "$work/perch.key"
"$target/release/perch-sitl" campaign --funnel "$work/funnel-200g/funnel.bin" \
  --public-key "$work/perch.key.pub" --n "$flights" --seed 1 --in-process --out "$work/campaign-200g"
no_go_that_fails "$work/campaign-200g/campaign.json"

step "fuzz smoke: every fuzz target for $fuzz_seconds s (nightly, cargo-fuzz)"
# The tools come from the registries when missing (a fresh machine); a failure to get them
# fails the soak.
if ! rustup toolchain list | grep -q '^nightly'; then
  rustup toolchain install nightly --profile minimal
fi
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
  cargo install cargo-fuzz --locked
fi
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
  echo "soak: cargo-fuzz on a nightly toolchain is needed and could not be installed" >&2
  exit 1
fi
for crate in shared firmware host; do
  for t in "$crate"/fuzz/fuzz_targets/*.rs; do
    name="$(basename "$t" .rs)"
    corpus="$work/corpus/$crate/$name"
    mkdir -p "$corpus"
    seeds=()
    [ -d "$crate/fuzz/seeds/$name" ] && seeds=("$crate/fuzz/seeds/$name")
    step "fuzz $crate/$name"
    # No sanitizer: the fuzzed code is safe Rust, and instrumented builds of the host's
    # dependencies would take most of the soak's time.
    (cd "$crate/fuzz" && cargo +nightly fuzz run -s none "$name" "$corpus" "${seeds[@]/#/../../}" \
      -- -max_total_time="$fuzz_seconds")
  done
done
step "done"
