# Scene of the playback_equals_live rostest: the default scene's bodies and marker error models, with a real
# (non-placeholder) CT registration so that pointer_tip_in_ct is valid from the first samples, and a second
# watch that does not pass through the patient reference.
frames:
  - name: tracker

tracked_bodies:
  - frame: patient_ref
    parent: tracker
    topic: /tracker/patient_ref/pose
    message_type: PoseStamped
    max_age: 0.1
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.02859, 0.04102], [0.0, 0.0, 0.088], [0.0, -0.04432, 0.04045]]
      fle_rms: 0.00025
  - frame: pointer
    parent: tracker
    topic: /tracker/pointer/pose
    message_type: PoseStamped
    max_age: 0.1
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.05], [0.0, 0.025, 0.1], [0.0, -0.025, 0.135]]
      fle_rms: 0.00025
  - frame: us_probe
    parent: tracker
    topic: /tracker/us_probe/pose
    message_type: PoseStamped
    max_age: 0.1
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.045, 0.0, 0.0], [0.02, 0.06, 0.0], [0.07, 0.04, 0.0]]
      fle_rms: 0.00025

static_edges:
  - parent: pointer
    child: pointer_tip
    translation: [0.0, 0.0, -0.16]
    quaternion: [0.0, 0.0, 0.0, 1.0]
    sigmas: [0.0003, 0.0003, 0.0003, 0.0, 0.0, 0.0]
  # A registered CT (not a placeholder): chains through it are valid.
  - parent: patient_ref
    child: ct
    translation: [0.012, -0.034, 0.051]
    rpy: [0.1, -0.2, 0.3]
    sigmas: [0.0005, 0.0005, 0.0005, 0.002, 0.002, 0.002]

watches:
  - name: pointer_tip_in_ct
    target: ct
    source: pointer_tip
    point: [0.0, 0.0, 0.0]
    confidence: 0.95
    mode: on_update
  - name: pointer_tip_in_tracker
    target: tracker
    source: pointer_tip
    point: [0.0, 0.0, 0.0]
    confidence: 0.99
    mode: on_update

calibration_file: ""
bound_sigmas: 3

interpolation:
  max_gap: 0.5
  extrapolation_tolerance: 0.005
  max_rotation_warning: 0.17453292519943295
  buffer_duration: 10.0
