// libFuzzer target: the calibration file parser (core/include/surgnav/core/calibration_file.h) on arbitrary text.
//
// Invariants (a violation aborts: a finding):
// - parseCalibration(text, "fuzz") returns or throws a surgnav::Error (ConfigError); nothing else escapes,
//   nothing crashes, hangs or leaks;
// - what it accepts round-trips: serializeCalibration accepts it, and parseCalibration of that text gives the same
//   entries (frames, translation, covariance, bounds, provenance exactly; the rotation matrix to 1e-12, as the
//   file stores a quaternion of it) and the same version and saved time.
// Most mutated files fail the checksum; the seeds include files with `checksum: none` (allowed for hand-edited
// files), whose mutations reach the entry parser.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>

#include "fuzz_common.h"
#include "surgnav/core/calibration_file.h"

using namespace surgnav;
using surgnav::fuzz::finding;

namespace {

// A string as C-escaped bytes, for messages.
std::string escaped(const std::string& s) {
  std::string out = "\"";
  for (unsigned char c : s) {
    if (c == '\\' || c == '"') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", c);
      out += buf;
    }
  }
  return out + "\"";
}

void compareStrings(const std::string& a, const std::string& b, const char* field, std::size_t i) {
  if (a != b)
    finding("round trip changed entry #%zu %s %s into %s", i + 1, field, escaped(a).c_str(), escaped(b).c_str());
}

// Exact equality of doubles, bit patterns aside (+0 == -0 is not a difference the file can keep).
template <typename A, typename B>
bool sameNumbers(const A& a, const B& b) {
  for (int i = 0; i < a.size(); ++i)
    if (!(a.data()[i] == b.data()[i])) return false;
  return true;
}

void compareEntries(const StaticEdge& a, const StaticEdge& b, std::size_t i) {
  compareStrings(a.parent, b.parent, "parent", i);
  compareStrings(a.child, b.child, "child", i);
  if (!sameNumbers(a.translation, b.translation)) finding("round trip changed entry #%zu translation", i + 1);
  const double dR = (a.rotation - b.rotation).cwiseAbs().maxCoeff();
  if (!(dR <= 1e-12)) finding("round trip changed entry #%zu rotation by %g", i + 1, dR);
  if (!sameNumbers(a.covariance, b.covariance)) finding("round trip changed entry #%zu covariance", i + 1);
  if (a.bounds.has_value() != b.bounds.has_value() || (a.bounds && !sameNumbers(*a.bounds, *b.bounds)))
    finding("round trip changed entry #%zu bounds", i + 1);
  if (a.placeholder != b.placeholder) finding("round trip changed entry #%zu placeholder flag", i + 1);
  const Provenance &p = a.provenance, &q = b.provenance;
  compareStrings(p.date, q.date, "provenance date", i);
  compareStrings(p.method, q.method, "provenance method", i);
  if (p.samples != q.samples)
    finding("round trip changed entry #%zu provenance samples %lld -> %lld", i + 1, static_cast<long long>(p.samples),
            static_cast<long long>(q.samples));
  if (!(p.residual == q.residual))
    finding("round trip changed entry #%zu provenance residual %.17g -> %.17g", i + 1, p.residual, q.residual);
  compareStrings(p.note, q.note, "provenance note", i);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  CalibrationData parsed;
  if (!fuzz::acceptedOrRefused("parseCalibration", [&] { parsed = parseCalibration(text, "fuzz"); })) return 0;

  std::string written;
  try {
    written = serializeCalibration(parsed);
  } catch (const std::exception& e) {
    finding("serializeCalibration refused what parseCalibration accepted: %s: %s", typeid(e).name(), e.what());
  }
  CalibrationData back;
  try {
    back = parseCalibration(written, "fuzz round trip");
  } catch (const std::exception& e) {
    finding("parseCalibration refused what serializeCalibration wrote: %s: %s\n---- written ----\n%s----",
            typeid(e).name(), e.what(), written.c_str());
  }
  // Written as the lowest version that holds the content (1 without relations, so older builds read it): a
  // version-2 file without relations comes back as version 1 by design.
  const int written_version = parsed.relations.empty() ? 1 : 2;
  if (back.version != written_version)
    finding("round trip wrote version %d for a file of version %d (expected %d)", back.version, parsed.version,
            written_version);
  if (back.saved != parsed.saved)
    finding("round trip changed 'saved' %s into %s", escaped(parsed.saved).c_str(), escaped(back.saved).c_str());
  if (back.entries.size() != parsed.entries.size())
    finding("round trip changed the entry count %zu -> %zu", parsed.entries.size(), back.entries.size());
  for (std::size_t i = 0; i < parsed.entries.size(); ++i) compareEntries(parsed.entries[i], back.entries[i], i);
  return 0;
}
