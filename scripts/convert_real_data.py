#!/usr/bin/env python3
"""Converts the real tracker recordings in shared/data/real into rosbags of geometry_msgs/PoseStamped on the
scene's tracker topics (metres, rotation blocks re-orthonormalised, the recordings' own timestamps).

  convert_real_data.py plus  <sequence.igs.mha> <out.bag>   PLUS sequence metafile: ReferenceToTracker ->
                                                            /tracker/patient_ref/pose, StylusToTracker ->
                                                            /tracker/pointer/pose; a frame whose status is
                                                            not OK is written as a NaN pose (body lost).
  convert_real_data.py sksurgery <matrices.txt> <out.bag> [--period 0.047] [--start 1.0]
                                                            SciKit-Surgery 4x4 ToolToTracker matrices ->
                                                            /tracker/pointer/pose; the file has no
                                                            timestamps, so samples are --period s apart.
The tracker frame id is 'tracker'. Millimetres are converted to metres here, once.
"""
import argparse
import re
import sys

import numpy as np
import rosbag
import rospy
from geometry_msgs.msg import PoseStamped

MM = 1e-3


def nearest_rotation(M):
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def quaternion_xyzw(R):
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (Shepperd's method)."""
    t = np.trace(R)
    if t > 0:
        s = 2.0 * np.sqrt(1.0 + t)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0, 0.0, 0.0, (R[k, j] - R[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def pose_msg(T_mm, stamp, frame_id="tracker"):
    m = PoseStamped()
    m.header.frame_id = frame_id
    m.header.stamp = rospy.Time.from_sec(stamp)
    if T_mm is None:  # body lost: NaN, as drivers report it
        nan = float("nan")
        m.pose.position.x = m.pose.position.y = m.pose.position.z = nan
        m.pose.orientation.x = m.pose.orientation.y = m.pose.orientation.z = m.pose.orientation.w = nan
        return m
    R = nearest_rotation(T_mm[:3, :3])
    q = quaternion_xyzw(R)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (T_mm[:3, 3] * MM).tolist()
    m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = q.tolist()
    return m


def read_plus(path):
    """Frames of a PLUS sequence metafile: list of (timestamp, {name: 4x4 mm or None})."""
    frames = {}
    pattern = re.compile(r"^Seq_Frame(\d+)_(\w*?)(TransformStatus|Transform|Timestamp)\s*=\s*(.*)$")
    with open(path, errors="replace") as f:
        for line in f:
            m = pattern.match(line.strip())
            if not m:
                continue
            idx, name, kind, value = int(m.group(1)), m.group(2), m.group(3), m.group(4).strip()
            fr = frames.setdefault(idx, {"transforms": {}, "status": {}, "stamp": None})
            if kind == "Timestamp":
                fr["stamp"] = float(value)
            elif kind == "Transform":
                fr["transforms"][name] = np.array([float(v) for v in value.split()]).reshape(4, 4)
            else:
                fr["status"][name] = value
    out = []
    for idx in sorted(frames):
        fr = frames[idx]
        if fr["stamp"] is None:
            raise ValueError("%s: frame %d has no Timestamp" % (path, idx))
        poses = {}
        for name, T in fr["transforms"].items():
            poses[name] = T if fr["status"].get(name, "OK") == "OK" else None
        out.append((fr["stamp"], poses))
    return out


def read_matrices(path):
    values = np.loadtxt(path)
    if values.ndim != 2 or values.shape[1] != 4 or values.shape[0] % 4:
        raise ValueError("%s: expected 4x4 matrices, 4 lines each, got shape %s" % (path, values.shape))
    return values.reshape(-1, 4, 4)


def convert_plus(src, dst):
    topics = {"ReferenceToTracker": "/tracker/patient_ref/pose", "StylusToTracker": "/tracker/pointer/pose"}
    frames = read_plus(src)
    n = 0
    with rosbag.Bag(dst, "w") as bag:
        for stamp, poses in frames:
            for name, topic in topics.items():
                if name in poses:
                    m = pose_msg(poses[name], stamp)
                    bag.write(topic, m, m.header.stamp)
                    n += 1
    print("%s: %d frames, %d messages, %.1f s -> %s" % (src, len(frames), n, frames[-1][0] - frames[0][0], dst))


def convert_sksurgery(src, dst, period, start):
    mats = read_matrices(src)
    with rosbag.Bag(dst, "w") as bag:
        for k, T in enumerate(mats):
            m = pose_msg(T, start + k * period)
            bag.write("/tracker/pointer/pose", m, m.header.stamp)
    print("%s: %d poses, %.1f s -> %s" % (src, len(mats), (len(mats) - 1) * period, dst))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("kind", choices=["plus", "sksurgery"])
    p.add_argument("src")
    p.add_argument("dst")
    p.add_argument("--period", type=float, default=0.047)
    p.add_argument("--start", type=float, default=1.0)
    a = p.parse_args()
    if a.kind == "plus":
        convert_plus(a.src, a.dst)
    else:
        convert_sksurgery(a.src, a.dst, a.period, a.start)
    return 0


if __name__ == "__main__":
    sys.exit(main())
