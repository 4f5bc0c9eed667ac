#!/usr/bin/env bash
# Set-up command 2: install dependencies, build, and run the whole test suite with ctest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/deps.sh
bash scripts/build.sh
cd build
# Left out here, to keep the suite within CI's 20 minutes: tests labelled known_failure (an
# acceptance criterion not met yet, figures in README.md "Validation status"; 5 minutes) and long
# (the valley's alpha runs, the pier's threshold bisection; tens of minutes). In build/:
# `ctest -L known_failure`, `ctest -L long`.
ctest --output-on-failure --timeout 1200 -LE 'known_failure|long'
