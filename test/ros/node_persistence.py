#!/usr/bin/env python3
"""rostest node_persistence.test: calibrations survive a restart of the surgnav node, and a node killed with
SIGKILL during repeated saves restarts from a valid file (main or backup) and answers.

The test starts and stops surgnav_node itself (unique node names, a private calibration file under /tmp).
"""
import atexit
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
from geometry_msgs.msg import Point
from std_srvs.srv import Trigger
from surgnav.srv import ListFrames, LookupPose, RegisterPoints, SetTransform

SCENE = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'test_scene.yaml')
LOG_DIR = tempfile.mkdtemp(prefix='surgnav_rt_persistence_')
atexit.register(shutil.rmtree, LOG_DIR, True)  # node logs (failures quote them)


class TestPersistence(unittest.TestCase):
    def setUp(self):
        self.calibration = '/tmp/surgnav_rt_persist_%s.yaml' % uuid.uuid4().hex
        self.nodes = []

    def tearDown(self):
        for n in self.nodes:
            n.stop(signal.SIGKILL)
        for suffix in ('', '.bak', '.corrupt', '.tmp'):
            try:
                os.remove(self.calibration + suffix)
            except OSError:
                pass

    def start(self, tag):
        n = NodeProcess('surgnav_%s_%s' % (tag, uuid.uuid4().hex[:6]), SCENE, self.calibration, LOG_DIR,
                        ready_services=('lookup', 'set_transform'))
        self.nodes.append(n)
        try:
            n.wait_ready()
        except rospy.ROSException:
            self.fail('node %s did not come up:\n%s' % (n.name, n.output()))
        return n

    def lookup(self, node, target, source):
        return node.service('lookup', LookupPose)(target_frame=target, source_frame=source)

    def test_round_trip_across_restart(self):
        a = self.start('a')
        # A registration with store.
        moving = [Point(0, 0, 0), Point(0.1, 0, 0.01), Point(0, 0.08, -0.01), Point(0.05, 0.05, 0.06)]
        fixed = [Point(p.x + 0.01, p.y - 0.02, p.z + 0.03 + (0.0002 if i == 1 else 0.0)) for i, p in enumerate(moving)]
        reg = a.service('register_points', RegisterPoints)(
            fixed_frame='patient_ref', moving_frame='mri', fixed_points=fixed, moving_points=moving, fle_rms=0.0003,
            store=True)
        self.assertTrue(reg.success, reg.message)
        self.assertTrue(reg.stored, reg.message)
        # A set_transform with store, and one without (not persisted).
        st = a.service('set_transform', SetTransform)(
            parent_frame='ct', child_frame='lesion', transform=transform((0.01, 0.02, 0.03), (0.0, 0.0, 0.6, 0.8)),
            covariance=diag_cov(0.001, 0.002), store=True)
        self.assertTrue(st.success, st.message)
        st = a.service('set_transform', SetTransform)(
            parent_frame='ct', child_frame='volatile', transform=transform((0.0, 0.0, 0.1)),
            covariance=diag_cov(0.001, 0.002), store=False)
        self.assertTrue(st.success, st.message)
        before_mri = self.lookup(a, 'patient_ref', 'mri')
        before_lesion = self.lookup(a, 'patient_ref', 'lesion')
        self.assertTrue(before_mri.success, before_mri.message)
        self.assertTrue(before_lesion.success, before_lesion.message)
        self.assertTrue(os.path.exists(self.calibration))
        a.stop()
        self.assertEqual(a.proc.returncode, 0, a.output())

        b = self.start('b')
        for before, source in ((before_mri, 'mri'), (before_lesion, 'lesion')):
            after = self.lookup(b, 'patient_ref', source)
            self.assertTrue(after.success, '%s lost across the restart: %s' % (source, after.message))
            ta, tb = before.transform.transform, after.transform.transform
            for f in ('x', 'y', 'z'):
                self.assertAlmostEqual(getattr(ta.translation, f), getattr(tb.translation, f), places=12)
            qa = [ta.rotation.x, ta.rotation.y, ta.rotation.z, ta.rotation.w]
            qb = [tb.rotation.x, tb.rotation.y, tb.rotation.z, tb.rotation.w]
            self.assertAlmostEqual(abs(sum(x * y for x, y in zip(qa, qb))), 1.0, places=12)
            for ca, cb in zip(before.covariance, after.covariance):
                self.assertAlmostEqual(ca, cb, delta=1e-15 + 1e-9 * abs(ca))
            self.assertAlmostEqual(before.worst_case, after.worst_case, places=12)
        self.assertFalse(self.lookup(b, 'patient_ref', 'volatile').success, 'an unstored edge was persisted')
        frames = {f.name: f for f in b.service('list_frames', ListFrames)().frames}
        self.assertTrue(frames['mri'].persisted)
        self.assertIn('paired_point', frames['mri'].source)
        self.assertEqual(frames['mri'].parent, 'patient_ref')
        self.assertTrue(frames['lesion'].persisted)
        self.assertIn('set_transform', frames['lesion'].source)
        self.assertFalse(frames['ct'].persisted)
        b.stop()

    def test_corrupt_file_falls_back_to_backup(self):
        a = self.start('c')
        setter = a.service('set_transform', SetTransform)
        for x in (0.01, 0.02):  # two saves: the second leaves the first as the backup
            self.assertTrue(setter(parent_frame='ct', child_frame='lesion', transform=transform((x, 0.0, 0.0)),
                                   covariance=diag_cov(0.001, 0.002), store=True).success)
        a.stop()
        self.assertTrue(os.path.exists(self.calibration + '.bak'))
        with open(self.calibration + '.bak') as f:
            backup = f.read()
        with open(self.calibration, 'w') as f:
            f.write('this: is: not a calibration file\n')
        b = self.start('d')
        lk = self.lookup(b, 'ct', 'lesion')
        self.assertTrue(lk.success, 'the backup was not loaded: %s\n%s' % (lk.message, b.output()))
        self.assertAlmostEqual(lk.transform.transform.translation.x, 0.01, places=12)
        # A new save does not overwrite the good backup with the corrupt file.
        self.assertTrue(b.service('save_calibration', Trigger)().success)
        with open(self.calibration + '.bak') as f:
            self.assertEqual(f.read(), backup)
        b.stop()
        self.assertIn('refused', b.output(), 'the corrupt file was not reported')

    def test_kill_during_repeated_saves(self):
        for cycle in range(3):
            n = self.start('k%d' % cycle)
            setter = n.service('set_transform', SetTransform)
            done = []  # translations whose save was acknowledged
            stop = threading.Event()

            def save_loop():
                i = 0
                while not stop.is_set():
                    x = 1e-4 * (1000 * cycle + i)
                    try:
                        r = setter(parent_frame='ct', child_frame='k9', transform=transform((x, 0.0, 0.0)),
                                   covariance=diag_cov(0.001, 0.002), store=True)
                        if r.success:
                            done.append(x)
                        # A second, growing entry so the file changes size between saves.
                        setter(parent_frame='ct', child_frame='k9_%d' % (i % 20), transform=transform((0.0, x, 0.0)),
                               covariance=diag_cov(0.001, 0.002), store=True)
                    except (rospy.ServiceException, rospy.ROSException):
                        return  # the node died under us
                    i += 1

            worker = threading.Thread(target=save_loop)
            worker.start()
            deadline = time.time() + 10.0
            while len(done) < 5 + 3 * cycle and time.time() < deadline:
                time.sleep(0.01)  # pacing only: the kill lands at a varying point of the save loop
            self.assertGreater(len(done), 0, 'no save acknowledged:\n' + n.output())
            acknowledged = list(done)
            os.kill(n.proc.pid, signal.SIGKILL)
            n.proc.wait()
            stop.set()
            worker.join(10.0)
            self.assertEqual(n.proc.returncode, -signal.SIGKILL)

            m = self.start('r%d' % cycle)
            lk = self.lookup(m, 'ct', 'k9')
            self.assertTrue(lk.success, 'after kill -9: %s\n%s' % (lk.message, m.output()))
            x = lk.transform.transform.translation.x
            # The file is the last acknowledged save, the one in flight, or (from the backup) the one before.
            candidates = set(done) | {acknowledged[-1] + 1e-4}
            self.assertTrue(any(abs(x - c) < 1e-12 for c in candidates),
                            'restored x = %r, acknowledged %r' % (x, acknowledged[-3:]))
            self.assertGreaterEqual(x, acknowledged[-1] - 1e-4 - 1e-12, 'more than one save lost')
            # And it answers and keeps saving.
            self.assertTrue(m.service('save_calibration', Trigger)().success)
            m.stop()
            self.assertEqual(m.proc.returncode, 0, m.output())


if __name__ == '__main__':
    rospy.init_node('node_persistence_test', anonymous=True)
    rostest.rosrun('surgnav', 'node_persistence', TestPersistence)
