#!/usr/bin/env bash
# Configures and builds sabo in build/ (Release). In CI (CI=true) warnings are errors.
set -euo pipefail
cd "$(dirname "$0")/.."
werror=OFF
[ "${CI:-}" = "true" ] && werror=ON
# From scripts/test.sh: SABO_CHECKED_DIR, a checked build whose unit tests and sabo ctest runs
# too; SABO_TSAN_DIR, a ThreadSanitizer build whose sabo runs the determinism cases;
# SABO_PORTABLE_DIR, a portable build whose sabo ctest compares with this one (arch_compare).
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DSABO_WERROR=$werror \
  -DSABO_CHECKED_DIR="${SABO_CHECKED_DIR:-}" -DSABO_TSAN_DIR="${SABO_TSAN_DIR:-}" \
  -DSABO_PORTABLE_DIR="${SABO_PORTABLE_DIR:-}" \
  > build.log 2>&1 || { cat build.log; exit 1; }
cmake --build build -j"$(nproc)" >> build.log 2>&1 || { tail -50 build.log; exit 1; }
echo "sabo: built build/sabo"
