# surgnav calibration file (written by surgnav; see core/include/surgnav/core/calibration_file.h).
# Static edges T_parent_child: translation m, rotation quaternion x y z w, covariance row-major over
# [dx dy dz drx dry drz] with dt, dtheta in the parent frame (m^2, rad^2). Edit only with care: the
# checksum covers every byte above it (write `checksum: none` to skip it for a hand-edited file).
format: surgnav_calibration
version: 1
saved: "2026-12-15T07:35:29Z"
entries:
  - parent: "pointer"
    child: "pointer_tip"
    translation: [0.0011999999999999999, -0.00029999999999999997, -0.16009999999999999]
    rotation: [0, 0, 0, 1]
    covariance: [8.9999999999999999e-08, 0, 0, 0, 0, 0, 0, 8.9999999999999999e-08, 0, 0, 0, 0, 0, 0, 8.9999999999999999e-08, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]
    provenance:
      date: "2024-05-01T12:00:00Z"
      method: "pivot"
      samples: 412
      residual: 0.00031
      note: ""
  - parent: "patient_ref"
    child: "ct"
    translation: [0.050000000000000003, 0.10000000000000001, -0.02]
    rotation: [0.10391372781674944, -0.17318954636124906, 0.27710327417799857, 0.93937271284737889]
    covariance: [0.00012600999999999999, 1.1e-05, -5.200000000000001e-05, -5.0000000000000002e-05, -2.1999999999999999e-05, 6.0000000000000018e-06, 1.1e-05, 0.00015401000000000002, 1.1000000000000003e-05, -4.1000000000000007e-05, -4.1e-05, -4.1000000000000007e-05, -5.200000000000001e-05, 1.1000000000000003e-05, 0.00012600999999999999, 2.0000000000000002e-05, -7.9999999999999996e-06, -3.5999999999999994e-05, -5.0000000000000002e-05, -4.1000000000000007e-05, 2.0000000000000002e-05, 5.5009999999999997e-05, 2.4999999999999998e-05, -4.9999999999999987e-06, -2.1999999999999999e-05, -4.1e-05, -7.9999999999999996e-06, 2.4999999999999998e-05, 1.9010000000000003e-05, 1.2999999999999999e-05, 6.0000000000000018e-06, -4.1000000000000007e-05, -3.5999999999999994e-05, -4.9999999999999987e-06, 1.2999999999999999e-05, 3.1009999999999996e-05]
    bounds: [0.0030000000000000001, 0.0030000000000000001, 0.0030000000000000001, 0.01, 0.01, 0.01]
    provenance:
      date: "2024-05-01T12:05:00Z"
      method: "paired_point"
      samples: 6
      residual: 8.1000000000000004e-05
      note: "registration \"CT\" é with: colon # hash"
checksum: none
