# Scene of the rostest igtl_bridge.test: the test scene's frames and edges, on topics of its own, with two
# watches for the OpenIGTLink bridge (one igtl_name, one default name). Units: metres, radians, seconds.
frames:
  - name: tracker

tracked_bodies:
  - frame: patient_ref
    parent: tracker
    topic: /igtl_test_tracker/patient_ref/pose
    max_age: 0.2
    error_model:
      type: fixed
      sigmas: [0.0002, 0.0002, 0.0002, 0.001, 0.001, 0.001]
  - frame: pointer
    parent: tracker
    topic: /igtl_test_tracker/pointer/pose
    max_age: 0.2
    error_model:
      type: fixed
      sigmas: [0.0003, 0.0003, 0.0003, 0.002, 0.002, 0.002]

static_edges:
  - parent: pointer
    child: pointer_tip
    translation: [0.01, -0.005, -0.16]
    sigmas: [0.0003, 0.0003, 0.0003, 0.0, 0.0, 0.0]
  - parent: patient_ref
    child: ct
    translation: [0.05, 0.1, -0.02]
    quaternion: [0.5, 0.5, 0.5, 0.5]
    sigmas: [0.001, 0.001, 0.001, 0.002, 0.002, 0.002]
  # An ultrasound image edge: its TRANSFORM UsImageToUsProbe carries the pixel scale (PLUS's ImageToProbe).
  - parent: tracker
    child: us_probe
    translation: [0.2, 0.0, -1.0]
    sigmas: [0.001, 0.001, 0.001, 0.002, 0.002, 0.002]
  - parent: us_probe
    child: us_image
    translation: [0.0, 0.025, -0.10]
    rpy: [-1.5707963267948966, 0.0, 0.3]
    sigmas: [0.003, 0.003, 0.003, 0.03, 0.03, 0.03]
    image:
      pixel_spacing: [8.0e-5, 1.2e-4]
      pixel_spacing_sigma: [3.0e-6, 5.0e-6]
      elevation_sigma: 0.0005

watches:
  - name: pointer_tip_in_ct       # TRANSFORM TipInCt, STRING TipInCtError
    target: ct
    source: pointer_tip
    point: [0.001, 0.002, 0.003]
    igtl_name: TipInCt
  - name: patient_ref_in_tracker  # default name PatientRefToTracker, STRING PatientRefToTraError
    target: tracker
    source: patient_ref
