#!/usr/bin/env python3
"""rostest playback_equals_live.test: the node answers a bag replay exactly as it answered live.

Three phases, each with its OWN roscore on a free port (the rostest master is not used: /use_sim_time must be
false live and true in the replays, and every phase needs a fresh node):
  LIVE    surgnav_node (test/ros/playback_scene.yaml) beside surgnav_sim_tracker (60 Hz, fixed seed, noise
          and occlusions on, DURATION s of scenario), `rosbag record` of /tracker/*/pose and
          /surgnav/error_bounds until the simulator has ended.
  REPLAY  /use_sim_time true, a fresh node, `rosbag play --clock` of ONLY the tracker topics of the live bag;
          /surgnav/error_bounds recorded.
  LOOP    the same with `rosbag play --loop`: time jumps back at each restart; the node must
          warn, and after the jump valid ErrorBounds must resume with the first pass's values at equal stamps.

Comparison: per watch, messages keyed by header stamp; only messages whose status is OK are compared. The
invalid ones (STALE, MISSING, NO_DATA) are driven by the node's 20 Hz clock timer (wall time live, /clock in
the replay) or by which body's sample arrives first, so their count and stamps may legitimately differ at the
edges of an occlusion or at the start and end of the run. The OK stream is a function of the samples (stamps
from the message headers, the chain evaluated at the latest common stamp): >= 95 % of the live OK messages
must have a replay counterpart at the same stamp, every matched pair must agree to 1e-9 in every figure, and
every replay OK message must exist live, with one documented exception: a stamp that falls in a live "STALE
gap" (between two live OK messages with STALE published between them). That happens when the tracker stalls
(CPU load): the samples arrive late in a burst, the node's clock timer has meanwhile advanced the graph clock
to wall time, and the first late sample is judged older than max_age (correctly, doc/conventions.md section 5);
in the replay /clock is sampled by the 20 Hz timer at other instants, so the same sample may be fresh. Such
stamps are counted and limited to 2 % of the live OK messages."""
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import unittest
import xmlrpc.client

import rosbag
import rostest

HERE = os.path.dirname(os.path.abspath(__file__))
SCENE = os.path.join(HERE, 'playback_scene.yaml')
TRACKER_TOPICS = ['/tracker/patient_ref/pose', '/tracker/pointer/pose', '/tracker/us_probe/pose']
EB_TOPIC = '/surgnav/error_bounds'
WATCHES = ['pointer_tip_in_ct', 'pointer_tip_in_tracker']
DURATION = 16.0  # s of scenario (the pivot phase, then the first fiducial rests)
SEED = 3
LOOP_SECOND_PASS = 6.0  # s of the second pass played before the loop is stopped
MAX_EXCUSED = 0.02
TOL = 1e-9
MIN_MATCH = 0.95


def log(msg):
    sys.stdout.write('[playback_equals_live] %s\n' % msg)
    sys.stdout.flush()


def free_port():
    s = socket.socket()
    s.bind(('127.0.0.1', 0))
    port = s.getsockname()[1]
    s.close()
    return port


class Session:
    """A private ROS master and the processes started against it; stop() ends them all (by pid/group)."""

    def __init__(self, workdir, name, use_sim_time):
        self.port = free_port()
        self.uri = 'http://127.0.0.1:%d' % self.port
        self.dir = os.path.join(workdir, name)
        os.makedirs(self.dir)
        self.env = dict(os.environ, ROS_MASTER_URI=self.uri, ROS_HOSTNAME='127.0.0.1',
                        ROS_LOG_DIR=os.path.join(self.dir, 'ros_log'))
        self.env.pop('ROS_IP', None)
        self.procs = []
        self.master = xmlrpc.client.ServerProxy(self.uri)
        self.roscore = self.start('roscore', ['roscore', '-p', str(self.port)])
        deadline = time.time() + 30.0
        while True:
            try:
                code, _, _ = self.master.getParam('/playback_test', '/run_id')
                if code == 1:
                    break
            except (OSError, xmlrpc.client.Error):
                pass
            if time.time() > deadline or self.roscore.poll() is not None:
                raise RuntimeError('roscore on port %d did not come up:\n%s' % (self.port, self.tail('roscore')))
            time.sleep(0.1)
        self.master.setParam('/playback_test', '/use_sim_time', bool(use_sim_time))

    def start(self, name, cmd):
        out = open(os.path.join(self.dir, name + '.log'), 'w')
        p = subprocess.Popen(cmd, env=self.env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        p.log_name = name
        self.procs.append(p)
        return p

    def tail(self, name, n=40):
        try:
            with open(os.path.join(self.dir, name + '.log')) as f:
                return ''.join(f.readlines()[-n:])
        except OSError:
            return ''

    def read_log(self, name):
        with open(os.path.join(self.dir, name + '.log')) as f:
            return f.read()

    def wait_for(self, what, predicate, timeout=20.0):
        deadline = time.time() + timeout
        while not predicate():
            if time.time() > deadline:
                raise RuntimeError('timed out waiting for %s' % what)
            time.sleep(0.05)

    def has_service(self, service):
        code, _, _ = self.master.lookupService('/playback_test', service)
        return code == 1

    def subscribers(self, topic):
        _, _, (_, subs, _) = self.master.getSystemState('/playback_test')
        for t, nodes in subs:
            if t == topic:
                return nodes
        return []

    def publishers(self, topic):
        _, _, (pubs, _, _) = self.master.getSystemState('/playback_test')
        for t, nodes in pubs:
            if t == topic:
                return nodes
        return []

    def start_node(self):
        node = self.start('surgnav', ['rosrun', 'surgnav', 'surgnav_node', '__name:=surgnav', '_scene:=' + SCENE,
                                      '_calibration_file:=none'])
        self.wait_for('surgnav_node', lambda: node.poll() is not None or self.has_service('/surgnav/lookup'))
        if node.poll() is not None:
            raise RuntimeError('surgnav_node exited:\n' + self.tail('surgnav'))
        return node

    def start_record(self, bag, topics):
        rec = self.start('record', ['rosbag', 'record', '--tcpnodelay', '-O', bag] + topics)
        # Subscribed to every topic (the recorder registers them all at start, published or not).
        self.wait_for('rosbag record', lambda: all(self.subscribers(t) for t in topics) or rec.poll() is not None)
        return rec

    def wait_connected(self, topic, timeout=10.0):
        """Waits until the node's publisher of `topic` has a connection (its bus info lists one)."""
        self.wait_for('a subscriber of ' + topic, lambda: len(self.subscribers(topic)) > 0, timeout)

    @staticmethod
    def interrupt(p, timeout=15.0):
        if p.poll() is not None:
            return
        try:
            os.killpg(p.pid, signal.SIGINT)
        except ProcessLookupError:
            return
        try:
            p.wait(timeout)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait()

    def stop_record(self, rec, bag):
        self.interrupt(rec)
        # rosbag record writes <bag>.active and renames it when the bag is closed.
        deadline = time.time() + 10.0
        while not os.path.exists(bag) and time.time() < deadline:
            time.sleep(0.05)
        if not os.path.exists(bag):
            raise RuntimeError('rosbag record did not finalise %s:\n%s' % (bag, self.tail('record')))

    def stop(self):
        """SIGINT to every process but roscore at once, then roscore; SIGKILL what is left after 15 s."""
        others = [p for p in self.procs if p is not self.roscore and p.poll() is None]
        for p in others:
            try:
                os.killpg(p.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
        for p in others:
            self.interrupt(p)
        self.interrupt(self.roscore)


def read_error_bounds(bag_path):
    """{watch: [ErrorBound, ...]} in publication order: by header.seq (roscpp numbers each publisher's messages),
    not by bag time, which under use_sim_time jumps back with the looped bag's /clock."""
    out = {w: [] for w in WATCHES}
    with rosbag.Bag(bag_path) as bag:
        msgs = [m for _, m, _ in bag.read_messages(topics=[EB_TOPIC])]
    for m in sorted(msgs, key=lambda m: m.header.seq):
        out.setdefault(m.name, []).append(m)
    return out


def tracker_stamps(bag_path):
    """The header stamps (ns) of every tracker message in a bag."""
    with rosbag.Bag(bag_path) as bag:
        return set(m.header.stamp.to_nsec() for _, m, _ in bag.read_messages(topics=TRACKER_TOPICS))


def ok_by_stamp(msgs):
    """{stamp ns: message} of the OK messages; a stamp published twice must carry the same figures."""
    d = {}
    for m in msgs:
        if m.status != 'OK':
            continue
        if not m.valid:
            raise AssertionError('%s: status OK but valid false at %s' % (m.name, m.header.stamp))
        k = m.header.stamp.to_nsec()
        if k in d:
            diff = max_difference(d[k], m)
            if diff > TOL:
                raise AssertionError('%s: stamp %s published twice with different figures (%g)' % (m.name, k, diff))
        d[k] = m
    return d


def figures(m):
    t, q = m.transform.translation, m.transform.rotation
    return ([m.point.x, m.point.y, m.point.z] + list(m.point_covariance) + list(m.pose_covariance) +
            [t.x, t.y, t.z, q.x, q.y, q.z, q.w, m.rms, m.bound, m.worst_case, m.confidence, m.rotation_rms,
             m.rotation_bound, m.rotation_worst_case, m.point_in_source.x, m.point_in_source.y, m.point_in_source.z])


def max_difference(a, b):
    """Largest absolute difference of the figures; inf when the non-numeric fields differ."""
    if (a.header.frame_id, a.target_frame, a.source_frame, a.valid, a.status, list(a.path)) != \
            (b.header.frame_id, b.target_frame, b.source_frame, b.valid, b.status, list(b.path)):
        return float('inf')
    return max(abs(x - y) for x, y in zip(figures(a), figures(b)))


def stale_gaps(msgs):
    """(lo, hi) stamp intervals (ns) between two consecutive OK messages of a stream between which the node
    published STALE: there the node judged the chain too old against its clock (wall time live, the 20 Hz timer
    sampling /clock in a replay), so whether a stamp inside got an OK message depends on timing, not on data."""
    gaps, last_ok, stale = [], None, False
    for m in msgs:
        if m.status == 'OK':
            k = m.header.stamp.to_nsec()
            if stale and last_ok is not None:
                gaps.append((last_ok, k))
            stale = False
            last_ok = k if last_ok is None else max(last_ok, k)
        elif m.status == 'STALE':
            stale = True
    return gaps


def excused(stamps, gaps):
    return [k for k in stamps if any(lo < k < hi for lo, hi in gaps)]


def compare(reference, candidate, label):
    """Matches OK messages by stamp. Returns (n_reference, n_matched, max_diff, missing, extra)."""
    matched, worst = 0, 0.0
    for k, m in candidate.items():
        if k in reference:
            d = max_difference(reference[k], m)
            if d > TOL:
                raise AssertionError('%s: %s at stamp %.9f differs by %g' % (label, m.name, k * 1e-9, d))
            worst = max(worst, d)
            matched += 1
    missing = sorted(set(reference) - set(candidate))
    extra = sorted(set(candidate) - set(reference))
    return len(reference), matched, worst, missing, extra


class PlaybackEqualsLive(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.work = tempfile.mkdtemp(prefix='surgnav_playback_')
        cls.live_bag = os.path.join(cls.work, 'live.bag')
        cls.replay_bag = os.path.join(cls.work, 'replay.bag')
        cls.loop_bag = os.path.join(cls.work, 'loop.bag')
        t0 = time.time()
        cls.run_live()
        log('live phase: %.1f s' % (time.time() - t0))
        t0 = time.time()
        cls.run_replay()
        log('replay phase: %.1f s' % (time.time() - t0))
        t0 = time.time()
        cls.run_loop()
        log('loop phase: %.1f s' % (time.time() - t0))

    @classmethod
    def tearDownClass(cls):
        if os.environ.get('SURGNAV_KEEP_TEST_DIR'):
            log('kept ' + cls.work)
        else:
            shutil.rmtree(cls.work, ignore_errors=True)

    @classmethod
    def run_live(cls):
        s = Session(cls.work, 'live', use_sim_time=False)
        try:
            rec = s.start_record(cls.live_bag, TRACKER_TOPICS + [EB_TOPIC])
            s.start_node()
            s.wait_for('the recorder on ' + EB_TOPIC, lambda: s.subscribers(EB_TOPIC))
            sim = s.start('sim', ['rosrun', 'surgnav', 'surgnav_sim_tracker', '_scene:=' + SCENE, '_rate:=60.0',
                                  '_seed:=%d' % SEED, '_duration:=%f' % DURATION, '_noise:=true', '_occlusions:=true',
                                  '_start_delay:=1.5'])
            try:
                sim.wait(DURATION + 30.0)
            except subprocess.TimeoutExpired:
                raise RuntimeError('the simulator did not end:\n' + s.tail('sim'))
            if sim.returncode != 0:
                raise RuntimeError('the simulator failed:\n' + s.tail('sim'))
            time.sleep(0.5)
            s.stop_record(rec, cls.live_bag)
            cls.live_node_log = s.read_log('surgnav')
        finally:
            s.stop()

    @classmethod
    def play(cls, s, extra_args, bag_out, run_for=None):
        rec = s.start_record(bag_out, [EB_TOPIC])
        s.start_node()
        play = s.start('play', ['rosbag', 'play', '--quiet', '--clock', '--delay=1.0'] + extra_args + [cls.live_bag,
                                                                                            '--topics'] + TRACKER_TOPICS)
        if run_for is None:
            try:
                play.wait(DURATION + 30.0)
            except subprocess.TimeoutExpired:
                raise RuntimeError('rosbag play did not end:\n' + s.tail('play'))
        else:
            time.sleep(run_for)
            s.interrupt(play)
        time.sleep(0.5)
        s.stop_record(rec, bag_out)
        return s.read_log('surgnav')

    @classmethod
    def run_replay(cls):
        s = Session(cls.work, 'replay', use_sim_time=True)
        try:
            cls.replay_node_log = cls.play(s, [], cls.replay_bag)
            cls.replay_play_log = s.read_log('play')
        finally:
            s.stop()

    @classmethod
    def run_loop(cls):
        s = Session(cls.work, 'loop', use_sim_time=True)
        try:
            # One pass, the restart, then LOOP_SECOND_PASS s of the second pass.
            cls.loop_node_log = cls.play(s, ['--loop'], cls.loop_bag, run_for=1.0 + DURATION + LOOP_SECOND_PASS)
        finally:
            s.stop()

    # ----------------------------------------------------------------------------------------------------------

    def test_1_live_bag(self):
        with rosbag.Bag(self.live_bag) as bag:
            counts = {t: bag.get_message_count(t) for t in TRACKER_TOPICS + [EB_TOPIC]}
        log('live bag: %s' % counts)
        for t in TRACKER_TOPICS:
            self.assertGreater(counts[t], 0.8 * 60 * DURATION * 0.9, '%s: too few samples recorded' % t)
        live = read_error_bounds(self.live_bag)
        samples = tracker_stamps(self.live_bag)
        for w in WATCHES:
            ok = ok_by_stamp(live[w])
            self.assertGreater(len(ok), 0.7 * 60 * DURATION, '%s: too few valid ErrorBounds live' % w)
            # Stamps are integer nanoseconds from the driver's header to the ErrorBound: each valid bound's stamp
            # IS a tracker message's stamp, to the nanosecond (no float seconds in between).
            foreign = sorted(k for k in ok if k not in samples)
            self.assertEqual(foreign, [], '%s: valid ErrorBounds at stamps no tracker message carries (ns): %s'
                             % (w, foreign[:10]))

    def test_2_replay_equals_live(self):
        live = read_error_bounds(self.live_bag)
        replay = read_error_bounds(self.replay_bag)
        samples = tracker_stamps(self.live_bag)
        for w in WATCHES:
            ref, cand = ok_by_stamp(live[w]), ok_by_stamp(replay[w])
            n, matched, worst, missing, extra = compare(ref, cand, 'replay vs live')
            excuse = excused(extra, stale_gaps(live[w]))
            statuses = sorted(set(m.status for m in live[w]) | set(m.status for m in replay[w]))
            log('%s: live %d messages (%d OK), replay %d (%d OK); %d matched, max difference %.3g; statuses %s; '
                'live OK absent from replay: %d %s; replay OK absent from live: %d, inside a live STALE gap: %d'
                % (w, len(live[w]), n, len(replay[w]), len(cand), matched, worst, statuses, len(missing),
                   [k * 1e-9 for k in missing[:5]], len(extra), len(excuse)))
            foreign = sorted(k for k in cand if k not in samples)
            self.assertEqual(foreign, [], '%s: replayed valid ErrorBounds at stamps no tracker message carries (ns): %s'
                             % (w, foreign[:10]))
            unexplained = sorted(set(extra) - set(excuse))
            self.assertEqual(unexplained, [], '%s: OK replay messages absent from live (and not in a live STALE gap) '
                             'at stamps %s' % (w, [k * 1e-9 for k in unexplained[:10]]))
            self.assertLessEqual(len(excuse), MAX_EXCUSED * n, '%s: %d replay OK messages fall where live was STALE'
                                 % (w, len(excuse)))
            self.assertGreaterEqual(matched, MIN_MATCH * n, '%s: only %d of %d live OK messages replayed'
                                    % (w, matched, n))

    def test_3_loop_recovers(self):
        self.assertIn('time jumped backwards', self.loop_node_log, 'the node did not warn about the time jump')
        loop = read_error_bounds(self.loop_bag)
        for w in WATCHES:
            msgs = loop[w]
            # Split at the first backwards jump of the stamps (> 1 s, the graph's time-jump tolerance).
            split = None
            newest = None
            for i, m in enumerate(msgs):
                t = m.header.stamp.to_sec()
                if newest is not None and t < newest - 1.0 and m.header.stamp.to_nsec() != 0:
                    split = i
                    break
                if m.header.stamp.to_nsec() != 0:
                    newest = t if newest is None else max(newest, t)
            self.assertIsNotNone(split, '%s: no backwards time jump in the looped stream' % w)
            first, second = ok_by_stamp(msgs[:split]), ok_by_stamp(msgs[split:])
            self.assertGreater(len(first), 0.7 * 60 * DURATION, '%s: too few OK messages in the first pass' % w)
            # Valid ErrorBounds resume after the jump and cover the part of the second pass that was played.
            self.assertGreater(len(second), 0.5 * 60 * (LOOP_SECOND_PASS - 2.0), '%s: valid ErrorBounds did not resume' % w)
            first_stamp = min(first)
            resume = min(second)
            self.assertLess((resume - first_stamp) * 1e-9, 0.5, '%s: recovery took %.3f s of bag time'
                            % (w, (resume - first_stamp) * 1e-9))
            # The second pass equals the first at the same stamps (every OK message of the second pass exists
            # in the first, same figures).
            n, matched, worst, missing, extra = compare(first, second, 'loop second pass vs first')
            excuse = excused(extra, stale_gaps(msgs[:split]))
            log('%s: loop first pass %d OK, second pass %d OK, %d matched, max difference %.3g, resumed %.3f s '
                'after the bag start; second-pass OK absent from the first pass: %d (in a STALE gap: %d)'
                % (w, n, len(second), matched, worst, (resume - first_stamp) * 1e-9, len(extra), len(excuse)))
            unexplained = sorted(set(extra) - set(excuse))
            self.assertEqual(unexplained, [], '%s: second-pass OK messages absent from the first pass at %s'
                             % (w, [k * 1e-9 for k in unexplained[:10]]))
            self.assertGreaterEqual(matched, MIN_MATCH * len(second), '%s: only %d of the %d second-pass OK messages '
                                    'match the first pass' % (w, matched, len(second)))
            # And the first pass of the loop is itself the live stream.
            live_msgs = read_error_bounds(self.live_bag)[w]
            n, matched, worst, _, extra = compare(ok_by_stamp(live_msgs), first, 'loop first pass vs live')
            unexplained = sorted(set(extra) - set(excused(extra, stale_gaps(live_msgs))))
            self.assertEqual(unexplained, [], '%s: loop OK messages absent from live' % w)


if __name__ == '__main__':
    rostest.rosrun('surgnav', 'playback_equals_live', PlaybackEqualsLive)
