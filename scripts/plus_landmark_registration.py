#!/usr/bin/env python3
"""Real-data run: registers the PLUS phantom's eight landmarks to the reference body with points that the
node collects from the stylus stream while it rests in each divot (a playback of the PLUS recording).

Expects surgnav_node running with config/plus_scene.yaml and the bag playing (scripts/run_real_data.sh does
both). Prints every collected point, the registration and its errors, and compares the collected points with
the pairs derived independently in shared/data/real (landmark_point_pairs_derived.csv).
"""
import argparse
import itertools
import math
import sys
import time
import xml.etree.ElementTree as ET

import numpy as np
import rospy
from geometry_msgs.msg import Point

from surgnav.srv import CollectPoint, RegisterPoints

NODE = "/surgnav"


def landmarks_from_plus_config(path):
    root = ET.parse(path).getroot()
    pts = []
    for lm in root.iter("Landmark"):
        x, y, z = (float(v) * 1e-3 for v in lm.get("Position").split())  # mm -> m
        pts.append((lm.get("Name"), Point(x, y, z)))
    return pts


def derived_pairs(path):
    out = []
    for line in open(path):
        if line.startswith("#") or not line.strip():
            continue
        v = line.split(",")
        out.append(tuple(float(x) * 1e-3 for x in v[4:7]))
    return out


def rigid_fit_rms(model, measured):
    """RMS residual of the least-squares rigid fit of model onto measured (Arun with the reflection guard)."""
    cm, cd = model.mean(axis=0), measured.mean(axis=0)
    U, _, Vt = np.linalg.svd((model - cm).T @ (measured - cd))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    r = measured - (model - cm) @ R.T - cd
    return math.sqrt((r ** 2).sum(axis=1).mean())


def dist(a, b):
    return math.sqrt((a.x - b.x) ** 2 + (a.y - b.y) ** 2 + (a.z - b.z) ** 2)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--config", required=True, help="PlusDeviceSet_fCal_Sim_RecordPhantomLandmarks.xml")
    p.add_argument("--derived", default="", help="landmark_point_pairs_derived.csv (optional comparison)")
    p.add_argument("--min-separation", type=float, default=0.015, help="m between two divots")
    p.add_argument("--timeout", type=float, default=120.0, help="s of ROS time for the whole collection")
    p.add_argument("--max-fre", type=float, default=0.002, help="m; a larger FRE fails the run")
    a = p.parse_args(rospy.myargv()[1:])
    rospy.init_node("surgnav_plus_registration", disable_signals=True)
    landmarks = landmarks_from_plus_config(a.config)
    rospy.wait_for_service(NODE + "/collect_point", timeout=30)
    collect = rospy.ServiceProxy(NODE + "/collect_point", CollectPoint)
    register = rospy.ServiceProxy(NODE + "/register_points", RegisterPoints)
    wall_deadline = time.time() + 30
    while rospy.get_time() == 0 and not rospy.is_shutdown():  # wait for the bag's /clock
        if time.time() > wall_deadline:
            print("FAILED: no /clock from the bag playback within 30 s")
            return 1
        time.sleep(0.05)
    start = rospy.get_time()
    candidates = []
    print("collecting still periods of the stylus tip (0.7 s within 0.5 mm) until the recording ends", flush=True)
    last_clock, last_wall = rospy.get_time(), time.time()
    while rospy.get_time() - start < a.timeout:
        r = collect(tip_frame="pointer_tip", reference_frame="patient_ref", duration=0.7, max_motion=0.5e-3, timeout=3.0)
        now = rospy.get_time()
        if now != last_clock:
            last_clock, last_wall = now, time.time()
        elif time.time() - last_wall > 5.0:
            break  # the bag has ended: the clock stopped
        if not r.success:
            continue  # moving between divots, or tracking lost: try again
        pt = r.point.point
        if candidates and dist(pt, candidates[-1][0]) < a.min_separation:
            continue  # still in the divot just collected
        candidates.append((pt, r))
        print("  still period %d: (%.2f, %.2f, %.2f) mm in the reference frame, %d samples, motion %.3f mm RMS" % (
            len(candidates), 1e3 * pt.x, 1e3 * pt.y, 1e3 * pt.z, r.samples, 1e3 * r.motion_rms), flush=True)
    if len(candidates) < len(landmarks):
        print("FAILED: %d still periods for %d landmarks" % (len(candidates), len(landmarks)))
        return 1
    # The divots are visited in order; other still periods (the stylus put down before or after) are the ones
    # that do not fit the phantom: keep the order-preserving choice of 8 with the smallest rigid-fit residual.
    model = np.array([[p.x, p.y, p.z] for _, p in landmarks])
    best = None
    for subset in itertools.combinations(range(len(candidates)), len(landmarks)):
        pts = np.array([[candidates[i][0].x, candidates[i][0].y, candidates[i][0].z] for i in subset])
        fre = rigid_fit_rms(model, pts)
        if best is None or fre < best[0]:
            best = (fre, subset)
    collected = [candidates[i][0] for i in best[1]]
    skipped = [i + 1 for i in range(len(candidates)) if i not in best[1]]
    print("landmarks = still periods %s; not in a divot: %s" % ([i + 1 for i in best[1]], skipped or "none"), flush=True)
    moving = [p for _, p in landmarks]
    r = register(fixed_frame="patient_ref", moving_frame="phantom", fixed_points=collected, moving_points=moving,
                 targets=moving, store=False)
    if not r.success:
        print("FAILED: register_points: " + r.message)
        return 1
    print(r.message)
    t = r.transform
    print("T_reference_phantom: translation (%.2f, %.2f, %.2f) mm, rotation (x y z w) (%.5f, %.5f, %.5f, %.5f)" % (
        1e3 * t.translation.x, 1e3 * t.translation.y, 1e3 * t.translation.z,
        t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w))
    print("FRE %.3f mm RMS; FLE estimated %.3f mm; per landmark: residual / predicted TRE (mm):" % (
        1e3 * r.fre_rms, 1e3 * r.fle_rms_used))
    for (name, _), res, tre in zip(landmarks, r.residuals, r.tre_rms):
        print("  %s  %.3f / %.3f" % (name, 1e3 * res, 1e3 * tre))
    if a.derived:
        ref = derived_pairs(a.derived)
        diffs = [math.sqrt(sum((getattr(c, ax) - d[i]) ** 2 for i, ax in enumerate("xyz"))) for c, d in zip(collected, ref)]
        print("collected vs derived pairs: max %.3f mm, mean %.3f mm" % (1e3 * max(diffs), 1e3 * sum(diffs) / len(diffs)))
    if r.fre_rms > a.max_fre:
        print("FAILED: FRE %.2f mm above %.2f mm: the collected points do not fit the phantom" % (1e3 * r.fre_rms, 1e3 * a.max_fre))
        return 1
    print("REAL DATA RUN OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
