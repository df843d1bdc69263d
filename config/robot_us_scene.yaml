# surgnav robot scene: an ultrasound probe held by a 6-joint arm (config/urdf/surgnav_arm6.urdf), beside the
# default scene's optical tracker, patient reference and pointer. The probe is not tracked optically: its pose
# comes from the robot's joint readings (sensor_msgs/JointState) through the URDF chain, and the arm's base is
# registered to the tracker. Schema: core/include/surgnav/core/scene_config.h (key kinematic_chains: kinematic_edges.h);
# what is propagated: doc/robot.md. Units: metres, radians, seconds (REP 103). Covariances are row-major over
# [dx, dy, dz, drx, dry, drz] in the PARENT frame (doc/conventions.md section 3); `sigmas` are the square roots
# of a diagonal covariance (m, m, m, rad, rad, rad).
#
# Geometry (the simulator's, src/sim/sim_robot.cpp): the tracker looks down its -z axis at the patient (NDI
# convention); the skin faces the camera at z ~ -1.44 m. The arm stands on the table 0.45 m to the side of the
# patient (tracker +x), its base 0.16 m below the skin, base z towards the camera; the probe points down (-z)
# onto the patient and sweeps slowly over it.

frames:
  - name: tracker            # root: the tracker's measurement frame

tracked_bodies:
  # As in config/default_scene.yaml (NDI passive 4-sphere tools, 0.25 mm RMS FLE, 60 Hz).
  - frame: patient_ref
    parent: tracker
    topic: /tracker/patient_ref/pose
    message_type: PoseStamped
    max_age: 0.1
    unit_scale: 1.0
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.02859, 0.04102], [0.0, 0.0, 0.088], [0.0, -0.04432, 0.04045]]
      fle_rms: 0.00025
  - frame: pointer
    parent: tracker
    topic: /tracker/pointer/pose
    message_type: PoseStamped
    max_age: 0.1
    unit_scale: 1.0
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.05], [0.0, 0.025, 0.1], [0.0, -0.025, 0.135]]
      fle_rms: 0.00025

kinematic_chains:
  - name: arm
    parent: tracker
    urdf_file: urdf/surgnav_arm6.urdf   # relative to this file
    root_link: base_link
    tip_link: probe_tip                 # every link base_link .. probe_tip is a frame (probe_link included)
    joint_states_topic: /arm/joint_states
    max_age: 0.1                        # s: the arm's driver publishes at the tracker's 60 Hz or faster
    # Base registration T_tracker_base_link (a hand-eye / pointer-based registration of the robot base to the
    # tracker, done once): base z towards the camera, base x towards the patient. Its error dominates the
    # probe's error at the patient: 0.5 mm per axis and 1 mrad per axis (at the ~0.5 m from the base to the
    # image, 1 mrad is another 0.5 mm) are what a careful base registration of an arm of this size achieves.
    translation: [0.60, -0.15, -1.60]
    rpy: [0.01, -0.015, 3.0915926535897933]   # rad (yaw = pi - 0.05)
    sigmas: [0.0005, 0.0005, 0.0005, 0.001, 0.001, 0.001]
    joint_errors:
      # sigma_position: encoder and transmission error of each reading (rad), 0.2 mrad for the three large
      # joints, 0.4 mrad for the wrist joints (smaller gearboxes, more backlash).
      # sigma_origin [dx, dy, dz, drx, dry, drz] of a joint's origin in its parent link: the two long link
      # lengths (upper arm 0.425 m and forearm 0.392 m, the z of the elbow's and wrist 1's origins) known to
      # 0.15 mm, as an uncalibrated arm's nominal model is; the other origins are taken as exact.
      shoulder_pan_joint: {sigma_position: 0.0002}
      shoulder_lift_joint: {sigma_position: 0.0002}
      elbow_joint: {sigma_position: 0.0002, sigma_origin: [0.0, 0.0, 0.00015, 0.0, 0.0, 0.0]}
      wrist_1_joint: {sigma_position: 0.0004, sigma_origin: [0.0, 0.0, 0.00015, 0.0, 0.0, 0.0]}
      wrist_2_joint: {sigma_position: 0.0004}
      wrist_3_joint: {sigma_position: 0.0004}
      # The probe mount (probe_mount_joint, fixed) carries no error of its own: the ultrasound calibration below
      # is made relative to probe_link, so an error of the mount is part of it.

static_edges:
  # Pointer tip: nominal offset along the shaft (a pivot calibration replaces it; ~calibrate_pivot store).
  - parent: pointer
    child: pointer_tip
    translation: [0.0, 0.0, -0.16]
    quaternion: [0.0, 0.0, 0.0, 1.0]
    sigmas: [0.0003, 0.0003, 0.0003, 0.0, 0.0, 0.0]
  # Ultrasound image in probe_link (the robot's probe holder), as PLUS defines an image frame: origin at the
  # image's top-left corner, x lateral (probe_link x), y depth (along the probe, probe_link z), z = x cross y.
  # The probe's face is probe_tip (0.16 m along probe_link z); the image is 38 mm wide, centred on the probe
  # axis. Sigmas: the default scene's ultrasound calibration (0.5 mm, 10 mrad per axis).
  - parent: probe_link
    child: us_image
    translation: [-0.019, 0.0, 0.16]
    rpy: [1.5707963267948966, 0.0, 0.0]
    sigmas: [0.0005, 0.0005, 0.0005, 0.01, 0.01, 0.01]
  # CT image in the patient reference: identity placeholder until a registration (~register_points store)
  # replaces it, as in the default scene. Chains through it are flagged as uncalibrated.
  - parent: patient_ref
    child: ct
    translation: [0.0, 0.0, 0.0]
    quaternion: [0.0, 0.0, 0.0, 1.0]
    sigmas: [0.01, 0.01, 0.01, 0.02, 0.02, 0.02]
    placeholder: true

watches:
  # A point 4 cm deep on the image's centre line (x = half the width): where a target seen in the image is.
  - name: us_point_in_tracker
    target: tracker
    source: us_image
    point: [0.019, 0.04, 0.0]
    confidence: 0.95
    mode: on_update
  # The same point relative to the patient: adds the patient reference's optical error and follows breathing.
  - name: us_point_in_patient_ref
    target: patient_ref
    source: us_image
    point: [0.019, 0.04, 0.0]
    confidence: 0.95
    mode: on_update

calibration_file: ~/.ros/surgnav/calibration.yaml
bound_sigmas: 3

interpolation:
  max_gap: 0.5
  extrapolation_tolerance: 0.005
  max_rotation_warning: 0.17453292519943295
  buffer_duration: 10.0
