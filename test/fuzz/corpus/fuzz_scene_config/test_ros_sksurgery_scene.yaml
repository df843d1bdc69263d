# Scene of the real_data_bag rostest: the SciKit-Surgery pivot recording (shared/data/real/sksurgery_pivot,
# converted by scripts/convert_real_data.py to /tracker/pointer/pose, about 21 Hz) into a tracked pointer with
# a fixed pose covariance. No tip edge: the test pivot-calibrates it.
frames:
  - name: tracker

tracked_bodies:
  - frame: pointer
    parent: tracker
    topic: /tracker/pointer/pose
    message_type: PoseStamped
    max_age: 0.2                   # s (samples 47 ms apart)
    error_model:
      type: fixed
      sigmas: [0.00025, 0.00025, 0.00025, 0.001, 0.001, 0.001]   # m, rad

calibration_file: ""
