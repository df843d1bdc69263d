# Scene of the rostests (test/ros/*.test). Fixed error models so the expected covariances follow from the
# core directly (the tests build the same graph with surgnav::FrameGraph and compare). Topics are under
# /test_tracker so a running simulator cannot interfere. Units: metres, radians, seconds.
frames:
  - name: tracker

tracked_bodies:
  - frame: patient_ref
    parent: tracker
    topic: /test_tracker/patient_ref/pose
    message_type: PoseStamped
    max_age: 0.2
    unit_scale: 1.0
    error_model:
      type: fixed
      sigmas: [0.0002, 0.0002, 0.0002, 0.001, 0.001, 0.001]
  - frame: pointer
    parent: tracker
    topic: /test_tracker/pointer/pose
    message_type: PoseStamped
    max_age: 0.2
    unit_scale: 1.0
    error_model:
      type: fixed
      sigmas: [0.0003, 0.0003, 0.0003, 0.002, 0.002, 0.002]

static_edges:
  - parent: pointer
    child: pointer_tip
    translation: [0.01, -0.005, -0.16]
    quaternion: [0.0, 0.0, 0.0, 1.0]
    sigmas: [0.0003, 0.0003, 0.0003, 0.0, 0.0, 0.0]
  # A real (non-placeholder) CT registration, so chains through ct are valid.
  - parent: patient_ref
    child: ct
    translation: [0.05, 0.1, -0.02]
    quaternion: [0.5, 0.5, 0.5, 0.5]
    sigmas: [0.001, 0.001, 0.001, 0.002, 0.002, 0.002]

watches:
  - name: pointer_tip_in_ct
    target: ct
    source: pointer_tip
    point: [0.001, 0.002, 0.003]
    confidence: 0.95
    mode: on_update

# calibration_file: none here; each test passes its own ~calibration_file under /tmp.
bound_sigmas: 3

interpolation:
  max_gap: 0.5
  extrapolation_tolerance: 0.005
  max_rotation_warning: 0.17453292519943295
  buffer_duration: 10.0
