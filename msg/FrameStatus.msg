# One frame of the scene as reported by ~list_frames. Units: seconds.

string KIND_ROOT=root
# Pose of the frame in its parent comes from a tracker topic (a tracked body).
string KIND_TRACKED=tracked
# Pose of the frame in its parent is a static edge (scene configuration, calibration or registration).
string KIND_STATIC=static
# Pose of the frame in its parent is a robot joint, driven by sensor_msgs/JointState (a kinematic chain).
string KIND_JOINT=joint

# Frame name (lower_snake ROS frame id, no leading slash).
string name
# Parent frame name; empty for a root frame.
string parent
# One of KIND_ROOT, KIND_TRACKED, KIND_STATIC, KIND_JOINT.
string kind
# Tracked frames: the tracker topic that feeds the edge; empty otherwise.
string topic
# Tracked frames: stamp of the newest sample (0 when none yet). Static frames: time the edge was last set.
time stamp
# Tracked frames: age of the newest sample at the time of the list_frames call (s); -1 when no sample yet.
# Static and root frames: 0.
float64 age
# Tracked frames: true when fresh (age <= max_age) and not reported missing. Static/root frames: true
# unless the edge is a configuration placeholder (see status).
bool valid
# Same codes as surgnav/ErrorBound status (OK, STALE, MISSING, NO_DATA, UNCALIBRATED, ...).
string status
# Static frames: how the edge was obtained (scene, pivot, paired_point, set_transform, ...) and when
# (provenance from the calibration file, ISO 8601); empty otherwise.
string source
# True when the edge is stored in the calibration file (persisted).
bool persisted
