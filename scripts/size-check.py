#!/usr/bin/env python3
"""The size rule of docs/architecture.md: no non-test function over 120 lines and no file
over 650 lines before its test module, in the crates' sources (tests, benches and fuzz
targets aside). Prints every offender and exits 1 if there is one; `.ci/run` runs it."""
import os
import re
import sys

FUNCTION_LINES = 120
FILE_LINES = 650
FN = re.compile(r'\s*(pub(\([^)]*\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?fn\s+(\w+)')
TEST_MOD = re.compile(r'\s*#\[cfg\(test\)\]')


def non_test_lines(path):
    lines = open(path, encoding='utf-8').read().split('\n')
    for i, line in enumerate(lines):
        if TEST_MOD.match(line) and i + 1 < len(lines) and re.match(r'\s*mod tests', lines[i + 1]):
            return lines[:i]
    return lines


def long_functions(lines):
    i = 0
    while i < len(lines):
        m = FN.match(lines[i])
        if m:
            depth, started, j = 0, False, i
            while j < len(lines):
                for c in lines[j]:
                    if c == '{':
                        depth += 1
                        started = True
                    elif c == '}':
                        depth -= 1
                if started and depth == 0:
                    break
                if not started and lines[j].rstrip().endswith(';'):
                    break
                j += 1
            if started and j - i + 1 > FUNCTION_LINES:
                yield m.group(6), j - i + 1
        i += 1


def main(root):
    bad = []
    for crate in ['shared', 'host', 'firmware', 'hil']:
        for d, _, files in os.walk(os.path.join(root, crate, 'src')):
            for f in sorted(files):
                if not f.endswith('.rs'):
                    continue
                path = os.path.join(d, f)
                lines = non_test_lines(path)
                if len(lines) > FILE_LINES:
                    bad.append(f'{path}: {len(lines)} lines before its tests (limit {FILE_LINES})')
                for name, n in long_functions(lines):
                    bad.append(f'{path}: fn {name} is {n} lines (limit {FUNCTION_LINES})')
    for b in bad:
        print(f'size-check: {b}', file=sys.stderr)
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else '.'))
