# surgnav robot scene with a hand-eye calibration (make demo SCENARIO=robot; doc/robot.md): config/robot_us_scene.yaml
# without its typed-in base registration. A marker on the arm's flange (arm_marker, on tool0) is tracked; where the
# arm's base sits in the tracker (Y) and where the marker sits on the flange (X) come from ~calibrate_hand_eye. Until
# then the base's attachment is a placeholder and every chain through it is UNCALIBRATED. Same units, conventions and
# error models as robot_us_scene.yaml (see its comments).

frames:
  - name: tracker

tracked_bodies:
  - {frame: patient_ref, parent: tracker, topic: /tracker/patient_ref/pose, message_type: PoseStamped, max_age: 0.1,
     error_model: {type: markers, fle_rms: 0.00025,
                   markers: [[0.0, 0.0, 0.0], [0.0, 0.02859, 0.04102], [0.0, 0.0, 0.088], [0.0, -0.04432, 0.04045]]}}
  - {frame: pointer, parent: tracker, topic: /tracker/pointer/pose, message_type: PoseStamped, max_age: 0.1,
     error_model: {type: markers, fle_rms: 0.00025,
                   markers: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.05], [0.0, 0.025, 0.1], [0.0, -0.025, 0.135]]}}
  # The flange's marker: an NDI 4-sphere rigid body (0.25 mm RMS FLE), 8 cm out from the flange.
  - {frame: arm_marker, parent: tracker, topic: /tracker/arm_marker/pose, message_type: PoseStamped, max_age: 0.1,
     error_model: {type: markers, fle_rms: 0.00025,
                   markers: [[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.06, 0.0], [-0.03, 0.035, 0.0]]}}

kinematic_chains:
  - name: arm
    parent: tracker
    urdf_file: urdf/surgnav_arm6.urdf
    root_link: base_link
    tip_link: probe_tip
    joint_states_topic: /arm/joint_states
    max_age: 0.1
    # Where the base stands (the table plan, to a few cm): the simulator's true base is this, perturbed by the
    # sigmas. A placeholder: ~calibrate_hand_eye replaces it.
    translation: [0.60, -0.15, -1.60]
    rpy: [0.01, -0.015, 3.0915926535897933]
    sigmas: [0.0005, 0.0005, 0.0005, 0.001, 0.001, 0.001]
    placeholder: true
    joint_errors:
      shoulder_pan_joint: {sigma_position: 0.0002}
      shoulder_lift_joint: {sigma_position: 0.0002}
      elbow_joint: {sigma_position: 0.0002, sigma_origin: [0.0, 0.0, 0.00015, 0.0, 0.0, 0.0]}
      wrist_1_joint: {sigma_position: 0.0004, sigma_origin: [0.0, 0.0, 0.00015, 0.0, 0.0, 0.0]}
      wrist_2_joint: {sigma_position: 0.0004}
      wrist_3_joint: {sigma_position: 0.0004}

static_edges:
  - {parent: pointer, child: pointer_tip, translation: [0.0, 0.0, -0.16], sigmas: [0.0003, 0.0003, 0.0003, 0.0, 0.0, 0.0]}
  - {parent: probe_link, child: us_image, translation: [-0.019, 0.0, 0.16], rpy: [1.5707963267948966, 0.0, 0.0],
     sigmas: [0.0005, 0.0005, 0.0005, 0.01, 0.01, 0.01]}
  - {parent: patient_ref, child: ct, placeholder: true, sigmas: [0.01, 0.01, 0.01, 0.02, 0.02, 0.02]}

watches:
  - {name: us_point_in_tracker, target: tracker, source: us_image, point: [0.019, 0.04, 0.0], confidence: 0.95}
  - {name: us_point_in_patient_ref, target: patient_ref, source: us_image, point: [0.019, 0.04, 0.0], confidence: 0.95}

calibration_file: ~/.ros/surgnav/calibration.yaml
bound_sigmas: 3

interpolation:
  max_gap: 0.5
  extrapolation_tolerance: 0.005
  max_rotation_warning: 0.17453292519943295
  buffer_duration: 60.0
