#!/usr/bin/env python3
"""rostest real_data_bag.test: rosbags generated at test time from the real recordings in shared/data/real
(the repository's parent dir + shared/data/real; SURGNAV_REAL_DATA overrides) by scripts/convert_real_data.py.

- PLUS (plus_landmarks/*.igs.mha): 1000 PoseStamped on each of /tracker/patient_ref/pose and
  /tracker/pointer/pose, stamps = Seq_FrameNNNN_Timestamp, translations = mm / 1000 (1e-9), unit quaternions
  whose rotation matches the recorded (nearly orthonormal) block.
- SciKit-Surgery (sksurgery_pivot/tool_to_tracker_1151.txt): 1151 PoseStamped on /tracker/pointer/pose,
  0.047 s apart from 1.0 s, same checks.
- The SciKit-Surgery bag played with --clock under use_sim_time into surgnav_node (test/ros/sksurgery_scene.yaml),
  pivot calibration START / STOP_AND_SOLVE of 'pointer' through ~calibrate_pivot. Without outlier rejection
  the solve reproduces SciKit-Surgery's published result for this recording; with 3-sigma rejection the tip
  is plausible (offset length 0.39-0.40 m, residual < 3 mm, >= 90 % of the poses kept).
Bags go to a temporary directory, removed at the end."""
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import unittest

import numpy as np
import rosbag
import rospkg
import rospy
import rostest
from surgnav.srv import CalibratePivot, CalibratePivotRequest

PKG = rospkg.RosPack().get_path('surgnav')
DATA = os.environ.get('SURGNAV_REAL_DATA') or os.path.normpath(os.path.join(PKG, '..', 'shared', 'data', 'real'))
PLUS = os.path.join(DATA, 'plus_landmarks', 'EightLandmarkPointsTrackedForPhantomRegistration.igs.mha')
SKS = os.path.join(DATA, 'sksurgery_pivot', 'tool_to_tracker_1151.txt')
CONVERT = os.path.join(PKG, 'scripts', 'convert_real_data.py')
PYTHON = '/usr/bin/python3' if os.path.exists('/usr/bin/python3') else sys.executable


def quat_to_matrix(q):
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def read_plus_frames(path):
    """{frame index: {'Timestamp': float, '<Name>Transform': 4x4}} straight from the metafile."""
    frames = {}
    pattern = re.compile(r'^Seq_Frame(\d+)_(\w+?)\s*=\s*(.*)$')
    with open(path, errors='replace') as f:
        for line in f:
            m = pattern.match(line.strip())
            if not m:
                continue
            idx, key, value = int(m.group(1)), m.group(2), m.group(3).strip()
            fr = frames.setdefault(idx, {})
            if key == 'Timestamp':
                fr[key] = float(value)
            elif key.endswith('Transform'):
                fr[key] = np.array([float(v) for v in value.split()]).reshape(4, 4)
            else:
                fr[key] = value
    return frames


def bag_messages(path, topic):
    with rosbag.Bag(path) as bag:
        return [(m, t) for _, m, t in bag.read_messages(topics=[topic])]


class RealDataBags(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.work = tempfile.mkdtemp(prefix='surgnav_real_bags_')
        cls.plus_bag = os.path.join(cls.work, 'plus.bag')
        cls.sks_bag = os.path.join(cls.work, 'sksurgery.bag')
        for kind, src, dst in (('plus', PLUS, cls.plus_bag), ('sksurgery', SKS, cls.sks_bag)):
            if not os.path.exists(src):
                raise RuntimeError('real data not found: %s (shared/data/real beside the repository, or set '
                                   'SURGNAV_REAL_DATA)' % src)
            subprocess.run([PYTHON, CONVERT, kind, src, dst], check=True, timeout=120)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.work, ignore_errors=True)

    def check_pose(self, m, T_mm, label):
        self.assertEqual(m.header.frame_id, 'tracker', label)
        p = np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])
        np.testing.assert_allclose(p, T_mm[:3, 3] / 1000.0, rtol=0, atol=1e-9, err_msg=label + ': translation (m)')
        q = np.array([m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w])
        self.assertAlmostEqual(float(np.linalg.norm(q)), 1.0, delta=1e-9, msg=label + ': quaternion norm')
        # The recorded blocks are orthonormal only to ~5e-4: the quaternion is their nearest rotation.
        np.testing.assert_allclose(quat_to_matrix(q), T_mm[:3, :3], rtol=0, atol=5e-3, err_msg=label + ': rotation')

    def test_plus_bag(self):
        frames = read_plus_frames(PLUS)
        self.assertEqual(len(frames), 1000)
        for topic, key in (('/tracker/patient_ref/pose', 'ReferenceToTrackerTransform'),
                           ('/tracker/pointer/pose', 'StylusToTrackerTransform')):
            msgs = bag_messages(self.plus_bag, topic)
            self.assertEqual(len(msgs), 1000, topic)
            for k, (idx, (m, t)) in enumerate(zip(sorted(frames), msgs)):
                fr = frames[idx]
                self.assertEqual(m.header.stamp, rospy.Time.from_sec(fr['Timestamp']), '%s #%d stamp' % (topic, k))
                self.assertAlmostEqual(m.header.stamp.to_sec(), fr['Timestamp'], delta=1e-6)
                self.assertEqual(t, m.header.stamp, '%s #%d: bag time = stamp' % (topic, k))
                self.check_pose(m, fr[key], '%s #%d' % (topic, k))
            stamps = [m.header.stamp.to_sec() for m, _ in msgs]
            self.assertTrue(all(b > a for a, b in zip(stamps, stamps[1:])), topic + ': stamps increase')

    def test_sksurgery_bag(self):
        mats = np.loadtxt(SKS).reshape(-1, 4, 4)
        msgs = bag_messages(self.sks_bag, '/tracker/pointer/pose')
        self.assertEqual(len(mats), 1151)
        self.assertEqual(len(msgs), 1151)
        for k, (m, t) in enumerate(msgs):
            self.assertEqual(m.header.stamp, rospy.Time.from_sec(1.0 + k * 0.047), '#%d stamp' % k)
            self.check_pose(m, mats[k], '#%d' % k)

    def test_sksurgery_playback_pivot(self):
        rospy.wait_for_service('/surgnav/calibrate_pivot', timeout=30.0)
        calibrate = rospy.ServiceProxy('/surgnav/calibrate_pivot', CalibratePivot)
        start = calibrate(CalibratePivotRequest(tool_frame='pointer', tip_frame='pointer_tip',
                                                action=CalibratePivotRequest.START))
        self.assertTrue(start.success, start.message)
        t0 = time.time()
        subprocess.run(['rosbag', 'play', '--quiet', '--clock', '--delay=1.0', '--rate=8', self.sks_bag,
                        '--topics', '/tracker/pointer/pose'], check=True, timeout=60,
                       stdout=subprocess.DEVNULL)
        time.sleep(0.5)
        # All the bag's poses, given explicitly, no rejection (SOLVE_GIVEN with an empty list is refused by the
        # node, although CalibratePivot.srv documents it as "the poses collected so far"): the published SciKit-Surgery result for this recording is tip (-14.476, 395.143, -7.558) mm with a
        # residual of 1.8385 mm per axis, i.e. a 3-D RMS of 1.8385 * sqrt(3) = 3.184 mm.
        full = calibrate(CalibratePivotRequest(tool_frame='pointer', tip_frame='pointer_tip',
                                               action=CalibratePivotRequest.SOLVE_GIVEN, reject_outliers=False,
                                               poses=[m.pose for m, _ in bag_messages(self.sks_bag,
                                                                                      '/tracker/pointer/pose')]))
        self.assertTrue(full.success, full.message)
        full_offset = np.array([full.tip_offset.x, full.tip_offset.y, full.tip_offset.z])
        self.assertEqual(full.poses_used, 1151)
        np.testing.assert_allclose(full_offset, [-0.014476, 0.395143, -0.007558], rtol=0, atol=1e-4)
        self.assertAlmostEqual(full.residual_rms, 1.8385e-3 * np.sqrt(3.0), delta=0.1e-3)
        # Then stop, reject the outliers (3 sigma) and solve: a plausible tip with a residual under 3 mm.
        res = calibrate(CalibratePivotRequest(tool_frame='pointer', tip_frame='pointer_tip',
                                              action=CalibratePivotRequest.STOP_AND_SOLVE, reject_outliers=True))
        offset = np.array([res.tip_offset.x, res.tip_offset.y, res.tip_offset.z])
        sys.stdout.write('[real_data_bag] pivot from playback (%.1f s): all %d poses: tip %s m, residual %.3f mm; '
                         'with rejection: %d used, %d rejected, tip %s m (|%.4f| m), residual %.3f mm, spread %.1f '
                         'deg\n' % (time.time() - t0, full.poses_used, full_offset.round(6), full.residual_rms * 1e3,
                                     res.poses_used, res.poses_rejected, offset.round(6), np.linalg.norm(offset),
                                     res.residual_rms * 1e3, np.degrees(res.angular_spread)))
        self.assertTrue(res.success, res.message)
        self.assertGreaterEqual(res.poses_used + res.poses_rejected, 0.95 * 1151, 'poses the node received')
        self.assertGreaterEqual(res.poses_used, 0.9 * (res.poses_used + res.poses_rejected))
        self.assertGreater(np.linalg.norm(offset), 0.39)
        self.assertLess(np.linalg.norm(offset), 0.40)
        self.assertLess(res.residual_rms, 0.003)

if __name__ == '__main__':
    rostest.rosrun('surgnav', 'real_data_bag', RealDataBags)
