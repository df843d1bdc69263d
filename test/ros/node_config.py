#!/usr/bin/env python3
"""rostest node_config.test: scene validation at start. A bad scene makes surgnav_node exit non-zero with a
message naming the entry; the test scene itself starts fine."""
import os
import subprocess
import tempfile
import unittest
import uuid

import rospy
import rostest

SCENE = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'test_scene.yaml')
with open(SCENE) as f:
    BASE = f.read()


def run_node(scene_text, timeout=20.0):
    """Runs surgnav_node on a scene; returns (exit code or None if still running after timeout, output)."""
    with tempfile.NamedTemporaryFile('w', suffix='.yaml', prefix='surgnav_rt_scene_', delete=False) as f:
        f.write(scene_text)
        path = f.name
    name = 'surgnav_cfg_' + uuid.uuid4().hex[:6]
    proc = subprocess.Popen(['rosrun', 'surgnav', 'surgnav_node', '__name:=' + name, '_scene:=' + path,
                             '_calibration_file:=none'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        out, _ = proc.communicate(timeout=timeout)
        code = proc.returncode
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        code = None
    os.remove(path)
    return code, out


class TestConfigValidation(unittest.TestCase):
    def expect_refused(self, scene_text, *needles):
        code, out = run_node(scene_text)
        self.assertIsNotNone(code, 'the node kept running on a bad scene:\n' + out)
        self.assertNotEqual(code, 0, out)
        for n in needles:
            self.assertIn(n, out, 'the error does not name %r:\n%s' % (n, out))

    def test_unknown_parent(self):
        self.expect_refused(BASE.replace('  - parent: patient_ref\n    child: ct',
                                         '  - parent: nowhere_frame\n    child: ct'), 'nowhere_frame', 'ct')

    def test_unknown_parent_of_tracked_body(self):
        self.expect_refused(BASE.replace('  - frame: pointer\n    parent: tracker', '  - frame: pointer\n    parent: camera_x'),
                            'camera_x', 'pointer')

    def test_duplicate_frame(self):
        self.expect_refused(BASE.replace('    child: pointer_tip', '    child: patient_ref'), 'patient_ref')

    def test_bad_covariance(self):
        self.expect_refused(BASE.replace('sigmas: [0.0003, 0.0003, 0.0003, 0.002, 0.002, 0.002]',
                                         'sigmas: [0.0003, -0.0003, 0.0003, 0.002, 0.002, 0.002]'), 'pointer', 'sigmas')

    def test_unknown_message_type(self):
        self.expect_refused(BASE.replace('    topic: /test_tracker/pointer/pose\n    message_type: PoseStamped',
                                         '    topic: /test_tracker/pointer/pose\n    message_type: Odometry'),
                            'pointer', 'Odometry')

    def test_missing_scene_file(self):
        code, out = run_node('')  # an empty file
        self.assertIsNotNone(code, out)
        self.assertNotEqual(code, 0, out)

    def test_good_scene_starts(self):
        code, out = run_node(BASE, timeout=3.0)
        self.assertIsNone(code, 'the test scene was refused:\n' + out)


if __name__ == '__main__':
    rospy.init_node('node_config_test', anonymous=True)
    rostest.rosrun('surgnav', 'node_config', TestConfigValidation)
