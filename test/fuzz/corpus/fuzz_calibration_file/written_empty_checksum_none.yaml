# surgnav calibration file (written by surgnav; see core/include/surgnav/core/calibration_file.h).
# Static edges T_parent_child: translation m, rotation quaternion x y z w, covariance row-major over
# [dx dy dz drx dry drz] with dt, dtheta in the parent frame (m^2, rad^2). Edit only with care: the
# checksum covers every byte above it (write `checksum: none` to skip it for a hand-edited file).
format: surgnav_calibration
version: 1
saved: "2026-12-15T07:35:29Z"
entries: []
checksum: none
