#!/usr/bin/env python3
"""rostest node_robot.test, node_robot_playback: the arm's chain answers a bag replay exactly as it answered live.

Two phases, each with its OWN roscore on a free port (Session of playback_equals_live.py; /use_sim_time must be
false live and true in the replay, and each phase needs a fresh node):
  LIVE    surgnav_node (config/robot_us_scene.yaml, node name surgnav_robot_pb) beside surgnav_sim_tracker (the arm
          publishing JointState, the patient reference and the pointer; 60 Hz, fixed seed, DURATION s), `rosbag
          record` of the JointState and tracker topics; when the simulator has ended, ~lookup at QUERY stamps taken
          from the bag (every STRIDE-th JointState stamp, and 30 % of the way to the next one: interpolated).
  REPLAY  /use_sim_time true, a fresh node, `rosbag play --clock` of the live bag, then the same lookups.
Queries at explicit stamps inside the buffer are history (answered whatever the clock says), so both nodes must
answer them from the same samples: every query answered in both must agree to 1e-9 in every figure, and at least
95 % of them must be answered in both (the rest: a sample the live node dropped under CPU load).
The lookups are made by this script run as a client (`--client queries.json answers.json`) inside each phase's
environment: one rospy process per master.
"""
import json
import os
import shutil
import sys
import tempfile
import time
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
SCENE = os.path.join(HERE, '..', '..', 'config', 'robot_us_scene.yaml')
NODE = 'surgnav_robot_pb'
TOPICS = ['/arm/joint_states', '/tracker/patient_ref/pose', '/tracker/pointer/pose']
DURATION = 8.0  # s of scenario: within the node's 10 s buffer, so every recorded stamp can still be asked live
SEED = 4
STRIDE = 10
# (target, source, point in source): the chain alone, and the chain with the optical patient reference.
LOOKUPS = [('tracker', 'probe_tip', (0.0, 0.0, 0.0)), ('patient_ref', 'us_image', (0.019, 0.04, 0.0))]
TOL = 1e-9
MIN_BOTH = 0.95


def log(msg):
    sys.stdout.write('[node_robot_playback] %s\n' % msg)
    sys.stdout.flush()


def run_client(queries_path, answers_path):
    """Client mode: one ~lookup per query against the master of the environment; answers as JSON."""
    import rospy
    from geometry_msgs.msg import Point
    from surgnav.srv import LookupPose
    rospy.init_node('node_robot_lookup_client', anonymous=True, disable_signals=True)
    rospy.wait_for_service('/%s/lookup' % NODE, timeout=20)
    lookup = rospy.ServiceProxy('/%s/lookup' % NODE, LookupPose, persistent=True)
    with open(queries_path) as f:
        queries = json.load(f)
    answers = []
    for q in queries:
        r = lookup(target_frame=q['target'], source_frame=q['source'], stamp=rospy.Time(nsecs=q['stamp_ns']),
                   point=Point(*q['point']), confidence=0.95)
        t, o, p = r.transform.transform.translation, r.transform.transform.rotation, r.point_in_target
        answers.append({'success': r.success, 'status': r.status, 'message': r.message, 'path': list(r.path),
                        'stamp_ns': r.transform.header.stamp.to_nsec(),
                        'figures': [t.x, t.y, t.z, o.x, o.y, o.z, o.w, p.x, p.y, p.z, r.rms, r.bound, r.worst_case,
                                    r.rotation_rms, r.rotation_bound, r.rotation_worst_case] +
                                   list(r.covariance) + list(r.point_covariance)})
    with open(answers_path, 'w') as f:
        json.dump(answers, f)


class NodeRobotPlayback(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        from playback_equals_live import Session
        cls.Session = Session
        cls.work = tempfile.mkdtemp(prefix='surgnav_robot_playback_')
        cls.bag = os.path.join(cls.work, 'live.bag')
        cls.queries_path = os.path.join(cls.work, 'queries.json')
        t0 = time.time()
        cls.live = cls.run_phase('live', use_sim_time=False)
        log('live phase: %.1f s, %d queries' % (time.time() - t0, len(cls.queries)))
        t0 = time.time()
        cls.replay = cls.run_phase('replay', use_sim_time=True)
        log('replay phase: %.1f s' % (time.time() - t0))

    @classmethod
    def tearDownClass(cls):
        if os.environ.get('SURGNAV_KEEP_TEST_DIR'):
            log('kept ' + cls.work)
        else:
            shutil.rmtree(cls.work, ignore_errors=True)

    @classmethod
    def start_node(cls, s):
        node = s.start('surgnav', ['rosrun', 'surgnav', 'surgnav_node', '__name:=' + NODE, '_scene:=' + SCENE,
                                   '_calibration_file:=none'])
        s.wait_for('surgnav_node', lambda: node.poll() is not None or s.has_service('/%s/lookup' % NODE))
        if node.poll() is not None:
            raise RuntimeError('surgnav_node exited:\n' + s.tail('surgnav'))

    @classmethod
    def make_queries(cls):
        import rosbag
        with rosbag.Bag(cls.bag) as bag:
            stamps = [m.header.stamp.to_nsec() for _, m, _ in bag.read_messages(topics=[TOPICS[0]])]
        queries = []
        for i in range(1, len(stamps) - 1, STRIDE):
            for k in (stamps[i], stamps[i] + int(0.3 * (stamps[i + 1] - stamps[i]))):
                for target, source, point in LOOKUPS:
                    queries.append({'target': target, 'source': source, 'point': point, 'stamp_ns': k})
        with open(cls.queries_path, 'w') as f:
            json.dump(queries, f)
        cls.joint_states = len(stamps)
        cls.queries = queries

    @classmethod
    def ask(cls, s, name):
        answers = os.path.join(cls.work, name + '_answers.json')
        client = s.start('client', [sys.executable, os.path.abspath(__file__), '--client', cls.queries_path, answers])
        client.wait(60)
        if client.returncode != 0:
            raise RuntimeError('the lookup client failed:\n' + s.tail('client'))
        with open(answers) as f:
            return json.load(f)

    @classmethod
    def run_phase(cls, name, use_sim_time):
        s = cls.Session(cls.work, name, use_sim_time=use_sim_time)
        try:
            cls.start_node(s)
            if not use_sim_time:
                rec = s.start_record(cls.bag, TOPICS)
                sim = s.start('sim', ['rosrun', 'surgnav', 'surgnav_sim_tracker', '_scene:=' + SCENE, '_rate:=60.0',
                                      '_seed:=%d' % SEED, '_duration:=%f' % DURATION, '_start_delay:=1.5'])
                sim.wait(DURATION + 30.0)
                if sim.returncode != 0:
                    raise RuntimeError('the simulator failed:\n' + s.tail('sim'))
                time.sleep(0.5)
                s.stop_record(rec, cls.bag)
                cls.make_queries()
            else:
                play = s.start('play', ['rosbag', 'play', '--quiet', '--clock', '--delay=1.0', cls.bag])
                play.wait(DURATION + 30.0)
                time.sleep(0.5)
            return cls.ask(s, name)
        finally:
            s.stop()

    def test_1_live_run(self):
        self.assertGreater(self.joint_states, 0.8 * 60 * DURATION, 'too few JointState messages recorded')
        answered = [a for a in self.live if a['success']]
        log('live: %d of %d lookups answered' % (len(answered), len(self.live)))
        self.assertGreaterEqual(len(answered), MIN_BOTH * len(self.live),
                                'live: lookups refused: %s' % sorted({a['message'] for a in self.live if not a['success']}))
        for q, a in zip(self.queries, self.live):
            if a['success']:
                self.assertEqual((a['path'][0], a['path'][-1]), (q['target'], q['source']))

    def test_2_replay_equals_live(self):
        both, worst = 0, 0.0
        for q, a, b in zip(self.queries, self.live, self.replay):
            if not (a['success'] and b['success']):
                continue
            both += 1
            what = '%s <- %s at %d' % (q['target'], q['source'], q['stamp_ns'])
            self.assertEqual(a['stamp_ns'], b['stamp_ns'], what)
            self.assertEqual(a['path'], b['path'], what)
            d = max(abs(x - y) for x, y in zip(a['figures'], b['figures']))
            self.assertLessEqual(d, TOL, '%s: replay differs from live by %g' % (what, d))
            worst = max(worst, d)
        log('replay: %d of %d lookups answered in both, max difference %.3g; replay refused: %s'
            % (both, len(self.queries), worst, sorted({b['message'] for b in self.replay if not b['success']})[:3]))
        self.assertGreaterEqual(both, MIN_BOTH * len(self.queries), 'too few lookups answered in both')


if __name__ == '__main__':
    if '--client' in sys.argv:
        i = sys.argv.index('--client')
        run_client(sys.argv[i + 1], sys.argv[i + 2])
    else:
        sys.path.insert(0, HERE)
        import rostest
        rostest.rosrun('surgnav', 'node_robot_playback', NodeRobotPlayback)
