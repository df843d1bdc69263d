// libFuzzer target: the OpenIGTLink wire decoding the server applies to what clients send (igtl_wire.h):
// the 58-byte header, the per-type body cap, the POINT body (version 1 and 2 headers), and the text repairs
// (UTF-8 sanitising, cutting a text to what a STRING holds).
//
// Input: 58 header bytes, then the body. The header's own version decides the POINT layout (1 or 2; anything
// else is tried as 2 too, to reach the extended-header checks); the body size is the input's, not the
// header's (the server checks the header's against the cap before reading; that check is fuzzed separately).
//
// Invariants (a violation aborts: a finding):
// - no crash, no undefined behaviour, no read outside the input, no leak; nothing throws;
// - igtlBodySizeCap(type, m) <= m and <= 16 MiB for the default m;
// - an accepted POINT body: version 1 gives body / 136 points; every name, group, owner and the device name
//   is valid UTF-8 without control characters (sanitizing it again changes nothing) and no longer than 3 bytes
//   per byte of its field; every position is finite;
// - sanitizeIgtlText is idempotent; truncateIgtlText gives at most max bytes and, from valid UTF-8, valid UTF-8.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "fuzz_common.h"
#include "surgnav/igtl/igtl_wire.h"

namespace {

using surgnav::fuzz::finding;

void checkText(const std::string& text, std::size_t field, const char* what) {
  bool replaced = true;
  if (surgnav::sanitizeIgtlText(text, replaced) != text || replaced) finding("%s is not clean UTF-8", what);
  if (text.size() > 3 * field) finding("%s has %zu bytes from a %zu-byte field", what, text.size(), field);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < surgnav::kIgtlHeaderSize) return 0;
  try {
    surgnav::IgtlHeader h = surgnav::parseIgtlHeader(data);
    const std::uint64_t max = 16u * 1024u * 1024u;
    if (surgnav::igtlBodySizeCap(h.type, max) > max) finding("cap above max_body_size for '%s'", h.type.c_str());
    if (h.version != 1) h.version = 2;
    // The body on the heap at exactly its size: an over-read is an ASan report.
    const std::vector<unsigned char> body(data + surgnav::kIgtlHeaderSize, data + size);
    surgnav::IgtlPointList list;
    std::string error;
    std::vector<std::string> warnings;
    if (surgnav::parseIgtlPointBody(h, body.data(), body.size(), list, error, warnings)) {
      if (h.version == 1 && list.points.size() != body.size() / surgnav::kIgtlPointElementSize) {
        finding("%zu points from a body of %zu bytes", list.points.size(), body.size());
      }
      checkText(list.device_name, 20, "device name");
      for (const surgnav::IgtlPoint& p : list.points) {
        checkText(p.name, 64, "point name");
        checkText(p.group, 32, "point group");
        checkText(p.owner, 20, "point owner");
        for (const double x : p.position) {
          if (!std::isfinite(x)) finding("accepted a non-finite position");
        }
      }
    } else if (error.empty()) {
      finding("a refused POINT body without a reason");
    }
    // The text path of a STRING: repaired, then cut.
    bool replaced = false, truncated = false;
    const std::string raw(reinterpret_cast<const char*>(data), size);
    const std::string clean = surgnav::sanitizeIgtlText(raw, replaced);
    bool again = true;
    if (surgnav::sanitizeIgtlText(clean, again) != clean || again) finding("sanitizeIgtlText is not idempotent");
    const std::size_t limit = size % 300;
    const std::string cut = surgnav::truncateIgtlText(clean, limit, "... [truncated]", truncated);
    if (cut.size() > limit && truncated) finding("cut to %zu bytes, more than %zu", cut.size(), limit);
    if (truncated && surgnav::sanitizeIgtlText(cut, again) != cut) finding("cut inside a character");
  } catch (const std::exception& e) {
    finding("exception %s", e.what());
  }
  return 0;
}
