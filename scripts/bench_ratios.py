#!/usr/bin/env python3
"""Pairs Google Benchmark results named '<ratio>/ours' and '<ratio>/peer' (median aggregates) and prints
'ratio <ratio> <ours/peer>' for each pair found in the given JSON files."""
import json
import sys


def medians(paths):
    times = {}
    for path in paths:
        with open(path) as f:
            data = json.load(f)
        for b in data.get("benchmarks", []):
            if b.get("run_type") == "aggregate" and b.get("aggregate_name") != "median":
                continue
            if b.get("error_occurred"):  # skipped (e.g. no ROS master): no figure
                print("skipped %s: %s" % (b["name"], b.get("error_message", "")), file=sys.stderr)
                continue
            name = b.get("run_name", b["name"])
            # Strip benchmark-added suffixes such as '/real_time' or '/threads:4'.
            parts = name.split("/")
            if len(parts) < 2:
                continue
            key = (parts[0], parts[1])
            times[key] = b["real_time"]
            for q in ("p50_us", "p99_us"):  # percentile counters, where a benchmark reports them
                if q in b:
                    times[(parts[0] + "_" + q[:3], parts[1])] = b[q]
    return times


def main(paths):
    times = medians(paths)
    found = 0
    for (ratio, side), t in sorted(times.items()):
        if side != "ours" or (ratio, "peer") not in times or times[(ratio, "peer")] <= 0:
            continue
        print("ratio %s %.3f" % (ratio, t / times[(ratio, "peer")]))
        found += 1
    if not found:
        print("no benchmark pairs found", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
