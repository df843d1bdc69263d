"""What the demo sessions share (scripts/demo_session.py, demo_robot_session.py, demo_bump_session.py): the node's
and the simulator's names, the failure exit, the summary table, the matplotlib (Agg) figure and the entry point.

A module, not a program: the sessions import it from their own directory (also through a catkin relay script, see
import_siblings in each session), and CMakeLists.txt installs it beside them.
"""
import math
import sys

NODE = "/surgnav"
SIM = "/surgnav_sim_tracker"


def start(node_name, description):
    """The common start of a simulated-device session: --out (the output directory, created) and --seed, then
    rospy.init_node(node_name). Returns the parsed arguments."""
    import argparse
    import os
    import rospy
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--out", default="/tmp/surgnav_demo")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(rospy.myargv()[1:])
    os.makedirs(args.out, exist_ok=True)
    rospy.init_node(node_name, disable_signals=True)
    return args


def fail(msg):
    """Ends the session with "DEMO FAILED: <msg>" and exit status 1."""
    print("DEMO FAILED: " + msg, flush=True)
    sys.exit(1)


def print_table(rows, title="summary"):
    """Prints "== <title>" and the (label, value) rows, labels padded to one column."""
    print("== " + title, flush=True)
    width = max(len(r[0]) for r in rows)
    for k, v in rows:
        print("  %-*s  %s" % (width, k, v), flush=True)


def rms(values):
    """Root mean square of a sequence (nan when empty)."""
    values = list(values)
    return math.sqrt(sum(v * v for v in values) / len(values)) if values else float("nan")


def pyplot():
    """matplotlib.pyplot with the non-interactive Agg backend, or None (and a note) when matplotlib is missing."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("(python3-matplotlib missing: no plot)")
        return None
    return plt


def save_figure(fig, path):
    """Writes the figure (PNG, 110 dpi), closes it and prints "plot: <path>"."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt
    plt.close(fig)
    print("plot: " + path, flush=True)


def run(main):
    """The sessions' entry point: exit with main()'s status; a failure is reported, never a traceback alone."""
    try:
        sys.exit(main())
    except Exception as e:
        fail(str(e))
