#!/usr/bin/env python3
"""Counts test cases in catkin's JUnit results and prints 'N passed, N failed'.

A test binary that crashed or never wrote its results leaves a MISSING-RESULT or an error entry behind
(catkin's run_tests writes one): it counts as failed. Exit status 1 on any failure or when nothing ran.
"""
import glob
import os
import sys
import xml.etree.ElementTree as ET


def main(results_dir):
    passed, failed, skipped = 0, 0, 0
    failures = []
    for path in sorted(glob.glob(os.path.join(results_dir, "**", "*.xml"), recursive=True)):
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError as e:
            failed += 1
            failures.append("%s: unreadable results (%s)" % (path, e))
            continue
        cases = root.iter("testcase")
        for case in cases:
            name = "%s.%s" % (case.get("classname", "?"), case.get("name", "?"))
            if case.find("failure") is not None or case.find("error") is not None:
                failed += 1
                failures.append("%s (%s)" % (name, os.path.basename(path)))
            elif case.find("skipped") is not None or case.get("status") == "notrun":
                skipped += 1
            else:
                passed += 1
    for f in failures:
        print("FAILED: " + f)
    print("%d passed, %d failed, %d skipped" % (passed, failed, skipped))
    return 1 if failed or passed == 0 else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "build/test_results"))
