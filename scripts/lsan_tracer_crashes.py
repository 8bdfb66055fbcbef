#!/usr/bin/env python3
"""Reads a CTest JUnit report and says whether every failed test failed by LeakSanitizer's own
tracer crash, which is not tinviz's defect (google/sanitizers#1353).

Exit status 0: there were failures and each one's output shows the crash; their names are printed,
one per line, for the caller to run again. Exit status 1: some failure shows no such crash (those
are printed on stderr); the caller fails without a rerun. Exit status 2: the report is unreadable.

The crash, as it appears once the test body has finished (LSan's check runs at exit):
    Tracer caught signal 11: addr=0x3910 pc=0x7ffa122e80f0 sp=0x7ffa0edffd10
    ==14964==LeakSanitizer has encountered a fatal error.
A real leak prints "ERROR: LeakSanitizer: detected memory leaks" instead and is never rerun.
"""
import sys
import xml.etree.ElementTree as ET

SIGNATURE = ("Tracer caught signal", "LeakSanitizer has encountered a fatal error")
# Any sign of a defect of tinviz's own in the same output rules the rerun out, crash or not.
DEFECTS = ("ERROR: AddressSanitizer", "ERROR: LeakSanitizer: detected memory leaks", "runtime error:")


def main(path: str) -> int:
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        print(f"{path}: cannot read the CTest JUnit report: {e}", file=sys.stderr)
        return 2
    crashed, other = [], []
    for case in root.iter("testcase"):
        if case.get("status") not in ("fail", "failed") and case.find("failure") is None:
            continue
        text = "".join(case.itertext())
        name = case.get("name", "?")
        if all(s in text for s in SIGNATURE) and not any(d in text for d in DEFECTS):
            crashed.append(name)
        else:
            other.append(name)
    for name in other:
        print(f"failed, and not by LeakSanitizer's tracer crash: {name}", file=sys.stderr)
    if other or not crashed:
        return 1
    print("\n".join(crashed))
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print("usage: lsan_tracer_crashes.py CTEST_JUNIT_XML", file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
