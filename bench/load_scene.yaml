# The node-level load benchmark (scripts/run_load_bench.sh): 10 tracked bodies published at 1 kHz each by
# bench/load_generator.cpp (PoseStamped on /load/<frame>/pose, header.stamp = send time), marker error models
# (NDI passive 4-sphere geometries, FLE 0.25 mm), five on_update watches tool<k>_tip in ct through the patient
# reference: ct <- patient_ref <- tracker -> tool<k> -> tool<k>_tip. body6..body9 are tracked but watched by
# nothing (their samples go to the graph and /tf only). The CT registration is a real (non-placeholder) edge so
# that every watch is valid. Units: metres, radians, seconds.

frames:
  - name: tracker

tracked_bodies:
  - frame: patient_ref
    parent: tracker
    topic: /load/patient_ref/pose
    message_type: PoseStamped
    max_age: 0.1
    unit_scale: 1.0
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.02859, 0.04102], [0.0, 0.0, 0.088], [0.0, -0.04432, 0.04045]]
      fle_rms: 0.00025
  - frame: tool1
    parent: tracker
    topic: /load/tool1/pose
    message_type: PoseStamped
    max_age: 0.1
    unit_scale: 1.0
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.05], [0.0, 0.025, 0.1], [0.0, -0.025, 0.135]]
      fle_rms: 0.00025
  - frame: tool2
    parent: tracker
    topic: /load/tool2/pose
    message_type: PoseStamped
    max_age: 0.1
    unit_scale: 1.0
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.045, 0.0, 0.0], [0.02, 0.06, 0.0], [0.07, 0.04, 0.0]]
      fle_rms: 0.00025
  - frame: tool3
    parent: tracker
    topic: /load/tool3/pose
    message_type: PoseStamped
    max_age: 0.1
    unit_scale: 1.0
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.02859, 0.04102], [0.0, 0.0, 0.088], [0.0, -0.04432, 0.04045]]
      fle_rms: 0.00025
  - frame: tool4
    parent: tracker
    topic: /load/tool4/pose
    message_type: PoseStamped
    max_age: 0.1
    unit_scale: 1.0
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.05], [0.0, 0.025, 0.1], [0.0, -0.025, 0.135]]
      fle_rms: 0.00025
  - frame: tool5
    parent: tracker
    topic: /load/tool5/pose
    message_type: PoseStamped
    max_age: 0.1
    unit_scale: 1.0
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.045, 0.0, 0.0], [0.02, 0.06, 0.0], [0.07, 0.04, 0.0]]
      fle_rms: 0.00025
  - frame: body6
    parent: tracker
    topic: /load/body6/pose
    message_type: PoseStamped
    max_age: 0.1
    unit_scale: 1.0
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.02859, 0.04102], [0.0, 0.0, 0.088], [0.0, -0.04432, 0.04045]]
      fle_rms: 0.00025
  - frame: body7
    parent: tracker
    topic: /load/body7/pose
    message_type: PoseStamped
    max_age: 0.1
    unit_scale: 1.0
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.05], [0.0, 0.025, 0.1], [0.0, -0.025, 0.135]]
      fle_rms: 0.00025
  - frame: body8
    parent: tracker
    topic: /load/body8/pose
    message_type: PoseStamped
    max_age: 0.1
    unit_scale: 1.0
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.045, 0.0, 0.0], [0.02, 0.06, 0.0], [0.07, 0.04, 0.0]]
      fle_rms: 0.00025
  - frame: body9
    parent: tracker
    topic: /load/body9/pose
    message_type: PoseStamped
    max_age: 0.1
    unit_scale: 1.0
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.02859, 0.04102], [0.0, 0.0, 0.088], [0.0, -0.04432, 0.04045]]
      fle_rms: 0.00025

static_edges:
  - parent: patient_ref
    child: ct
    translation: [-0.10, 0.08, 0.02]
    rpy: [0.02, 0.01, -0.03]
    sigmas: [0.0005, 0.0005, 0.0005, 0.002, 0.002, 0.002]
  - parent: tool1
    child: tool1_tip
    translation: [0.0, 0.0, -0.16]
    quaternion: [0.0, 0.0, 0.0, 1.0]
    sigmas: [0.0003, 0.0003, 0.0003, 0.0, 0.0, 0.0]
  - parent: tool2
    child: tool2_tip
    translation: [0.0, 0.0, -0.16]
    quaternion: [0.0, 0.0, 0.0, 1.0]
    sigmas: [0.0003, 0.0003, 0.0003, 0.0, 0.0, 0.0]
  - parent: tool3
    child: tool3_tip
    translation: [0.0, 0.0, -0.16]
    quaternion: [0.0, 0.0, 0.0, 1.0]
    sigmas: [0.0003, 0.0003, 0.0003, 0.0, 0.0, 0.0]
  - parent: tool4
    child: tool4_tip
    translation: [0.0, 0.0, -0.16]
    quaternion: [0.0, 0.0, 0.0, 1.0]
    sigmas: [0.0003, 0.0003, 0.0003, 0.0, 0.0, 0.0]
  - parent: tool5
    child: tool5_tip
    translation: [0.0, 0.0, -0.16]
    quaternion: [0.0, 0.0, 0.0, 1.0]
    sigmas: [0.0003, 0.0003, 0.0003, 0.0, 0.0, 0.0]

watches:
  - name: tool1_tip_in_ct
    target: ct
    source: tool1_tip
    point: [0.0, 0.0, 0.0]
    confidence: 0.95
    mode: on_update
  - name: tool2_tip_in_ct
    target: ct
    source: tool2_tip
    point: [0.0, 0.0, 0.0]
    confidence: 0.95
    mode: on_update
  - name: tool3_tip_in_ct
    target: ct
    source: tool3_tip
    point: [0.0, 0.0, 0.0]
    confidence: 0.95
    mode: on_update
  - name: tool4_tip_in_ct
    target: ct
    source: tool4_tip
    point: [0.0, 0.0, 0.0]
    confidence: 0.95
    mode: on_update
  - name: tool5_tip_in_ct
    target: ct
    source: tool5_tip
    point: [0.0, 0.0, 0.0]
    confidence: 0.95
    mode: on_update

bound_sigmas: 3

interpolation:
  max_gap: 0.5
  extrapolation_tolerance: 0.005
  max_rotation_warning: 0.17453292519943295
  buffer_duration: 10.0
