#!/usr/bin/env bash
# The whole test suite under AddressSanitizer + UndefinedBehaviorSanitizer (TINVIZ_SANITIZE),
# built into build-asan/. Any memory error, leak or undefined behaviour fails the test that
# hit it. Arguments go to ctest (e.g. -R loader_test).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
# -O1 -g1: what ASan recommends (fast enough to run the reference caster, line numbers in
# every report) and quicker to compile than -O2 -g, which matters on a 2-core CI machine.
# Warnings are not errors here (scripts/test.sh makes them so): with ASan, gcc 12 reports
# -Wmaybe-uninitialized inside libstdc++'s <regex>, which is not tinviz's code.
cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" \
  -DTINVIZ_SANITIZE=ON
cmake --build build-asan -j2
# Leak detection stays on: PoCL (the OpenCL driver) gave no leak reports in this suite
# (docs/reliability.md), so no suppressions are needed. halt_on_error: the first report fails
# the test that made it.
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:halt_on_error=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
# The browser test is left out: under ASan a full 512x512 frame took 4-7 s here, past its 20 s
# budget for the page to settle after several edits. It found no sanitizer report before it
# timed out, and viewer_server_test still drives the same server and Viewer under ASan.
# A failing test is run once more (--repeat until-pass:2), for one reason: LeakSanitizer's own
# tracer sometimes crashes while it stops the threads at exit ("Tracer caught signal 11 ...
# LeakSanitizer has encountered a fatal error", google/sanitizers#1353), more often on a loaded
# machine; it did so once in 737 tests here, in a CLI run with PoCL's threads alive. What tinviz
# itself gets wrong is found on the same fixed inputs every time, so it fails both tries; ctest
# lists every test that needed the second.
ctest --test-dir build-asan --output-on-failure -j2 --repeat until-pass:2 -E '^viewer_browser_test$' "$@"
