#!/usr/bin/env python3
"""rostest node_consistency.test: catching a wrong error model at the node. Two patient references are tracked
(the test publishes them): ~capture_relation arms the consistency check, a bump of one reference makes it fail
(~consistency INCONSISTENT, the guarded watch INCONSISTENT, the other watch untouched) and it recovers when the
reference is back; the relation survives a restart; ~verify_point judges a touched landmark; register_points
with fuse fuses a consistent re-registration and refuses an inconsistent one with d2.
"""
import math
import os
import random
import signal
import subprocess
import tempfile
import threading
import time
import unittest
import uuid

import rospy
import rostest
from geometry_msgs.msg import Point, PoseStamped, Quaternion
from surgnav.msg import Consistency, ErrorBound
from surgnav.srv import CaptureRelation, LookupPose, RegisterPoints, VerifyPoint

SCENE = '''
frames: [tracker]
tracked_bodies:
  - {frame: patient_ref, parent: tracker, topic: /cons_test/ref, max_age: 0.2,
     error_model: {type: fixed, sigmas: [0.0002, 0.0002, 0.0002, 0.001, 0.001, 0.001]}}
  - {frame: patient_ref2, parent: tracker, topic: /cons_test/ref2, max_age: 0.2,
     error_model: {type: fixed, sigmas: [0.0002, 0.0002, 0.0002, 0.001, 0.001, 0.001]}}
  - {frame: pointer, parent: tracker, topic: /cons_test/pointer, max_age: 0.2,
     error_model: {type: fixed, sigmas: [0.0002, 0.0002, 0.0002, 0.001, 0.001, 0.001]}}
static_edges:
  - {parent: pointer, child: pointer_tip, translation: [0.0, 0.0, -0.16], sigmas: [0.0002, 0.0002, 0.0002, 0, 0, 0]}
  - {parent: patient_ref, child: ct, translation: [0.01, 0.02, 0.03], sigmas: [0.0005, 0.0005, 0.0005, 0.001, 0.001, 0.001]}
watches:
  - {name: tip_in_ct, target: ct, source: pointer_tip}
  - {name: tip_in_tracker, target: tracker, source: pointer_tip}
consistency_checks:
  - {name: second_reference, frame_a: patient_ref, frame_b: patient_ref2, confidence: 0.999, guards: [tip_in_ct]}
'''

REF = (0.0, 0.0, -1.30)
REF2 = (0.12, 0.03, -1.28)
TIP = (0.05, 0.01, -1.20)  # where the pointer tip rests (tracker frame)


class Streamer:
    def __init__(self):
        self.pubs = {k: rospy.Publisher('/cons_test/' + k, PoseStamped, queue_size=10) for k in ('ref', 'ref2', 'pointer')}
        self.bump = 0.0
        self.jitter = 0.0  # m, per-axis Gaussian noise of the pointer's position (a real tracker's jitter)
        self.rng = random.Random(7)
        self.stop_event = threading.Event()
        self.thread = threading.Thread(target=self.run)

    def send(self, key, t, stamp):
        m = PoseStamped()
        m.header.frame_id = 'tracker'
        m.header.stamp = stamp
        m.pose.position = Point(*t)
        m.pose.orientation = Quaternion(0, 0, 0, 1)
        self.pubs[key].publish(m)

    def run(self):
        while not self.stop_event.is_set() and not rospy.is_shutdown():
            now = rospy.Time.now()
            self.send('ref', REF, now)
            self.send('ref2', (REF2[0] + self.bump, REF2[1], REF2[2]), now)
            j = [self.rng.gauss(0.0, self.jitter) for _ in range(3)]
            # the tip is 0.16 m below the pointer origin
            self.send('pointer', (TIP[0] + j[0], TIP[1] + j[1], TIP[2] + 0.16 + j[2]), now)
            time.sleep(0.01)

    def __enter__(self):
        time.sleep(0.5)
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop_event.set()
        self.thread.join(5.0)


class TestConsistency(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.scene = tempfile.NamedTemporaryFile('w', suffix='.yaml', prefix='surgnav_cons_', delete=False)
        cls.scene.write(SCENE)
        cls.scene.close()
        cls.calibration = '/tmp/surgnav_cons_%s.yaml' % uuid.uuid4().hex

    @classmethod
    def tearDownClass(cls):
        os.remove(cls.scene.name)
        for suffix in ('', '.bak', '.bak.2', '.audit'):
            try:
                os.remove(cls.calibration + suffix)
            except OSError:
                pass

    def start(self):
        name = 'surgnav_cons_' + uuid.uuid4().hex[:6]
        self.log = tempfile.TemporaryFile('w+')
        self.proc = subprocess.Popen(['rosrun', 'surgnav', 'surgnav_node', '__name:=' + name,
                                      '_scene:=' + self.scene.name, '_calibration_file:=' + self.calibration],
                                     stdout=self.log, stderr=subprocess.STDOUT)
        self.ns = '/' + name + '/'
        rospy.wait_for_service(self.ns + 'capture_relation', timeout=20.0)
        self.consistency, self.bounds = [], []
        self.subs = [rospy.Subscriber(self.ns + 'consistency', Consistency, self.consistency.append, queue_size=1000),
                     rospy.Subscriber(self.ns + 'error_bounds', ErrorBound, self.bounds.append, queue_size=1000)]

    def stop(self):
        for s in self.subs:
            s.unregister()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            self.proc.wait(10.0)

    def latest(self, msgs, name, timeout=2.0, pred=lambda m: True):
        deadline = time.time() + timeout
        while time.time() < deadline:
            found = [m for m in list(msgs) if m.name == name and pred(m)]
            if found:
                return found[-1]
            time.sleep(0.02)
        return None

    def test_1_check_bump_recovery_and_restart(self):
        self.start()
        try:
            with Streamer() as s:
                time.sleep(0.5)
                armed = self.latest(self.consistency, 'second_reference')
                self.assertIsNotNone(armed)
                self.assertEqual(armed.status, 'NOT_CAPTURED')
                cap = rospy.ServiceProxy(self.ns + 'capture_relation', CaptureRelation)(name='second_reference',
                                                                                     duration=1.0)
                self.assertTrue(cap.success, cap.message)
                self.assertAlmostEqual(cap.transform.translation.x, REF2[0] - REF[0], places=9)
                del self.consistency[:]
                ok = self.latest(self.consistency, 'second_reference', pred=lambda m: m.status == 'OK')
                self.assertIsNotNone(ok, 'the check did not arm')
                self.assertLess(ok.d2, ok.threshold)
                # The second reference is bumped by 2 mm: caught within a few updates.
                t_bump = time.time()
                s.bump = 0.002
                bad = self.latest(self.consistency, 'second_reference', pred=lambda m: m.status == 'INCONSISTENT')
                self.assertIsNotNone(bad, 'the bump was not caught')
                detection = time.time() - t_bump
                self.assertAlmostEqual(bad.translation_error, 0.002, places=6)
                self.assertGreater(bad.d2, bad.threshold)
                guarded = self.latest(self.bounds, 'tip_in_ct', pred=lambda m: m.status == 'INCONSISTENT')
                self.assertIsNotNone(guarded, 'the guarded watch stayed valid')
                self.assertFalse(guarded.valid)
                self.assertIn('second_reference', guarded.message)
                free = self.latest(self.bounds, 'tip_in_tracker')
                self.assertTrue(free.valid, free.message)
                print('bump of 2 mm detected %.3f s after it started' % detection)
                # Back in place: consistent, the guarded watch valid again.
                s.bump = 0.0
                self.assertIsNotNone(self.latest(self.consistency, 'second_reference',
                                                 pred=lambda m: m.status == 'OK' and m.header.stamp.to_sec() > time.time() - 0.5))
                self.assertIsNotNone(self.latest(self.bounds, 'tip_in_ct', pred=lambda m: m.valid))
        finally:
            self.stop()
        # The relation was persisted: a restarted node is armed at once.
        self.start()
        try:
            with Streamer():
                ok = self.latest(self.consistency, 'second_reference', timeout=5.0, pred=lambda m: m.status == 'OK')
                self.assertIsNotNone(ok, 'the stored relation did not re-arm the check')
        finally:
            self.stop()

    def test_2_verify_point(self):
        self.start()
        try:
            with Streamer() as streamer:
                time.sleep(0.5)
                verify = rospy.ServiceProxy(self.ns + 'verify_point', VerifyPoint)
                lk = rospy.ServiceProxy(self.ns + 'lookup', LookupPose)(target_frame='ct', source_frame='pointer_tip')
                self.assertTrue(lk.success, lk.message)
                p = lk.point_in_target
                good = verify(tip_frame='pointer_tip', image_frame='ct', landmark=Point(p.x, p.y, p.z + 0.0003),
                              landmark_rms=0.0005, duration=0.5, confidence=0.95)
                self.assertTrue(good.success, good.message)
                self.assertTrue(good.consistent, good.message)
                self.assertAlmostEqual(good.distance, 0.0003, delta=1e-6)
                self.assertGreater(good.bound, good.predicted_rms)
                bad = verify(tip_frame='pointer_tip', image_frame='ct', landmark=Point(p.x + 0.01, p.y, p.z),
                             landmark_rms=0.0005, duration=0.5)
                self.assertTrue(bad.success, bad.message)
                self.assertFalse(bad.consistent)
                self.assertIn('NOT consistent', bad.message)
                # A tip that jitters by 0.4 mm per axis (0.7 mm RMS, within the chain's predicted error) is still:
                # the window's motion threshold follows the predicted RMS (a fixed 0.5 mm never completed one).
                streamer.jitter = 0.0004
                time.sleep(0.3)
                jittery = verify(tip_frame='pointer_tip', image_frame='ct', landmark=Point(p.x, p.y, p.z),
                                 landmark_rms=0.0005, duration=0.5)
                self.assertTrue(jittery.success, jittery.message)
                self.assertTrue(jittery.consistent, jittery.message)
                self.assertLess(jittery.distance, 0.0005)
                streamer.jitter = 0.0
            # No tracking: refused at once.
            time.sleep(0.5)
            t0 = time.time()
            stale = rospy.ServiceProxy(self.ns + 'verify_point', VerifyPoint)(tip_frame='pointer_tip', image_frame='ct',
                                                                              landmark=Point(0, 0, 0), duration=1.0)
            self.assertFalse(stale.success)
            self.assertIn('STALE', stale.message)
            self.assertLess(time.time() - t0, 0.5)
        finally:
            self.stop()

    def test_3_register_points_fuse(self):
        self.start()
        try:
            reg = rospy.ServiceProxy(self.ns + 'register_points', RegisterPoints)
            moving = [Point(0, 0, 0), Point(0.1, 0, 0.01), Point(0, 0.08, -0.01), Point(0.05, 0.05, 0.06),
                      Point(-0.04, 0.03, 0.02)]
            off = (0.01, -0.02, 0.03)

            def fixed(extra=(0.0, 0.0, 0.0), k=0):
                jitter = [(2e-4 * math.sin(3.1 * i + k), 2e-4 * math.cos(2.3 * i + k), 1e-4 * math.sin(i + 2 * k))
                          for i in range(len(moving))]
                return [Point(p.x + off[0] + extra[0] + j[0], p.y + off[1] + extra[1] + j[1], p.z + off[2] + extra[2] + j[2])
                        for p, j in zip(moving, jitter)]

            first = reg(fixed_frame='ct', moving_frame='mri', fixed_points=fixed(), moving_points=moving,
                        fle_rms=0.0004, store=True)
            self.assertTrue(first.success, first.message)
            second = reg(fixed_frame='ct', moving_frame='mri', fixed_points=fixed(k=1), moving_points=moving,
                         fle_rms=0.0004, store=True, fuse=True)
            self.assertTrue(second.success, second.message)
            self.assertTrue(second.fused)
            self.assertLess(second.d2, second.d2_threshold)
            # The fused covariance is smaller than either registration's.
            self.assertLess(second.covariance[0], first.covariance[0])
            lk = rospy.ServiceProxy(self.ns + 'lookup', LookupPose)(target_frame='ct', source_frame='mri')
            self.assertAlmostEqual(lk.covariance[0], second.covariance[0], delta=1e-15)
            # A registration 5 mm away is not the same transform: refused with d2, nothing stored.
            far = reg(fixed_frame='ct', moving_frame='mri', fixed_points=fixed(extra=(0.005, 0, 0)),
                      moving_points=moving, fle_rms=0.0004, store=True, fuse=True)
            self.assertFalse(far.success)
            self.assertIn('d2', far.message)
            lk2 = rospy.ServiceProxy(self.ns + 'lookup', LookupPose)(target_frame='ct', source_frame='mri')
            self.assertEqual(lk2.transform.transform.translation.x, lk.transform.transform.translation.x)
            nothing = reg(fixed_frame='ct', moving_frame='fresh', fixed_points=fixed(), moving_points=moving,
                          store=True, fuse=True)
            self.assertFalse(nothing.success)
            self.assertIn('no registration', nothing.message)
        finally:
            self.stop()


if __name__ == '__main__':
    rospy.init_node('node_consistency_test', anonymous=True)
    rostest.rosrun('surgnav', 'node_consistency', TestConsistency)
