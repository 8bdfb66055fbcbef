#!/usr/bin/env python3
"""Start-up of tinviz commands as whole processes (issue 9 §4, docs/performance.md "Start-up").

For each command: the median over --runs of the wall time and of the CPU time (user + system,
which the load of a shared machine inflates less than the wall time), and for a render the
frame time it logs ("... in N ms"), so that wall − frame is what the process adds to a frame.

  python3 bench/start_up.py --tinviz build/tinviz --runs 20
"""
import argparse
import os
import re
import resource
import statistics
import subprocess
import tempfile
import time

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "data")


def commands(out):
    green, red = os.path.join(DATA, "coloc-green.tif"), os.path.join(DATA, "coloc-red.tif")
    mesc = os.path.join(DATA, "mesc-spindle-3ch.tif")
    found = all(os.path.exists(p) for p in (green, red, mesc))
    listed = [("--help", ["--help"]), ("render --help", ["render", "--help"])]
    if found:
        listed += [
            ("info coloc (2 files)", ["info", green, red]),
            ("info mesc", ["info", mesc]),
            ("render coloc 512² PNG", ["render", green, red, "-o", os.path.join(out, "coloc")]),
            ("render mesc 512² PNG", ["render", mesc, "-o", os.path.join(out, "mesc")]),
        ]
    listed += [("render --demo 512² PNG", ["render", "--demo", "-o", os.path.join(out, "demo")])]
    return listed, found


def run_once(tinviz, args):
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([tinviz] + args, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"tinviz {' '.join(args)} failed: {done.stderr.strip()}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    # "rendered ... with <backend> (program loaded from cache in N ms) in <frame> ms -> out"
    frame = re.search(r" in ([0-9.]+) ms(?: \(adaptive[^)]*\))? -> ", done.stdout)
    return wall, cpu, float(frame.group(1)) / 1000 if frame else None


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tinviz", default="build/tinviz")
    parser.add_argument("--runs", type=int, default=20)
    o = parser.parse_args()
    with tempfile.TemporaryDirectory() as out:
        listed, found = commands(out)
        if not found:
            print(f"(real stacks not found in {DATA}: only --help and the demo)")
        print(f"{'command':28} {'wall ms':>8} {'cpu ms':>8} {'frame ms':>9} {'wall-frame':>10}")
        for name, args in listed:
            runs = [run_once(o.tinviz, args) for _ in range(o.runs if "render" not in args else max(3, o.runs // 2))]
            wall = statistics.median(r[0] for r in runs)
            cpu = statistics.median(r[1] for r in runs)
            frames = [r[2] for r in runs if r[2] is not None]
            if frames and "--help" not in args:
                frame = statistics.median(frames)
                print(f"{name:28} {wall*1e3:8.1f} {cpu*1e3:8.1f} {frame*1e3:9.1f} {(wall-frame)*1e3:10.1f}")
            else:
                print(f"{name:28} {wall*1e3:8.1f} {cpu*1e3:8.1f} {'':>9} {'':>10}")


if __name__ == "__main__":
    main()
