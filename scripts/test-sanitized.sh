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
# Leak detection stays on, with one suppression (scripts/lsan-suppressions.txt): PoCL, the
# OpenCL driver, leaks an object each time it compiles a kernel that its own cache lacks, which
# on a fresh machine is every test's first build. halt_on_error: the first report fails the test
# that made it. use_sigaltstack=0: PoCL initialises LLVM, which replaces the alternate
# signal stack of the thread it runs in by a malloc'ed one wherever ASan's is smaller than LLVM
# wants (on the AMD EPYC machines here, MINSIGSTKSZ is 13504 bytes); when that thread exits, ASan
# tries to munmap LLVM's heap block and aborts every OpenCL run ("AddressSanitizer failed to
# deallocate 0x134c0 (79040) bytes ... unable to unmap"). Without its own alternate stack ASan
# still reports every memory error; only a stack overflow shows as a plain SEGV.
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:halt_on_error=1:use_sigaltstack=0}"
export LSAN_OPTIONS="${LSAN_OPTIONS:-suppressions=$PWD/scripts/lsan-suppressions.txt}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
# The browser test is left out: under ASan a full 512x512 frame took 4-7 s here, past its 20 s
# budget for the page to settle after several edits. It found no sanitizer report before it
# timed out, and viewer_server_test still drives the same server and Viewer under ASan.
#
# A failed test is run again for one reason only: LeakSanitizer's own tracer sometimes crashes
# while it stops the threads at exit ("Tracer caught signal 11 ... LeakSanitizer has encountered a
# fatal error", google/sanitizers#1353), after the test's body has finished; on a loaded CI machine
# it hit 4 of 906 tests twice in a row. scripts/lsan_tracer_crashes.py reads every failure's
# output: if any failure lacks that crash, or shows a memory error, a leak or undefined behaviour,
# the run fails at once; if all of them are the crash, those tests (and only they) get up to three
# more tries, one at a time, with LeakSanitizer not scanning dynamic TLS
# (intercept_tls_get_addr=0). On 2026-12-20 two tests crashed so on every try
# (`OpenClHost.KernelSourcesAreCompleteAndBuildErrorsCarryTheLog`, `...ProgramCacheIs...`): the
# tracer read a garbage dynamic-TLS range ("DTLS 8 at 0x91d-0x800001a1f" with
# LSAN_OPTIONS=verbosity=1), the runtime's misdetection of glibc's TLS block layout
# (google/sanitizers#1322); without that scan they pass, and leaks are still reported.
# The crash also hits the tinviz processes that tests start (most often those that load the
# OpenImageIO module: 3 of 6 runs of Animate.ViewsMoviesAndErrors here, none of 6 with
# intercept_tls_get_addr=0); under ASan such a process exits 1, which the test sees as a failure,
# so tests print a failed child's stderr (tests/support/test_cli.h), where this script finds it.
# The GPU bundle's test is left out too: it checks what a script packs (the sanitized binary
# would bundle the sanitizers' runtimes), and the binary it runs is tested everywhere else.
report="$PWD/build-asan/sanitized-junit.xml"
if ctest --test-dir build-asan --output-on-failure -j2 --output-junit "$report" -E '^(viewer_browser_test|gpu_bundle_test)$' "$@"; then
  exit 0
fi
if ! python3 scripts/lsan_tracer_crashes.py "$report"; then
  exit 1
fi
echo "test-sanitized.sh: the failures above were LeakSanitizer's tracer crash; running those tests again"
ASAN_OPTIONS="$ASAN_OPTIONS:intercept_tls_get_addr=0" \
  ctest --test-dir build-asan --output-on-failure -j1 --rerun-failed --repeat until-pass:3
