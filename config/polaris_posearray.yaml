# surgnav scene for a polaris_sensor-style driver (`rosrun polaris_sensor polaris_sensor_node
# _roms:="ref.rom,pointer.rom" _port:=/dev/ttyUSB0`). What the driver publishes:
#   /polaris_sensor/targets   geometry_msgs/PoseArray, one pose per ROM file in the order of `_roms`, metres,
#                             NaN for a tool that is not visible (surgnav: MISSING at that stamp), header.frame_id
#                             "polaris" or "/polaris" (a leading slash is accepted as the tracker frame, counted)
# `index` is the tool's position in the array (= its ROM's position in `_roms`).

frames:
  - name: polaris

tracked_bodies:
  - frame: patient_ref
    parent: polaris
    topic: /polaris_sensor/targets
    message_type: PoseArray
    index: 0
    max_age: 0.1
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.02859, 0.04102], [0.0, 0.0, 0.088], [0.0, -0.04432, 0.04045]]
      fle_rms: 0.00025
  - frame: pointer
    parent: polaris
    topic: /polaris_sensor/targets
    message_type: PoseArray
    index: 1
    max_age: 0.1
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.05], [0.0, 0.025, 0.1], [0.0, -0.025, 0.135]]
      fle_rms: 0.00025

static_edges:
  - parent: pointer
    child: pointer_tip
    translation: [0.0, 0.0, -0.16]
    sigmas: [0.0003, 0.0003, 0.0003, 0.0, 0.0, 0.0]
  - parent: patient_ref
    child: ct
    sigmas: [0.01, 0.01, 0.01, 0.02, 0.02, 0.02]
    placeholder: true

watches:
  - name: pointer_tip_in_ct
    target: ct
    source: pointer_tip
  - name: pointer_tip_in_ref
    target: patient_ref
    source: pointer_tip

calibration_file: ~/.ros/surgnav/polaris_calibration.yaml
