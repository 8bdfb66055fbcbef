#!/usr/bin/env bash
# Did PoCL vectorise the ray casting kernels? Compiles each kernel afresh (empty PoCL and tinviz
# caches in a temporary folder), disassembles the work-group function PoCL generated, and counts
# its single-precision arithmetic: packed (8 or 16 floats per instruction, ymm/zmm registers)
# against scalar (one float, the *ss forms). A kernel whose per-sample work is vectorised shows
# mostly packed arithmetic.
#
#   bash bench/kernel_vectorisation.sh [path/to/tinviz]
# Needs objdump (binutils). Only meaningful for PoCL's CPU device.
set -euo pipefail
tinviz=${1:-build/tinviz}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

printf '%-8s %10s %10s %10s %8s\n' kernel packed scalar gathers packed%
for kernel in ray packet; do
    POCL_CACHE_DIR="$work/pocl-$kernel" TINVIZ_KERNEL_CACHE="$work/tinviz-$kernel" \
        "$tinviz" render --demo --kernel "$kernel" --width 64 --height 64 -o "$work/out-$kernel" >/dev/null
    so=$(find "$work/pocl-$kernel" -name 'tz_raycast*.so' | head -n 1)
    objdump -d --no-show-raw-insn "$so" >"$work/$kernel.s"
    # Arithmetic only (add, sub, mul, div, fma, min, max, sqrt, compares, conversions), not moves.
    ops='(add|sub|mul|div|fmadd[0-9]*|fmsub[0-9]*|fnmadd[0-9]*|min|max|sqrt|cmp[a-z]*|cvt[a-z0-9]*)'
    packed=$(grep -cE "\sv${ops}ps\s.*%[yz]mm" "$work/$kernel.s" || true)
    scalar=$(grep -cE "\sv${ops}ss\s" "$work/$kernel.s" || true)
    gathers=$(grep -cE "\svp?gather" "$work/$kernel.s" || true)
    printf '%-8s %10d %10d %10d %7.0f%%\n' "$kernel" "$packed" "$scalar" "$gathers" \
        "$(echo "100 * $packed / ($packed + $scalar)" | bc -l)"
done
