#!/usr/bin/env python3
"""The scene of one node of the two-node load run (scripts/run_load_bench.sh, doc/scaling.md): bench/load_scene.yaml
restricted to some of its tracked bodies, with the static edges whose parent is one of them and the watches whose
source tip hangs from one of them. Everything else (interpolation, bound_sigmas, frames) is kept.
  split_load_scene.py <load_scene.yaml> <out.yaml> <frame> [<frame> ...]"""
import sys

import yaml


def main(source, out, frames):
    with open(source) as f:
        scene = yaml.safe_load(f)
    known = {b["frame"] for b in scene["tracked_bodies"]}
    unknown = sorted(set(frames) - known)
    if unknown:
        sys.exit("split_load_scene: no tracked body %s in %s" % (", ".join(unknown), source))
    scene["tracked_bodies"] = [b for b in scene["tracked_bodies"] if b["frame"] in frames]
    scene["static_edges"] = [e for e in scene["static_edges"] if e["parent"] in frames]
    children = {e["child"] for e in scene["static_edges"]}
    scene["watches"] = [w for w in scene["watches"] if w["source"] in children]
    with open(out, "w") as f:
        f.write("# Written by scripts/split_load_scene.py from %s: bodies %s.\n" % (source, " ".join(frames)))
        yaml.safe_dump(scene, f, sort_keys=False)
    return 0


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1], sys.argv[2], sys.argv[3:]))
