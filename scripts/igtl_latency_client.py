#!/usr/bin/env python3
"""OpenIGTLink client for scripts/bench_igtl.sh: connects to surgnav_igtl_bridge, reads every message for
--duration s and prints, per TRANSFORM, the latency from the pose's stamp (the tracker message's stamp, carried
in the header) to its arrival here (p50/p99/max), the rate per device, and the bridge's and node's CPU over the
same window (from /proc). With rospy it also times the node's ~error_bounds (stamp to arrival) for comparison.
Plain sockets: the 58-byte v1 header is parsed with struct (big-endian), bodies are skipped."""
import argparse
import os
import socket
import struct
import sys
import threading
import time

HEADER = struct.Struct(">H12s20sQQQ")  # version, type, device name, timestamp (32.32), body size, CRC


def read_exact(sock, n):
    data = bytearray()
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise EOFError("connection closed by the bridge")
        data += chunk
    return bytes(data)


def cpu_seconds(pid):
    with open("/proc/%d/stat" % pid) as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def percentile(values, p):
    s = sorted(values)
    return s[min(len(s) - 1, int(round(p / 100.0 * (len(s) - 1))))] if s else float("nan")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--bridge-pid", type=int, required=True)
    ap.add_argument("--node-pid", type=int, required=True)
    ap.add_argument("--node", default="/surgnav")
    args = ap.parse_args()

    node_latency = []
    try:
        import rospy
        from surgnav.msg import ErrorBound
        rospy.init_node("igtl_latency_client", anonymous=True, disable_signals=True)
        lock = threading.Lock()

        def on_bound(msg):
            if msg.valid:
                with lock:
                    node_latency.append(time.time() - msg.header.stamp.to_sec())
        rospy.Subscriber(args.node + "/error_bounds", ErrorBound, on_bound, queue_size=1000, tcp_nodelay=True)
    except ImportError as e:
        print("(no rospy: node latency not measured: %s)" % e)

    sock = socket.create_connection(("127.0.0.1", args.port), timeout=5.0)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    latency, counts = [], {}
    warmup_end = time.time() + 2.0
    while time.time() < warmup_end:  # latched edges and the first poses
        version, kind, device, stamp, size, crc = HEADER.unpack(read_exact(sock, HEADER.size))
        read_exact(sock, size)
    del node_latency[:]
    cpu0 = (cpu_seconds(args.bridge_pid), cpu_seconds(args.node_pid))
    t0 = time.time()
    while time.time() - t0 < args.duration:
        version, kind, device, stamp, size, crc = HEADER.unpack(read_exact(sock, HEADER.size))
        now = time.time()
        read_exact(sock, size)
        kind, device = kind.rstrip(b"\0").decode(), device.rstrip(b"\0").decode()
        counts[(kind, device)] = counts.get((kind, device), 0) + 1
        if kind == "TRANSFORM":
            latency.append(now - ((stamp >> 32) + (stamp & 0xFFFFFFFF) / 2.0 ** 32))
    elapsed = time.time() - t0
    cpu1 = (cpu_seconds(args.bridge_pid), cpu_seconds(args.node_pid))
    sock.close()

    print("window %.1f s, %d TRANSFORM messages" % (elapsed, len(latency)))
    for (kind, device), n in sorted(counts.items()):
        print("  %-9s %-20s %6.1f Hz" % (kind, device, n / elapsed))
    ms = [x * 1e3 for x in latency]
    print("latency pose stamp -> TRANSFORM received (ms): p50 %.2f  p99 %.2f  max %.2f" %
          (percentile(ms, 50), percentile(ms, 99), max(ms) if ms else float("nan")))
    if node_latency:
        nl = [x * 1e3 for x in node_latency]
        print("latency pose stamp -> ErrorBound received by rospy (ms): p50 %.2f  p99 %.2f  (%d messages)" %
              (percentile(nl, 50), percentile(nl, 99), len(nl)))
    print("CPU (%% of one core): bridge %.1f  node %.1f" %
          (100.0 * (cpu1[0] - cpu0[0]) / elapsed, 100.0 * (cpu1[1] - cpu0[1]) / elapsed))
    return 0 if latency else 1


if __name__ == "__main__":
    sys.exit(main())
