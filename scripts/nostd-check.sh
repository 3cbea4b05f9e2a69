#!/usr/bin/env bash
# no_std proof for perch-firmware (and perch-shared beneath it):
#  1. build firmware/nostd-check, a `#![no_std] #![no_main]` binary with its own panic handler,
#     for the host target: std sneaking into the graph fails the link (duplicate `panic_impl`);
#  2. run it: exit code 0 means the linked supervisor said GO for a state inside the example
#     funnel (the code really runs without std);
#  3. `nm`: no allocator symbol (`__rust_alloc`, `__rg_alloc`, `__rdl_alloc`, `malloc`, ...);
#  4. if the thumbv7em-none-eabihf target is installed (or `rustup target add` succeeds), build
#     the same binary for it and print its `.text` size; otherwise skip with a message.
# Target dir: $NOSTD_CHECK_TARGET_DIR, default target/nostd-check (own dir: the check has its
# own workspace, profile and panic strategy).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
crate="$root/firmware/nostd-check"
export CARGO_TARGET_DIR="${NOSTD_CHECK_TARGET_DIR:-$root/target/nostd-check}"
unset RUSTFLAGS CARGO_ENCODED_RUSTFLAGS

echo "nostd-check: building the no_std check binary for the host target"
cargo build --release --manifest-path "$crate/Cargo.toml"
host_bin="$CARGO_TARGET_DIR/release/perch-nostd-check"

echo "nostd-check: running it"
if "$host_bin"; then
  echo "nostd-check: the no_std binary ran and the supervisor said GO inside the example funnel"
else
  code=$?
  echo "nostd-check: FAILED: the no_std binary exited with $code" >&2
  exit 1
fi

alloc_re='__rust_alloc|__rust_dealloc|__rust_realloc|__rust_alloc_zeroed|__rg_alloc|__rdl_alloc|__rust_alloc_error_handler|__rust_no_alloc_shim_is_unstable|(^| )(malloc|calloc|realloc|free)$'
if nm "$host_bin" | grep -Eq "$alloc_re"; then
  echo "nostd-check: FAILED: allocator symbols present:" >&2
  nm "$host_bin" | grep -E "$alloc_re" >&2
  exit 1
fi
echo "nostd-check: no allocator symbol in $(basename "$host_bin")"

thumb=thumbv7em-none-eabihf
have_thumb=0
if command -v rustup >/dev/null 2>&1; then
  if rustup target list --installed 2>/dev/null | grep -qx "$thumb"; then
    have_thumb=1
  elif rustup target add "$thumb" >/dev/null 2>&1; then
    have_thumb=1
  fi
fi
if [ "$have_thumb" -eq 1 ]; then
  echo "nostd-check: building for $thumb"
  cargo build --release --manifest-path "$crate/Cargo.toml" --target "$thumb"
  thumb_bin="$CARGO_TARGET_DIR/$thumb/release/perch-nostd-check"
  if nm "$thumb_bin" | grep -Eq "$alloc_re"; then
    echo "nostd-check: FAILED: allocator symbols present in the $thumb binary" >&2
    exit 1
  fi
  # readelf -SW: "[Nr] Name Type Addr Off Size ..."; the index may be "[ 3]" or "[13]".
  text_hex="$(readelf -SW "$thumb_bin" | sed -n 's/^ *\[ *[0-9]*\] \.text  *PROGBITS  *[0-9a-f]*  *[0-9a-f]*  *\([0-9a-f]*\) .*/\1/p')"
  if [ -z "$text_hex" ]; then
    echo "nostd-check: FAILED: no .text section in $thumb_bin" >&2
    exit 1
  fi
  echo "nostd-check: $thumb .text size: $((16#$text_hex)) bytes (release, opt-level s, LTO; f64 is software on this FPU)"
else
  echo "nostd-check: SKIPPED the $thumb build: the target is not installed and could not be added"
fi
echo "nostd-check: OK"
