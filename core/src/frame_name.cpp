#include "surgnav/core/frame_name.h"

#include <cctype>

#include "surgnav/core/errors.h"

namespace surgnav {

std::string frameNameProblem(const std::string& name) {
  if (name.empty()) return "is empty";
  if (name.size() > 256) return "is longer than 256 characters";
  if (name.front() == '/') {
    return "starts with '/' (tf2 refuses it; use '" + name.substr(name.find_first_not_of('/') == std::string::npos
                                                                       ? name.size()
                                                                       : name.find_first_not_of('/')) +
           "')";
  }
  for (const char ch : name) {
    const unsigned char c = static_cast<unsigned char>(ch);
    if (std::isspace(c)) return "contains white space";
    if (!(std::isalnum(c) || ch == '_' || ch == '-' || ch == '.' || ch == '/')) {
      return std::string("contains '") + (std::isprint(c) ? std::string(1, ch) : "\\x" + std::to_string(int(c))) +
             "' (allowed: letters, digits, '_', '-', '.', '/')";
    }
  }
  return "";
}

void checkFrameName(const std::string& name, const std::string& field) {
  const std::string problem = frameNameProblem(name);
  if (!problem.empty()) throw InvalidInputError(field + ": frame name '" + name + "' " + problem);
}

}  // namespace surgnav
