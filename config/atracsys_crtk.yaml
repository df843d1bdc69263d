# surgnav scene for an Atracsys fusionTrack / spryTrack through the cisst/CRTK bridge (sawAtracsysFusionTrack's
# ROS node, `rosrun atracsys_ros atracsys -j <config.json>`). What the driver publishes:
#   /atracsys/<tool>/measured_cp         geometry_msgs/PoseStamped per tool, metres, header.frame_id "atracsys"
#                                        (the camera); header.stamp = 0 while the tool is not visible
#   /atracsys/<tool>/registration_error  std_msgs/Float64, the RMS residual of the marker fit (m): surgnav uses
#                                        FLE = max(fle_rms, sqrt(N/(N-2)) * registration_error) for N markers, so
#                                        the reported covariance grows when the fit gets worse
# The fusionTrack runs at ~335 Hz per tool. Tool names (<tool>) come from the driver's JSON configuration.

frames:
  - name: atracsys

tracked_bodies:
  - frame: patient_ref
    parent: atracsys
    topic: /atracsys/Reference/measured_cp
    frame_id: atracsys
    max_age: 0.05                  # s (several samples at 335 Hz)
    fit_error_topic: /atracsys/Reference/registration_error
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.02859, 0.04102], [0.0, 0.0, 0.088], [0.0, -0.04432, 0.04045]]
      fle_rms: 0.00009             # m: the fusionTrack's ~0.09 mm RMS; the fit error raises it when worse
  - frame: pointer
    parent: atracsys
    topic: /atracsys/Pointer/measured_cp
    frame_id: atracsys
    max_age: 0.05
    fit_error_topic: /atracsys/Pointer/registration_error
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.05], [0.0, 0.025, 0.1], [0.0, -0.025, 0.135]]
      fle_rms: 0.00009

static_edges:
  - parent: pointer
    child: pointer_tip
    translation: [0.0, 0.0, -0.16]
    sigmas: [0.0003, 0.0003, 0.0003, 0.0, 0.0, 0.0]
  - parent: patient_ref
    child: ct
    sigmas: [0.01, 0.01, 0.01, 0.02, 0.02, 0.02]
    placeholder: true

watches:
  - name: pointer_tip_in_ct
    target: ct
    source: pointer_tip
  - name: pointer_tip_in_ref
    target: patient_ref
    source: pointer_tip

calibration_file: ~/.ros/surgnav/atracsys_crtk_calibration.yaml
interpolation:
  max_gap: 0.1                     # s: at 335 Hz a longer gap is a real loss of tracking
