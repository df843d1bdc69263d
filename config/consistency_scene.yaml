# surgnav consistency scene (make demo SCENARIO=bump, scripts/consistency_false_alarms.py; doc/consistency.md):
# the default scene plus a second patient reference, patient_ref2, clamped to the patient a few cm from the first,
# and the consistency check `second_reference` on the relation patient_ref -> patient_ref2 that guards the tip in
# CT: a bumped reference makes the watch pointer_tip_in_ct INCONSISTENT instead of silently wrong.
# The watch pointer_tip_in_ct_unguarded is the same chain without the guard (what navigation would show without
# the check; the demo plots it). Schema: core/include/surgnav/core/scene_config.h. Units: metres, radians, seconds.

frames:
  - name: tracker            # root: the tracker's measurement frame

tracked_bodies:
  # Marker geometries are in each body's own frame (m), NDI passive 4-sphere style (50-100 mm spans).
  # fle_rms is the 3-D RMS marker localisation error (0.25 mm, Polaris class): per-axis sigma = fle_rms/sqrt(3).
  - frame: patient_ref
    parent: tracker
    topic: /tracker/patient_ref/pose
    message_type: PoseStamped
    max_age: 0.1               # s (tracker at 60 Hz)
    unit_scale: 1.0            # messages in metres (0.001 for a millimetre driver)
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
  - frame: us_probe
    parent: tracker
    topic: /tracker/us_probe/pose
    message_type: PoseStamped
    max_age: 0.1
    unit_scale: 1.0
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.045, 0.0, 0.0], [0.02, 0.06, 0.0], [0.07, 0.04, 0.0]]
      fle_rms: 0.00025
  # The second reference: its own 4-marker geometry (a smaller star than patient_ref's, about 70 mm across),
  # marker plane facing the camera. The simulator clamps it to the patient 9 cm from patient_ref (sim_scenario.h).
  - frame: patient_ref2
    parent: tracker
    topic: /tracker/patient_ref2/pose
    message_type: PoseStamped
    max_age: 0.1
    unit_scale: 1.0
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.03, 0.022], [0.0, 0.008, 0.066], [0.0, -0.034, 0.046]]
      fle_rms: 0.00025

static_edges:
  # Pointer tip: nominal offset along the shaft (a pivot calibration replaces it; ~calibrate_pivot store).
  - parent: pointer
    child: pointer_tip
    translation: [0.0, 0.0, -0.16]
    quaternion: [0.0, 0.0, 0.0, 1.0]
    sigmas: [0.0003, 0.0003, 0.0003, 0.0, 0.0, 0.0]
  # Ultrasound image plane in the probe's marker frame (nominal; a probe calibration replaces it).
  - parent: us_probe
    child: us_image
    translation: [0.035, 0.02, -0.09]
    rpy: [1.5707963267948966, 0.0, 0.0]
    sigmas: [0.0005, 0.0005, 0.0005, 0.01, 0.01, 0.01]
  # CT image in the patient reference: identity placeholder until a registration (~register_points store)
  # replaces it. Deliberately loose covariance; chains through it are flagged as uncalibrated.
  - parent: patient_ref
    child: ct
    translation: [0.0, 0.0, 0.0]
    quaternion: [0.0, 0.0, 0.0, 1.0]
    sigmas: [0.01, 0.01, 0.01, 0.02, 0.02, 0.02]
    placeholder: true

watches:
  - name: pointer_tip_in_ct
    target: ct
    source: pointer_tip
    point: [0.0, 0.0, 0.0]     # m, in pointer_tip
    confidence: 0.95
    mode: on_update
  - name: pointer_tip_in_ct_unguarded
    target: ct
    source: pointer_tip
    point: [0.0, 0.0, 0.0]
    confidence: 0.95
    mode: on_update

# The two references are on the patient and reach the tracker by their own tracked edges (no shared static edge:
# consistency_check.h). After ~capture_relation the live T_patient_ref_patient_ref2 is tested on every update;
# while d2 > chi2inv(0.999, 6) = 22.46 the guarded watch is INCONSISTENT.
consistency_checks:
  - name: second_reference
    frame_a: patient_ref
    frame_b: patient_ref2
    confidence: 0.999
    guards: [pointer_tip_in_ct]

# Calibrations and registrations are stored here (atomic save, one backup <file>.bak). "~/" = $HOME.
calibration_file: ~/.ros/surgnav/calibration_consistency.yaml
bound_sigmas: 3                 # b_i = 3 sigma_i for edges without explicit worst-case bounds

interpolation:
  max_gap: 0.5                  # s, largest gap between samples interpolated across
  extrapolation_tolerance: 0.005  # s
  max_rotation_warning: 0.17453292519943295  # rad (10 deg)
  buffer_duration: 10.0         # s of history per tracked edge
