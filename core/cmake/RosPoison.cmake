# Generates, under DIR, one header for every header of the ROS packages installed in /usr/include; each
# one stops the compilation with an #error. Searched before /usr/include by surgnav_core and its tests.
# urdf/ is liburdf-dev's ROS urdf::Model (the core parses with urdfdom's urdf_parser/, which is not ROS).
function(surgnav_make_ros_poison dir out_var)
  set(ros_include_roots ros rosbag roscpp rosconsole ros_type_introspection std_msgs std_srvs geometry_msgs
      sensor_msgs visualization_msgs diagnostic_msgs tf2 tf2_ros tf2_msgs tf2_eigen tf2_geometry_msgs
      xmlrpcpp rostest message_filters actionlib actionlib_msgs rosgraph_msgs urdf kdl_parser)
  if(NOT EXISTS ${dir}/.complete)
    foreach(root ${ros_include_roots})
      if(IS_DIRECTORY /usr/include/${root})
        file(GLOB_RECURSE headers RELATIVE /usr/include /usr/include/${root}/*)
        foreach(header ${headers})
          file(WRITE ${dir}/${header}
            "#error \"surgnav_core is ROS-free: it must not include <${header}> (move this code to the ROS layer)\"\n")
        endforeach()
      endif()
    endforeach()
    file(WRITE ${dir}/.complete "")
  endif()
  set(${out_var} ${dir} PARENT_SCOPE)
endfunction()
