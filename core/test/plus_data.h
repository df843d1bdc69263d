// Test helper: readers for the PLUS toolkit files in /work/shared/data/real/plus_temporal (see its README.md).
// Tiny hand-written parsers, enough for these files: a MetaImage sequence header ("Seq_FrameNNNN_<Field> =
// <value>" lines up to "ElementDataFile"), and flat XML elements whose attributes are quoted. Every reader throws
// std::runtime_error naming the path when the file cannot be opened or a field is malformed.
#pragma once

#include <Eigen/Core>

#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace plus_data {

/// The per-frame fields of a PLUS sequence metafile header, in frame order: fields[i]["Timestamp"] is the text
/// after "Seq_Frame<i>_Timestamp = ". Reading stops at "ElementDataFile" (pixel data, if any, follows it).
inline std::vector<std::map<std::string, std::string>> readSequenceFrames(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot open " + path);
  std::vector<std::map<std::string, std::string>> frames;
  std::string line;
  const std::string prefix = "Seq_Frame";
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.compare(0, 15, "ElementDataFile") == 0) break;
    if (line.compare(0, prefix.size(), prefix) != 0) continue;
    const std::size_t underscore = line.find('_', prefix.size());
    const std::size_t equals = line.find(" = ");
    if (underscore == std::string::npos || equals == std::string::npos || equals < underscore) {
      throw std::runtime_error(path + ": malformed line '" + line + "'");
    }
    const std::size_t index = std::stoul(line.substr(prefix.size(), underscore - prefix.size()));
    if (index >= frames.size()) frames.resize(index + 1);
    std::string value = line.substr(equals + 3);
    while (!value.empty() && value.back() == ' ') value.pop_back();
    frames[index][line.substr(underscore + 1, equals - underscore - 1)] = value;
  }
  return frames;
}

/// The field `name` of one frame, or std::runtime_error naming it.
inline const std::string& frameField(const std::map<std::string, std::string>& frame, const std::string& name,
                                     const std::string& path) {
  const auto it = frame.find(name);
  if (it == frame.end()) throw std::runtime_error(path + ": a frame has no field " + name);
  return it->second;
}

/// Whitespace-separated numbers of a field ("16 numbers, row-major 4x4", "x y").
inline std::vector<double> parseNumbers(const std::string& text) {
  std::vector<double> out;
  std::istringstream in(text);
  std::string token;
  while (in >> token) {
    char* end = nullptr;
    const double v = std::strtod(token.c_str(), &end);
    if (end == token.c_str() || *end != '\0') throw std::runtime_error("not a number: '" + token + "'");
    out.push_back(v);
  }
  return out;
}

/// A row-major 4x4 matrix field (PLUS writes transforms this way, millimetres).
inline Eigen::Matrix4d parseMatrix4(const std::string& text) {
  const std::vector<double> v = parseNumbers(text);
  if (v.size() != 16) throw std::runtime_error("expected 16 numbers, got " + std::to_string(v.size()));
  Eigen::Matrix4d M;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) M(r, c) = v[static_cast<std::size_t>(4 * r + c)];
  return M;
}

/// The attributes of every element named `element` in a flat XML file, in file order (no nesting, entities or
/// comments are handled: PLUS's result files need none).
inline std::vector<std::map<std::string, std::string>> readXmlElements(const std::string& path,
                                                                      const std::string& element) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot open " + path);
  std::stringstream buffer;
  buffer << in.rdbuf();
  const std::string text = buffer.str();
  std::vector<std::map<std::string, std::string>> out;
  const std::string open = "<" + element;
  for (std::size_t pos = text.find(open); pos != std::string::npos; pos = text.find(open, pos + 1)) {
    const char after = text[pos + open.size()];
    if (after != ' ' && after != '\t' && after != '\r' && after != '\n' && after != '/' && after != '>') continue;
    const std::size_t end = text.find('>', pos);
    if (end == std::string::npos) throw std::runtime_error(path + ": unterminated <" + element);
    const std::string body = text.substr(pos + open.size(), end - pos - open.size());
    std::map<std::string, std::string> attributes;
    std::size_t i = 0;
    while (true) {
      const std::size_t eq = body.find('=', i);
      if (eq == std::string::npos) break;
      std::size_t name_begin = body.find_first_not_of(" \t\r\n", i);
      std::string name = body.substr(name_begin, eq - name_begin);
      while (!name.empty() && (name.back() == ' ' || name.back() == '\t')) name.pop_back();
      const std::size_t q1 = body.find('"', eq);
      const std::size_t q2 = q1 == std::string::npos ? q1 : body.find('"', q1 + 1);
      if (q2 == std::string::npos) throw std::runtime_error(path + ": unquoted attribute " + name);
      attributes[name] = body.substr(q1 + 1, q2 - q1 - 1);
      i = q2 + 1;
    }
    out.push_back(attributes);
  }
  return out;
}

}  // namespace plus_data
