# The simulator of `make demo SCENARIO=robot` (launch/demo.launch sim_params:=...; src/surgnav_sim_tracker.cpp,
# include/surgnav/sim/sim_robot.h): 15 hand-eye poses (2.5 s each) before the sweep.
robot:
  hand_eye_poses: 15
