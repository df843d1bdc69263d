// Frame names: the one rule for every name the scene, the calibration file and the services accept.
// ROS frame ids as tf2 accepts them (it refuses an empty id and a leading '/'), restricted to characters that
// survive a YAML file, a topic name and a log line: letters, digits, '_', '-', '.', and '/' (not leading).
#pragma once

#include <string>

namespace surgnav {

/// Empty when `name` is a valid frame name, else why not (e.g. "starts with '/' (tf2 refuses it; use 'lesion')").
std::string frameNameProblem(const std::string& name);
inline bool isValidFrameName(const std::string& name) { return frameNameProblem(name).empty(); }
/// Throws InvalidInputError "<field>: frame name '<name>' <problem>" unless the name is valid.
void checkFrameName(const std::string& name, const std::string& field);

}  // namespace surgnav
