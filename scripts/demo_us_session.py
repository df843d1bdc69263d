#!/usr/bin/env python3
"""The ultrasound demo (make demo SCENARIO=us): surgnav_node on config/us_scene.yaml, this script as the simulated
tracker and ultrasound scanner (scripts/sim_devices.py), doc/ultrasound.md.

The simulator's probe images a cross-wire fixed to the patient reference from 40 poses (tilted up to 20 deg about
every axis): the wire is seen where the true calibration and pixel spacing put it, with 0.5 px segmentation noise,
and only when it lies within the beam (|elevation| < 1 mm). ~calibrate_us_probe (by stamps, the wire's position
unknown) solves the image edge and the two pixel scales and stores them. Then the probe finds a lesion from 30 poses;
each image's pixel goes to ~lookup (pixel: true, target ct) at the image's stamp, and the session prints the lesion
in CT with its 95 % bound beside the true error, the fraction inside, and the calibration against the simulator's
truth (errors and their Mahalanobis distance under the predicted 8x8 covariance).

Exit status 0 only if at least 90 % of the lesion lookups are inside their 95 % bound, the calibration is stored,
and it lies inside its predicted covariance (d^2 below chi2inv(0.999, 8)). Started by scripts/run_demo.sh
(SCENARIO=us).
"""
import math
import os
import sys
import threading
import time

import numpy as np
import rospy
from geometry_msgs.msg import Point, PoseStamped

sys.path.insert(0, os.path.dirname(os.path.realpath(__file__)))
import demo_common as dc  # noqa: E402
import sim_devices as sd  # noqa: E402
from surgnav.client import Client, Error  # noqa: E402
from surgnav.srv import CalibrateUsProbe  # noqa: E402

NODE = dc.NODE
RATE = 60.0
SIGMAS = [1e-4] * 3 + [1e-3] * 3                       # the scene's tracking error of both bodies
REG_SIGMAS = [2e-4] * 3 + [1e-3] * 3                   # the scene's CT registration error
T_TRACKER_REF = (sd.rpy(0.05, -0.1, 0.4), np.array([0.02, 0.05, -1.40]))
T_REF_CT_NOMINAL = (sd.rpy(0.1, -0.05, 0.3), np.array([0.012, -0.02, 0.035]))
# The truth of the calibration the node must find (the scene's guess: (-25, 0, 90) mm, rpy (90, 0, 0) deg, 0.1 mm/px).
T_PROBE_IMAGE = (sd.rpy(math.pi / 2 + 0.03, -0.02, 0.025), np.array([-0.0231, 0.0014, 0.0918]))
SPACING = np.array([8.0e-5, 7.5e-5])                   # m/pixel (a 640 x 480 image: 51 x 36 mm)
WIDTH, HEIGHT = 640, 480
PIXEL_NOISE = 0.5                                      # px, segmentation
BEAM = 1e-3                                            # m: a target farther from the plane is not seen
ELEVATION_SIGMA = 4e-4                                 # m, of the target's distance from the plane when seen
# The in-plane error of one imaged point, in pixels, as pixel_sigma of the calibration: the segmentation and both
# bodies' tracking errors at the wire (0.1 mm and 1 mrad at about 0.1 m each: about 0.19 mm per axis), at about
# 0.08 mm/pixel. The residuals are judged against it (plausibility) and scale the covariance.
PIXEL_SIGMA = 2.5
WIRE_REF = np.array([0.01, -0.03, -0.05])              # the cross-wire, patient_ref frame (m)
LESION_CT = np.array([0.005, 0.012, -0.02])            # the lesion, CT frame (m)
R_PROBE_DOWN = sd.rpy(math.pi, 0.0, 0.0)               # probe z (its imaging direction) along the tracker's -z
CAL_POSES, LESION_POSES = 40, 30
MOVE, HOLD, SHOT = 0.25, 0.25, 0.1                     # s per pose: move, hold, the image this far into the hold
MIN_INSIDE = 0.90


def image_pose(rng, target_tracker, tilt):
    """A probe pose (T_tracker_probe) that sees the target at a random pixel and elevation, the probe tilted by up to
    `tilt` rad about each axis from straight down. Returns (pose, true pixel (u, v))."""
    R = sd.exp_so3(rng.uniform(-tilt, tilt, 3)) @ R_PROBE_DOWN @ T_PROBE_IMAGE[0]
    u, v = rng.uniform(80, WIDTH - 80), rng.uniform(60, HEIGHT - 60)
    e = float(np.clip(rng.normal(0.0, ELEVATION_SIGMA), -0.9 * BEAM, 0.9 * BEAM))
    T_tracker_image = (R, target_tracker - R @ np.array([SPACING[0] * u, SPACING[1] * v, e]))
    return sd.compose(T_tracker_image, sd.inverse(T_PROBE_IMAGE)), (u, v)


class Simulator:
    """The tracker (patient reference, probe) and the scanner: a pose schedule, one image per pose."""

    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)
        scene_rng = np.random.default_rng(seed + 100)
        # The true registration differs from the scene's by an error drawn once from its stated sigmas.
        self.T_ref_ct = sd.perturbed(T_REF_CT_NOMINAL, REG_SIGMAS, scene_rng)
        wire = sd.apply(T_TRACKER_REF, WIRE_REF)
        lesion = sd.apply(sd.compose(T_TRACKER_REF, self.T_ref_ct), LESION_CT)
        self.schedule = [("cal",) + image_pose(scene_rng, wire, 0.35) for _ in range(CAL_POSES)]
        self.schedule += [("lesion",) + image_pose(scene_rng, lesion, 0.25) for _ in range(LESION_POSES)]
        self.images = []  # (kind, stamp_ns, measured (u, v), true (u, v))
        self.lock = threading.Lock()
        self.pubs = {n: rospy.Publisher("/tracker/%s/pose" % n, PoseStamped, queue_size=100)
                     for n in ("patient_ref", "us_probe")}
        self.t0_ns = None
        self.ticker = sd.Ticker(RATE, self.tick)

    def duration(self):
        return 1.0 + len(self.schedule) * (MOVE + HOLD)

    def probe(self, t):
        """T_tracker_probe at t s and the index of the pose it holds (or None while moving)."""
        k = int((t - 1.0) // (MOVE + HOLD)) if t >= 1.0 else -1
        if k < 0:
            return self.schedule[0][1], None
        k = min(k, len(self.schedule) - 1)
        tau = t - 1.0 - k * (MOVE + HOLD)
        if tau >= MOVE or k == 0:
            return self.schedule[k][1], (k if tau >= MOVE + SHOT else None)
        s = tau / MOVE
        s = s * s * (3.0 - 2.0 * s)
        return sd.interpolate(self.schedule[k - 1][1], self.schedule[k][1], s), None

    def publish(self, name, pose, stamp_ns):
        sd.publish_measured(self.pubs[name], "tracker", pose, stamp_ns, SIGMAS, self.rng)

    def tick(self, now_ns):
        if self.t0_ns is None:
            self.t0_ns = now_ns
        probe, held = self.probe((now_ns - self.t0_ns) * 1e-9)
        self.publish("patient_ref", T_TRACKER_REF, now_ns)
        self.publish("us_probe", probe, now_ns)
        with self.lock:
            if held is not None and len(self.images) == held:  # the first tick SHOT s into the hold: the image
                kind, _, (u, v) = self.schedule[held]
                measured = (u + self.rng.normal(0, PIXEL_NOISE), v + self.rng.normal(0, PIXEL_NOISE))
                self.images.append((kind, now_ns, measured, (u, v)))

    def taken(self, kind):
        with self.lock:
            return [im for im in self.images if im[0] == kind]


def wait_for(predicate, timeout, sim):
    deadline = time.time() + timeout
    while not predicate():
        if sim.ticker.error:
            dc.fail("simulator: %s" % sim.ticker.error)
        if time.time() > deadline:
            dc.fail("timed out waiting for the simulated images")
        time.sleep(0.1)


def calibration_error(r):
    """[dt; dtheta; dsx; dsy] of the truth against the result (message convention, probe frame) and its d^2."""
    q = r.transform.rotation
    R = sd.quaternion_matrix([q.x, q.y, q.z, q.w])
    t = np.array([r.transform.translation.x, r.transform.translation.y, r.transform.translation.z])
    e = np.concatenate([T_PROBE_IMAGE[1] - t, sd.log_so3(T_PROBE_IMAGE[0] @ R.T), SPACING - np.array(r.pixel_spacing)])
    C = np.array(r.covariance).reshape(8, 8)
    return e, float(e @ np.linalg.solve(C, e))


def main():
    args = dc.start("surgnav_us_demo", __doc__.splitlines()[0])
    rospy.wait_for_service(NODE + "/calibrate_us_probe", timeout=60)
    calibrate = rospy.ServiceProxy(NODE + "/calibrate_us_probe", CalibrateUsProbe)
    nav = Client(node=NODE, timeout=60)  # the python client (surgnav.client): numpy in and out
    sim = Simulator(args.seed)
    rospy.sleep(1.0)
    sim.ticker.start()
    print("== 1. probe calibration: %d images of a cross-wire (its position unknown), %.1f px noise" %
          (CAL_POSES, PIXEL_NOISE), flush=True)
    wait_for(lambda: len(sim.taken("cal")) == CAL_POSES, sim.duration() + 30, sim)
    time.sleep(0.1)  # the newest image's probe sample has a successor in the node's buffer
    cal = sim.taken("cal")
    r = calibrate(probe_frame="us_probe", image_frame="us_image", reference_frame="patient_ref",
                  pixels=[Point(u, v, 0.0) for _, _, (u, v), _ in cal], stamps=[sd.ros_time(ns) for _, ns, _, _ in cal],
                  pixel_sigma=PIXEL_SIGMA, store=True)
    if not r.success or not r.stored:
        dc.fail("calibrate_us_probe: " + r.message)
    print("   " + r.message, flush=True)
    e, d2 = calibration_error(r)
    wire_err = np.linalg.norm(np.array([r.point.x, r.point.y, r.point.z]) - WIRE_REF)
    print("== 2. the lesion: %d images, each pixel looked up in CT at its stamp (pixel: true)" % LESION_POSES, flush=True)
    wait_for(lambda: len(sim.taken("lesion")) == LESION_POSES, sim.duration() + 30, sim)
    time.sleep(0.1)
    sim.ticker.stop()
    inside, errors, bounds = 0, [], []
    for k, (_, ns, (u, v), _) in enumerate(sim.taken("lesion")):
        try:
            q = nav.lookup("ct", "us_image", point=(u, v, 0.0), stamp=sd.ros_time(ns), confidence=0.95, pixel=True)
        except Error as e:
            dc.fail("lookup of lesion image %d: %s" % (k, e))
        p = q.point
        err = float(np.linalg.norm(p - LESION_CT))
        inside += err <= q.bound
        errors.append(err)
        bounds.append(q.bound)
        print("  image %2d  pixel (%5.1f, %5.1f)  lesion in ct (%7.2f %7.2f %7.2f) mm  95%% bound %.2f mm  "
              "true error %.2f mm%s" % (k, u, v, *(1e3 * p), 1e3 * q.bound, 1e3 * err,
                                        "" if err <= q.bound else " (outside)"), flush=True)
    frac = inside / len(errors)
    dc.print_table([
        ("lesion inside 95 % bound", "%.1f %% of %d (true error %.2f mm RMS, bound %.2f mm mean)" %
         (100 * frac, len(errors), 1e3 * dc.rms(errors), 1e3 * float(np.mean(bounds)))),
        ("calibration translation", "%.2f mm from the truth (predicted RMS %.2f mm)" %
         (1e3 * np.linalg.norm(e[:3]), 1e3 * math.sqrt(np.trace(np.array(r.covariance).reshape(8, 8)[:3, :3])))),
        ("calibration rotation", "%.3f deg from the truth" % math.degrees(np.linalg.norm(e[3:6]))),
        ("pixel spacing", "%.5f x %.5f mm/px, truth %.5f x %.5f (%.2f %%, %.2f %%)" %
         (1e3 * r.pixel_spacing[0], 1e3 * r.pixel_spacing[1], 1e3 * SPACING[0], 1e3 * SPACING[1],
          100 * e[6] / SPACING[0], 100 * e[7] / SPACING[1])),
        ("calibration d^2 (8 dof)", "%.2f (chi2inv 0.95: 15.51, 0.999: 26.12)" % d2),
        ("cross-wire", "estimated %.2f mm from the truth" % (1e3 * wire_err)),
        ("residual", "%.3f mm RMS over %d images, %d outliers" % (1e3 * r.residual_rms, len(r.residuals),
                                                                 len(r.outliers))),
    ], "ultrasound: calibrate, then navigate in pixels")
    if d2 > 26.12:
        dc.fail("the calibration is outside its predicted covariance (d^2 %.1f > 26.12)" % d2)
    if frac < MIN_INSIDE:
        dc.fail("%.1f %% of the lesion lookups inside the 95 %% bound (< %.0f %%)" % (100 * frac, 100 * MIN_INSIDE))
    print("DEMO PASSED", flush=True)
    return 0


if __name__ == "__main__":
    dc.run(main)
