// Calibration file: format, validation, atomic save with five backups (see calibration_file.h; the durable
// write steps are in durable_file.cpp).
#include "surgnav/core/calibration_file.h"

#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <ctime>
#include <limits>
#include <mutex>
#include <sstream>

#include "surgnav/core/errors.h"
#include "surgnav/core/format.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/uncertain_transform.h"
#include "surgnav/core/yaml_reader.h"
#include "durable_file.h"

namespace surgnav {

using namespace durable_file;

namespace {

constexpr double kFileQuaternionTolerance = 1e-6;
const char* const kFormatName = "surgnav_calibration";
const char* const kChecksumKey = "checksum:";

std::mutex g_save_mutex;

/// A double that reads back exactly.
std::string exact(double x) { return fmt(x, 17); }

std::string quoted(const std::string& s) {
  YAML::Emitter e;
  e << YAML::DoubleQuoted << s;
  return e.c_str();
}

template <typename It>
std::string flowList(It begin, It end) {
  std::string out = "[";
  for (It it = begin; it != end; ++it) out += (it == begin ? "" : ", ") + exact(*it);
  return out + "]";
}

std::string entryName(const StaticEdge& e) { return "entry '" + e.parent + " -> " + e.child + "'"; }

/// Whether the YAML emitter writes `s` back unchanged: well-formed UTF-8 (no stray or overlong bytes, surrogates or
/// code points above U+10FFFF) without the noncharacters U+FDD0..U+FDEF and U+xxFFFE/F, all of which the emitter
/// silently replaces with U+FFFD (a frame name or note would change on the next save).
bool isPreservedUtf8(const std::string& s) {
  static const uint32_t kMinimum[5] = {0, 0, 0x80, 0x800, 0x10000};
  for (std::size_t i = 0; i < s.size();) {
    const unsigned char lead = static_cast<unsigned char>(s[i]);
    if (lead < 0x80) {
      ++i;
      continue;
    }
    int length = 0;
    if (lead >= 0xC2 && lead <= 0xDF) length = 2;
    else if (lead >= 0xE0 && lead <= 0xEF) length = 3;
    else if (lead >= 0xF0 && lead <= 0xF4) length = 4;
    if (length == 0 || i + length > s.size()) return false;
    uint32_t cp = lead & (0x7Fu >> length);
    for (int k = 1; k < length; ++k) {
      const unsigned char next = static_cast<unsigned char>(s[i + k]);
      if ((next & 0xC0u) != 0x80u) return false;
      cp = (cp << 6) | (next & 0x3Fu);
    }
    if (cp < kMinimum[length] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF) || (cp >= 0xFDD0 && cp <= 0xFDEF) ||
        (cp & 0xFFFEu) == 0xFFFEu)
      return false;
    i += length;
  }
  return true;
}

void validateProvenance(const Provenance& p, const std::string& name, const YamlReader& in, const YAML::Node& at) {
  const auto checkText = [&](const std::string& text, const char* field) {
    if (!isPreservedUtf8(text)) in.fail(name, std::string(field) + " is not valid UTF-8 text", at);
  };
  checkText(p.date, "provenance date");
  checkText(p.method, "provenance method");
  checkText(p.note, "provenance note");
  if (p.samples < 0) in.fail(name, "provenance samples must be >= 0", at);
  if (!std::isfinite(p.residual) || p.residual < 0.0) in.fail(name, "provenance residual must be finite and >= 0 m", at);
}

void validateEntry(const StaticEdge& e, const std::string& where, const YamlReader& in,
                   const YAML::Node& at = YAML::Node()) {
  const std::string name = where.empty() ? entryName(e) : where;
  // Frame names are checked by the write path (calibration_store.h), not here: a file written by an older build
  // with a name the rules now refuse must still load, so that its other entries apply and that one is skipped.
  if (e.parent.empty() || e.child.empty()) in.fail(name, "parent and child must be non-empty", at);
  if (e.parent == e.child) in.fail(name, "parent and child are the same frame", at);
  if (e.placeholder) in.fail(name, "a placeholder cannot be stored (it stands for a missing calibration)", at);
  const auto checkText = [&](const std::string& text, const char* field) {
    if (!isPreservedUtf8(text)) in.fail(name, std::string(field) + " is not valid UTF-8 text", at);
  };
  checkText(e.parent, "parent");
  checkText(e.child, "child");
  validateProvenance(e.provenance, name, in, at);
  if (e.image) {
    try {
      checkImageSpec(*e.image, "image");
    } catch (const InvalidInputError& ex) {
      in.fail(name, ex.what(), at);
    }
  }
}

void validateDevice(const StoredDeviceClock& d, const YamlReader& in, const YAML::Node& at = YAML::Node()) {
  const std::string name = "device '" + d.name + "'";
  if (d.name.empty() || !isPreservedUtf8(d.name)) in.fail(name, "name must be non-empty UTF-8 text", at);
  if (!(std::abs(d.clock_offset) <= 10.0)) in.fail(name, "clock_offset must be within +-10 s", at);
  if (!(d.clock_offset_sigma >= 0.0 && d.clock_offset_sigma <= 1.0)) {
    in.fail(name, "clock_offset_sigma must be in [0, 1] s", at);
  }
  validateProvenance(d.provenance, name, in, at);
}

}  // namespace

uint32_t crc32(const std::string& bytes) {
  static const std::array<uint32_t, 256> table = [] {
    std::array<uint32_t, 256> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  uint32_t c = 0xFFFFFFFFu;
  for (unsigned char ch : bytes) c = table[(c ^ ch) & 0xFFu] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

namespace {
/// A file's text without its "saved:" and "checksum:" lines: what a save changed beyond its own time stamp.
std::string withoutSaveStamp(const std::string& text) {
  std::string out;
  std::size_t start = 0;
  while (start < text.size()) {
    std::size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    const std::string_view line(text.data() + start, end - start);
    if (line.rfind("saved:", 0) != 0 && line.rfind(kChecksumKey, 0) != 0) out.append(line).push_back('\n');
    start = end + 1;
  }
  return out;
}
}  // namespace

std::string isoTimestampUtc() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string calibrationBackupPath(const std::string& path, int k) {
  return k <= 1 ? path + ".bak" : path + ".bak." + std::to_string(k);
}
std::string calibrationCorruptPath(const std::string& path) { return path + ".corrupt"; }

std::string toString(CalibrationSource source) {
  switch (source) {
    case CalibrationSource::Main: return "main";
    case CalibrationSource::Backup: return "backup";
    case CalibrationSource::None: return "none";
  }
  return "?";
}

const StaticEdge* CalibrationData::find(const std::string& child) const {
  for (const auto& e : entries)
    if (e.child == child) return &e;
  return nullptr;
}

void CalibrationData::upsert(const StaticEdge& entry) {
  for (auto& e : entries) {
    if (e.child == entry.child) {
      e = entry;
      return;
    }
  }
  entries.push_back(entry);
}

const StoredRelation* CalibrationData::findRelation(const std::string& name) const {
  for (const auto& r : relations)
    if (r.name == name) return &r;
  return nullptr;
}

void CalibrationData::upsertRelation(const StoredRelation& relation) {
  for (auto& r : relations) {
    if (r.name == relation.name) {
      r = relation;
      return;
    }
  }
  relations.push_back(relation);
}

const StoredDeviceClock* CalibrationData::findDevice(const std::string& name) const {
  for (const auto& d : devices)
    if (d.name == name) return &d;
  return nullptr;
}

void CalibrationData::upsertDevice(const StoredDeviceClock& clock) {
  for (auto& d : devices) {
    if (d.name == clock.name) {
      d = clock;
      return;
    }
  }
  devices.push_back(clock);
}

bool CalibrationData::remove(const std::string& child) {
  for (auto it = entries.begin(); it != entries.end(); ++it) {
    if (it->child == child) {
      entries.erase(it);
      return true;
    }
  }
  return false;
}

namespace {

// One edge in the file's layout (entries and relations share it), two-space list indentation.
void writeProvenance(std::ostream& o, const Provenance& p, const std::string& indent);

void writeEdge(std::ostringstream& o, const StaticEdge& e, const std::string* name) {
  const Eigen::Vector4d q = quaternionToXyzw(quaternionFromMatrix(e.rotation()));
  const Mat6 C = e.covariance();
  std::vector<double> cov(36);
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) cov[6 * r + c] = C(r, c);
  o << "  - ";
  if (name) o << "name: " << quoted(*name) << "\n    ";
  o << "parent: " << quoted(e.parent) << "\n"
    << "    child: " << quoted(e.child) << "\n"
    << "    translation: " << flowList(e.translation().data(), e.translation().data() + 3) << "\n"
    << "    rotation: " << flowList(q.data(), q.data() + 4) << "\n"
    << "    covariance: " << flowList(cov.begin(), cov.end()) << "\n";
  if (e.bounds) o << "    bounds: " << flowList(e.bounds->data(), e.bounds->data() + 6) << "\n";
  if (e.image) {
    o << "    image: {pixel_spacing: " << flowList(e.image->pixel_spacing.data(), e.image->pixel_spacing.data() + 2)
      << ", pixel_spacing_sigma: "
      << flowList(e.image->pixel_spacing_sigma.data(), e.image->pixel_spacing_sigma.data() + 2)
      << ", elevation_sigma: " << exact(e.image->elevation_sigma) << "}\n";
  }
  writeProvenance(o, e.provenance, "    ");
}

void writeProvenance(std::ostream& o, const Provenance& p, const std::string& indent) {
  o << indent << "provenance:\n"
    << indent << "  date: " << quoted(p.date) << "\n"
    << indent << "  method: " << quoted(p.method) << "\n"
    << indent << "  samples: " << p.samples << "\n"
    << indent << "  residual: " << exact(p.residual) << "\n"
    << indent << "  note: " << quoted(p.note) << "\n";
}

}  // namespace

std::string serializeCalibration(const CalibrationData& data) {
  const YamlReader in("calibration data");
  for (size_t i = 0; i < data.entries.size(); ++i) {
    validateEntry(data.entries[i], "", in);
    for (size_t j = 0; j < i; ++j)
      if (data.entries[j].child == data.entries[i].child)
        in.fail(entryName(data.entries[i]), "duplicate child frame '" + data.entries[i].child + "'");
  }
  for (size_t i = 0; i < data.relations.size(); ++i) {
    validateEntry(data.relations[i].relation, "relation '" + data.relations[i].name + "'", in);
    for (size_t j = 0; j < i; ++j)
      if (data.relations[j].name == data.relations[i].name)
        in.fail("relation '" + data.relations[i].name + "'", "duplicate relation name");
  }
  for (size_t i = 0; i < data.devices.size(); ++i) {
    validateDevice(data.devices[i], in);
    for (size_t j = 0; j < i; ++j)
      if (data.devices[j].name == data.devices[i].name) in.fail("device '" + data.devices[i].name + "'", "duplicate device");
  }
  // The lowest version that holds the content (files without the newer content stay readable by older builds).
  bool images = false;
  for (const auto& e : data.entries) images = images || e.image.has_value();
  const int version = !data.devices.empty() || images ? 3 : data.relations.empty() ? 1 : 2;
  std::ostringstream o;
  o << "# surgnav calibration file (written by surgnav; see core/include/surgnav/core/calibration_file.h).\n"
    << "# Static edges T_parent_child: translation m, rotation quaternion x y z w, covariance row-major over\n"
    << "# [dx dy dz drx dry drz] with dt, dtheta in the parent frame (m^2, rad^2). Edit only with care: the\n"
    << "# checksum covers every byte above it (write `checksum: none` to skip it for a hand-edited file).\n"
    << "format: " << kFormatName << "\n"
    << "version: " << version << "\n"
    << "saved: " << quoted(data.saved) << "\n";
  o << (data.entries.empty() ? "entries: []\n" : "entries:\n");
  for (const auto& e : data.entries) writeEdge(o, e, nullptr);
  if (!data.relations.empty()) {
    o << "relations:\n";
    for (const auto& r : data.relations) writeEdge(o, r.relation, &r.name);
  }
  if (!data.devices.empty()) {
    o << "devices:\n";
    for (const auto& d : data.devices) {
      o << "  - name: " << quoted(d.name) << "\n"
        << "    clock_offset: " << exact(d.clock_offset) << "\n"
        << "    clock_offset_sigma: " << exact(d.clock_offset_sigma) << "\n";
      writeProvenance(o, d.provenance, "    ");
    }
  }
  std::string body = o.str();
  char sum[16];
  std::snprintf(sum, sizeof(sum), "%08x", crc32(body));
  return body + kChecksumKey + " \"crc32:" + sum + "\"\n";
}

namespace {

// The body above the checksum line, after checking that line (the last one) against the CRC-32 of the body.
std::string verifiedBody(const std::string& text, const YamlReader& in) {
  if (text.empty()) in.fail("", "empty file");
  // The checksum line is the last line: find it, check that nothing but whitespace follows it.
  size_t pos = text.rfind(std::string("\n") + kChecksumKey);
  size_t line_start = pos == std::string::npos ? (text.rfind(kChecksumKey, 0) == 0 ? 0 : std::string::npos) : pos + 1;
  if (line_start == std::string::npos) in.fail("", "no checksum line at the end (truncated or partially written file)");
  const std::string body = text.substr(0, line_start);
  std::string line = text.substr(line_start);
  const size_t nl = line.find('\n');
  if (nl != std::string::npos) {
    if (line.find_first_not_of(" \t\r\n", nl) != std::string::npos)
      in.fail("", "content after the checksum line (line " +
                      std::to_string(std::count(body.begin(), body.end(), '\n') + 2) + ")");
    line = line.substr(0, nl);
  }
  YAML::Node sum_node;
  try {
    sum_node = YAML::Load(line)["checksum"];
  } catch (const YAML::Exception&) {
    in.fail("", "unreadable checksum line '" + line + "'");
  }
  const std::string sum = sum_node.IsScalar() ? sum_node.Scalar() : "";
  if (sum != "none") {
    if (sum.rfind("crc32:", 0) != 0 || sum.size() != 14) in.fail("", "malformed checksum '" + sum + "' (expected crc32:xxxxxxxx)");
    char expect[16];
    std::snprintf(expect, sizeof(expect), "%08x", crc32(body));
    if (sum.substr(6) != expect) {
      in.fail("", "checksum mismatch (file says " + sum.substr(6) + ", content gives " + expect +
                      "): the file is corrupt or was edited");
    }
  }

  return body;
}

Provenance parseProvenance(const YamlReader& in, const YAML::Node& p, const std::string& pw);

// One entry or relation (same layout; a relation has a name). Returns the edge and its name for messages.
std::pair<StaticEdge, std::string> parseEdge(const YamlReader& in, const YAML::Node& n, std::string what, bool named,
                                           std::string* name_out) {
  std::vector<std::string> keys = {"parent",     "child",  "translation", "rotation",
                                   "covariance", "bounds", "provenance",  "image"};
  std::vector<std::string> required = {"parent", "child", "translation", "rotation", "covariance", "provenance"};
  if (named) {
    keys.push_back("name");
    required.push_back("name");
  }
  in.checkKeys(n, what, keys, required);
  const std::string parent = in.string(n, "parent", what, true);
  const std::string child = in.string(n, "child", what, true);
  if (named) *name_out = in.string(n, "name", what, true);
  what += " '" + (named ? *name_out + "' (" : "") + parent + " -> " + child + (named ? ")" : "'");
  const Vec3 t = in.vec3(n, "translation", what, Vec3::Zero());
  const auto q = in.numbers(n["rotation"], "rotation (x y z w)", what, 4);
  const Quat quat = quaternionFromXyzw(q[0], q[1], q[2], q[3]);
  if (std::abs(quat.norm() - 1.0) > kFileQuaternionTolerance) {
    in.fail(what, "rotation quaternion is not unit (norm " + fmt(quat.norm()) + ")", n["rotation"]);
  }
  const auto c = in.numbers(n["covariance"], "covariance", what, 36);
  Mat6 C;
  for (int r = 0; r < 6; ++r)
    for (int k = 0; k < 6; ++k) C(r, k) = c[6 * r + k];
  std::optional<Vec6> bounds;
  if (YamlReader::has(n, "bounds")) {
    const auto b = in.numbers(n["bounds"], "bounds", what, 6);
    bounds = Vec6(Eigen::Map<const Vec6>(b.data()));
  }
  // The file does not know the scene's bound_sigmas: the write path normalises the edge to it when applying.
  StaticEdge e;
  try {
    e = StaticEdge::measured(parent, child, quat.normalized().toRotationMatrix(), t, C, bounds);
  } catch (const InvalidInputError& ex) {
    in.fail(what, ex.what(), n);
  }
  const YAML::Node img = n["image"];
  if (img.IsDefined() && !img.IsNull()) {
    const std::string iw = what + ": image";
    in.checkKeys(img, iw, {"pixel_spacing", "pixel_spacing_sigma", "elevation_sigma"},
                 {"pixel_spacing", "pixel_spacing_sigma", "elevation_sigma"});
    ImageSpec spec;
    const auto sp = in.numbers(img["pixel_spacing"], "pixel_spacing", iw, 2);
    const auto ss = in.numbers(img["pixel_spacing_sigma"], "pixel_spacing_sigma", iw, 2);
    spec.pixel_spacing = Eigen::Vector2d(sp[0], sp[1]);
    spec.pixel_spacing_sigma = Eigen::Vector2d(ss[0], ss[1]);
    spec.elevation_sigma = in.number(img, "elevation_sigma", iw, 0.0);
    e.image = spec;
  }
  e.provenance = parseProvenance(in, n["provenance"], what + ": provenance");
  validateEntry(e, what, in, n);
  return std::make_pair(e, what);
}

Provenance parseProvenance(const YamlReader& in, const YAML::Node& p, const std::string& pw) {
  in.checkKeys(p, pw, {"date", "method", "samples", "residual", "note"}, {"date", "method", "samples", "residual"});
  Provenance out;
  out.date = in.string(p, "date", pw, true);
  out.method = in.string(p, "method", pw, true);
  out.samples = in.integer(p, "samples", pw, 0, std::numeric_limits<int64_t>::min() / 2,
                           std::numeric_limits<int64_t>::max() / 2);
  out.residual = in.number(p, "residual", pw, 0.0);
  out.note = in.string(p, "note", pw, false);
  return out;
}

}  // namespace

CalibrationData parseCalibration(const std::string& text, const std::string& name) {
  const YamlReader in(name);
  const std::string body = verifiedBody(text, in);
  const YAML::Node root = in.load(body);
  if (!root.IsMap()) in.fail("", "not a calibration file (top level is not a map)");
  in.checkKeys(root, "top level", {"format", "version", "saved", "entries", "relations", "devices"},
               {"format", "version", "entries"});
  if (in.string(root, "format", "top level", true) != kFormatName)
    in.fail("", "format is '" + root["format"].Scalar() + "', expected '" + kFormatName + "'", root["format"]);
  CalibrationData data;
  data.version = static_cast<int>(in.integer(root, "version", "top level", 0, -1000000, 1000000));
  if (data.version < 1 || data.version > kCalibrationFormatVersion) {
    in.fail("", "unsupported version " + root["version"].Scalar() + " (this build reads 1.." +
                    std::to_string(kCalibrationFormatVersion) + ")",
            root["version"]);
  }
  data.saved = in.string(root, "saved", "top level", false);
  if (!isPreservedUtf8(data.saved)) in.fail("top level", "'saved' is not valid UTF-8 text", root["saved"]);
  const YAML::Node entries = root["entries"];
  if (!entries.IsSequence()) in.fail("", "'entries' must be a list", entries);
  for (size_t i = 0; i < entries.size(); ++i) {
    auto [e, what] = parseEdge(in, entries[i], "entry #" + std::to_string(i + 1), false, nullptr);
    if (data.find(e.child)) in.fail(what, "duplicate child frame '" + e.child + "'", entries[i]);
    data.entries.push_back(std::move(e));
  }
  const YAML::Node relations = root["relations"];
  if (relations.IsDefined() && !relations.IsNull()) {
    if (data.version < 2) in.fail("", "'relations' needs version 2", relations);
    if (!relations.IsSequence()) in.fail("", "'relations' must be a list", relations);
    for (size_t i = 0; i < relations.size(); ++i) {
      StoredRelation r;
      auto [e, what] = parseEdge(in, relations[i], "relation #" + std::to_string(i + 1), true, &r.name);
      if (data.findRelation(r.name)) in.fail(what, "duplicate relation name", relations[i]);
      r.relation = std::move(e);
      data.relations.push_back(std::move(r));
    }
  }
  for (const StaticEdge& e : data.entries) {
    if (e.image && data.version < 3) in.fail("entry '" + e.parent + " -> " + e.child + "'", "'image' needs version 3");
  }
  const YAML::Node devices = root["devices"];
  if (devices.IsDefined() && !devices.IsNull()) {
    if (data.version < 3) in.fail("", "'devices' needs version 3", devices);
    if (!devices.IsSequence()) in.fail("", "'devices' must be a list", devices);
    for (size_t i = 0; i < devices.size(); ++i) {
      const std::string what = "device #" + std::to_string(i + 1);
      const YAML::Node& n = devices[i];
      in.checkKeys(n, what, {"name", "clock_offset", "clock_offset_sigma", "provenance"},
                   {"name", "clock_offset", "clock_offset_sigma", "provenance"});
      StoredDeviceClock d;
      d.name = in.string(n, "name", what, true);
      d.clock_offset = in.number(n, "clock_offset", what, 0.0);
      d.clock_offset_sigma = in.number(n, "clock_offset_sigma", what, 0.0);
      d.provenance = parseProvenance(in, n["provenance"], what + ": provenance");
      validateDevice(d, in, n);
      if (data.findDevice(d.name)) in.fail(what, "duplicate device '" + d.name + "'", n);
      data.devices.push_back(std::move(d));
    }
  }
  return data;
}

CalibrationData loadCalibrationFile(const std::string& path) {
  const std::string name = "calibration file '" + path + "'";
  if (!fileExists(path)) throw ConfigError(name + ": file does not exist");
  std::string text;
  if (!readFile(path, text)) throw ConfigError(name + ": cannot read: " + errnoText());
  return parseCalibration(text, name);
}

CalibrationSaveResult saveCalibrationFile(const std::string& path, const CalibrationData& data_in) {
  std::lock_guard<std::mutex> lock(g_save_mutex);
  const std::string name = "calibration file '" + path + "'";
  if (path.empty()) throw ConfigError("calibration file: empty path");
  CalibrationSaveResult result;
  CalibrationData data = data_in;
  data.version = kCalibrationFormatVersion;
  data.saved = isoTimestampUtc();
  result.saved = data.saved;
  std::string text;
  try {
    text = serializeCalibration(data);
  } catch (const ConfigError& e) {
    throw ConfigError(name + ": refusing to save invalid data: " + e.what());
  }
  parseCalibration(text, name + " (new content)");  // the writer and the reader agree

  const std::string dir = dirName(path);
  mkdirs(dir, path);
  const std::string tmp = writeTemp(path, text, path);
  std::string readback;
  if (!readFile(tmp, readback) || readback != text) {
    ::unlink(tmp.c_str());
    throw ConfigError(name + ": temp file '" + tmp + "' does not read back as written");
  }

  // Rotate the backup: only a previous file that loads and validates becomes the backup.
  std::string previous;
  if (fileExists(path)) {
    bool good = false;
    if (readFile(path, previous)) {
      try {
        parseCalibration(previous, name);
        good = true;
      } catch (const ConfigError&) {
        good = false;
      }
    }
    if (good && withoutSaveStamp(previous) == withoutSaveStamp(text)) {
      // The same calibrations (only the save time and the checksum differ): the history is not rotated, so five
      // no-op saves (save_calibration) do not flush the five backups.
    } else if (good) {
      // Keep the last kCalibrationBackups good files: shift .bak.(k-1) -> .bak.k (each rename atomic), then copy the
      // current file to .bak (a copy, not a rename: the target must exist at every instant).
      for (int k = kCalibrationBackups; k > 1; --k) {
        const std::string from = calibrationBackupPath(path, k - 1);
        if (fileExists(from)) ::rename(from.c_str(), calibrationBackupPath(path, k).c_str());
      }
      const std::string bak = calibrationBackupPath(path);
      std::string bak_tmp;
      try {
        bak_tmp = writeTemp(bak, previous, path);
        renameOver(bak_tmp, bak, path);
      } catch (const ConfigError&) {
        ::unlink(tmp.c_str());
        throw;
      }
      result.backup_updated = true;
    } else {
      result.previous_corrupt = true;
      result.corrupt_path = calibrationCorruptPath(path);
      if (::rename(path.c_str(), result.corrupt_path.c_str()) != 0) result.corrupt_path.clear();
    }
  }
  renameOver(tmp, path, path);
  fsyncDir(dir, path);
  return result;
}

CalibrationLoadResult loadCalibrationWithFallback(const std::string& path) {
  CalibrationLoadResult r;
  bool any_backup = false;
  for (int k = 1; k <= kCalibrationBackups; ++k) any_backup = any_backup || fileExists(calibrationBackupPath(path, k));
  const bool have_main = fileExists(path);
  if (!have_main && !any_backup) return r;
  if (have_main) {
    try {
      r.data = loadCalibrationFile(path);
      r.source = CalibrationSource::Main;
      r.path_used = path;
      return r;
    } catch (const ConfigError& e) {
      r.main_error = e.what();
    }
  } else {
    r.main_error = "calibration file '" + path + "': file does not exist";
  }
  if (!any_backup) throw ConfigError(r.main_error + "; no backup '" + calibrationBackupPath(path) + "'");
  // The newest backup that loads.
  std::string refused;
  for (int k = 1; k <= kCalibrationBackups; ++k) {
    const std::string bak = calibrationBackupPath(path, k);
    if (!fileExists(bak)) continue;
    try {
      r.data = loadCalibrationFile(bak);
      r.source = CalibrationSource::Backup;
      r.path_used = bak;
      return r;
    } catch (const ConfigError& e) {
      refused += std::string(refused.empty() ? "" : "; ") + e.what();
    }
  }
  throw ConfigError(r.main_error + "; backup refused too: " + refused);
}


}  // namespace surgnav
