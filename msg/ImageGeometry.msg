# The pixel geometry of an ultrasound image frame (CONVENTIONS.md section 9; doc/ultrasound.md): pixel (u, v) is the
# point (sx u, sy v, 0) of the image frame (origin at pixel (0, 0), x along columns, y along rows, z out of plane).
# Units: metres.
#
# header.frame_id = the image frame; parent_frame = the frame its static edge hangs off (the probe).
std_msgs/Header header
string parent_frame
# (sx, sy) m/pixel and their standard deviations; the out-of-plane (beam thickness) standard deviation (m).
float64[2] pixel_spacing
float64[2] pixel_spacing_sigma
float64 elevation_sigma
