# Scene for the PLUS toolkit recording in shared/data/real/plus_landmarks (converted to a bag by
# scripts/convert_real_data.py): a tracked reference body on the phantom, a tracked stylus, the stylus tip
# calibration from the PLUS configuration (StylusTipToStylus, error 0.462 mm), and the phantom frame,
# unregistered until register_points stores its registration.
frames:
  - name: tracker

tracked_bodies:
  - frame: patient_ref             # PLUS "Reference"
    parent: tracker
    topic: /tracker/patient_ref/pose
    message_type: PoseStamped
    max_age: 0.2                   # s (recording at about 15 Hz)
    error_model:
      type: fixed
      sigmas: [0.00025, 0.00025, 0.00025, 0.001, 0.001, 0.001]   # m, rad: Polaris-class pose error
  - frame: pointer                 # PLUS "Stylus"
    parent: tracker
    topic: /tracker/pointer/pose
    message_type: PoseStamped
    max_age: 0.2
    error_model:
      type: fixed
      sigmas: [0.00025, 0.00025, 0.00025, 0.001, 0.001, 0.001]

static_edges:
  - parent: pointer
    child: pointer_tip             # PLUS "StylusTip"
    translation: [0.108565, 0.00777385, 0.0025389]
    quaternion: [-0.00041764010834289997, -0.011683127867207025, 0.03572195638901901, 0.9992933863144093]
    sigmas: [0.000267, 0.000267, 0.000267, 0.0, 0.0, 0.0]   # 0.462 mm calibration error, per axis
  - parent: patient_ref
    child: phantom
    placeholder: true

watches:
  - name: stylus_tip_in_phantom
    target: phantom
    source: pointer_tip
    confidence: 0.95
    mode: on_update

calibration_file: ""
