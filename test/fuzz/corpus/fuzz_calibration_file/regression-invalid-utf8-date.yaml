# hand-edited calibration (fuzz seed): flow style, comments, escapes, a large sample count
format: surgnav_calibration
version: 1
entries:
  - {parent: tracker, child: camera, translation: [1.5, -0.25, 2e-3], rotation: [0.5, 0.5, 0.5, 0.5],
     covariance: [1e-6, 0, 0, 0, 0, 0, 0, 1e-6, 0, 0, 0, 0, 0, 0, 1e-6, 0, 0, 0, 0, 0, 0, 1e-4, 0, 0, 0, 0, 0, 0, 1e-4, 0, 0, 0, 0, 0, 0, 1e-4],
     bounds: [0, 0, 0, 0, 0, 0],
     provenance: {date: '2024-0ì1-01T00:00:00Z', method: manual, samples: 4611686018427387903, residual: 0, note: "tab\there\nnewline \u00e9 \x41"}}
checksum: none
