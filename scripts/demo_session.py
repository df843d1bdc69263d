#!/usr/bin/env python3
"""A complete headless navigation session against surgnav_node and the simulated tracker.

1. pivot-calibrate the pointer from its live stream (calibrate_pivot START / STOP_AND_SOLVE, store);
2. collect each CT fiducial with the pointer tip (collect_point) and register CT to the patient reference
   (register_points, store);
3. navigate: print the pointer tip in CT with its 95 % bound and predicted error beside the true error;
4. print a summary table and write a PNG of the true error and the predicted bound over time.

Exit status 0 only if the whole workflow succeeded. Started by scripts/run_demo.sh (make demo).
"""
import argparse
import math
import os
import sys
import threading

import rospy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point, PointStamped, PoseArray
from std_msgs.msg import String

# The sibling module demo_common: from the source directory also when run through a catkin relay script (whose own
# directory holds relays, not the modules).
sys.path.insert(0, os.path.dirname(os.path.realpath(__file__)))
import demo_common as dc  # noqa: E402
from surgnav.msg import ErrorBound  # noqa: E402
from surgnav.srv import CalibratePivot, CalibratePivotRequest, CollectPoint, RegisterPoints  # noqa: E402

NODE = dc.NODE
SIM = dc.SIM


class Session:
    """The simulator's phase, the true tip in CT, and the navigation samples of one watch."""

    def __init__(self, args, watch="pointer_tip_in_ct"):
        self.args = args
        self.watch = watch
        self.lock = threading.Lock()
        self.phase = ""
        self.phase_event = threading.Condition(self.lock)
        self.truth = {}  # stamp (ns) -> true tip in CT (m)
        self.samples = []  # (t, true error, bound, rms, worst case) during navigation
        self.navigating = False
        self.valid_prev = None
        self.loss_episodes = 0
        self.invalid_messages = 0
        self.diagnostics = {}
        self.last_print = 0.0
        self.t0 = None

    @staticmethod
    def key(stamp):
        return int(round(stamp.to_nsec() / 1e4))  # 10 us bins

    # ---- subscriptions
    def on_phase(self, msg):
        with self.lock:
            self.phase = msg.data
            self.phase_event.notify_all()

    def on_truth(self, msg):
        with self.lock:
            self.truth[self.key(msg.header.stamp)] = (msg.point.x, msg.point.y, msg.point.z)
            if len(self.truth) > 5000:
                for k in sorted(self.truth)[:2500]:
                    del self.truth[k]

    def on_diagnostics(self, msg):
        for s in msg.status:
            if s.name.startswith("surgnav: "):
                self.diagnostics[s.name[9:]] = {kv.key: kv.value for kv in s.values}

    def on_bound(self, msg):
        if msg.name != self.watch or not self.navigating:
            return
        with self.lock:
            if self.valid_prev is True and not msg.valid:
                self.loss_episodes += 1
            self.valid_prev = msg.valid
            if not msg.valid:
                self.invalid_messages += 1
                return
            # The node's stamps pass through double seconds (about 0.2 us resolution): match within 10 us.
            k = self.key(msg.header.stamp)
            truth = self.truth.get(k, self.truth.get(k - 1, self.truth.get(k + 1)))
        if truth is None:
            return
        err = math.sqrt((msg.point.x - truth[0]) ** 2 + (msg.point.y - truth[1]) ** 2 + (msg.point.z - truth[2]) ** 2)
        t = msg.header.stamp.to_sec()
        if self.t0 is None:
            self.t0 = t
        self.samples.append((t - self.t0, err, msg.bound, msg.rms, msg.worst_case))
        if t - self.last_print >= 0.5:
            self.last_print = t
            print("  t=%5.1f s  tip in ct (%7.2f %7.2f %7.2f) mm   95%% bound %5.2f mm   predicted rms %5.2f mm   "
                  "true error %5.2f mm %s%s" % (t - self.t0, 1e3 * msg.point.x, 1e3 * msg.point.y, 1e3 * msg.point.z,
                                                1e3 * msg.bound, 1e3 * msg.rms, 1e3 * err,
                                                "" if err <= msg.bound else "(outside)", self.line_suffix()), flush=True)

    def line_suffix(self):
        """More state for the navigation lines (none here)."""
        return ""

    # ---- sequencing
    def wait_phase(self, predicate, timeout):
        deadline = rospy.get_time() + timeout
        with self.lock:
            while not predicate(self.phase):
                remaining = deadline - rospy.get_time()
                if remaining <= 0 or rospy.is_shutdown():
                    raise RuntimeError("timed out waiting for the simulator phase (now '%s')" % self.phase)
                self.phase_event.wait(min(remaining, 0.2))
            return self.phase


def subscribe(s):
    """The subscriptions of a session: phase, true tip, ErrorBound, diagnostics."""
    rospy.Subscriber(SIM + "/phase", String, s.on_phase)
    rospy.Subscriber(SIM + "/ground_truth/pointer_tip_in_ct", PointStamped, s.on_truth, queue_size=1000)
    rospy.Subscriber(NODE + "/error_bounds", ErrorBound, s.on_bound, queue_size=1000)
    rospy.Subscriber("/diagnostics", DiagnosticArray, s.on_diagnostics)


def calibrate_pivot(s):
    """Step 1: the live pivot calibration of the pointer (stored). Returns the CalibratePivot response."""
    rospy.wait_for_service(NODE + "/calibrate_pivot", timeout=30)
    pivot = rospy.ServiceProxy(NODE + "/calibrate_pivot", CalibratePivot)
    print("== 1. pivot calibration: waiting for the pointer to pivot in the divot", flush=True)
    s.wait_phase(lambda p: p == "pivot", 60)
    r = pivot(tool_frame="pointer", tip_frame="pointer_tip", action=CalibratePivotRequest.START)
    if not r.success:
        dc.fail("calibrate_pivot START: " + r.message)
    s.wait_phase(lambda p: p not in ("pivot", "start"), 60)
    r = pivot(tool_frame="pointer", tip_frame="pointer_tip", action=CalibratePivotRequest.STOP_AND_SOLVE,
              reject_outliers=True, store=True)
    if not r.success:
        dc.fail("calibrate_pivot STOP_AND_SOLVE: " + r.message)
    print("   " + r.message, flush=True)
    return r


def register_ct(s, fiducials_ct):
    """Step 2: each CT fiducial collected with the pointer, then CT registered to the patient reference (stored).
    Returns (the collected points, the RegisterPoints response)."""
    for name in ("collect_point", "register_points"):
        rospy.wait_for_service(NODE + "/" + name, timeout=30)
    collect = rospy.ServiceProxy(NODE + "/collect_point", CollectPoint)
    register = rospy.ServiceProxy(NODE + "/register_points", RegisterPoints)
    print("== 2. registration: collecting %d fiducials with the pointer" % len(fiducials_ct.poses), flush=True)
    collected = []
    for k in range(len(fiducials_ct.poses)):
        s.wait_phase(lambda p, k=k: p == "fiducial %d" % k, 30)
        r = collect(tip_frame="pointer_tip", reference_frame="patient_ref", duration=1.5, max_motion=2e-3, timeout=2.8)
        if not r.success:
            dc.fail("collect_point for fiducial %d: %s" % (k, r.message))
        collected.append(r.point.point)
        print("   fiducial %d: (%.2f, %.2f, %.2f) mm in patient_ref, %d samples, rms %.2f mm" % (
            k, 1e3 * r.point.point.x, 1e3 * r.point.point.y, 1e3 * r.point.point.z, r.samples, 1e3 * r.rms), flush=True)
    moving = [Point(p.position.x, p.position.y, p.position.z) for p in fiducials_ct.poses]
    centroid = Point(*[sum(getattr(p, a) for p in moving) / len(moving) for a in "xyz"])
    r = register(fixed_frame="patient_ref", moving_frame="ct", fixed_points=collected, moving_points=moving,
                 fle_rms=0.0, targets=[centroid], store=True)
    if not r.success:
        dc.fail("register_points: " + r.message)
    print("   " + r.message, flush=True)
    print("   predicted TRE at the fiducial centroid: %.2f mm RMS" % (1e3 * r.tre_rms[0]), flush=True)
    return collected, r


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", default="build/demo")
    parser.add_argument("--navigate", type=float, default=40.0, help="s of navigation to record")
    args = parser.parse_args(rospy.myargv()[1:])
    os.makedirs(args.out, exist_ok=True)
    rospy.init_node("surgnav_demo", disable_signals=True)
    s = Session(args)
    subscribe(s)
    fiducials_ct = rospy.wait_for_message(SIM + "/ground_truth/fiducials_ct", PoseArray, timeout=30)
    pivot_result = calibrate_pivot(s)
    collected, fre_result = register_ct(s, fiducials_ct)

    # 3. Navigation.
    print("== 3. navigation: pointer tip in CT (%.0f s)" % args.navigate, flush=True)
    s.wait_phase(lambda p: p == "trace", 60)
    s.navigating = True
    deadline = rospy.get_time() + args.navigate
    while rospy.get_time() < deadline and not rospy.is_shutdown():
        rospy.sleep(0.1)
    s.navigating = False

    # 4. Summary.
    n = len(s.samples)
    if n < 100:
        dc.fail("only %d navigation samples matched with the ground truth" % n)
    inside = sum(1 for x in s.samples if x[1] <= x[2]) / n
    true_rms = math.sqrt(sum(x[1] ** 2 for x in s.samples) / n)
    pred_rms = math.sqrt(sum(x[3] ** 2 for x in s.samples) / n)
    diag = s.diagnostics.get("pointer", {})
    rejected = sum(int(v) for k, v in diag.items() if k.startswith("rejected") and v.isdigit())
    rows = [
        ("pivot residual (RMS tip distance)", "%.3f mm" % (1e3 * pivot_result.residual_rms)),
        ("pivot poses used / rejected", "%d / %d" % (pivot_result.poses_used, pivot_result.poses_rejected)),
        ("pivot angular spread", "%.1f deg" % math.degrees(pivot_result.angular_spread)),
        ("FRE (RMS over %d fiducials)" % len(collected), "%.3f mm" % (1e3 * fre_result.fre_rms)),
        ("FLE used (%s)" % ("estimated from FRE"), "%.3f mm" % (1e3 * fre_result.fle_rms_used)),
        ("predicted TRE at fiducial centroid", "%.3f mm" % (1e3 * fre_result.tre_rms[0])),
        ("predicted tip error (RMS of rms)", "%.3f mm" % (1e3 * pred_rms)),
        ("actual tip error (RMS)", "%.3f mm" % (1e3 * true_rms)),
        ("true error inside 95 % bound", "%.1f %% of %d samples" % (100 * inside, n)),
        ("invalid ErrorBound messages", "%d" % s.invalid_messages),
        ("tracking-loss episodes", "%d" % s.loss_episodes),
        ("pointer messages received / rejected", "%s / %d" % (diag.get("received", "?"), rejected)),
    ]
    dc.print_table(rows)
    write_plot(s.samples, os.path.join(args.out, "demo_tip_error.png"))
    if inside < 0.5:
        dc.fail("the true error left the 95 %% bound in %.0f %% of samples: the error model is not credible" %
             (100 * (1 - inside)))
    print("DEMO OK", flush=True)
    return 0


def write_plot(samples, path, title="surgnav demo: pointer tip in CT", events=(), shaded=(), legend="upper right"):
    """The tip-error plot: true error, 95 % bound and predicted RMS over navigation time (s, mm). events: (t, label,
    colour) vertical lines; shaded: (t0, t1, label) spans; legend: its matplotlib location."""
    plt = dc.pyplot()
    if plt is None:
        return
    # Break the lines where tracking was lost (no valid sample for more than 0.1 s).
    rows = []
    for prev, x in zip([None] + samples[:-1], samples):
        if prev is not None and x[0] - prev[0] > 0.1:
            rows.append((0.5 * (x[0] + prev[0]),) + (float("nan"),) * 4)
        rows.append(x)
    t = [x[0] for x in rows]
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(t, [1e3 * x[1] for x in rows], lw=0.8, label="true tip error")
    ax.plot(t, [1e3 * x[2] for x in rows], lw=1.2, label="95 % bound")
    ax.plot(t, [1e3 * x[3] for x in rows], lw=1.0, ls="--", label="predicted RMS error")
    ax.set_xlabel("navigation time (s)")
    ax.set_ylabel("mm")
    for i, (t0, t1, label) in enumerate(shaded):
        ax.axvspan(t0, t1, color="tab:red", alpha=0.12, lw=0, label=label if i == 0 else None)
    for t_event, label, colour in events:
        ax.axvline(t_event, color=colour, lw=1.2, ls=":", label=label)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc=legend)
    dc.save_figure(fig, path)


if __name__ == "__main__":
    dc.run(main)
