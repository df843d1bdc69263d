#!/usr/bin/env python3
"""Per-call figures from a callgrind output file recorded with --toggle-collect (only the toggled function's
calls are collected): total collected instructions, the number of calls of a marker function that runs exactly
once per toggled call (e.g. surgnav::TrackedBody::ingest for surgnav_node's onTrackerMessage), and the calls of
allocation functions (malloc, operator new) inside, each divided by that number.
  callgrind_per_call.py <callgrind.out> <marker function substring>"""
import re
import sys


def main(path, marker):
    names = {}
    total = 0
    calls_to = {}
    cfn = None
    pending_calls = None
    with open(path, errors="replace") as f:
        for line in f:
            line = line.rstrip("\n")
            m = re.match(r"(c?fn)=\((\d+)\)(?: (.*))?$", line)
            if m:
                kind, ident, name = m.groups()
                if name is not None:
                    names[ident] = name
                if kind == "cfn":
                    cfn = names.get(ident, ident)
                continue
            if line.startswith("summary:") or line.startswith("totals:"):
                total = max(total, int(line.split()[1]))
                continue
            m = re.match(r"calls=(\d+)", line)
            if m:
                pending_calls = int(m.group(1))
                continue
            if pending_calls is not None:
                calls_to[cfn] = calls_to.get(cfn, 0) + pending_calls
                pending_calls = None
    markers = sum(c for n, c in calls_to.items() if marker in n)
    allocs = sum(c for n, c in calls_to.items()
                 if re.search(r"^(malloc|calloc|realloc|aligned_alloc|posix_memalign)$", n) and "tbb" not in n)
    if markers == 0:
        print("no calls of '%s' recorded" % marker)
        return 1
    print("calls %d  Ir per call %.0f  allocations per call %.2f" % (markers, total / markers, allocs / markers))
    top = sorted(((c, n) for n, c in calls_to.items()
                  if re.search(r"(malloc|operator new)", n)), reverse=True)[:3]
    for c, n in top:
        print("  %8d  %s" % (c, n[:150]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
