"""Simulated tracking devices for the time and ultrasound demos (scripts/demo_motion_session.py,
demo_us_session.py): poses with the scene's own noise model, device clocks with an offset and a stamp jitter, and a
publisher that runs a scripted truth at the tracker's rate.

The demos that use it are their own simulator: the truth is a python function of time, written independently of the
core library, and the node sees only the messages. A module, not a program (imported like demo_common).

Conventions (doc/conventions.md section 3): a pose is (R, t) as numpy arrays, T_parent_child; the noise of a body
with a `fixed` error model is the message convention, t* = t + dt, R* = Exp(dtheta) R with [dt; dtheta] drawn from
N(0, diag(sigmas^2)) in the parent frame.
"""
import math
import threading
import time

import numpy as np


def skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def exp_so3(w):
    """Rodrigues: the rotation matrix of rotation vector w (rad)."""
    a = float(np.linalg.norm(w))
    if a < 1e-12:
        return np.eye(3) + skew(w)
    K = skew(np.asarray(w) / a)
    return np.eye(3) + math.sin(a) * K + (1.0 - math.cos(a)) * K @ K


def log_so3(R):
    """The rotation vector (rad) of a rotation matrix (angles below pi)."""
    c = max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0))
    a = math.acos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    return w if a < 1e-9 else w * (a / math.sin(a))


def interpolate(a, b, s):
    """The pose a fraction s in [0, 1] of the way from a to b (translation linear, rotation along the geodesic)."""
    return a[0] @ exp_so3(s * log_so3(a[0].T @ b[0])), (1.0 - s) * a[1] + s * b[1]


def rpy(roll, pitch, yaw):
    """R = Rz(yaw) Ry(pitch) Rx(roll), as the scene's rpy."""
    return exp_so3([0, 0, yaw]) @ exp_so3([0, pitch, 0]) @ exp_so3([roll, 0, 0])


def compose(a, b):
    return a[0] @ b[0], a[0] @ b[1] + a[1]


def inverse(a):
    return a[0].T, -a[0].T @ a[1]


def apply(a, p):
    return a[0] @ np.asarray(p, dtype=float) + a[1]


def quaternion(R):
    """(x, y, z, w) of a rotation matrix (Shepperd's method: stable for every angle)."""
    m = R
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        return ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    i = int(np.argmax([m[0, 0], m[1, 1], m[2, 2]]))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
    q = [0.0, 0.0, 0.0, 0.0]
    q[i] = 0.25 * s
    q[j] = (m[j, i] + m[i, j]) / s
    q[k] = (m[k, i] + m[i, k]) / s
    q[3] = (m[k, j] - m[j, k]) / s
    return tuple(q)


def quaternion_matrix(q):
    """The rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def perturbed(pose, sigmas, rng):
    """The pose measured with the scene's fixed error model (message convention, module comment)."""
    e = rng.normal(0.0, 1.0, 6) * np.asarray(sigmas, dtype=float)
    return exp_so3(e[3:]) @ pose[0], pose[1] + e[:3]


def pose_msg(pose, msg):
    """Fills a geometry_msgs/Pose from (R, t)."""
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in pose[1])
    q = quaternion(pose[0])
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = q
    return msg


def ros_time(ns):
    """rospy.Time of integer nanoseconds (exact: no double seconds)."""
    import rospy  # here, so that the rest of the module needs no ROS
    return rospy.Time(ns // 10 ** 9, ns % 10 ** 9)


def publish_measured(pub, frame, pose, stamp_ns, sigmas, rng):
    """Publishes a geometry_msgs/PoseStamped of the pose measured with the fixed error model (sigmas) at stamp_ns."""
    from geometry_msgs.msg import PoseStamped
    m = PoseStamped()
    m.header.frame_id = frame
    m.header.stamp = ros_time(stamp_ns)
    pose_msg(perturbed(pose, sigmas, rng), m.pose)
    pub.publish(m)


class DeviceClock:
    """A device's stamps: device stamp = true time - offset + N(0, jitter^2) per sample, so the node's
    graph time = device stamp + clock_offset is the true time when clock_offset = offset."""

    def __init__(self, offset=0.0, jitter=0.0, seed=1):
        self.offset = offset
        self.jitter = jitter
        self.rng = np.random.default_rng(seed)

    def stamp_ns(self, true_ns):
        e = self.rng.normal(0.0, self.jitter) if self.jitter > 0 else 0.0
        return int(true_ns - round((self.offset - e) * 1e9))


class Ticker(threading.Thread):
    """Calls tick(t_ns) at `rate` Hz on the wall clock's schedule (true time in integer ns), until stop().
    The stamps come from the schedule, not from when python got to run: a late tick is late on the wire only."""

    def __init__(self, rate, tick):
        super().__init__(daemon=True)
        self.period_ns = int(round(1e9 / rate))
        self.tick = tick
        self.stopping = threading.Event()
        self.t0_ns = None
        self.error = None

    def run(self):
        k = 0
        self.t0_ns = time.time_ns()
        try:
            while not self.stopping.is_set():
                due = self.t0_ns + k * self.period_ns
                delay = (due - time.time_ns()) * 1e-9
                if delay > 0:
                    time.sleep(delay)
                self.tick(due)
                k += 1
        except Exception as e:  # reported by the session, never a silent dead thread
            self.error = e

    def stop(self):
        self.stopping.set()
        self.join(5.0)
