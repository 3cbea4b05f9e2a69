#!/usr/bin/env bash
# Worst-case stack of the firmware on thumbv7em-none-eabihf, from the compiler's own figures:
#  1. build firmware/nostd-check with nightly `-Z emit-stack-sizes` (every function's frame in
#     a `.stack_sizes` section) for thumbv7em-none-eabihf, release (opt-level s, LTO);
#  2. read the frames (`llvm-readobj --stack-sizes`) and the direct call graph (`bl`/`b.w` to a
#     function's start in `llvm-objdump -d`);
#  3. print, for each root, the worst call chain: the sum of the frames along it, and the chain.
# Roots: `perch_nostd_check::boot` (the seal check and decoding the artifact in place:
# `Supervisor::init` and below; its two parts, the Ed25519 verify and the in-place decode,
# are also printed as roots of their own),
# `perch_nostd_check::decide` (one frame through `push_bytes_with` and the contact verdict) and
# `_start` (the whole check). Indirect calls (`blx rN`: `core::fmt` writers, closures passed
# as `dyn`) are not followed and are listed; a recursive cycle is reported, not summed.
# Needs: rustup with nightly and the thumbv7em-none-eabihf target, llvm-objdump, llvm-readobj,
# llvm-cxxfilt, python3. Target dir: $STACK_SIZES_TARGET_DIR, default target/stack-sizes.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
crate="$root/firmware/nostd-check"
thumb=thumbv7em-none-eabihf
export CARGO_TARGET_DIR="${STACK_SIZES_TARGET_DIR:-$root/target/stack-sizes}"
unset CARGO_ENCODED_RUSTFLAGS
for tool in llvm-objdump llvm-readobj llvm-cxxfilt python3; do
  command -v "$tool" >/dev/null || { echo "stack-sizes: needs $tool" >&2; exit 2; }
done
echo "stack-sizes: building the no_std check for $thumb with -Z emit-stack-sizes (nightly)" >&2
RUSTFLAGS="-Z emit-stack-sizes" cargo +nightly build --release --manifest-path "$crate/Cargo.toml" \
  --target "$thumb" >&2
bin="$CARGO_TARGET_DIR/$thumb/release/perch-nostd-check"
frames="$(mktemp)"
calls="$(mktemp)"
trap 'rm -f "$frames" "$calls"' EXIT
llvm-readobj --stack-sizes "$bin" >"$frames"
llvm-objdump -d --no-show-raw-insn "$bin" >"$calls"
python3 - "$frames" "$calls" <<'EOF'
import re, subprocess, sys
frames_txt, dis_txt = (open(p).read() for p in sys.argv[1:3])
frame = {}
for fs, size in re.findall(r"Functions: \[([^\]]*)\]\s*\n\s*Size: (0x[0-9A-Fa-f]+)", frames_txt):
    for f in fs.split(","):
        frame[f.strip()] = int(size, 16)
callees, indirect, current = {}, {}, None
for line in dis_txt.splitlines():
    m = re.match(r"^[0-9a-f]+ <(.+)>:$", line)
    if m and m.group(1).startswith("$"):
        continue  # ARM mapping symbols ($t code, $d data) inside a function
    if m:
        current = m.group(1)
        callees.setdefault(current, set())
        continue
    m = re.search(r"\t(bl|b\.w|b)\t0x[0-9a-f]+ <([^>+]+)>", line)
    if m and current and m.group(2) != current:
        callees[current].add(m.group(2))
    elif current and re.search(r"\tblx\tr\d+", line):
        indirect[current] = indirect.get(current, 0) + 1
names = sorted(set(frame) | set(callees))
demangled = dict(zip(names, subprocess.run(["llvm-cxxfilt"], input="\n".join(names),
                                           capture_output=True, text=True).stdout.split("\n")))
def short(n):
    d = demangled.get(n, n)
    return re.sub(r"::h[0-9a-f]{16}$", "", d)
best, cycles = {}, set()
def worst(f, path=()):
    if f in path:
        cycles.add(short(f)); return 0, [f]
    if f in best:
        return best[f]
    own = frame.get(f, 0)
    sub = max((worst(c, path + (f,)) for c in callees.get(f, ())), default=(0, []), key=lambda t: t[0])
    best[f] = (own + sub[0], [f] + sub[1])
    return best[f]
def root(pattern):
    hits = [n for n in names if re.fullmatch(pattern, short(n))]
    return hits[0] if hits else None
for label, pattern in [("boot (check the seal, decode the artifact)", r"perch_nostd_check::boot"),
                       ("  boot's seal check (Ed25519 verify)", r"<perch_shared::funnel::signature::Seal>::is_valid_for"),
                       ("  boot's in-place decode", r"perch_shared::funnel::slot::decode_in_place"),
                       ("decision (one frame, contact verdict)", r"perch_nostd_check::decide"),
                       ("whole check (_start)", r"_start")]:
    r = root(pattern)
    if r is None:
        print(f"{label}: root not found"); continue
    total, chain = worst(r)
    print(f"{label}: {total} bytes ({total / 1024:.1f} KiB)")
    for f in chain:
        ind = f"  [+{indirect[f]} indirect call(s) not followed]" if f in indirect else ""
        print(f"  {frame.get(f, 0):6d}  {short(f)}{ind}")
if cycles:
    print("recursion (not summed):", ", ".join(sorted(cycles)))
EOF
