#!/usr/bin/env bash
# Set-up command 2: install dependencies, build, and run the whole test suite with ctest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/deps.sh test
# The checked build (declared-access checks, AddressSanitizer + UndefinedBehaviorSanitizer, -O1)
# of sabo, the unit tests and the access-fault plugin, in build-checked/: ctest runs the unit
# tests in it, every built-in case a few dozen steps (checked) and the fuzz test with its sabo.
# Warnings are not errors there: GCC's flow warnings are unreliable on instrumented code (the
# release build, with -Werror in CI, is the one that holds the code to them).
cmake -S . -B build-checked -DCMAKE_BUILD_TYPE=Debug -DSABO_CHECKED=ON -DSABO_BUILD_BENCH=OFF \
  > build-checked.log 2>&1 || { cat build-checked.log; exit 1; }
cmake --build build-checked -j"$(nproc)" --target sabo sabo_unit sabo_access_fault_plugin \
  >> build-checked.log 2>&1 || { tail -50 build-checked.log; exit 1; }
echo "sabo: built build-checked/sabo (checked)"
# The ThreadSanitizer build of sabo, in build-tsan/, against Debian's oneTBB rebuilt with TSan
# (build-tsan-tbb/): ctest runs the determinism cases in it (tsan).
bash scripts/tsan_tbb.sh build-tsan-tbb
cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSABO_TSAN=ON -DSABO_BUILD_TESTS=OFF \
  -DSABO_BUILD_BENCH=OFF -DTBB_DIR="$PWD/build-tsan-tbb/lib/cmake/TBB" > build-tsan.log 2>&1 ||
  { cat build-tsan.log; exit 1; }
cmake --build build-tsan -j"$(nproc)" --target sabo >> build-tsan.log 2>&1 ||
  { tail -50 build-tsan.log; exit 1; }
echo "sabo: built build-tsan/sabo (ThreadSanitizer)"
# The portable build (no AVX2: the scalar candidate test and unvectorised kernels) of sabo alone,
# in build-portable/: ctest's arch_compare runs a case in it and in build/ and compares the bits.
cmake -S . -B build-portable -DCMAKE_BUILD_TYPE=Release -DSABO_ARCH=portable -DSABO_BUILD_TESTS=OFF \
  -DSABO_BUILD_BENCH=OFF > build-portable.log 2>&1 || { cat build-portable.log; exit 1; }
cmake --build build-portable -j"$(nproc)" --target sabo >> build-portable.log 2>&1 ||
  { tail -50 build-portable.log; exit 1; }
echo "sabo: built build-portable/sabo (portable)"
SABO_CHECKED_DIR="$PWD/build-checked" SABO_TSAN_DIR="$PWD/build-tsan" \
  SABO_PORTABLE_DIR="$PWD/build-portable" bash scripts/build.sh
cd build
# Left out here, to keep the suite within CI's time: tests labelled long (the valley's alpha
# runs, the pier's threshold bisection; tens of minutes) and known_failure (an acceptance
# criterion not met yet, kept running with its figures: mdbc_known, README.md "Walls: DBC and
# mDBC").
# In build/: `ctest -L long`, `ctest -L known_failure`.
ctest --output-on-failure --timeout 1200 -LE 'known_failure|long'
