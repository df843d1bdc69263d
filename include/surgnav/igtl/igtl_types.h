// Plain data of the OpenIGTLink server's API (ROS-free): stamps, rigid transforms, POINT elements and lists.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace surgnav {

/// Time of a message: seconds and nanoseconds since the Unix epoch (as ros::Time). The header's 32.32
/// fixed-point timestamp carries it to within 1 ns.
struct IgtlStamp {
  std::uint32_t sec = 0;
  std::uint32_t nsec = 0;
};

/// A transform T_a_b (p_a = R p_b + t): the 3x3 block R row-major (a rotation; for an ultrasound image, PLUS's
/// ImageToProbe style, the rotation times the pixel scale in mm/pixel), t in METRES (sent in mm).
struct IgtlRigid {
  std::array<double, 9> rotation{{1, 0, 0, 0, 1, 0, 0, 0, 1}};
  std::array<double, 3> translation{{0, 0, 0}};
};

/// One element of a POINT message (positions in METRES in this API).
struct IgtlPoint {
  std::string name;                      ///< the element's name/label (<= 64 bytes on the wire)
  std::string group;                     ///< group name, e.g. "Fiducial" (<= 32 bytes)
  std::array<double, 3> position{{0, 0, 0}};  ///< m
  double radius = 0.0;                   ///< m
  std::array<std::uint8_t, 4> rgba{{255, 255, 0, 255}};
  std::string owner;                     ///< device name of the owner image (<= 20 bytes)
};

/// A POINT message received from a client. Text fields are valid UTF-8 (bytes that were not are U+FFFD).
struct IgtlPointList {
  int client_id = 0;         ///< IgtlServer's number of the client (1, 2, ... in order of connection)
  std::string sender;        ///< the client's numeric IP address ("127.0.0.1", "::1")
  int sender_port = 0;       ///< the client's TCP port
  std::string device_name;   ///< the message's device name (Slicer: the markups node's name)
  IgtlStamp stamp;           ///< the message's own header timestamp
  std::vector<IgtlPoint> points;
};

}  // namespace surgnav
