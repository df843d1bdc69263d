"""Shared by the rostest scripts that start surgnav_node themselves (node_persistence, node_reliability):
a node process with its own name, scene and calibration file, and small message helpers."""
import os
import signal
import subprocess

import rospy
from geometry_msgs.msg import Quaternion, Transform, Vector3


class NodeProcess:
    """A surgnav_node process with its own name and calibration file; its output goes to log_dir/<name>.log
    (failures quote it)."""

    def __init__(self, name, scene, calibration_file, log_dir, ready_services=('lookup',)):
        self.name = name
        self.ready_services = ready_services
        self.log_path = os.path.join(log_dir, name + '.log')
        self.log = open(self.log_path, 'w')
        # rosrun execs the binary: the Popen pid is the node itself (SIGKILL reaches it).
        self.proc = subprocess.Popen(
            ['rosrun', 'surgnav', 'surgnav_node', '__name:=' + name, '_scene:=' + scene,
             '_calibration_file:=' + calibration_file], stdout=self.log, stderr=subprocess.STDOUT)
        self.ns = '/' + name + '/'

    def wait_ready(self, timeout=20.0):
        for s in self.ready_services:
            rospy.wait_for_service(self.ns + s, timeout=timeout)

    def service(self, name, srv_type):
        return rospy.ServiceProxy(self.ns + name, srv_type)

    def stop(self, sig=signal.SIGINT, timeout=10.0):
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()

    def output(self):
        with open(self.log_path) as f:
            return f.read()


def transform(t, q=(0.0, 0.0, 0.0, 1.0)):
    return Transform(translation=Vector3(*t), rotation=Quaternion(*q))


def diag_cov(st, sr):
    """Row-major 6x6 diagonal covariance [t; theta] with standard deviations st (m) and sr (rad)."""
    c = [0.0] * 36
    for i in range(3):
        c[7 * i] = st * st
        c[7 * (i + 3)] = sr * sr
    return c
