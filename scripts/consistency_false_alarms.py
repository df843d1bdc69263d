#!/usr/bin/env python3
"""The consistency check's false-alarm rate (make false-alarms MINUTES=10; doc/consistency.md): surgnav_node on
config/consistency_scene.yaml beside the simulator looping its default 100 s scenario, with no bump.

The check `second_reference` is armed (~capture_relation) and CT is registered with the simulator's true fiducials
(so the guarded watch is valid); then for MINUTES of ROS time every ~consistency message is recorded. Printed:
- per message and per distinct stamp (each tracker sample reaches the check twice, once per reference, and the
  first of the two re-evaluates the previous stamp), the fraction INCONSISTENT against the nominal 1 - confidence;
- the alarm episodes (runs of consecutive INCONSISTENT stamps) and the guarded watch's INCONSISTENT messages;
- the distribution of d2: its mean (6 if C were the covariance of the discrepancy), the lag-1 autocorrelation of
  successive d2 (how independent successive tests are), and the observed vs nominal rate at other confidences from
  the same d2 values.
Exit status 0 when the run recorded at least 80 % of the expected evaluations. Started by scripts/run_demo.sh
(SCENARIO=false_alarms); not part of CI.
"""
import argparse
import os
import sys

import numpy as np
import rospy
from geometry_msgs.msg import Point, PoseArray

# The sibling modules: from the source directory also when run through a catkin relay script (whose own
# directory holds relays, not the modules).
sys.path.insert(0, os.path.dirname(os.path.realpath(__file__)))
import consistency_figures as cf  # noqa: E402
import demo_common as dc  # noqa: E402
from surgnav.msg import Consistency, ErrorBound
from surgnav.srv import CaptureRelation, RegisterPoints

NODE = dc.NODE
SIM = dc.SIM
CHECK = "second_reference"
GUARDED = "pointer_tip_in_ct"
RATE = 60.0  # Hz, the simulator's default


class Recorder:
    def __init__(self):
        self.recording = False
        self.checks = []   # (stamp s, valid, status, d2, threshold, confidence)
        self.guarded = {}  # status -> count of the guarded watch's messages

    def on_consistency(self, msg):
        if self.recording and msg.name == CHECK:
            self.checks.append((msg.header.stamp.to_sec(), msg.valid, msg.status, msg.d2, msg.threshold,
                                msg.confidence))

    def on_bound(self, msg):
        if self.recording and msg.name == GUARDED:
            self.guarded[msg.status] = self.guarded.get(msg.status, 0) + 1


def arm(fiducials_ref, fiducials_ct):
    """Registers CT with the true fiducials and captures the relation (retried across an occlusion)."""
    for name in ("capture_relation", "register_points"):
        rospy.wait_for_service(NODE + "/" + name, timeout=30)
    register = rospy.ServiceProxy(NODE + "/register_points", RegisterPoints)
    pts = lambda a: [Point(p.position.x, p.position.y, p.position.z) for p in a.poses]
    r = register(fixed_frame="patient_ref", moving_frame="ct", fixed_points=pts(fiducials_ref),
                 moving_points=pts(fiducials_ct), fle_rms=0.00025, store=True)
    if not r.success:
        raise RuntimeError("register_points: " + r.message)
    capture = rospy.ServiceProxy(NODE + "/capture_relation", CaptureRelation)
    for _ in range(5):
        cap = capture(name=CHECK, duration=2.0)
        if cap.success:
            print("armed: " + cap.message, flush=True)
            return
        print("capture_relation: %s (retrying)" % cap.message, flush=True)
    raise RuntimeError("capture_relation failed: " + cap.message)


def autocorrelation(x):
    x = np.asarray(x, float) - np.mean(x)
    return float(np.dot(x[:-1], x[1:]) / np.dot(x, x)) if len(x) > 2 else float("nan")


def report(rec, minutes):
    msgs = rec.checks
    valid = [c for c in msgs if c[1]]
    if not valid:
        raise RuntimeError("no valid ~consistency message")
    threshold, confidence = valid[0][4], valid[0][5]
    by_stamp = {}
    for c in valid:
        by_stamp.setdefault(c[0], c)
    stamps = sorted(by_stamp)
    d2 = np.array([by_stamp[t][3] for t in stamps])
    alarms = d2 > threshold
    n_msg_alarm = sum(1 for c in valid if c[2] == "INCONSISTENT")
    expected = (1.0 - confidence) * len(stamps)
    mean_d2 = float(np.mean(d2))
    rows = [
        ("recorded", "%.1f min of ROS time, %d messages (%d valid)" % (minutes, len(msgs), len(valid))),
        ("distinct stamps evaluated", "%d (%.2f messages per stamp)" % (len(stamps), len(valid) / len(stamps))),
        ("INCONSISTENT messages", "%d of %d = %.2e" % (n_msg_alarm, len(valid), n_msg_alarm / len(valid))),
        ("INCONSISTENT stamps", "%d of %d = %.2e (nominal 1 - confidence = %.1e: %.1f expected)" % (
            int(alarms.sum()), len(stamps), alarms.mean(), 1.0 - confidence, expected)),
        ("alarm episodes", "%d (runs of consecutive INCONSISTENT stamps)" % cf.episodes(alarms)),
        ("guarded watch messages by status", ", ".join("%s %d" % kv for kv in sorted(rec.guarded.items()))),
        ("d2: mean / median / max", "%.2f / %.2f / %.2f (chi2(6): 6 / 5.35; threshold %.2f)" % (
            mean_d2, float(np.median(d2)), float(d2.max()), threshold)),
        ("d2 lag-1 autocorrelation", "%.3f (successive stamps; 0 = independent tests)" % autocorrelation(d2)),
        ("rate predicted from the mean d2", "%.1e per test (chi2(6) scaled by mean d2 / 6 = %.2f)" % (
            cf.chi2_sf6(threshold * 6.0 / mean_d2), mean_d2 / 6.0)),
    ]
    for c in (0.9, 0.99, 0.999):
        thr = cf.chi2inv6(c)
        x = d2 > thr
        rows.append(("at confidence %.3f (d2 > %.2f)" % (c, thr), "%.2e of stamps (nominal %.0e), %d episodes" % (
            x.mean(), 1.0 - c, cf.episodes(x))))
    dc.print_table(rows, "false alarms of '%s' (confidence %.3f), no bump" % (CHECK, confidence))
    return len(stamps)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", default="build/demo")
    parser.add_argument("--minutes", type=float, default=10.0, help="minutes of ROS time to record")
    args = parser.parse_args(rospy.myargv()[1:])
    os.makedirs(args.out, exist_ok=True)
    rospy.init_node("surgnav_false_alarms", disable_signals=True)
    rec = Recorder()
    rospy.Subscriber(NODE + "/consistency", Consistency, rec.on_consistency, queue_size=1000)
    rospy.Subscriber(NODE + "/error_bounds", ErrorBound, rec.on_bound, queue_size=1000)
    fiducials_ref = rospy.wait_for_message(SIM + "/ground_truth/fiducials_ref", PoseArray, timeout=30)
    fiducials_ct = rospy.wait_for_message(SIM + "/ground_truth/fiducials_ct", PoseArray, timeout=30)
    arm(fiducials_ref, fiducials_ct)
    print("recording %.1f min of navigation without a bump" % args.minutes, flush=True)
    rec.recording = True
    start = rospy.get_time()
    deadline = start + 60.0 * args.minutes
    next_print = start + 60.0
    while rospy.get_time() < deadline and not rospy.is_shutdown():
        rospy.sleep(0.5)
        if rospy.get_time() >= next_print:
            next_print += 60.0
            n = sum(1 for c in rec.checks if c[2] == "INCONSISTENT")
            print("  %.0f min: %d messages, %d INCONSISTENT" % ((rospy.get_time() - start) / 60.0, len(rec.checks), n),
                  flush=True)
    rec.recording = False
    stamps = report(rec, (rospy.get_time() - start) / 60.0)
    if stamps < 0.8 * RATE * 60.0 * args.minutes:
        print("FALSE-ALARM RUN INCOMPLETE: %d distinct stamps of %.0f expected" % (stamps, RATE * 60.0 * args.minutes))
        return 1
    print("FALSE-ALARM RUN OK", flush=True)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except Exception as e:
        print("FALSE-ALARM RUN FAILED: %s" % e, flush=True)
        sys.exit(1)
