# surgnav default scene: an optical tracker (NDI Polaris class) with a patient reference, a pointer and an
# ultrasound probe. Schema: core/include/surgnav/core/scene_config.h. Units: metres, radians, seconds (REP 103).
# Covariances are row-major over [dx, dy, dz, drx, dry, drz], dt and dtheta in the PARENT frame
# (CONVENTIONS.md section 3); `sigmas` gives the square roots of a diagonal covariance (m, m, m, rad, rad, rad).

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

# Calibrations and registrations are stored here (atomic save, one backup <file>.bak). "~/" = $HOME.
calibration_file: ~/.ros/surgnav/calibration.yaml
bound_sigmas: 3                 # b_i = 3 sigma_i for edges without explicit worst-case bounds

interpolation:
  max_gap: 0.5                  # s, largest gap between samples interpolated across
  extrapolation_tolerance: 0.005  # s
  max_rotation_warning: 0.17453292519943295  # rad (10 deg)
  buffer_duration: 10.0         # s of history per tracked edge
