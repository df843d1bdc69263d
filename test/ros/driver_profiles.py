#!/usr/bin/env python3
"""rostest driver_profiles.test: surgnav_node beside what real tracker drivers publish, exactly as they publish it
(the shipped scenes config/ndi_crtk.yaml, config/atracsys_crtk.yaml, config/polaris_posearray.yaml, and an older
bridge's TransformStamped in millimetres with an empty frame_id). For each: lookups equal the composition of the
published poses, a lost tool (stamp 0 or NaN) is MISSING (counted as lost, not rejected) and recovers, and for
Atracsys the covariance grows with the driver's registration_error.
"""
import math
import os
import signal
import subprocess
import tempfile
import threading
import time
import unittest
import uuid

import numpy as np
import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped, Quaternion, TransformStamped, Vector3
from std_msgs.msg import Float64
from surgnav.srv import LookupPose

HERE = os.path.dirname(os.path.abspath(__file__))
CONFIG = os.path.join(HERE, '..', '..', 'config')
NAN = float('nan')

# Poses of the two tools in the camera frame (m, quaternion x y z w) and the scenes' tip offset.
REF_T, REF_Q = (0.05, -0.02, -1.30), (0.0, 0.0, 0.0, 1.0)
PTR_T, PTR_Q = (0.12, 0.03, -1.25), (0.0, math.sin(0.2), 0.0, math.cos(0.2))
TIP = (0.0, 0.0, -0.16)

LEGACY_SCENE = '''
frames: [camera]
tracked_bodies:
  - {frame: patient_ref, parent: camera, topic: /legacy/reference, message_type: TransformStamped, unit_scale: 0.001,
     max_age: 0.1, error_model: {type: fixed, sigmas: [0.0002, 0.0002, 0.0002, 0.001, 0.001, 0.001]}}
  - {frame: pointer, parent: camera, topic: /legacy/pointer, message_type: TransformStamped, unit_scale: 0.001,
     max_age: 0.1, error_model: {type: fixed, sigmas: [0.0002, 0.0002, 0.0002, 0.001, 0.001, 0.001]}}
static_edges:
  - {parent: pointer, child: pointer_tip, translation: [0.0, 0.0, -0.16], sigmas: [0.0003, 0.0003, 0.0003, 0, 0, 0]}
'''


def rot(q):
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def expected_tip_in_ref():
    R_ref, R_ptr = rot(REF_Q), rot(PTR_Q)
    tip_cam = R_ptr.dot(TIP) + np.array(PTR_T)
    return R_ref.T.dot(tip_cam - np.array(REF_T))


def pose(t, q, scale=1.0):
    return Pose(position=Point(*(scale * c for c in t)), orientation=Quaternion(*q))


NAN_POSE = Pose(position=Point(NAN, NAN, NAN), orientation=Quaternion(NAN, NAN, NAN, NAN))


class Driver:
    """Publishes like one driver: publish(visible_pointer) sends one cycle of messages."""

    def __init__(self, kind):
        self.kind = kind
        if kind in ('ndi', 'atracsys'):
            dev = 'NDI' if kind == 'ndi' else 'atracsys'
            self.frame_id = dev
            self.ref = rospy.Publisher('/%s/Reference/measured_cp' % dev, PoseStamped, queue_size=10)
            self.ptr = rospy.Publisher('/%s/Pointer/measured_cp' % dev, PoseStamped, queue_size=10)
            if kind == 'atracsys':
                self.ref_err = rospy.Publisher('/atracsys/Reference/registration_error', Float64, queue_size=10)
                self.ptr_err = rospy.Publisher('/atracsys/Pointer/registration_error', Float64, queue_size=10)
        elif kind == 'polaris':
            self.arr = rospy.Publisher('/polaris_sensor/targets', PoseArray, queue_size=10)
        else:
            self.ref = rospy.Publisher('/legacy/reference', TransformStamped, queue_size=10)
            self.ptr = rospy.Publisher('/legacy/pointer', TransformStamped, queue_size=10)
        self.pointer_visible = True
        self.fit_error = 0.0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run)

    def cycle(self):
        now = rospy.Time.now()
        if self.kind in ('ndi', 'atracsys'):
            m = PoseStamped()
            m.header.frame_id = self.frame_id
            m.header.stamp = now
            m.pose = pose(REF_T, REF_Q)
            self.ref.publish(m)
            p = PoseStamped()
            p.header.frame_id = self.frame_id
            # cisst/CRTK: the last pose, stamped 0, while the tool is not visible.
            p.header.stamp = now if self.pointer_visible else rospy.Time(0)
            p.pose = pose(PTR_T, PTR_Q)
            self.ptr.publish(p)
            if self.kind == 'atracsys':
                self.ref_err.publish(Float64(0.0))
                self.ptr_err.publish(Float64(self.fit_error))
        elif self.kind == 'polaris':
            a = PoseArray()
            a.header.frame_id = '/polaris'  # with the leading slash some drivers write
            a.header.stamp = now
            a.poses = [pose(REF_T, REF_Q), pose(PTR_T, PTR_Q) if self.pointer_visible else NAN_POSE]
            self.arr.publish(a)
        else:
            for pub, t, q, visible in ((self.ref, REF_T, REF_Q, True), (self.ptr, PTR_T, PTR_Q, self.pointer_visible)):
                m = TransformStamped()
                m.header.frame_id = ''  # older bridges: no frame id
                m.header.stamp = now
                m.transform.translation = Vector3(*(1000.0 * c for c in t)) if visible else Vector3(NAN, NAN, NAN)
                m.transform.rotation = Quaternion(*q)
                pub.publish(m)

    def run(self):
        while not self.stop.is_set() and not rospy.is_shutdown():
            self.cycle()
            time.sleep(0.01)

    def __enter__(self):
        time.sleep(0.5)  # subscriptions connect
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(5.0)


class TestDriverProfiles(unittest.TestCase):
    def setUp(self):
        self.proc = None
        self.scene_file = None

    def tearDown(self):
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        if self.scene_file:
            os.remove(self.scene_file)

    def start(self, scene):
        name = 'surgnav_drv_' + uuid.uuid4().hex[:6]
        self.log = tempfile.NamedTemporaryFile('w+', prefix='surgnav_drv_', suffix='.log', delete=False)
        self.proc = subprocess.Popen(['rosrun', 'surgnav', 'surgnav_node', '__name:=' + name, '_scene:=' + scene,
                                      '_calibration_file:=none'], stdout=self.log, stderr=subprocess.STDOUT)
        rospy.wait_for_service('/%s/lookup' % name, timeout=20.0)
        self.lookup = rospy.ServiceProxy('/%s/lookup' % name, LookupPose, persistent=False)
        return name

    def wait_status(self, status, timeout=2.0, target='patient_ref', source='pointer_tip'):
        deadline = time.time() + timeout
        r = None
        while time.time() < deadline:
            r = self.lookup(target_frame=target, source_frame=source)
            if r.status == status:
                return r
            time.sleep(0.02)
        self.fail('status %s not reached (last: %s %s)' % (status, r.status, r.message))

    def lost_count(self, frame='pointer', timeout=3.0):
        deadline = time.time() + timeout
        while time.time() < deadline:
            diag = rospy.wait_for_message('/diagnostics', DiagnosticArray, timeout=3.0)
            for s in diag.status:
                if s.name == 'surgnav: ' + frame:
                    return {v.key: v.value for v in s.values}
        self.fail('no diagnostics for ' + frame)

    def run_profile(self, kind, scene, extra=None):
        self.start(scene)
        with Driver(kind) as drv:
            ok = self.wait_status('OK')
            x = ok.point_in_target
            np.testing.assert_allclose([x.x, x.y, x.z], expected_tip_in_ref(), atol=1e-9)
            self.assertGreater(ok.rms, 0.0)
            # The tool disappears the way this driver says it: MISSING at once (not STALE after max_age).
            drv.pointer_visible = False
            missing = self.wait_status('MISSING', timeout=0.5)
            self.assertIn("'pointer'", missing.message)
            self.assertFalse(missing.success)
            time.sleep(0.2)
            drv.pointer_visible = True
            self.wait_status('OK', timeout=0.5)
            values = self.lost_count()
            self.assertGreater(int(values['lost (stamp 0 or NaN)']), 0, values)
            for key in ('rejected frame_id', 'rejected quaternion', 'rejected distance (max_distance)',
                        'rejected covariance', 'rejected other'):
                self.assertEqual(int(values[key]), 0, '%s: %s' % (key, values))
            if extra:
                extra(drv)
            return values

    def test_ndi_crtk(self):
        self.run_profile('ndi', os.path.join(CONFIG, 'ndi_crtk.yaml'))

    def test_atracsys_crtk_covariance_grows_with_registration_error(self):
        def fit_error(drv):
            r0 = self.wait_status('OK')
            drv.fit_error = 0.0003  # 0.3 mm residual: FLE sqrt(4/2) * 0.3 mm = 0.42 mm > 0.09 mm configured
            deadline = time.time() + 2.0
            r1 = r0
            while time.time() < deadline and r1.rms < 1.5 * r0.rms:
                r1 = self.lookup(target_frame='patient_ref', source_frame='pointer_tip')
                time.sleep(0.02)
            self.assertGreater(r1.rms, 1.5 * r0.rms, 'rms %g -> %g' % (r0.rms, r1.rms))
            values = self.lost_count()
            self.assertAlmostEqual(float(values['marker fit error (m)']), 0.0003, places=9)
            self.assertAlmostEqual(float(values['FLE used (m)']), math.sqrt(2.0) * 0.0003, places=9)
            # Back to a good fit: the configured FLE again.
            drv.fit_error = 0.0
            time.sleep(0.3)
            r2 = self.lookup(target_frame='patient_ref', source_frame='pointer_tip')
            self.assertAlmostEqual(r2.rms, r0.rms, delta=1e-3 * r0.rms)

        self.run_profile('atracsys', os.path.join(CONFIG, 'atracsys_crtk.yaml'), fit_error)

    def test_polaris_posearray(self):
        values = self.run_profile('polaris', os.path.join(CONFIG, 'polaris_posearray.yaml'))
        self.assertGreater(int(values['frame_id empty or \'/\'-prefixed, taken as the tracker']), 0, values)

    def test_legacy_transform_millimetres(self):
        with tempfile.NamedTemporaryFile('w', suffix='.yaml', prefix='surgnav_legacy_', delete=False) as f:
            f.write(LEGACY_SCENE)
            self.scene_file = f.name
        values = self.run_profile('legacy', self.scene_file)
        self.assertGreater(int(values['frame_id empty or \'/\'-prefixed, taken as the tracker']), 0, values)


if __name__ == '__main__':
    rospy.init_node('driver_profiles_test', anonymous=True)
    rostest.rosrun('surgnav', 'driver_profiles', TestDriverProfiles)
