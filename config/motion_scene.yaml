# surgnav motion scene (make demo SCENARIO=motion; doc/time.md): a pointer seen by two devices whose clocks differ.
# The first tracker (device `tracker`, the reference clock) sees the patient reference and a check marker on the
# pointer (`pointer_b`); a second tracker (device `tracker2`, co-registered to the first) sees the pointer's own
# marker. The simulator (scripts/demo_motion_session.py) stamps tracker2's samples 15 ms early, the typical latency
# of a driver that stamps on receipt, with a 3 ms per-sample jitter. This scene states what a user knows before
# calibrating: the jitter (measured, doc/time.md "What you must measure"), not the offset (0, with no uncertainty).
# Units: metres, radians, seconds (REP 103). Covariances: [dx, dy, dz, drx, dry, drz] in the parent frame.

frames:
  - name: tracker

devices:
  - name: tracker              # the reference clock
    stamp_jitter: 0.0005
  - name: tracker2
    clock_offset: 0.0          # unknown until ~calibrate_time_offset stores it
    clock_offset_sigma: 0.0
    stamp_jitter: 0.003

tracked_bodies:
  - frame: patient_ref
    parent: tracker
    device: tracker
    topic: /tracker/patient_ref/pose
    message_type: PoseStamped
    max_age: 0.1
    error_model: {type: fixed, sigmas: [0.0001, 0.0001, 0.0001, 0.001, 0.001, 0.001]}
  - frame: pointer_b           # the first tracker's marker on the pointer: the reference of the time calibration
    parent: tracker
    device: tracker
    topic: /tracker/pointer_b/pose
    message_type: PoseStamped
    max_age: 0.1
    error_model: {type: fixed, sigmas: [0.0001, 0.0001, 0.0001, 0.001, 0.001, 0.001]}
  - frame: pointer
    parent: tracker2
    device: tracker2
    topic: /tracker2/pointer/pose
    message_type: PoseStamped
    max_age: 0.1
    error_model: {type: fixed, sigmas: [0.0001, 0.0001, 0.0001, 0.001, 0.001, 0.001]}

static_edges:
  # The second tracker in the first (a co-registration done once).
  - parent: tracker
    child: tracker2
    translation: [0.3, 0.0, 0.0]
    rpy: [0.0, 0.0, 0.2]
    sigmas: [0.00005, 0.00005, 0.00005, 0.0001, 0.0001, 0.0001]
  - parent: pointer
    child: pointer_tip
    translation: [0.0, 0.0, -0.16]
    sigmas: [0.0002, 0.0002, 0.0002, 0.0, 0.0, 0.0]
  - parent: patient_ref
    child: ct
    translation: [0.012, -0.02, 0.035]
    rpy: [0.1, -0.05, 0.3]
    sigmas: [0.0002, 0.0002, 0.0002, 0.001, 0.001, 0.001]

watches:
  - name: pointer_tip_in_ct
    target: ct
    source: pointer_tip
    point: [0.0, 0.0, 0.0]
    confidence: 0.95
    mode: on_update

calibration_file: ~/.ros/surgnav/calibration.yaml
bound_sigmas: 3

interpolation:
  max_gap: 0.5
  extrapolation_tolerance: 0.005
  buffer_duration: 20.0
