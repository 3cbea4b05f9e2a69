#!/usr/bin/env bash
# No `match` or comparison on a string that names a domain concept: truth outcomes
# (`perch_shared::sim::Fate`), constraints (`Constraint`), boundary sides and reason codes
# (`perch_hil::reason::Code`) are types, and their names are written, never read back to
# decide. Fails, printing the offending lines, when a source file matches on or compares with
# such a name, or matches on a string's `as_str()` in a crate's library code.
set -euo pipefail
cd "$(dirname "$0")/.."
names='success|undecided|nose|tail|adhesion|sliding|max_force|grid_edge'
names+='|inside-funnel|outside-level|predicted-outside-level|barrier|predicted-barrier'
names+='|sensor-mismatch|stale|publisher-dead|no-decision|no-contact-verdict'
files=$(git ls-files '*.rs' | grep -v '/fuzz/')
status=0
report() {
  echo "typed-check: $1:" >&2
  echo "$2" >&2
  status=1
}
arms=$(grep -nE "^\s*\"($names)\"\s*(=>|\|)" $files || true)
[ -z "$arms" ] || report "a match arm on a domain name" "$arms"
compares=$(grep -nE "(==|!=)\s*\"($names)\"" $files || true)
[ -z "$compares" ] || report "a comparison with a domain name" "$compares"
lib=$(echo "$files" | grep -E '^(shared|host|hil|firmware)/src/')
as_str=$(grep -nE 'match [^{]*\.as_str\(\)' $lib || true)
[ -z "$as_str" ] || report "a match on a string in library code" "$as_str"
exit "$status"
