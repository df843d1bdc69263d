#!/usr/bin/env python3
"""rostest python_client.test: surgnav.client.Client against a live surgnav_node on test/ros/test_scene.yaml.

Known answers from the scene (the static registration patient_ref -> ct and its sigmas), from exact synthetic data
(a registration, a pivot), the watch stream matched against the poses this test publishes, and every refusal of the
node raised as surgnav.client.Error with the node's message.
"""
import atexit
import math
import os
import shutil
import tempfile
import threading
import unittest
import uuid

import numpy as np
import rospy
import rostest
from geometry_msgs.msg import PoseStamped
from node_process import NodeProcess
from surgnav.client import Client, Error

SCENE = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'test_scene.yaml')
LOG_DIR = tempfile.mkdtemp(prefix='surgnav_rt_client_')
atexit.register(shutil.rmtree, LOG_DIR, True)


def quat_matrix(x, y, z, w):
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def homogeneous(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def rot(axis, angle):
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


# The scene's registration and tip (test_scene.yaml).
T_REF_CT = homogeneous(quat_matrix(0.5, 0.5, 0.5, 0.5), [0.05, 0.1, -0.02])
TIP = np.array([0.01, -0.005, -0.16])
WATCH_POINT = np.array([0.001, 0.002, 0.003])
T_TRACKER_REF = homogeneous(rot([0.2, 1.0, 0.1], 0.3), [0.02, -0.05, -1.3])
T_TRACKER_POINTER = homogeneous(rot([1.0, -0.3, 0.2], 0.6), [0.1, 0.05, -1.25])


class TestClient(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node('test_python_client', anonymous=True)
        cls.name = 'surgnav_client_%s' % uuid.uuid4().hex[:6]
        cls.calibration = '/tmp/surgnav_rt_client_%s.yaml' % uuid.uuid4().hex
        cls.node = NodeProcess(cls.name, SCENE, cls.calibration, LOG_DIR,
                               ready_services=('lookup', 'register_points', 'calibrate_pivot'))
        cls.node.wait_ready()
        cls.client = Client(node='/' + cls.name, timeout=10.0)

    @classmethod
    def tearDownClass(cls):
        cls.node.stop()
        for suffix in ('', '.bak', '.audit'):
            try:
                os.remove(cls.calibration + suffix)
            except OSError:
                pass

    def test_lookup_of_the_static_registration_is_the_scene(self):
        r = self.client.lookup('patient_ref', 'ct', point=[0.01, 0.02, 0.03])
        np.testing.assert_allclose(r.T, T_REF_CT, atol=1e-12)
        np.testing.assert_allclose(r.covariance, np.diag([1e-6] * 3 + [4e-6] * 3), atol=1e-15)
        np.testing.assert_allclose(r.point, T_REF_CT[:3, :3] @ [0.01, 0.02, 0.03] + T_REF_CT[:3, 3], atol=1e-12)
        self.assertEqual(r.point_covariance.shape, (3, 3))
        self.assertEqual(r.status, 'OK')
        self.assertGreater(r.bound, r.rms)
        self.assertEqual(r.path[0], 'patient_ref')

    def test_a_refused_lookup_raises_with_the_nodes_message_and_status(self):
        with self.assertRaises(Error) as e:
            self.client.lookup('ct', 'no_such_frame')
        self.assertIn('no_such_frame', str(e.exception))
        self.assertEqual(e.exception.status, 'UNKNOWN_FRAME')
        with self.assertRaises(Error):
            self.client.lookup('ct', 'patient_ref', point=[float('nan'), 0, 0])

    def test_register_points_known_answer_and_refusal(self):
        moving = np.array([[0, 0, 0], [0.1, 0, 0.01], [0, 0.08, -0.01], [0.05, 0.05, 0.06]])
        T = homogeneous(rot([0.3, -0.2, 1.0], 0.4), [0.01, -0.02, 0.03])
        fixed = (T[:3, :3] @ moving.T).T + T[:3, 3]
        r = self.client.register_points('patient_ref', 'mri', fixed, moving, fle_rms=3e-4)
        np.testing.assert_allclose(r['T'], T, atol=1e-9)
        self.assertLess(r['fre_rms'], 1e-9)
        self.assertEqual(r['covariance'].shape, (6, 6))
        self.assertFalse(r['stored'])
        with self.assertRaises(Error) as e:
            self.client.register_points('patient_ref', 'mri', fixed[:2], moving[:2])
        self.assertIn('3', str(e.exception))

    def test_calibrate_pivot_known_answer(self):
        tip, pivot = np.array([0.01, -0.02, -0.15]), np.array([0.1, 0.0, -1.2])
        poses = []
        for k in range(12):
            R = rot([math.cos(k), math.sin(k), 0.0], 0.35) @ rot([0, 0, 1], 0.5 * k)
            poses.append(homogeneous(R, pivot - R @ tip))
        r = self.client.calibrate_pivot('pointer', 'pointer_tip', poses=poses)
        np.testing.assert_allclose(r['tip_offset'], tip, atol=1e-9)
        np.testing.assert_allclose(r['pivot_point'], pivot, atol=1e-9)
        self.assertEqual(r['poses_used'], 12)
        with self.assertRaises(Error):
            self.client.calibrate_pivot('pointer', 'pointer_tip', poses=[np.eye(4) * 2.0])  # not a rotation

    def test_watch_streams_the_published_chain(self):
        pubs = {n: rospy.Publisher('/test_tracker/%s/pose' % n, PoseStamped, queue_size=10)
                for n in ('patient_ref', 'pointer')}
        stop = threading.Event()

        def publish():
            rate = rospy.Rate(30)
            while not stop.is_set() and not rospy.is_shutdown():
                stamp = rospy.Time.now()
                for name, T in (('patient_ref', T_TRACKER_REF), ('pointer', T_TRACKER_POINTER)):
                    m = PoseStamped()
                    m.header.stamp, m.header.frame_id = stamp, 'tracker'
                    R = T[:3, :3]
                    w = math.sqrt(1 + np.trace(R)) / 2
                    m.pose.orientation.x = (R[2, 1] - R[1, 2]) / (4 * w)
                    m.pose.orientation.y = (R[0, 2] - R[2, 0]) / (4 * w)
                    m.pose.orientation.z = (R[1, 0] - R[0, 1]) / (4 * w)
                    m.pose.orientation.w = w
                    m.pose.position.x, m.pose.position.y, m.pose.position.z = T[:3, 3]
                    pubs[name].publish(m)
                rate.sleep()

        thread = threading.Thread(target=publish, daemon=True)
        thread.start()
        try:
            want = np.linalg.inv(T_REF_CT) @ np.linalg.inv(T_TRACKER_REF) @ T_TRACKER_POINTER @ np.append(
                TIP + WATCH_POINT, 1.0)
            valid = []
            for b in self.client.watch('pointer_tip_in_ct', timeout=10.0, valid_only=True):
                valid.append(b)
                if len(valid) == 3:
                    break
            for b in valid:
                self.assertTrue(b['valid'])
                np.testing.assert_allclose(b['point'], want[:3], atol=1e-9)
                self.assertGreater(b['bound'], 0.0)
                self.assertEqual(b['pose_covariance'].shape, (6, 6))
        finally:
            stop.set()
            thread.join(2.0)
        with self.assertRaises(Error) as e:
            next(self.client.watch('no_such_watch', timeout=0.5))
        self.assertIn('no_such_watch', str(e.exception))

    def test_no_node_is_an_error_not_a_hang(self):
        with self.assertRaises(Error) as e:
            Client(node='/no_surgnav_here', timeout=0.5).lookup('ct', 'pointer_tip')
        self.assertIn('no service', str(e.exception))


if __name__ == '__main__':
    rostest.rosrun('surgnav', 'python_client', TestClient)
