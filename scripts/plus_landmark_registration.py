#!/usr/bin/env python3
"""Real-data run: registers the PLUS phantom's eight landmarks to the reference body with points that the
node collects from the stylus stream while it rests in each divot (a playback of the PLUS recording).

Expects surgnav_node running with config/plus_scene.yaml and the bag playing (scripts/run_real_data.sh does
both). Prints every collected point, the registration and its errors, and compares the collected points with
the pairs derived independently in shared/data/real (landmark_point_pairs_derived.csv).
"""
import argparse
import math
import sys
import xml.etree.ElementTree as ET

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


def dist(a, b):
    return math.sqrt((a.x - b.x) ** 2 + (a.y - b.y) ** 2 + (a.z - b.z) ** 2)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--config", required=True, help="PlusDeviceSet_fCal_Sim_RecordPhantomLandmarks.xml")
    p.add_argument("--derived", default="", help="landmark_point_pairs_derived.csv (optional comparison)")
    p.add_argument("--min-separation", type=float, default=0.015, help="m between two divots")
    p.add_argument("--timeout", type=float, default=120.0, help="s of ROS time for the whole collection")
    a = p.parse_args(rospy.myargv()[1:])
    rospy.init_node("surgnav_plus_registration", disable_signals=True)
    landmarks = landmarks_from_plus_config(a.config)
    rospy.wait_for_service(NODE + "/collect_point", timeout=30)
    collect = rospy.ServiceProxy(NODE + "/collect_point", CollectPoint)
    register = rospy.ServiceProxy(NODE + "/register_points", RegisterPoints)
    while rospy.get_time() == 0 and not rospy.is_shutdown():  # wait for the bag's /clock
        rospy.sleep(0.05)
    start = rospy.get_time()
    collected = []
    print("collecting %d landmarks from the stylus stream (still for 0.7 s within 0.5 mm)" % len(landmarks), flush=True)
    while len(collected) < len(landmarks):
        if rospy.get_time() - start > a.timeout:
            print("FAILED: only %d of %d landmarks collected" % (len(collected), len(landmarks)))
            return 1
        r = collect(tip_frame="pointer_tip", reference_frame="patient_ref", duration=0.7, max_motion=0.5e-3, timeout=5.0)
        if not r.success:
            continue  # moving between divots, or tracking lost: try again
        pt = r.point.point
        if collected and min(dist(pt, c) for c in collected) < a.min_separation:
            continue  # still in the divot just collected
        collected.append(pt)
        print("  landmark %s: (%.2f, %.2f, %.2f) mm in the reference frame, %d samples, motion %.3f mm RMS" % (
            landmarks[len(collected) - 1][0], 1e3 * pt.x, 1e3 * pt.y, 1e3 * pt.z, r.samples, 1e3 * r.motion_rms),
            flush=True)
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
    print("REAL DATA RUN OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
