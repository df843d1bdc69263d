# surgnav scene for an NDI Polaris / Vicra / Spectra through the cisst/CRTK bridge (sawNDITracker's ROS node,
# `rosrun ndi_tracker ndi_tracker -j <config.json>`). What the driver publishes (accepted as it publishes it):
#   /NDI/<tool>/measured_cp   geometry_msgs/PoseStamped per tool, metres (cisst's SI build), header.frame_id =
#                             the device ("NDI") or the reference tool when one is configured; header.stamp = 0
#                             while the tool is not visible (surgnav: the body is MISSING from that moment).
# The tool names (<tool>) are those of the driver's JSON configuration: here "Reference" and "Pointer"; match
# them to yours. Schema: core/include/surgnav/core/scene_config.h. Units: metres, radians, seconds.

frames:
  - name: ndi                      # root: the camera's measurement frame

tracked_bodies:
  - frame: patient_ref
    parent: ndi
    topic: /NDI/Reference/measured_cp
    message_type: PoseStamped
    frame_id: NDI                  # what the bridge writes; "" or "/NDI" would be accepted (and counted) too
    max_age: 0.1                   # s (the bridge publishes at the tracker's 20-60 Hz)
    error_model:                   # NDI passive 4-sphere reference (8700449-style geometry), 0.25 mm RMS FLE
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.02859, 0.04102], [0.0, 0.0, 0.088], [0.0, -0.04432, 0.04045]]
      fle_rms: 0.00025
  - frame: pointer
    parent: ndi
    topic: /NDI/Pointer/measured_cp
    message_type: PoseStamped
    frame_id: NDI
    max_age: 0.1
    error_model:
      type: markers
      markers: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.05], [0.0, 0.025, 0.1], [0.0, -0.025, 0.135]]
      fle_rms: 0.00025

static_edges:
  - parent: pointer                # nominal tip; ~calibrate_pivot with store replaces it
    child: pointer_tip
    translation: [0.0, 0.0, -0.16]
    sigmas: [0.0003, 0.0003, 0.0003, 0.0, 0.0, 0.0]
  - parent: patient_ref            # placeholder until ~register_points stores the CT registration
    child: ct
    sigmas: [0.01, 0.01, 0.01, 0.02, 0.02, 0.02]
    placeholder: true

watches:
  - name: pointer_tip_in_ct
    target: ct
    source: pointer_tip
    igtl_name: PointerTipToCt
  - name: pointer_tip_in_ref
    target: patient_ref
    source: pointer_tip
    igtl_name: PointerTipToRef

calibration_file: ~/.ros/surgnav/ndi_crtk_calibration.yaml
