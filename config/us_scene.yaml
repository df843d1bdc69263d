# surgnav ultrasound scene (make demo SCENARIO=us; doc/ultrasound.md): a tracked ultrasound probe over the patient.
# The image edge below is a guess (the probe's drawing): ~calibrate_us_probe replaces it, with the pixel spacing,
# from images of a cross-wire fixed to the patient reference. The simulator is scripts/demo_us_session.py.
# Units: metres, radians, seconds, pixels where a key says so (REP 103). Covariances: [dx, dy, dz, drx, dry, drz]
# in the parent frame.

frames:
  - name: tracker

devices:
  - name: tracker
    stamp_jitter: 0.0005         # s: a driver's stamp jitter (doc/time.md); the probe is held still at each image

tracked_bodies:
  - frame: patient_ref
    parent: tracker
    topic: /tracker/patient_ref/pose
    message_type: PoseStamped
    max_age: 0.1
    error_model: {type: fixed, sigmas: [0.0001, 0.0001, 0.0001, 0.001, 0.001, 0.001]}
  - frame: us_probe
    parent: tracker
    topic: /tracker/us_probe/pose
    message_type: PoseStamped
    max_age: 0.1
    error_model: {type: fixed, sigmas: [0.0001, 0.0001, 0.0001, 0.001, 0.001, 0.001]}

static_edges:
  # The image in the probe, PLUS's convention: origin at pixel (0, 0), x along columns, y along rows (depth), z out
  # of plane. A guess from the probe's drawing (2 mm, 2 deg), and a nominal 0.1 mm/pixel: the calibration's job.
  - parent: us_probe
    child: us_image
    translation: [-0.025, 0.0, 0.09]
    rpy: [1.5707963267948966, 0.0, 0.0]
    sigmas: [0.002, 0.002, 0.002, 0.035, 0.035, 0.035]
    image: {pixel_spacing: [0.0001, 0.0001], pixel_spacing_sigma: [0.00001, 0.00001], elevation_sigma: 0.0005}
  # The CT registration (a paired-point registration done before; doc/registration.md).
  - parent: patient_ref
    child: ct
    translation: [0.012, -0.02, 0.035]
    rpy: [0.1, -0.05, 0.3]
    sigmas: [0.0002, 0.0002, 0.0002, 0.001, 0.001, 0.001]

calibration_file: ~/.ros/surgnav/calibration.yaml
bound_sigmas: 3

interpolation:
  max_gap: 0.5
  extrapolation_tolerance: 0.005
  buffer_duration: 40.0           # s: the calibration looks up 40 images taken over 20 s
