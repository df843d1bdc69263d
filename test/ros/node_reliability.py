#!/usr/bin/env python3
"""rostest node_reliability.test: the node off the happy path (issue: trustworthy under bad input, concurrency
and faults). Each test starts its own surgnav_node (unique name, private calibration file) and, where it needs
tracking, publishes the tracker poses itself.

- writes that would stop the node from starting again are refused, and a start with such a file skips them;
- the write path is all or nothing (a failed save changes nothing) and serialised (two clients x 500 writes);
- the lock, the audit file and five backups;
- long services cannot starve tracking; durations and request sizes are capped;
- per watch, ErrorBound stamps never decrease and no valid message follows a MISSING one computed later;
- a lagging or future-stamped body cannot clear or age the others; millimetres in a metre scene are refused.
"""
import atexit
import json
import math
import os
import shutil
import signal
import tempfile
import threading
import time
import unittest
import uuid

import rospy
import rostest
from node_process import NodeProcess, diag_cov, transform
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion
from std_srvs.srv import SetBool, Trigger
from surgnav.msg import ErrorBound
from surgnav.srv import (CalibratePivot, CollectPoint, ListFrames, LookupPose, RegisterPoints,
                         SetTransform)
from tf2_msgs.msg import TFMessage

HERE = os.path.dirname(os.path.abspath(__file__))
TEST_SCENE = os.path.join(HERE, 'test_scene.yaml')
DEFAULT_SCENE = os.path.join(HERE, '..', '..', 'config', 'default_scene.yaml')
LOG_DIR = tempfile.mkdtemp(prefix='surgnav_rt_reliability_')
atexit.register(shutil.rmtree, LOG_DIR, True)
NAN = float('nan')


class Streamer:
    """Publishes patient_ref and pointer poses (test scene topics) at `rate` Hz until stopped."""

    def __init__(self, rate=100.0, pointer=None, patient_ref=None):
        self.rate = rate
        self.pub_ref = rospy.Publisher('/test_tracker/patient_ref/pose', PoseStamped, queue_size=100)
        self.pub_ptr = rospy.Publisher('/test_tracker/pointer/pose', PoseStamped, queue_size=100)
        # pointer(k, stamp) / patient_ref(k, stamp) -> (position tuple, stamp) or None (publish nothing)
        self.pointer = pointer or (lambda k, s: ((0.1 + 0.01 * math.sin(0.5 * k), 0.0, -1.2), s))
        self.patient_ref = patient_ref or (lambda k, s: ((0.0, 0.1, -1.3), s))
        self.stop_event = threading.Event()
        self.thread = threading.Thread(target=self.run)
        self.published = []  # (kind, stamp, position) of every pointer message

    def msg(self, position, stamp):
        m = PoseStamped()
        m.header.frame_id = 'tracker'
        m.header.stamp = stamp
        m.pose.position = Point(*position)
        m.pose.orientation = Quaternion(NAN, NAN, NAN, NAN) if math.isnan(position[0]) else Quaternion(0, 0, 0, 1)
        return m

    def run(self):
        k = 0
        while not self.stop_event.is_set() and not rospy.is_shutdown():
            now = rospy.Time.now()
            r = self.patient_ref(k, now)
            if r is not None:
                self.pub_ref.publish(self.msg(*r))
            p = self.pointer(k, now)
            if p is not None:
                self.pub_ptr.publish(self.msg(*p))
                self.published.append((p[1].to_sec(), p[0]))
            k += 1
            time.sleep(1.0 / self.rate)

    def __enter__(self):
        time.sleep(0.3)  # let the node's subscriptions connect
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop_event.set()
        self.thread.join(5.0)


class TestReliability(unittest.TestCase):
    def setUp(self):
        self.calibration = os.path.join(LOG_DIR, 'cal_%s.yaml' % uuid.uuid4().hex)
        self.nodes = []

    def tearDown(self):
        for n in self.nodes:
            n.stop(signal.SIGKILL)

    def start(self, tag, scene=TEST_SCENE, calibration=None):
        n = NodeProcess('surgnav_%s_%s' % (tag, uuid.uuid4().hex[:6]), scene,
                        self.calibration if calibration is None else calibration, LOG_DIR,
                        ready_services=('lookup', 'collect_point'))
        self.nodes.append(n)
        try:
            n.wait_ready()
        except rospy.ROSException:
            self.fail('node %s did not come up:\n%s' % (n.name, n.output()))
        return n

    def set_tf(self, node, parent, child, t, store, q=(0.0, 0.0, 0.0, 1.0)):
        return node.service('set_transform', SetTransform)(
            parent_frame=parent, child_frame=child, transform=transform(t, q), covariance=diag_cov(0.001, 0.002),
            store=store)

    def assertRefused(self, res, *needles):
        self.assertFalse(res.success, 'accepted: %s' % res.message)
        for n in needles:
            self.assertIn(n, res.message)

    # ----- one write can no longer stop the node from starting -----
    def test_writes_that_would_break_the_next_start_are_refused(self):
        a = self.start('w', scene=DEFAULT_SCENE)
        self.assertRefused(self.set_tf(a, 'ct', '/lesion', (0, 0, 0), True), "'/lesion'", "starts with '/'")
        self.assertRefused(self.set_tf(a, 'ct', 'a b', (0, 0, 0), True), "'a b'", 'white space')
        pts = [Point(0, 0, 0), Point(0.1, 0, 0), Point(0, 0.1, 0), Point(0, 0, 0.1)]
        reg = a.service('register_points', RegisterPoints)(fixed_frame='ct', moving_frame='tracker',
                                                           fixed_points=pts, moving_points=pts, store=True)
        self.assertRefused(reg, "'tracker'", 'root of the scene')
        self.assertRefused(self.set_tf(a, 'pointer', 'ct', (0, 0, 0), False), "'ct'", 'second parent')
        self.assertRefused(self.set_tf(a, 'ct', 'tracker', (0, 0, 0), False), 'root of the scene')
        self.assertTrue(self.set_tf(a, 'ct', 'plan', (0, 0, 0.1), False).success)
        self.assertRefused(self.set_tf(a, 'plan', 'target', (0, 0, 0), True), 'only until the node restarts')
        # Without a registration, the pointer tip in CT is never valid.
        lk = a.service('lookup', LookupPose)(target_frame='ct', source_frame='pointer_tip')
        self.assertFalse(lk.success)
        self.assertEqual(lk.status, 'UNCALIBRATED', lk.message)
        a.stop()
        b = self.start('w2', scene=DEFAULT_SCENE)
        res = b.service('list_frames', ListFrames)()
        self.assertEqual(list(res.problems), [], res.problems)

    def test_stored_entries_that_do_not_fit_are_skipped_and_the_file_kept(self):
        entries = [('pointer', 'pointer_tip', 0.01), ('ct', 'tracker', 0.0), ('nowhere', 'lost', 0.0),
                   ('ct', '/lesion', 0.0)]
        text = 'format: surgnav_calibration\nversion: 1\nsaved: ""\nentries:\n'
        for parent, child, x in entries:
            text += ('  - parent: "%s"\n    child: "%s"\n    translation: [%r, 0, -0.16]\n    rotation: [0, 0, 0, 1]\n'
                     '    covariance: [%s]\n    provenance: {date: "", method: manual, samples: 0, residual: 0}\n'
                     % (parent, child, x, ', '.join(['1e-8' if i % 7 == 0 else '0' for i in range(36)])))
        text += 'checksum: none\n'
        with open(self.calibration, 'w') as f:
            f.write(text)
        diag = []
        sub = rospy.Subscriber('/diagnostics', DiagnosticArray, lambda m: diag.append(m))
        a = self.start('s', scene=DEFAULT_SCENE)
        res = a.service('list_frames', ListFrames)()
        self.assertEqual(len(res.problems), 3, res.problems)
        joined = '\n'.join(res.problems)
        for needle in ("'ct' -> 'tracker'", 'root of the scene', "'nowhere' -> 'lost'", "'/lesion'"):
            self.assertIn(needle, joined)
        lk = a.service('lookup', LookupPose)(target_frame='pointer', source_frame='pointer_tip')
        self.assertTrue(lk.success, lk.message)
        self.assertAlmostEqual(lk.transform.transform.translation.x, 0.01, places=12)  # the good entry applied
        with open(self.calibration) as f:
            self.assertEqual(f.read(), text, 'the calibration file was changed')
        deadline = time.time() + 5.0
        level = None
        while time.time() < deadline and level is None:
            for m in list(diag):
                for s in m.status:
                    if s.name == 'surgnav: calibration' and s.hardware_id == self.calibration:
                        level = s.level
            time.sleep(0.1)
        sub.unregister()
        self.assertEqual(level, 2, 'no ERROR diagnostics for the skipped entries')  # DiagnosticStatus.ERROR
        self.assertIn('SKIPPED', a.output())

    # ----- all or nothing, serialised -----
    def test_failed_save_changes_nothing(self):
        blocker = os.path.join(LOG_DIR, 'not_a_dir_' + uuid.uuid4().hex)
        with open(blocker, 'w') as f:
            f.write('x')
        a = self.start('f', calibration=os.path.join(blocker, 'cal.yaml'))
        before = a.service('lookup', LookupPose)(target_frame='pointer', source_frame='pointer_tip')
        res = self.set_tf(a, 'pointer', 'pointer_tip', (0.05, 0.0, -0.16), True)
        self.assertRefused(res, 'NOT applied', 'nothing changed')
        after = a.service('lookup', LookupPose)(target_frame='pointer', source_frame='pointer_tip')
        self.assertEqual(before.transform.transform.translation.x, after.transform.transform.translation.x)
        frames = {f.name: f for f in a.service('list_frames', ListFrames)().frames}
        self.assertFalse(frames['pointer_tip'].persisted)
        b = self.start('f2', calibration='none')
        self.assertRefused(self.set_tf(b, 'pointer', 'pointer_tip', (0.05, 0.0, -0.16), True), 'no calibration file')
        lk = b.service('lookup', LookupPose)(target_frame='pointer', source_frame='pointer_tip')
        self.assertAlmostEqual(lk.transform.transform.translation.x, 0.01, places=12)

    def test_two_clients_five_hundred_writes_each_agree(self):
        a = self.start('c')
        errors = []

        def client(c):
            for k in range(500):
                r = self.set_tf(a, 'ct', 'lesion', (1e-4 * (1000 * c + k), 0.0, 0.0), True)
                if not r.success:
                    errors.append(r.message)

        threads = [threading.Thread(target=client, args=(c,)) for c in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(120.0)
        self.assertEqual(errors, [])
        lk = a.service('lookup', LookupPose)(target_frame='ct', source_frame='lesion')
        x_graph = lk.transform.transform.translation.x
        with open(self.calibration) as f:
            text = f.read()
        block = text[text.index('child: "lesion"'):]
        x_file = float(block[block.index('translation: [') + 14:].split(',')[0])
        self.assertEqual(x_graph, x_file)
        latched = rospy.wait_for_message('/tf_static', TFMessage, timeout=5.0)
        xs = [t.transform.translation.x for t in latched.transforms if t.child_frame_id == 'lesion']
        self.assertEqual(xs, [x_graph])
        with open(self.calibration + '.audit') as f:
            lines = [json.loads(line) for line in f]
        self.assertEqual(len([l for l in lines if l['result'] == 'intent']), 1000)  # written before each change
        lines = [l for l in lines if l['result'] != 'intent']
        self.assertEqual(len(lines), 1000)
        self.assertTrue(all(l['caller'] == rospy.get_name() for l in lines), lines[0])

    def test_lock_audit_and_five_backups(self):
        a = self.start('l')
        lock = a.service('lock', SetBool)
        self.assertTrue(lock(data=True).success)
        self.assertRefused(self.set_tf(a, 'ct', 'lesion', (0.01, 0, 0), True), 'locked')
        self.assertRefused(self.set_tf(a, 'ct', 'lesion', (0.01, 0, 0), False), 'locked')
        pts = [Point(0, 0, 0), Point(0.1, 0, 0), Point(0, 0.1, 0), Point(0, 0, 0.1)]
        reg = a.service('register_points', RegisterPoints)
        self.assertRefused(reg(fixed_frame='ct', moving_frame='mri', fixed_points=pts, moving_points=pts, store=True),
                           'locked')
        self.assertTrue(reg(fixed_frame='ct', moving_frame='mri', fixed_points=pts, moving_points=pts).success)
        self.assertRefused(a.service('save_calibration', Trigger)(), 'locked')
        self.assertTrue(lock(data=False).success)
        for k in range(7):
            self.assertTrue(self.set_tf(a, 'ct', 'lesion', (0.001 * k, 0, 0), True).success)
        for suffix in ('.bak', '.bak.2', '.bak.3', '.bak.4', '.bak.5'):
            self.assertTrue(os.path.exists(self.calibration + suffix), suffix)
        self.assertFalse(os.path.exists(self.calibration + '.bak.6'))
        with open(self.calibration + '.audit') as f:
            lines = [json.loads(line) for line in f if '"result": "intent"' not in line]
        services = [l['service'] for l in lines]
        self.assertEqual(services.count('lock'), 2)
        refused = [l for l in lines if l['result'] == 'refused']
        self.assertEqual(len(refused), 4, refused)
        self.assertTrue(all(l['caller'] == rospy.get_name() for l in lines))
        self.assertIn('lesion', lines[-1]['edge'])
        self.assertIsNotNone(lines[-1]['old'])

    # ----- services cannot starve tracking -----
    def test_long_calls_do_not_starve_tracking_and_requests_are_capped(self):
        a = self.start('q')
        with Streamer(rate=100.0):
            time.sleep(0.5)
            results = []

            def collect():
                r = a.service('collect_point', CollectPoint)(tip_frame='pointer_tip', reference_frame='ct',
                                                             duration=3.0, timeout=5.0, max_motion=1e-6)
                results.append(r)

            long_calls = [threading.Thread(target=collect) for _ in range(4)]
            for t in long_calls:
                t.start()
            time.sleep(0.5)
            fifth = a.service('collect_point', CollectPoint)(tip_frame='pointer_tip', reference_frame='ct',
                                                             duration=1.0)
            self.assertRefused(fifth, 'already running')
            lookup = a.service('lookup', LookupPose)
            ok = bad = 0
            t_end = time.time() + 3.0
            while time.time() < t_end:
                r = lookup(target_frame='ct', source_frame='pointer_tip')
                if r.success and r.status == 'OK':
                    ok += 1
                else:
                    bad += 1
                    print('lookup during long calls: %s %s' % (r.status, r.message))
                time.sleep(0.05)
            for t in long_calls:
                t.join(15.0)
        self.assertGreater(ok, 20)
        self.assertEqual(bad, 0)
        self.assertEqual(len(results), 4)
        self.assertTrue(all(not r.success and 'no still window' in r.message for r in results),
                        [r.message for r in results])
        # Durations and sizes are capped, naming the field and the cap.
        collect = a.service('collect_point', CollectPoint)
        self.assertRefused(collect(tip_frame='pointer_tip', reference_frame='ct', duration=float('inf')),
                           "'duration'", '60')
        self.assertRefused(collect(tip_frame='pointer_tip', reference_frame='ct', duration=1.0, timeout=1e6),
                           "'timeout'")
        many = [Point(0.001 * i, 0, 0) for i in range(100001)]
        reg = a.service('register_points', RegisterPoints)(fixed_frame='ct', moving_frame='mri', fixed_points=many,
                                                           moving_points=many)
        self.assertRefused(reg, 'fixed_points', '100000')
        piv = a.service('calibrate_pivot', CalibratePivot)(
            tool_frame='pointer', poses=[Pose(orientation=Quaternion(0, 0, 0, 1))] * 100001)
        self.assertRefused(piv, 'poses', '100000')

    # ----- ordered watches -----
    def test_watch_stamps_never_go_back_and_no_valid_after_a_later_missing(self):
        a = self.start('o')
        msgs = []
        sub = rospy.Subscriber(a.ns + 'error_bounds', ErrorBound, lambda m: msgs.append(m), queue_size=10000)

        def pointer(k, stamp):
            if k % 7 == 3:
                return ((NAN, NAN, NAN), stamp)  # lost, racing against the valid samples around it
            return ((0.1 + 1e-4 * k, 0.0, -1.2), stamp)

        with Streamer(rate=300.0, pointer=pointer):
            time.sleep(3.0)
        time.sleep(0.5)
        sub.unregister()
        self.assertGreater(len(msgs), 100)
        stamps = [m.header.stamp.to_sec() for m in msgs]
        backwards = [(i, stamps[i - 1], stamps[i]) for i in range(1, len(stamps)) if stamps[i] < stamps[i - 1]]
        self.assertEqual(backwards, [], 'stamps went back')
        self.assertTrue(all(s > 0 for s in stamps), 'a message without a stamp')
        statuses = set(m.status for m in msgs)
        self.assertIn('MISSING', statuses)
        self.assertIn('OK', statuses)
        latest_missing = 0.0
        for m in msgs:
            if m.status == 'MISSING':
                latest_missing = max(latest_missing, m.header.stamp.to_sec())
            elif m.valid:
                self.assertGreaterEqual(m.header.stamp.to_sec(), latest_missing,
                                        'a valid answer about older data after a MISSING one')
        for m in msgs:
            if not m.valid:
                self.assertEqual(m.rms, 0.0)

    # ----- clock rules and plausibility -----
    def test_lagging_future_and_millimetre_bodies_do_not_disturb_the_others(self):
        a = self.start('t')
        lookup = a.service('lookup', LookupPose)
        # patient_ref stamped 3 s in the past: STALE itself, and nothing cleared.
        with Streamer(rate=100.0, patient_ref=lambda k, s: ((0.0, 0.1, -1.3), s - rospy.Duration(3.0))):
            time.sleep(1.0)
            r = lookup(target_frame='tracker', source_frame='pointer')
            self.assertTrue(r.success, r.message)
            r = lookup(target_frame='tracker', source_frame='patient_ref')
            self.assertEqual(r.status, 'STALE', r.message)
        self.assertNotIn('time jumped', a.output())
        # patient_ref stamped 5 s in the future: refused, the pointer stays fresh.
        with Streamer(rate=100.0, patient_ref=lambda k, s: ((0.0, 0.1, -1.3), s + rospy.Duration(5.0))):
            time.sleep(1.0)
            self.assertTrue(lookup(target_frame='tracker', source_frame='pointer').success)
            r = lookup(target_frame='tracker', source_frame='patient_ref')
            self.assertIn(r.status, ('STALE', 'NO_DATA'), r.message)
        # Millimetres in a metre scene: refused, never valid.
        with Streamer(rate=100.0, patient_ref=lambda k, s: ((100.0, 20.0, -1300.0), s)):
            time.sleep(0.5)
            r = lookup(target_frame='tracker', source_frame='patient_ref')
            self.assertFalse(r.success, r.message)
        # /diagnostics counts and names each rejection (the node publishes once a second).
        values = {}
        deadline = time.time() + 5.0
        while time.time() < deadline and int(values.get('rejected distance (max_distance)', 0)) == 0:
            diag = rospy.wait_for_message('/diagnostics', DiagnosticArray, timeout=5.0)
            for s in diag.status:
                if s.name == 'surgnav: patient_ref':
                    values = {v.key: v.value for v in s.values}
        self.assertGreater(int(values['rejected future stamp']), 0, values)
        self.assertGreater(int(values['rejected distance (max_distance)']), 0, values)
        self.assertIn('millimetres', values['last rejection'])


if __name__ == '__main__':
    rospy.init_node('node_reliability_test', anonymous=True)
    rostest.rosrun('surgnav', 'node_reliability', TestReliability)
