# Fuzz seed: every key of the scene schema (core/include/surgnav/core/scene_config.h) at least once.
frames:
  - tracker
  - name: world
    parent: ""
  - name: camera
    parent: world
tracked_bodies:
  - frame: pointer
    parent: tracker
    topic: /ndi/pointer
    message_type: PoseArray
    index: 1
    frame_id: /tracker
    max_age: 0.2
    unit_scale: 0.001
    max_distance: 3.0
    fit_error_topic: /ndi/pointer/fit_error
    error_model:
      type: markers
      markers: [[0, 0, 0], [0, 0, 0.05], [0, 0.025, 0.1], [0, -0.025, 0.135]]
      fle_sigma: 0.0001
      fit: ml
  - frame: needle
    parent: tracker
    topic: /ndi/needle
    message_type: TransformStamped
    error_model:
      type: markers
      markers: [[0, 0, 0], [0.04, 0, 0], [0, 0.06, 0.01]]
      marker_covariances: [[1e-8, 0, 0, 0, 2e-8, 0, 0, 0, 4e-8], [1e-8, 0, 0, 0, 1e-8, 0, 0, 0, 1e-8],
                           [3e-8, 1e-9, 0, 1e-9, 1e-8, 0, 0, 0, 1e-8]]
      fit: svd
  - frame: patient_ref
    parent: tracker
    topic: /ndi/ref
    message_type: PoseWithCovarianceStamped
    error_model: {type: message}
  - frame: us_probe
    parent: camera
    topic: /cam/probe
    error_model:
      type: fixed
      covariance: [1e-8, 0, 0, 0, 0, 0,  0, 1e-8, 0, 0, 0, 0,  0, 0, 1e-8, 0, 0, 0,
                   0, 0, 0, 1e-6, 0, 0,  0, 0, 0, 0, 1e-6, 0,  0, 0, 0, 0, 0, 1e-6]
      bounds: [0.0003, 0.0003, 0.0003, 0.003, 0.003, 0.003]
static_edges:
  - parent: world
    child: tracker
    rpy: [0.1, -0.2, 0.3]
  - parent: pointer
    child: pointer_tip
    translation: [0, 0, -0.16]
    quaternion: [0, 0, 0, 1]
    sigmas: [0.0003, 0.0003, 0.0003, 0, 0, 0]
    bounds: [0.001, 0.001, 0.001, 0, 0, 0]
  - parent: patient_ref
    child: ct
    placeholder: true
  - parent: us_probe
    child: us_image
    translation: [0.035, 0.02, -0.09]
    quaternion: [0.7071067811865476, 0, 0, 0.7071067811865476]
    covariance: [2.5e-7, 0, 0, 0, 0, 0,  0, 2.5e-7, 0, 0, 0, 0,  0, 0, 2.5e-7, 0, 0, 0,
                 0, 0, 0, 1e-4, 0, 0,  0, 0, 0, 0, 1e-4, 0,  0, 0, 0, 0, 0, 1e-4]
watches:
  - name: pointer_tip_in_ct
    target: ct
    source: pointer_tip
    point: [0.001, 0, 0]
    confidence: 0.99
    mode: rate
    rate: 30
    igtl_name: TipToCt
  - name: image_in_world
    target: world
    source: us_image
    mode: on_update
    rate: 5
calibration_file: calib/calibration.yaml
locked: true
bound_sigmas: 2.5
interpolation:
  max_gap: 0.25
  extrapolation_tolerance: 0.01
  max_rotation_warning: 0.3
  buffer_duration: 5.0
  future_tolerance: 0.2
  time_jump_tolerance: 2.0
