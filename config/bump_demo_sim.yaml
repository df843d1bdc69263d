# The simulator of `make demo SCENARIO=bump` (launch/demo.launch sim_params:=...; the parameters are described in
# src/surgnav_sim_tracker.cpp, the scenario in include/surgnav/sim/sim_scenario.h). Units: m, rad, s.
# Timeline: the default one up to the last fiducial (45 s), then "landmark 0" (the pointer rests on the CT
# landmark for verify_point, 46.5-51.5 s), the trace (53-93 s: 40 s of navigation), "landmark 1" (94.5-99.5 s).
trace_duration: 40.0
landmark_rest_duration: 5.0
# A knocked reference clamp, 20 s into the trace: 3 mm sideways in the marker plane and a 1 deg twist, over 50 ms;
# the reference stays where it was knocked to. The occlusions of seed 1 are at least 2 s away.
bump:
  time: 73.0
  duration: 0.05
  translation: 0.003
  direction: [0.0, 1.0, -0.5]    # patient_ref frame (its marker plane is y-z)
  rotation: 0.017453292519943295
  axis: [0.3, 0.0, 1.0]
