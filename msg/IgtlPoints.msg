# A POINT list received from an OpenIGTLink client (3D Slicer: a markups point list sent through
# OpenIGTLinkIF) by surgnav_igtl_bridge, published on ~igtl/points (doc/slicer.md).
#
# Units: metres (the wire carries millimetres; the bridge converts once).
# The input of a registration workflow: CT fiducials picked in Slicer arrive here in the CT (image) frame;
# collect the same landmarks on the patient with ~collect_point, then call
# register_points(fixed_frame = patient_ref, moving_frame = ct, fixed_points = <collected>,
# moving_points = points) with store = true (the edge patient_ref -> ct of the default scene). Pair the two
# lists by label, not by position in the list.

# stamp = receive time (the bridge's ROS clock). frame_id = the bridge's ~points_frame parameter (default
# "ct"): the frame the client's coordinates are in. Slicer sends RAS coordinates of the node the markups
# belong to; with the CT volume loaded untransformed that is the CT's RAS frame, so ct must be defined in
# Slicer's RAS convention (not DICOM LPS) for the registration to be right.
std_msgs/Header header
# The OpenIGTLink header's timestamp (the sender's clock; 0 when the sender sets none).
time sent_stamp
# The message's device name (Slicer: the name of the markups node).
string device_name
# Per point, in the same order: its name/label as sent (Slicer: the control point's label, e.g. "F-1"),
# its group name (e.g. "Fiducial"), and its position (m).
string[] labels
string[] groups
geometry_msgs/Point[] points
# The client's numeric IP address ("127.0.0.1", "::1"): the bridge serves igtl_bind to the clients of
# igtl_allow (navigation.launch), and every client that reaches it can send POINT lists; check the sender
# before a registration uses them.
string sender
