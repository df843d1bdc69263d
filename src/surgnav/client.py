"""A python client of a running surgnav_node (CONVENTIONS.md section 9): numpy in and out, errors as exceptions.

    from surgnav.client import Client
    nav = Client()                                   # node '/surgnav'; rospy.init_node first (or init_node=True)
    r = nav.lookup("ct", "pointer_tip", point=[0, 0, 0])
    r.point, r.bound, r.T, r.covariance              # m, m, 4x4, 6x6 (message convention, doc/conventions.md)
    for b in nav.watch("pointer_tip_in_ct"):         # the ErrorBound stream as dicts of numpy arrays
        ...

Every call raises surgnav.client.Error with the node's own message when the node refuses (success false), when the
service is not there within the timeout, or when a lookup is not valid (its status in Error.status). Units are the
node's: metres, radians, seconds.
"""
import math
import queue
from dataclasses import dataclass, field

import numpy as np


class Error(Exception):
    """A refusal of the node (its message), or no node. status: the lookup status when there is one."""

    def __init__(self, message, status=""):
        super().__init__(message)
        self.status = status


@dataclass
class Lookup:
    """A valid lookup: T_target_source (4x4), its 6x6 covariance, the point in the target frame with its 3x3
    covariance and the figures at `confidence`."""
    T: np.ndarray
    covariance: np.ndarray
    point: np.ndarray
    point_covariance: np.ndarray
    rms: float
    bound: float
    worst_case: float
    rotation_rms: float
    rotation_bound: float
    confidence: float
    status: str
    stamp: object
    path: list = field(default_factory=list)


def _matrix(transform):
    """4x4 of a geometry_msgs/Transform or Pose."""
    t = getattr(transform, "translation", None) or transform.position
    q = getattr(transform, "rotation", None) or transform.orientation
    x, y, z, w = q.x, q.y, q.z, q.w
    T = np.eye(4)
    T[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    T[:3, 3] = [t.x, t.y, t.z]
    return T


def _pose(T):
    """geometry_msgs/Pose of a 4x4 (refused unless its rotation is orthonormal)."""
    from geometry_msgs.msg import Pose
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise Error("a pose must be a finite 4x4 matrix, got shape %s" % (T.shape,))
    R = T[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6:
        raise Error("a pose's rotation is not orthonormal (max |R^T R - I| %.2g)" % np.abs(R.T @ R - np.eye(3)).max())
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2.0
    if w > 1e-6:
        x, y, z = (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)
    else:  # 180 deg: the largest diagonal
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k]) * 2.0
        v = [0.0, 0.0, 0.0]
        v[i], v[j], v[k] = s / 4.0, (R[j, i] + R[i, j]) / s, (R[k, i] + R[i, k]) / s
        x, y, z = v
        w = (R[k, j] - R[j, k]) / s
    p = Pose()
    p.position.x, p.position.y, p.position.z = (float(v) for v in T[:3, 3])
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = x, y, z, w
    return p


def _points(points, name):
    """geometry_msgs/Point list of an (N, 3) array-like."""
    from geometry_msgs.msg import Point
    a = np.asarray(points, dtype=float).reshape(-1, 3) if len(points) else np.zeros((0, 3))
    if not np.all(np.isfinite(a)):
        raise Error("'%s' holds a non-finite value" % name)
    return [Point(*map(float, p)) for p in a]


def _array(p):
    return np.array([p.x, p.y, p.z])


class Client:
    """The node's services and its ErrorBound stream. node: the node's name ('/surgnav'); timeout: s to wait for a
    service; init_node: call rospy.init_node (anonymous) if this process has not."""

    def __init__(self, node="/surgnav", timeout=10.0, init_node=False):
        import rospy
        self._rospy = rospy
        if init_node and not rospy.core.is_initialized():
            rospy.init_node("surgnav_client", anonymous=True, disable_signals=True)
        self.node = node.rstrip("/")
        self.timeout = timeout
        self._proxies = {}

    def _call(self, name, srv_type, **request):
        rospy = self._rospy
        proxy = self._proxies.get(name)
        if proxy is None:
            try:
                rospy.wait_for_service(self.node + "/" + name, timeout=self.timeout)
            except rospy.ROSException:
                raise Error("no service %s/%s within %.1f s (is surgnav_node running?)" % (self.node, name,
                                                                                         self.timeout)) from None
            proxy = self._proxies[name] = rospy.ServiceProxy(self.node + "/" + name, srv_type)
        try:
            response = proxy(**request)
        except rospy.ServiceException as e:
            raise Error("%s/%s: %s" % (self.node, name, e)) from None
        if not response.success:
            raise Error(response.message, getattr(response, "status", ""))
        return response

    def lookup(self, target, source, point=None, stamp=None, confidence=0.95, pixel=False):
        """T_target_source and the point (source frame, m; pixels with pixel=True) in target, at stamp (rospy.Time;
        None = the latest common time). Raises Error (with .status) when the chain is not valid."""
        from geometry_msgs.msg import Point
        from surgnav.srv import LookupPose
        p = np.zeros(3) if point is None else np.asarray(point, dtype=float).reshape(3)
        r = self._call("lookup", LookupPose, target_frame=target, source_frame=source,
                       stamp=stamp if stamp is not None else self._rospy.Time(0), point=Point(*map(float, p)),
                       confidence=confidence, pixel=pixel)
        return Lookup(T=_matrix(r.transform.transform), covariance=np.reshape(r.covariance, (6, 6)),
                      point=_array(r.point_in_target), point_covariance=np.reshape(r.point_covariance, (3, 3)),
                      rms=r.rms, bound=r.bound, worst_case=r.worst_case, rotation_rms=r.rotation_rms,
                      rotation_bound=r.rotation_bound, confidence=r.confidence, status=r.status,
                      stamp=r.transform.header.stamp, path=list(r.path))

    def register_points(self, fixed_frame, moving_frame, fixed_points, moving_points, fle_rms=0.0, weights=None,
                        targets=None, store=False, fuse=False, force=False):
        """Paired-point registration T_fixed_moving (points (N, 3) in m, each in its own frame). Returns a dict:
        T (4x4), covariance (6x6), fre_rms, residuals (N, 3 norms: m), tre_rms, fle_rms_used, stored, fused,
        message."""
        from surgnav.srv import RegisterPoints
        r = self._call("register_points", RegisterPoints, fixed_frame=fixed_frame, moving_frame=moving_frame,
                       fixed_points=_points(fixed_points, "fixed_points"),
                       moving_points=_points(moving_points, "moving_points"),
                       weights=list(weights) if weights is not None else [], fle_rms=fle_rms,
                       targets=_points(targets if targets is not None else [], "targets"), store=store, fuse=fuse,
                       force=force)
        return {"T": _matrix(r.transform), "covariance": np.reshape(r.covariance, (6, 6)), "fre_rms": r.fre_rms,
                "residuals": np.asarray(r.residuals), "tre_rms": np.asarray(r.tre_rms),
                "targets_in_fixed": np.array([_array(p) for p in r.targets_in_fixed]).reshape(-1, 3),
                "fle_rms_used": r.fle_rms_used, "stored": r.stored, "fused": r.fused, "message": r.message}

    def calibrate_pivot(self, tool_frame, tip_frame, poses=None, action=0, reject_outliers=True, store=False):
        """Pivot calibration from poses (4x4 each, the tool in the tracker; None = the live collection) or the live
        actions (1 START, 2 STOP_AND_SOLVE, 3 CANCEL). Returns a dict: tip_offset (3,), pivot_point (3,),
        residual_rms, tip_covariance (3x3), poses_used, poses_rejected, angular_spread, stored, message."""
        from surgnav.srv import CalibratePivot
        r = self._call("calibrate_pivot", CalibratePivot, tool_frame=tool_frame, tip_frame=tip_frame,
                       poses=[_pose(T) for T in (poses or [])], action=action, reject_outliers=reject_outliers,
                       store=store)
        return {"tip_offset": _array(r.tip_offset), "pivot_point": _array(r.pivot_point),
                "residual_rms": r.residual_rms, "tip_covariance": np.reshape(r.tip_covariance, (3, 3)),
                "poses_used": r.poses_used, "poses_rejected": r.poses_rejected, "angular_spread": r.angular_spread,
                "condition_number": r.condition_number, "stored": r.stored, "message": r.message}

    def collect_point(self, tip_frame, reference_frame, point=None, duration=0.0, max_motion=0.0, timeout=0.0):
        """A still point of tip_frame in reference_frame (the node averages a still window). Returns a dict: point
        (3,), point_covariance (3x3), rms, motion_rms, samples, stamp, message."""
        from geometry_msgs.msg import Point
        from surgnav.srv import CollectPoint
        p = np.zeros(3) if point is None else np.asarray(point, dtype=float).reshape(3)
        r = self._call("collect_point", CollectPoint, tip_frame=tip_frame, reference_frame=reference_frame,
                       point=Point(*map(float, p)), duration=duration, max_motion=max_motion, timeout=timeout)
        return {"point": _array(r.point.point), "point_covariance": np.reshape(r.point_covariance, (3, 3)),
                "rms": r.rms, "motion_rms": r.motion_rms, "samples": r.samples, "stamp": r.point.header.stamp,
                "message": r.message}

    def watch(self, name, timeout=None, valid_only=False):
        """An iterator over the node's ErrorBound messages of watch `name`, each a dict (point (3,), T (4x4),
        point_covariance (3x3), pose_covariance (6x6), rms, bound, worst_case, valid, status, message, stamp).
        timeout: s to wait for the next message (None = forever): Error when none came."""
        from surgnav.msg import ErrorBound
        q = queue.Queue(maxsize=10000)
        sub = self._rospy.Subscriber(self.node + "/error_bounds", ErrorBound,
                                     lambda m: m.name == name and (m.valid or not valid_only) and q.put(m),
                                     queue_size=1000)
        try:
            while not self._rospy.is_shutdown():
                try:
                    m = q.get(timeout=timeout)
                except queue.Empty:
                    raise Error("no ErrorBound of watch '%s' within %.1f s" % (name, timeout)) from None
                yield {"point": _array(m.point), "T": _matrix(m.transform),
                       "point_covariance": np.reshape(m.point_covariance, (3, 3)),
                       "pose_covariance": np.reshape(m.pose_covariance, (6, 6)), "rms": m.rms, "bound": m.bound,
                       "worst_case": m.worst_case, "confidence": m.confidence, "valid": m.valid, "status": m.status,
                       "message": m.message, "stamp": m.header.stamp, "path": list(m.path)}
        finally:
            sub.unregister()
