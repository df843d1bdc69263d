#!/usr/bin/env python3
"""Tests of scripts/sim_devices.py, the simulated devices of the time and ultrasound demos: the rotation helpers
against closed forms and round trips, the device clock's offset and jitter, the fixed error model's convention.
Run by scripts/run_tests.sh: python3 test_sim_devices.py --junit <file>."""
import math
import os
import sys
import unittest
import xml.sax.saxutils as xs

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.realpath(__file__)), "..", "..", "scripts"))
import sim_devices as sd  # noqa: E402


class Rotations(unittest.TestCase):
    def test_exp_is_rodrigues_and_log_inverts_it(self):
        rng = np.random.default_rng(1)
        for _ in range(200):
            axis = rng.normal(0, 1, 3)
            w = axis / np.linalg.norm(axis) * rng.uniform(0, 3.0)  # log_so3 is for angles below pi
            R = sd.exp_so3(w)
            self.assertLess(np.abs(R.T @ R - np.eye(3)).max(), 1e-12)
            np.testing.assert_allclose(sd.log_so3(R), w, atol=1e-9)
        # 90 deg about z maps x to y.
        np.testing.assert_allclose(sd.exp_so3([0, 0, math.pi / 2]) @ [1, 0, 0], [0, 1, 0], atol=1e-15)

    def test_quaternion_of_a_known_rotation_and_every_branch(self):
        x, y, z, w = sd.quaternion(sd.exp_so3([0, 0, math.pi / 2]))
        np.testing.assert_allclose([x, y, z, w], [0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)], atol=1e-15)
        rng = np.random.default_rng(2)
        for _ in range(100):
            R = sd.exp_so3(rng.uniform(-2, 2, 3))
            np.testing.assert_allclose(sd.quaternion_matrix(sd.quaternion(R)), R, atol=1e-12)
        for axis in np.eye(3):  # 180 deg: the trace is -1, the other branches
            q = np.array(sd.quaternion(sd.exp_so3(math.pi * axis)))
            np.testing.assert_allclose(np.abs(q), np.append(axis, 0.0), atol=1e-12)

    def test_rpy_is_z_y_x(self):
        np.testing.assert_allclose(sd.rpy(0.1, 0.2, 0.3), sd.exp_so3([0, 0, 0.3]) @ sd.exp_so3([0, 0.2, 0]) @
                                   sd.exp_so3([0.1, 0, 0]), atol=1e-15)

    def test_compose_inverse_and_interpolate(self):
        a = (sd.rpy(0.3, -0.2, 1.0), np.array([1.0, 2.0, 3.0]))
        b = (sd.rpy(-0.5, 0.4, 0.1), np.array([-0.2, 0.1, 0.5]))
        I = sd.compose(a, sd.inverse(a))
        np.testing.assert_allclose(I[0], np.eye(3), atol=1e-12)
        np.testing.assert_allclose(I[1], 0, atol=1e-12)
        for s, want in ((0.0, a), (1.0, b)):
            got = sd.interpolate(a, b, s)
            np.testing.assert_allclose(got[0], want[0], atol=1e-12)
            np.testing.assert_allclose(got[1], want[1], atol=1e-12)


class Devices(unittest.TestCase):
    def test_the_clock_stamps_early_by_its_offset_with_its_jitter(self):
        exact = sd.DeviceClock(0.015, 0.0, seed=3)
        self.assertEqual(exact.stamp_ns(10 ** 12), 10 ** 12 - 15_000_000)
        clock = sd.DeviceClock(0.015, 0.003, seed=4)
        e = np.array([clock.stamp_ns(10 ** 12) - (10 ** 12 - 15_000_000) for _ in range(20000)]) * 1e-9
        self.assertLess(abs(e.mean()), 1e-4)
        self.assertLess(abs(e.std() / 0.003 - 1.0), 0.03)

    def test_fixed_error_model_is_the_message_convention(self):
        # t* = t + dt, R* = Exp(dtheta) R: log(R* R^T) and t* - t have the scene's sigmas.
        rng = np.random.default_rng(5)
        pose = (sd.rpy(0.4, 0.1, -0.7), np.array([0.1, 0.2, -1.4]))
        sigmas = np.array([1e-4, 2e-4, 3e-4, 1e-3, 2e-3, 3e-3])
        e = []
        for _ in range(20000):
            R, t = sd.perturbed(pose, sigmas, rng)
            e.append(np.concatenate([t - pose[1], sd.log_so3(R @ pose[0].T)]))
        np.testing.assert_allclose(np.std(e, axis=0) / sigmas, 1.0, atol=0.03)


def junit(result, path, tests):
    cases = []
    for test in tests:
        name = test.id()
        problems = [m for t, m in result.failures + result.errors if t.id() == name]
        body = "<failure message=%s/>" % xs.quoteattr(problems[0][-2000:]) if problems else ""
        cases.append('<testcase classname="sim_devices" name=%s>%s</testcase>' % (xs.quoteattr(name), body))
    with open(path, "w") as f:
        f.write('<testsuite name="sim_devices" tests="%d" failures="%d">%s</testsuite>\n' %
                (len(tests), len(result.failures) + len(result.errors), "".join(cases)))


if __name__ == "__main__":
    suite = unittest.defaultTestLoader.loadTestsFromModule(sys.modules[__name__])
    tests = list(suite)
    tests = [t for s in tests for t in s]
    result = unittest.TextTestRunner(verbosity=1).run(unittest.TestSuite(tests))
    if len(sys.argv) == 3 and sys.argv[1] == "--junit":
        junit(result, sys.argv[2], tests)
    sys.exit(0 if result.wasSuccessful() else 1)
