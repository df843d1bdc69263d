#!/usr/bin/env python3
"""The robot demo (make demo SCENARIO=robot): surgnav_node on config/robot_hand_eye_scene.yaml beside the simulated
arm, calibrate hand-eye, then navigate.

The simulator's arm first holds 15 poses with a tracked marker on its flange: the session takes each pose at the
stamp the simulator announces (~robot/hand_eye_pose) and calls ~calibrate_hand_eye by stamps (store), which puts the
robot's base in the tracker (Y) and the marker on the flange (X); both are printed against the simulator's truth
with their Mahalanobis distance under the reply's covariance. Then the arm sweeps an ultrasound probe over the
patient; the node knows only the URDF, the joint readings, the calibrated base and the scene's error model, the
simulator's true robot differs from it by errors drawn from that model (fixed link and image-calibration errors,
joint noise; include/surgnav/sim/sim_robot.h). For DURATION s this session matches every valid ErrorBound of the two watches (the image point in the tracker and in patient_ref) with
the simulator's ground truth at the same stamp, prints the point with its 95 % bound beside the true error, then
a summary table and a PNG of the true error against the predicted RMS and the bound.

Exit status 0 only if the run worked: the calibration stored, X and Y inside their predicted covariance (d^2 below
chi2inv(0.999, 6)), enough matched samples for each watch, at least 90 % of them inside the 95 % bound, and no
rejected or lost joint state. Started by scripts/run_demo.sh (SCENARIO=robot).
"""
import argparse
import math
import os
import sys
import threading

import numpy as np
import rospy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from std_msgs.msg import Header

# The sibling module demo_common: from the source directory also when run through a catkin relay script (whose own
# directory holds relays, not the modules).
sys.path.insert(0, os.path.dirname(os.path.realpath(__file__)))
import demo_common as dc  # noqa: E402
import sim_devices as sd  # noqa: E402
from surgnav.msg import ErrorBound  # noqa: E402
from surgnav.srv import CalibrateHandEye  # noqa: E402

NODE = dc.NODE
SIM = dc.SIM
# watch name -> the simulator's ground-truth topic of the same point
WATCHES = {
    "us_point_in_tracker": SIM + "/ground_truth/us_image_point",
    "us_point_in_patient_ref": SIM + "/ground_truth/us_image_point_in_patient_ref",
}
MIN_INSIDE = 0.90
MIN_MATCHED = 0.8  # of the ground-truth samples of the window (the rest: CPU stalls of this script)


def key(stamp):
    return int(round(stamp.to_nsec() / 1e4))  # 10 us bins: the node's stamps pass through double seconds


class Watch:
    def __init__(self, name):
        self.name = name
        self.truth = {}      # key -> true point (m)
        self.bounds = {}     # key -> (point (m), bound, rms) of the valid messages
        self.samples = []    # (t, true error, bound, rms) of the valid messages matched with the truth
        self.invalid = {}    # status -> count of invalid messages

    def match(self):
        """Pairs the valid messages with the ground truth at the same stamp (after the run: the truth may arrive
        after the node's message, they come by different connections). Returns the truth keys left unmatched."""
        matched = set()
        self.samples = []
        t0 = min(self.bounds) if self.bounds else 0
        for k in sorted(self.bounds):
            kk = next((c for c in (k, k - 1, k + 1) if c in self.truth), None)
            if kk is None:
                continue
            p, bound, rms_ = self.bounds[k]
            matched.add(kk)
            self.samples.append(((k - t0) * 1e-5, distance(p, self.truth[kk]), bound, rms_))
        return set(self.truth) - matched


CHI2_6_999 = 22.458


def pose_from_param(v):
    """(R, t) of [x, y, z, qx, qy, qz, qw]."""
    return sd.quaternion_matrix(v[3:]), np.array(v[:3])


def transform_error(tf, covariance, truth):
    """Translation (m) and rotation (rad) of the truth from a geometry_msgs/Transform, and d^2 under its 6x6
    covariance (message convention: [t_true - t; log(R_true R^T)])."""
    q = tf.rotation
    R = sd.quaternion_matrix([q.x, q.y, q.z, q.w])
    e = np.concatenate([truth[1] - np.array([tf.translation.x, tf.translation.y, tf.translation.z]),
                        sd.log_so3(truth[0] @ R.T)])
    return np.linalg.norm(e[:3]), np.linalg.norm(e[3:]), float(e @ np.linalg.solve(np.reshape(covariance, (6, 6)), e))


def calibrate_hand_eye():
    """Step 1: the hand-eye poses at the simulator's stamps, ~calibrate_hand_eye (stored). Returns the table rows and
    the problems found."""
    n = rospy.get_param(SIM + "/robot/hand_eye_poses")
    stamps, done = [], threading.Event()

    def on_pose(h):
        stamps.append(h.stamp)
        if len(stamps) == n:
            done.set()

    sub = rospy.Subscriber(SIM + "/robot/hand_eye_pose", Header, on_pose, queue_size=1000)
    print("== 1. hand-eye: the arm holds %d poses with the marker on its flange" % n, flush=True)
    if not done.wait(n * 4.0 + 30):
        dc.fail("the simulator announced %d of %d hand-eye poses" % (len(stamps), n))
    sub.unregister()
    rospy.sleep(0.2)  # the last pose's samples after its stamp reach the node
    calibrate = rospy.ServiceProxy(NODE + "/calibrate_hand_eye", CalibrateHandEye)
    r = calibrate(base_frame="base_link", hand_frame=rospy.get_param(SIM + "/robot/marker_link"),
                  sensor_frame="tracker", target_frame="arm_marker", stamps=stamps, store=True)
    if not r.success or not r.stored:
        dc.fail("calibrate_hand_eye: " + r.message)
    print("   " + r.message, flush=True)
    X = pose_from_param(rospy.get_param(SIM + "/robot/true_marker_mount"))
    Y = sd.inverse(pose_from_param(rospy.get_param(SIM + "/robot/true_base")))
    rows, problems = [], []
    for name, tf, cov, truth in (("X (marker on the flange)", r.hand_to_target, r.covariance_x, X),
                                 ("Y (tracker in the base)", r.base_to_sensor, r.covariance_y, Y)):
        dt, dr, d2 = transform_error(tf, cov, truth)
        C = np.reshape(cov, (6, 6))
        rows.append((name, "%.3f mm / %.3f deg from the truth (predicted RMS %.3f mm / %.3f deg), d^2 %.2f (6 dof)" %
                     (1e3 * dt, np.degrees(dr), 1e3 * math.sqrt(np.trace(C[:3, :3])),
                      np.degrees(math.sqrt(np.trace(C[3:, 3:]))), d2)))
        if d2 > CHI2_6_999:
            problems.append("%s outside its predicted covariance (d^2 %.1f > %.1f)" % (name, d2, CHI2_6_999))
    rows.append(("hand-eye residuals", "%.3f deg / %.3f mm RMS over %d poses, %d outliers" % (
        np.degrees(r.rotation_residual_rms), 1e3 * r.translation_residual_rms, len(r.residuals), len(r.outliers))))
    return rows, problems


def distance(a, b):
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))


class Session:
    def __init__(self):
        self.lock = threading.Lock()
        self.watches = {name: Watch(name) for name in WATCHES}
        self.recording = False
        self.first_valid = threading.Event()  # the node answers: the recording may start
        self.chain = {}
        self.t0 = None
        self.last_print = 0.0

    def on_truth(self, watch, msg):
        with self.lock:
            if self.recording:
                watch.truth[key(msg.header.stamp)] = (msg.point.x, msg.point.y, msg.point.z)

    def on_diagnostics(self, msg):
        for s in msg.status:
            if s.name == "surgnav: chain arm":
                self.chain = {kv.key: kv.value for kv in s.values}

    def on_bound(self, msg):
        w = self.watches.get(msg.name)
        if w is not None and msg.valid:
            self.first_valid.set()
        if w is None or not self.recording:
            return
        p = (msg.point.x, msg.point.y, msg.point.z)
        k = key(msg.header.stamp)
        with self.lock:
            if not msg.valid:
                w.invalid[msg.status] = w.invalid.get(msg.status, 0) + 1
                return
            w.bounds[k] = (p, msg.bound, msg.rms)
            truth = next((w.truth[c] for c in (k, k - 1, k + 1) if c in w.truth), None)
        t = msg.header.stamp.to_sec()
        if self.t0 is None:
            self.t0 = t
        if msg.name == "us_point_in_tracker" and truth is not None and t - self.last_print >= 2.0:
            self.last_print = t
            err = distance(p, truth)
            print("  t=%5.1f s  image point in tracker (%7.2f %7.2f %8.2f) mm   95%% bound %4.2f mm   predicted rms "
                  "%4.2f mm   true error %4.2f mm%s" % (t - self.t0, 1e3 * p[0], 1e3 * p[1], 1e3 * p[2],
                                                        1e3 * msg.bound, 1e3 * msg.rms, 1e3 * err,
                                                        "" if err <= msg.bound else " (outside)"), flush=True)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", default="build/demo")
    parser.add_argument("--duration", type=float, default=35.0, help="s of robot sweep to record")
    args = parser.parse_args(rospy.myargv()[1:])
    os.makedirs(args.out, exist_ok=True)
    rospy.init_node("surgnav_robot_demo", disable_signals=True)
    s = Session()
    for name, topic in WATCHES.items():
        rospy.Subscriber(topic, PointStamped, lambda m, w=s.watches[name]: s.on_truth(w, m), queue_size=1000)
    rospy.Subscriber(NODE + "/error_bounds", ErrorBound, s.on_bound, queue_size=1000)
    rospy.Subscriber("/diagnostics", DiagnosticArray, s.on_diagnostics)
    rospy.wait_for_service(NODE + "/lookup", timeout=30)
    deadline = rospy.get_time() + 30
    while not rospy.has_param(SIM + "/robot/image_point"):
        if rospy.get_time() > deadline:
            dc.fail("the simulator did not set up the robot (no %s/robot/image_point)" % SIM)
        rospy.sleep(0.1)
    image = rospy.get_param(SIM + "/robot/image_error")
    print("== the true robot (drawn once by the simulator from the scene's sigmas)", flush=True)
    print("   image calibration error: (%s) mm, (%s) mrad" % (
        ", ".join("%.3f" % (1e3 * v) for v in image[:3]), ", ".join("%.3f" % (1e3 * v) for v in image[3:])))
    for line in rospy.get_param(SIM + "/robot/origin_errors", []):
        f = line.split()
        print("   %s origin error: (%s) mm" % (f[0], ", ".join("%.3f" % (1e3 * float(v)) for v in f[1:4])))

    hand_eye_rows, problems = calibrate_hand_eye()
    dc.print_table(hand_eye_rows, "hand-eye against the simulator's truth")
    if not s.first_valid.wait(30):
        dc.fail("no valid ErrorBound from the node within 30 s")
    print("== 2. robot sweep: the ultrasound image point, 4 cm deep (%.0f s)" % args.duration, flush=True)
    s.recording = True
    start = rospy.get_time()
    while rospy.get_time() < start + args.duration and not rospy.is_shutdown():
        rospy.sleep(0.1)
    end = rospy.get_time()
    rospy.sleep(0.5)  # the last messages in flight
    s.recording = False

    rows = list(hand_eye_rows)
    for name, w in s.watches.items():
        with s.lock:
            # Ground truth of the window, leaving out its last 0.2 s (their ErrorBounds may still be in flight).
            w.truth = {k: p for k, p in w.truth.items() if k * 1e-5 <= end - 0.2}
            missing = len(w.match())
            truth_keys = w.truth
            samples = w.samples
        n = len(samples)
        inside = sum(1 for x in samples if x[1] <= x[2]) / n if n else 0.0
        invalid = sum(w.invalid.values())
        rows += [
            ("%s" % name, ""),
            ("  predicted error (RMS of rms)", "%.3f mm" % (1e3 * dc.rms([x[3] for x in samples]))),
            ("  actual error (RMS)", "%.3f mm" % (1e3 * dc.rms([x[1] for x in samples]))),
            ("  actual error (max)", "%.3f mm" % (1e3 * max([x[1] for x in samples], default=float("nan")))),
            ("  95 % bound (mean)", "%.3f mm" % (1e3 * sum(x[2] for x in samples) / n if n else float("nan"))),
            ("  true error inside 95 % bound", "%.1f %% of %d samples" % (100 * inside, n)),
            ("  invalid ErrorBound messages", "%d %s" % (invalid, dict(w.invalid) if w.invalid else "")),
            ("  ground-truth samples without a valid ErrorBound", "%d of %d" % (missing, len(truth_keys))),
        ]
        if n < MIN_MATCHED * max(len(truth_keys), 1) or n < 100:
            problems.append("%s: only %d of %d ground-truth samples matched" % (name, n, len(truth_keys)))
        if inside < MIN_INSIDE:
            problems.append("%s: the true error was inside the 95 %% bound in only %.1f %% of the samples"
                            % (name, 100 * inside))
    c = s.chain
    rows += [("chain arm: joint states received / accepted", "%s / %s" % (c.get("received", "?"), c.get("accepted", "?"))),
             ("chain arm: lost (joint absent or NaN) / rejected",
              "%s / %s" % (c.get("lost (joint absent or NaN)", "?"), c.get("rejected", "?")))]
    if not c:
        problems.append("no /diagnostics of chain arm")
    elif c.get("rejected") != "0" or c.get("lost (joint absent or NaN)") != "0":
        problems.append("joint states lost or rejected (last problem: %s)" % c.get("last problem", ""))
    dc.print_table(rows)
    write_plot(s.watches, os.path.join(args.out, "demo_robot_error.png"))
    if problems:
        dc.fail("; ".join(problems))
    print("DEMO OK", flush=True)
    return 0


def write_plot(watches, path):
    plt = dc.pyplot()
    if plt is None:
        return
    fig, axes = plt.subplots(len(watches), 1, figsize=(9, 3.2 * len(watches)), sharex=True)
    for ax, (name, w) in zip(axes, watches.items()):
        x = w.samples
        t = [v[0] for v in x]
        ax.plot(t, [1e3 * v[1] for v in x], lw=0.8, label="true error")
        ax.plot(t, [1e3 * v[2] for v in x], lw=1.2, label="95 % bound")
        ax.plot(t, [1e3 * v[3] for v in x], lw=1.0, ls="--", label="predicted RMS error")
        ax.set_ylabel("mm")
        ax.set_ylim(0.0, 1.2e3 * max([v[2] for v in x] + [v[1] for v in x], default=1e-3))
        ax.set_title("robot-held probe: image point, %s" % name.replace("us_point_in_", "in "))
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right")
    axes[-1].set_xlabel("time (s)")
    dc.save_figure(fig, path)


if __name__ == "__main__":
    dc.run(main)
