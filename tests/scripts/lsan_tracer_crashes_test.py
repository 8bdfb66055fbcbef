#!/usr/bin/env python3
"""scripts/lsan_tracer_crashes.py on CTest JUnit reports in the form CTest 3.25 writes them
(checked against one it wrote): only failures that are all LeakSanitizer's tracer crash, and
show no defect, are named for a rerun."""
import os
import subprocess
import sys
import tempfile
import unittest

SCRIPT = os.path.join(os.path.dirname(__file__), "..", "..", "scripts", "lsan_tracer_crashes.py")

CRASH = "[  PASSED  ] 1 test.\nTracer caught signal 11: addr=0x3910 pc=0x7ffa sp=0x7ffa\n" \
        "==14964==LeakSanitizer has encountered a fatal error.\n"


def case(name, status, output):
    failure = '<failure message="Failed"/>' if status == "fail" else ""
    return (f'<testcase name="{name}" classname="{name}" time="0.1" status="{status}">{failure}'
            f'<system-out>{output}</system-out></testcase>')


def report(*cases):
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<testsuite name="tinviz" tests="{}" failures="0">'
            .format(len(cases)) + "".join(cases) + "</testsuite>")


class TracerCrashes(unittest.TestCase):
    def run_script(self, xml):
        with tempfile.NamedTemporaryFile("w", suffix=".xml", delete=False) as f:
            f.write(xml)
        try:
            return subprocess.run([sys.executable, SCRIPT, f.name], capture_output=True, text=True)
        finally:
            os.unlink(f.name)

    def test_only_crashes_are_named_for_a_rerun(self):
        r = self.run_script(report(case("A.Crashed", "fail", CRASH), case("B.Fine", "run", "ok"),
                                   case("C.Crashed", "fail", CRASH)))
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual(r.stdout.split(), ["A.Crashed", "C.Crashed"])

    def test_a_real_failure_beside_a_crash_fails_without_rerun(self):
        r = self.run_script(report(case("A.Crashed", "fail", CRASH),
                                   case("B.Broken", "fail", "cli_test.cpp:302: Failure\nExpected equality")))
        self.assertEqual(r.returncode, 1)
        self.assertEqual(r.stdout, "")
        self.assertIn("B.Broken", r.stderr)
        self.assertNotIn("A.Crashed", r.stderr)

    def test_a_crash_with_a_sanitizer_report_is_a_real_failure(self):
        for defect in ("==1==ERROR: AddressSanitizer: heap-buffer-overflow on address",
                       "==1==ERROR: LeakSanitizer: detected memory leaks",
                       "host/io/loader.cpp:12:5: runtime error: signed integer overflow"):
            r = self.run_script(report(case("A.Mixed", "fail", defect + "\n" + CRASH)))
            self.assertEqual(r.returncode, 1, defect)
            self.assertIn("A.Mixed", r.stderr)

    def test_half_the_signature_is_not_the_crash(self):
        r = self.run_script(report(case("A.Segv", "fail", "Tracer caught signal 11: addr=0x0\n")))
        self.assertEqual(r.returncode, 1)

    def test_no_failure_and_unreadable_reports(self):
        self.assertEqual(self.run_script(report(case("B.Fine", "run", "ok"))).returncode, 1)
        self.assertEqual(self.run_script("<testsuite><testcase").returncode, 2)


if __name__ == "__main__":
    unittest.main()
