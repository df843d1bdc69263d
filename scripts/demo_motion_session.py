#!/usr/bin/env python3
"""The time demo (make demo SCENARIO=motion): surgnav_node on config/motion_scene.yaml, this script as the two
simulated trackers (scripts/sim_devices.py), doc/time.md.

A pointer's tip circles at 50, 100 and 200 mm/s in front of the trackers. Tracker 1 (the reference clock) sees the
patient reference and a check marker on the pointer; tracker 2 sees the pointer's own marker, its stamps 15 ms
early (a driver stamping on receipt) with a 3 ms jitter. The node composes both devices in the watch
pointer_tip_in_ct. The session
  (a) records the circles with the scene as written (tracker 2's offset unknown: 0 with no uncertainty),
  calibrates tracker 2's clock with ~calibrate_time_offset on a back-and-forth sweep (stored),
  (b) records the same circles again,
and prints per speed band the fraction of valid ErrorBounds whose true tip error (the simulator's truth at the
message's stamp) is inside the published 95 % bound, the recovered offset against the truth, and writes a CSV
and a plot of error and bound against speed.

Exit status 0 only if (b) has >= 95 % inside at every band, the offset is within 1 ms of the truth, and every band
has enough samples. Started by scripts/run_demo.sh (SCENARIO=motion).
"""
import math
import os
import sys
import threading
import time

import numpy as np
import rospy
from geometry_msgs.msg import PoseStamped

sys.path.insert(0, os.path.dirname(os.path.realpath(__file__)))
import demo_common as dc  # noqa: E402
import sim_devices as sd  # noqa: E402
from surgnav.msg import ErrorBound  # noqa: E402
from surgnav.srv import CalibrateTimeOffset  # noqa: E402

NODE = dc.NODE
RATE = 60.0
TRUE_OFFSET = 0.015          # s: tracker 2's stamps are this early
JITTER, REF_JITTER = 0.003, 0.0005
SIGMAS = [1e-4] * 3 + [1e-3] * 3  # the scene's fixed error model of every body
# The geometry (tracker frame; the scene's static edges where the node knows them).
T_TRACKER_TRACKER2 = (sd.rpy(0.0, 0.0, 0.2), np.array([0.3, 0.0, 0.0]))
T_REF_CT = (sd.rpy(0.1, -0.05, 0.3), np.array([0.012, -0.02, 0.035]))
T_TRACKER_REF = (sd.rpy(0.05, -0.1, 0.4), np.array([0.02, 0.05, -1.40]))
R_POINTER = sd.rpy(0.5, 0.2, 0.1)          # the pointer keeps its orientation: it translates
TIP = np.array([0.0, 0.0, -0.16])          # pointer -> pointer_tip (the scene's)
T_POINTER_B = (sd.rpy(0.3, 0.1, -0.2), np.array([0.03, 0.0, 0.05]))  # the check marker on the pointer
RADIUS = 0.04
CENTRE = np.array([0.0, 0.02, -1.33])
P0 = CENTRE + np.array([RADIUS, 0.0, 0.0])  # every phase starts and ends here
SPEEDS = (0.05, 0.10, 0.20)
REVOLUTIONS = (1, 2, 4)                    # one duration for every band: 2 pi R / 50 mm/s
BAND = 2.0 * math.pi * RADIUS / SPEEDS[0]
SETTLE = 0.3  # s after a speed change not judged (the node's velocity window is 0.125 s)
SWEEP, SWEEP_F = 14.0, 0.75  # s and Hz of the calibration sweep (10.5 cycles: it ends where it starts)
SWEEP_DIR = np.array([1.0, 0.3, 0.0]) / math.hypot(1.0, 0.3)
MIN_INSIDE = 0.95
MIN_SAMPLES = 150


class Script:
    """The tip's scripted path (tracker frame, s since the start). A 'wait' segment lasts until release(): the
    calibration's service call takes as long as it takes."""

    def __init__(self):
        segs = [("still", 3.0, None)]
        segs += [("a", BAND, i) for i in range(3)]
        segs += [("still", 1.0, None), ("sweep", SWEEP, None), ("wait", math.inf, None)]
        segs += [("b", BAND, i) for i in range(3)] + [("still", 2.0, None)]
        self.segments = []  # [kind, start, duration, band]
        t = 0.0
        for kind, d, band in segs:
            self.segments.append([kind, t, d, band])
            t += d
        self.lock = threading.Lock()

    def release(self, t):
        """Ends the wait at t (s) and schedules what follows."""
        with self.lock:
            for i, s in enumerate(self.segments):
                if s[0] == "wait":
                    s[2] = max(t - s[1], 0.0)
                    for nxt in self.segments[i + 1:]:
                        nxt[1] = s[1] + s[2]
                        s = nxt
                    return

    def segment(self, t):
        with self.lock:
            for s in self.segments:
                if t < s[1] + s[2]:
                    return tuple(s)
            return tuple(self.segments[-1])

    def end(self):
        with self.lock:
            return self.segments[-1][1] + self.segments[-1][2]

    def tip(self, t):
        kind, start, _, band = self.segment(t)
        tau = max(t - start, 0.0)
        if kind in ("a", "b"):
            phi = SPEEDS[band] * tau / RADIUS
            return CENTRE + RADIUS * np.array([math.cos(phi), math.sin(phi), 0.0])
        if kind == "sweep":
            amplitude = 0.04 * (1.0 + 0.35 * math.sin(2.0 * math.pi * tau / 9.3))
            return P0 + amplitude * math.sin(2.0 * math.pi * SWEEP_F * tau) * SWEEP_DIR
        return P0.copy()

    def speed(self, t):
        kind, _, _, band = self.segment(t)
        return SPEEDS[band] if kind in ("a", "b") else None

    def pointer(self, t, tip_offset):
        """T_tracker_pointer at t for the pointer whose tip is at tip_offset (pointer frame)."""
        return R_POINTER, self.tip(t) - R_POINTER @ tip_offset


class Simulator:
    """Both trackers: every tick, the truth at the true time, each device's stamp and noise."""

    def __init__(self, script, seed):
        self.script = script
        self.rng = np.random.default_rng(seed)
        # The true static edges differ from the scene's by errors drawn once from its stated sigmas.
        scene_rng = np.random.default_rng(seed + 100)
        self.T_tracker_tracker2 = sd.perturbed(T_TRACKER_TRACKER2, [5e-5] * 3 + [1e-4] * 3, scene_rng)
        self.tip_offset = TIP + scene_rng.normal(0.0, 2e-4, 3)
        T_ref_ct = sd.perturbed(T_REF_CT, [2e-4] * 3 + [1e-3] * 3, scene_rng)
        self.T_ct_tracker = sd.inverse(sd.compose(T_TRACKER_REF, T_ref_ct))
        self.clock1 = sd.DeviceClock(0.0, REF_JITTER, seed + 1)
        self.clock2 = sd.DeviceClock(TRUE_OFFSET, JITTER, seed + 2)
        self.pubs = {name: rospy.Publisher(topic, PoseStamped, queue_size=100) for name, topic in
                     (("patient_ref", "/tracker/patient_ref/pose"), ("pointer_b", "/tracker/pointer_b/pose"),
                      ("pointer", "/tracker2/pointer/pose"))}
        self.t0_ns = None
        self.release_at = threading.Event()
        self.released = threading.Event()
        self.ticker = sd.Ticker(RATE, self.tick)

    def seconds(self, ns):
        return (ns - self.t0_ns) * 1e-9

    def publish(self, name, frame, pose, stamp_ns):
        sd.publish_measured(self.pubs[name], frame, pose, stamp_ns, SIGMAS, self.rng)

    def tick(self, now_ns):
        if self.t0_ns is None:
            self.t0_ns = now_ns
        t = self.seconds(now_ns)
        if self.release_at.is_set() and not self.released.is_set():
            self.script.release(t)
            self.released.set()
        pointer = self.script.pointer(t, self.tip_offset)
        self.publish("patient_ref", "tracker", T_TRACKER_REF, self.clock1.stamp_ns(now_ns))
        self.publish("pointer_b", "tracker", sd.compose(pointer, T_POINTER_B), self.clock1.stamp_ns(now_ns))
        self.publish("pointer", "tracker2", sd.compose(sd.inverse(self.T_tracker_tracker2), pointer),
                     self.clock2.stamp_ns(now_ns))

    def tip_in_ct(self, t):
        return sd.apply(self.T_ct_tracker, self.script.tip(t))


def judge(sim, bounds):
    """Per (phase, band): [inside, n, errors, bounds, speeds] of the valid messages, and the still samples."""
    out = {}
    for stamp_ns, p, bound in bounds:
        t = sim.seconds(stamp_ns)
        kind, start, _, band = sim.script.segment(t)
        if kind in ("a", "b") and t - start < SETTLE:
            continue
        if kind not in ("a", "b", "still"):
            continue
        err = float(np.linalg.norm(p - sim.tip_in_ct(t)))
        key = (kind, band) if kind != "still" else ("still", None)
        r = out.setdefault(key, [0, 0, [], [], []])
        r[0] += err <= bound
        r[1] += 1
        r[2].append(err)
        r[3].append(bound)
        r[4].append(sim.script.speed(t) or 0.0)
    return out


def write_outputs(out_dir, results):
    path = os.path.join(out_dir, "motion_demo.csv")
    with open(path, "w") as f:
        f.write("phase,speed_m_s,true_error_m,bound_95_m\n")
        for (kind, _), r in sorted(results.items(), key=lambda kv: (kv[0][0], kv[0][1] or -1)):
            for e, b, v in zip(r[2], r[3], r[4]):
                f.write("%s,%.3f,%.6e,%.6e\n" % (kind, v, e, b))
    print("samples: " + path, flush=True)
    plt = dc.pyplot()
    if plt is None:
        return
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for kind, colour, label in (("a", "tab:red", "(a) offset unknown"), ("b", "tab:blue", "(b) calibrated + motion term")):
        for band in range(3):
            r = results.get((kind, band))
            if not r:
                continue
            jitter = np.random.default_rng(band).uniform(-3, 3, len(r[2]))
            v = 1e3 * np.asarray(r[4]) + jitter + (-6 if kind == "a" else 6)
            ax.scatter(v, 1e3 * np.asarray(r[2]), s=3, c=colour, alpha=0.35, label=label + " true error" if band == 0 else None)
            ax.scatter(v, 1e3 * np.asarray(r[3]), s=3, c=colour, marker="_", alpha=0.6,
                       label=label + " 95 % bound" if band == 0 else None)
    ax.set_xlabel("tip speed (mm/s)")
    ax.set_ylabel("mm")
    ax.set_title("surgnav motion demo: true tip error and the 95 % bound, two devices 15 ms apart")
    ax.legend(fontsize=8, markerscale=4)
    dc.save_figure(fig, os.path.join(out_dir, "motion_demo.png"))


def main():
    args = dc.start("surgnav_motion_demo", __doc__.splitlines()[0])
    bounds, lock = [], threading.Lock()

    def on_bound(m):
        if m.name == "pointer_tip_in_ct" and m.valid:
            with lock:
                bounds.append((m.header.stamp.to_nsec(), np.array([m.point.x, m.point.y, m.point.z]), m.bound))

    rospy.Subscriber(NODE + "/error_bounds", ErrorBound, on_bound, queue_size=1000)
    rospy.wait_for_service(NODE + "/calibrate_time_offset", timeout=60)
    calibrate = rospy.ServiceProxy(NODE + "/calibrate_time_offset", CalibrateTimeOffset)
    script = Script()
    sim = Simulator(script, args.seed)
    rospy.sleep(1.0)  # the node's subscriptions connect
    sim.ticker.start()
    print("== (a) circles at 50, 100, 200 mm/s; tracker 2's stamps %.0f ms early, its offset unknown to the node"
          % (TRUE_OFFSET * 1e3), flush=True)
    sweep = next(s for s in script.segments if s[0] == "sweep")
    rospy.sleep(sweep[1] + 0.3)
    print("== calibrate_time_offset on the back-and-forth sweep (12 s of tracker 2 against tracker 1)", flush=True)
    r = calibrate(device="tracker2", reference_device="tracker", frame="pointer", reference_frame="pointer_b",
                  duration=12.0, max_lag=0.2, store=True)
    if not r.success:
        dc.fail("calibrate_time_offset: " + r.message)
    print("   " + r.message, flush=True)
    sim.release_at.set()
    sim.released.wait(5.0)
    print("== (b) the same circles, tracker 2 calibrated", flush=True)
    while time.time_ns() < sim.t0_ns + (script.end() + 0.5) * 1e9:
        if sim.ticker.error:
            dc.fail("simulator: %s" % sim.ticker.error)
        rospy.sleep(0.2)
    sim.ticker.stop()
    rospy.sleep(0.3)
    with lock:
        results = judge(sim, list(bounds))
    rows, ok = [], True
    for band, v in enumerate(SPEEDS):
        cells = []
        for kind in ("a", "b"):
            res = results.get((kind, band), [0, 0, [], [], []])
            frac = res[0] / res[1] if res[1] else float("nan")
            cells.append("%5.1f %% of %3d (error %.2f mm RMS, bound %.2f mm)" %
                         (100 * frac, res[1], 1e3 * dc.rms(res[2]), 1e3 * float(np.mean(res[3])) if res[3] else math.nan))
            if kind == "b" and not (res[1] >= MIN_SAMPLES and frac >= MIN_INSIDE):
                ok = False
            if res[1] < MIN_SAMPLES:
                ok = False
        rows.append(("%3.0f mm/s (a)" % (v * 1e3), cells[0]))
        rows.append(("%3.0f mm/s (b)" % (v * 1e3), cells[1]))
    still = results.get(("still", None), [0, 0, [], [], []])
    rows.append(("still", "%5.1f %% of %d" % (100 * still[0] / max(still[1], 1), still[1])))
    offset_error = r.offset - TRUE_OFFSET
    rows.append(("offset", "%.3f ms recovered (sigma %.3f ms), truth %.1f ms: %+.3f ms" %
                 (r.offset * 1e3, r.offset_sigma * 1e3, TRUE_OFFSET * 1e3, offset_error * 1e3)))
    dc.print_table(rows, "inside the 95 % bound: (a) no offset model, (b) after calibrate_time_offset, motion term")
    write_outputs(args.out, results)
    if abs(offset_error) > 1e-3:
        dc.fail("the recovered offset is %.3f ms from the truth (> 1 ms)" % (offset_error * 1e3))
    if not ok:
        dc.fail("(b) below %.0f %% inside, or fewer than %d samples, in a speed band" % (100 * MIN_INSIDE, MIN_SAMPLES))
    print("DEMO PASSED", flush=True)
    return 0


if __name__ == "__main__":
    dc.run(main)
