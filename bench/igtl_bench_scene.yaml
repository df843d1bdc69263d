# Scene of scripts/bench_igtl.sh: the default scene (the simulated tracker's bodies and topics) with a real CT
# registration and five watches, so that surgnav_igtl_bridge sends five TRANSFORM + STRING pairs.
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
  # replaces it. Deliberately loose covariance; chains through it are flagged as uncalibrated.
  - parent: patient_ref
    child: ct                  # a registration (not a placeholder): chains through ct are valid
    translation: [0.02, -0.01, 0.05]
    quaternion: [0.0, 0.0, 0.0, 1.0]
    sigmas: [0.0005, 0.0005, 0.0005, 0.001, 0.001, 0.001]

watches:
  - {name: pointer_tip_in_ct, target: ct, source: pointer_tip}                 # PointerTipToCt
  - {name: pointer_tip_in_patient_ref, target: patient_ref, source: pointer_tip, igtl_name: TipToPatientRef}
  - {name: us_image_in_ct, target: ct, source: us_image}                       # UsImageToCt
  - {name: pointer_in_tracker, target: tracker, source: pointer}               # PointerToTracker
  - {name: us_probe_in_patient_ref, target: patient_ref, source: us_probe, igtl_name: ProbeToPatientRef}

calibration_file: ""
