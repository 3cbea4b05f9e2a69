#!/usr/bin/env bash
# Two rules of docs/architecture.md that the compiler alone does not guard.
#
# 1. No `match` or comparison on a string that names a domain concept: truth outcomes
#    (`perch_shared::sim::Fate`), constraints (`Constraint`), boundary sides and reason codes
#    (`perch_hil::reason::Code`) are types, and their names are written, never read back to
#    decide. Fails, printing the offending lines, when a source file matches on or compares
#    with such a name, or matches on a string's `as_str()` in a crate's library code.
# 2. hil's floors: a module of hil/src imports only from floors below its own (`crate::m`
#    paths in the code before its tests; `super::` stays inside a room). Fails naming each
#    file, the module it names and both floors; a new module must be given a floor here.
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

# hil's floors, bottom first (docs/architecture.md draws them).
hil_floors=(
  "error reason seed approach"                       # 0 leaves
  "wire"                                             # 1 the wire records
  "telemetry tlog transport"                         # 2 frames, logs, iceoryx2
  "decision_frames sensors truth children domain"    # 3 beside the frames
  "log_census report funnel_io"                      # 4 what is read and written
  "supervisor"                                       # 5 the firmware in a process
  "link"                                             # 6 the Link trait and its links
  "mav"                                              # 7 live MAVLink links
  "aircraft record"                                  # 8 the aircraft, the recorder
  "plot replay"                                      # 9
  "campaign"                                         # 10
  "cli"                                              # 11 composes every room
)
declare -A floor_of
for i in "${!hil_floors[@]}"; do
  for m in ${hil_floors[$i]}; do floor_of[$m]=$i; done
done
floors=""
for f in $(git ls-files 'hil/src/*.rs'); do
  rel=${f#hil/src/}
  mod=${rel%%/*}
  mod=${mod%.rs}
  case "$mod" in lib | bin) continue ;; esac
  own=${floor_of[$mod]:-}
  if [ -z "$own" ]; then
    floors+="$f: module \`$mod\` has no floor"$'\n'
    continue
  fi
  # the code before the file's test module, without comments
  used=$(awk '/^[[:space:]]*#\[cfg\(test\)\]/ { getline next_line; if (next_line ~ /mod tests/) exit; print next_line; next } { print }' "$f" |
    sed -e 's://.*$::' | grep -oE 'crate::[a-z_0-9]+' | sed 's/crate:://' | sort -u || true)
  for u in $used; do
    [ "$u" = "$mod" ] && continue
    theirs=${floor_of[$u]:-}
    if [ -z "$theirs" ] || [ "$theirs" -ge "$own" ]; then
      floors+="$f (floor $own): crate::$u (floor ${theirs:-none})"$'\n'
    fi
  done
done
[ -z "$floors" ] || report "a hil module importing from its own floor or above" "$floors"
exit "$status"
