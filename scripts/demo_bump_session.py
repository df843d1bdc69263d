#!/usr/bin/env python3
"""The bumped-reference demo (make demo SCENARIO=bump; doc/consistency.md): surgnav_node on
config/consistency_scene.yaml beside the simulator with config/bump_demo_sim.yaml.

The default workflow (pivot, fiducials, registration) and then:
1. ~capture_relation arms the check `second_reference` (patient_ref -> patient_ref2);
2. ~verify_point with the pointer resting on a CT landmark that is not a fiducial ("landmark 0");
3. navigation along the trace while the simulator knocks patient_ref relative to the patient (ground truth on
   ~ground_truth/bump): the time from the bump to the first INCONSISTENT ~consistency message and to the guarded
   watch going INCONSISTENT, the bump's size against the smallest change the check detects along its direction;
4. ~verify_point on the landmark again ("landmark 1"), after the bump;
5. a summary and the plot build/demo/demo_bump_tip_error.png: the unguarded watch's true error and bound (what
   navigation would show without the check) with the bump and the alarm marked.

Exit status 0 only if the workflow succeeded, no alarm fired before the bump (neither the check nor the guarded
watch INCONSISTENT) and the bump was caught (both INCONSISTENT after it). Started by scripts/run_demo.sh
(SCENARIO=bump).
"""
import argparse
import math
import os
import sys

import numpy as np
import rospy
from geometry_msgs.msg import Point, PointStamped, PoseArray, PoseStamped

# The sibling modules: from the source directory also when run through a catkin relay script (whose own
# directory holds relays, not the modules).
sys.path.insert(0, os.path.dirname(os.path.realpath(__file__)))
import consistency_figures as cf  # noqa: E402
import demo_common as dc  # noqa: E402
import demo_session as ds  # noqa: E402
from surgnav.msg import Consistency, ErrorBound  # noqa: E402
from surgnav.srv import CaptureRelation, LookupPose, VerifyPoint  # noqa: E402

CHECK = "second_reference"
GUARDED = "pointer_tip_in_ct"
UNGUARDED = "pointer_tip_in_ct_unguarded"


class BumpSession(ds.Session):
    """The default session's recorder on the unguarded watch, plus the check, the guarded watch and the bump."""

    def __init__(self, args):
        super().__init__(args, watch=UNGUARDED)
        self.checks = []     # (stamp s, status, d2, threshold, translation error, rotation error)
        self.guarded = []    # (stamp s, valid, status) of the guarded watch while navigating
        self.bump_stamp = None
        self.last_check = None

    def on_consistency(self, msg):
        if msg.name != CHECK:
            return
        row = (msg.header.stamp.to_sec(), msg.status, msg.d2, msg.threshold, msg.translation_error,
               msg.rotation_error)
        with self.lock:
            self.last_check = row
            if self.navigating:
                self.checks.append(row)

    def on_guarded(self, msg):
        if msg.name == GUARDED and self.navigating:
            with self.lock:
                self.guarded.append((msg.header.stamp.to_sec(), msg.valid, msg.status))

    def on_bump(self, msg):
        self.bump_stamp = msg.header.stamp.to_sec()
        print("  -- the simulator knocks patient_ref now (%.2f mm, ground truth)" %
              (1e3 * math.sqrt(msg.pose.position.x ** 2 + msg.pose.position.y ** 2 + msg.pose.position.z ** 2)),
              flush=True)

    def line_suffix(self):
        c = self.last_check
        return "" if c is None else "   check %s d2 %.1f" % (c[1], c[2])


def verify(s, landmark, label, args):
    """~verify_point on the landmark while the pointer rests on it (phase label). Returns the response."""
    s.wait_phase(lambda p: p == label, 90)
    r = rospy.ServiceProxy(dc.NODE + "/verify_point", VerifyPoint)(
        tip_frame="pointer_tip", image_frame="ct", landmark=landmark, landmark_rms=args.landmark_rms,
        duration=1.0, confidence=0.95)
    if not r.success:
        dc.fail("verify_point (%s): %s" % (label, r.message))
    print("   verify_point: " + r.message, flush=True)
    return r


def landmark_shift(bump_pose, landmark_ct, T_ref_ct):
    """|B^-1 p - p| (m): how far the bumped reference moves the landmark p (patient frame) in the navigation."""
    def rotation(q):
        x, y, z, w = q
        return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    p = rotation(T_ref_ct[3:]) @ np.array(landmark_ct) + np.array(T_ref_ct[:3])
    R, t = rotation(bump_pose[3:]), np.array(bump_pose[:3])
    return float(np.linalg.norm(R.T @ (p - t) - p))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", default="build/demo")
    parser.add_argument("--landmark-rms", type=float, default=0.0,
                        help="m, the landmark's own error (0: the simulator's CT landmark is exact)")
    args = parser.parse_args(rospy.myargv()[1:])
    os.makedirs(args.out, exist_ok=True)
    rospy.init_node("surgnav_demo_bump", disable_signals=True)
    s = BumpSession(args)
    ds.subscribe(s)
    rospy.Subscriber(dc.NODE + "/consistency", Consistency, s.on_consistency, queue_size=1000)
    rospy.Subscriber(dc.NODE + "/error_bounds", ErrorBound, s.on_guarded, queue_size=1000)
    rospy.Subscriber(dc.SIM + "/ground_truth/bump", PoseStamped, s.on_bump)
    fiducials_ct = rospy.wait_for_message(dc.SIM + "/ground_truth/fiducials_ct", PoseArray, timeout=30)
    landmark = rospy.wait_for_message(dc.SIM + "/ground_truth/landmark_ct", PointStamped, timeout=30).point
    change = np.array(rospy.get_param(dc.SIM + "/bump/relation_change"))
    bump_time = rospy.get_param(dc.SIM + "/bump/time")

    pivot_result = ds.calibrate_pivot(s)
    collected, fre_result = ds.register_ct(s, fiducials_ct)

    print("== 3. consistency check '%s': capture the relation patient_ref -> patient_ref2" % CHECK, flush=True)
    for name in ("capture_relation", "verify_point", "lookup"):
        rospy.wait_for_service(dc.NODE + "/" + name, timeout=30)
    cap = rospy.ServiceProxy(dc.NODE + "/capture_relation", CaptureRelation)(name=CHECK, duration=2.0)
    if not cap.success:
        dc.fail("capture_relation: " + cap.message)
    print("   " + cap.message, flush=True)
    live = rospy.ServiceProxy(dc.NODE + "/lookup", LookupPose)(target_frame="patient_ref", source_frame="patient_ref2")
    if not live.success:
        dc.fail("lookup patient_ref <- patient_ref2: " + live.message)
    # The check's covariance (consistency_check.h): C = C_live + C_expected, independent estimates.
    C = cf.covariance36(live.covariance) + cf.covariance36(cap.covariance)

    print("== 4. verification on the CT landmark (%.1f, %.1f, %.1f) mm before the bump" %
          (1e3 * landmark.x, 1e3 * landmark.y, 1e3 * landmark.z), flush=True)
    before = verify(s, Point(landmark.x, landmark.y, landmark.z), "landmark 0", args)

    print("== 5. navigation; the simulator bumps patient_ref at %.1f s of its timeline" % bump_time, flush=True)
    s.wait_phase(lambda p: p == "trace", 60)
    s.navigating = True
    s.wait_phase(lambda p: p != "trace", 120)
    s.navigating = False

    print("== 6. verification on the same landmark after the bump", flush=True)
    after = verify(s, Point(landmark.x, landmark.y, landmark.z), "landmark 1", args)

    return summary(s, C, change, pivot_result, fre_result, collected, before, after, landmark)


def summary(s, C, change, pivot_result, fre_result, collected, before, after, landmark):
    if s.bump_stamp is None:
        dc.fail("no bump was announced on %s/ground_truth/bump" % dc.SIM)
    tb = s.bump_stamp
    checks_before = [c for c in s.checks if c[0] < tb]
    checks_after = [c for c in s.checks if c[0] >= tb]
    alarm = next((c for c in checks_after if c[1] == "INCONSISTENT"), None)
    watch_alarm = next((g for g in s.guarded if g[0] >= tb and g[2] == "INCONSISTENT"), None)
    false_alarms = sum(1 for c in checks_before if c[1] == "INCONSISTENT")
    watch_false_alarms = sum(1 for g in s.guarded if g[0] < tb and g[2] == "INCONSISTENT")
    threshold = s.checks[0][3] if s.checks else float("nan")
    # The bump's size in the check's convention, and the smallest change of the same shape the check detects.
    dt, dth = np.linalg.norm(change[:3]), np.linalg.norm(change[3:])
    k_min = cf.smallest_detectable(C, change, threshold) / np.linalg.norm(change)
    d2_expected = threshold / k_min ** 2  # d2 of the noise-free bump: (1 / k_min)^2 threshold
    s_t = cf.smallest_detectable(C, np.concatenate([change[:3], np.zeros(3)]), threshold)
    s_r = cf.smallest_detectable(C, np.concatenate([np.zeros(3), change[3:]]), threshold)
    settled = [c for c in checks_after if c[0] >= tb + 0.5]
    inside_before = [x for x in s.samples if x[0] + s.t0 < tb]
    inside_after = [x for x in s.samples if x[0] + s.t0 >= tb + 0.1]

    def frac_inside(xs):
        return "%.1f %% of %d samples" % (100.0 * sum(1 for x in xs if x[1] <= x[2]) / max(len(xs), 1), len(xs))

    shift = landmark_shift(rospy.get_param(dc.SIM + "/bump/displacement"), (landmark.x, landmark.y, landmark.z),
                           rospy.get_param(dc.SIM + "/T_patient_ref_ct"))
    rows = [
        ("pivot residual (RMS tip distance)", "%.3f mm" % (1e3 * pivot_result.residual_rms)),
        ("FRE (RMS over %d fiducials)" % len(collected), "%.3f mm" % (1e3 * fre_result.fre_rms)),
        ("bump (ground truth): relation change", "%.3f mm, %.3f deg" % (1e3 * dt, math.degrees(dth))),
        ("smallest detectable, same shape (0.999)", "%.3f mm, %.3f deg (bump = %.1f x that)" % (
            1e3 * k_min * dt, math.degrees(k_min * dth), 1.0 / k_min)),
        ("smallest detectable, translation only", "%.3f mm along the bump's translation" % (1e3 * s_t)),
        ("smallest detectable, rotation only", "%.3f deg about the bump's axis" % math.degrees(s_r)),
        ("d2 after the bump: expected / median", "%.1f / %.1f (threshold %.2f)" % (
            d2_expected, float(np.median([c[2] for c in settled])) if settled else float("nan"), threshold)),
        ("relation change seen by the check", "%.3f mm, %.3f deg (median after the bump)" % (
            1e3 * float(np.median([c[4] for c in settled])) if settled else float("nan"),
            math.degrees(float(np.median([c[5] for c in settled]))) if settled else float("nan"))),
        ("check: bump -> first INCONSISTENT", "%.3f s" % (alarm[0] - tb) if alarm else "NOT CAUGHT"),
        ("guarded watch: bump -> INCONSISTENT", "%.3f s" % (watch_alarm[0] - tb) if watch_alarm else "never"),
        ("check INCONSISTENT before / after", "%d of %d / %d of %d messages" % (
            false_alarms, len(checks_before),
            sum(1 for c in checks_after if c[1] == "INCONSISTENT"), len(checks_after))),
        ("guarded watch INCONSISTENT before", "%d of %d messages" % (
            watch_false_alarms, sum(1 for g in s.guarded if g[0] < tb))),
        ("verify before: distance / bound", "%.3f / %.3f mm (predicted RMS %.3f): %s" % (
            1e3 * before.distance, 1e3 * before.bound, 1e3 * before.predicted_rms,
            "consistent" if before.consistent else "NOT consistent")),
        ("verify after: distance / bound", "%.3f / %.3f mm (predicted RMS %.3f): %s" % (
            1e3 * after.distance, 1e3 * after.bound, 1e3 * after.predicted_rms,
            "consistent" if after.consistent else "NOT consistent")),
        ("bump's shift at the landmark (truth)", "%.3f mm" % (1e3 * shift)),
        ("unguarded: true error inside bound", "before the bump %s; after %s" % (
            frac_inside(inside_before), frac_inside(inside_after))),
    ]
    dc.print_table(rows)
    events = [(tb - s.t0, "bump (ground truth)", "black")]
    if alarm:
        events.append((alarm[0] - s.t0, "check INCONSISTENT (%.0f ms later)" % (1e3 * (alarm[0] - tb)), "tab:red"))
    ds.write_plot(s.samples, os.path.join(s.args.out, "demo_bump_tip_error.png"),
                  title="surgnav demo SCENARIO=bump: pointer tip in CT without the guard", events=events,
                  shaded=inconsistent_spans(s.guarded, s.t0), legend="upper left")
    if false_alarms or watch_false_alarms:
        dc.fail("an alarm fired before the bump (check %d, guarded watch %d messages)" % (
            false_alarms, watch_false_alarms))
    if alarm is None or watch_alarm is None:
        dc.fail("the bump was not caught (check %s, guarded watch %s)" % (
            "INCONSISTENT" if alarm else "never INCONSISTENT", "INCONSISTENT" if watch_alarm else "never INCONSISTENT"))
    print("DEMO OK", flush=True)
    return 0


def inconsistent_spans(guarded, t0):
    """(start, end, label) spans in navigation time where the guarded watch was INCONSISTENT."""
    spans, start, last = [], None, None
    for t, _, status in guarded:
        if status == "INCONSISTENT" and start is None:
            start = t
        elif status != "INCONSISTENT" and start is not None:
            spans.append((start - t0, t - t0, "guarded watch INCONSISTENT"))
            start = None
        last = t
    if start is not None:
        spans.append((start - t0, last - t0, "guarded watch INCONSISTENT"))
    return spans


if __name__ == "__main__":
    dc.run(main)
