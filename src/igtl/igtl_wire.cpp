// The OpenIGTLink wire format as the server reads it (see igtl_wire.h). Standard library only.
#include "surgnav/igtl/igtl_wire.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace surgnav {

namespace {

constexpr std::size_t kExtendedHeaderMinSize = 12;  // header version 2 bodies
constexpr std::uint64_t kKiB = 1024;
const char kReplacement[] = "\xEF\xBF\xBD";  // U+FFFD

std::uint64_t be64(const unsigned char* p) {
  std::uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v = (v << 8) | p[i];
  return v;
}
std::uint32_t be32(const unsigned char* p) {
  return (std::uint32_t(p[0]) << 24) | (std::uint32_t(p[1]) << 16) | (std::uint32_t(p[2]) << 8) | p[3];
}
std::uint16_t be16(const unsigned char* p) { return static_cast<std::uint16_t>((p[0] << 8) | p[1]); }
float beFloat(const unsigned char* p) {
  const std::uint32_t bits = be32(p);
  float f;
  std::memcpy(&f, &bits, sizeof f);
  return f;
}

bool startsWith(const std::string& s, const char* prefix) { return s.rfind(prefix, 0) == 0; }

/// Length of the valid UTF-8 sequence starting at s[i] (1..4), or 0 when it is not one (overlong forms,
/// surrogates and code points past U+10FFFF are invalid, as in RFC 3629).
std::size_t utf8SequenceLength(const std::string& s, std::size_t i) {
  const auto b = [&](std::size_t k) { return static_cast<unsigned char>(s[i + k]); };
  const unsigned char c = b(0);
  if (c < 0x80) return 1;
  std::size_t n;
  std::uint32_t cp;
  if (c >= 0xC2 && c <= 0xDF) {
    n = 2, cp = c & 0x1Fu;
  } else if (c >= 0xE0 && c <= 0xEF) {
    n = 3, cp = c & 0x0Fu;
  } else if (c >= 0xF0 && c <= 0xF4) {
    n = 4, cp = c & 0x07u;
  } else {
    return 0;
  }
  if (i + n > s.size()) return 0;
  for (std::size_t k = 1; k < n; ++k) {
    if ((b(k) & 0xC0u) != 0x80u) return 0;
    cp = (cp << 6) | (b(k) & 0x3Fu);
  }
  if ((n == 3 && cp < 0x800) || (n == 4 && (cp < 0x10000 || cp > 0x10FFFF))) return 0;
  if (cp >= 0xD800 && cp <= 0xDFFF) return 0;
  return n;
}

std::string sanitizedField(const unsigned char* field, std::size_t size, const char* what, std::size_t index,
                           std::vector<std::string>& warnings) {
  bool replaced = false;
  std::string text = sanitizeIgtlText(igtlField(field, size), replaced);
  if (replaced) {
    warnings.push_back("point " + std::to_string(index) + ": " + what +
                       " is not valid UTF-8 text; the bad bytes are replaced by U+FFFD: '" + text + "'");
  }
  return text;
}

}  // namespace

IgtlHeader parseIgtlHeader(const unsigned char* raw) {
  IgtlHeader h;
  h.version = be16(raw);
  h.type = igtlField(raw + 2, 12);
  h.device_name = igtlField(raw + 14, 20);
  h.timestamp = be64(raw + 34);
  h.body_size = be64(raw + 42);
  h.crc = be64(raw + 50);
  return h;
}

std::uint64_t igtlBodySizeCap(const std::string& type, std::uint64_t max_body_size) {
  std::uint64_t cap = max_body_size;
  if (type == "POINT") {
    cap = 256 * kKiB;
  } else if (type == "STRING") {
    cap = 128 * kKiB;
  } else if (type == "TRANSFORM" || type == "STATUS" || type == "CAPABILITY" || startsWith(type, "GET_") ||
             startsWith(type, "STT_") || startsWith(type, "STP_") || startsWith(type, "RTS_")) {
    cap = 64 * kKiB;
  }
  return std::min(cap, max_body_size);
}

std::string igtlField(const unsigned char* field, std::size_t size) {
  const auto* text = reinterpret_cast<const char*>(field);
  const void* nul = std::memchr(text, 0, size);
  return std::string(text, nul ? static_cast<const char*>(nul) - text : size);
}

std::string sanitizeIgtlText(const std::string& raw, bool& replaced) {
  replaced = false;
  std::string out;
  out.reserve(raw.size());
  for (std::size_t i = 0; i < raw.size();) {
    const std::size_t n = utf8SequenceLength(raw, i);
    const unsigned char c = static_cast<unsigned char>(raw[i]);
    if (n == 0 || (n == 1 && (c < 0x20 || c == 0x7F))) {
      out += kReplacement;
      replaced = true;
      ++i;
    } else {
      out.append(raw, i, n);
      i += n;
    }
  }
  return out;
}

std::string truncateIgtlText(const std::string& text, std::size_t max_bytes, const std::string& suffix,
                             bool& truncated) {
  truncated = text.size() > max_bytes;
  if (!truncated) return text;
  std::size_t keep = max_bytes > suffix.size() ? max_bytes - suffix.size() : 0;
  while (keep > 0 && (static_cast<unsigned char>(text[keep]) & 0xC0u) == 0x80u) --keep;  // not mid-character
  return text.substr(0, keep) + suffix.substr(0, max_bytes - keep);
}

bool parseIgtlPointBody(const IgtlHeader& h, const unsigned char* body, std::size_t size, IgtlPointList& list,
                        std::string& error, std::vector<std::string>& warnings) {
  std::size_t offset = 0;
  if (h.version == 2) {
    if (size < kExtendedHeaderMinSize) {
      error = "header version 2 body shorter than its extended header";
      return false;
    }
    const std::size_t ext = be16(body), meta_header = be16(body + 2), meta = be32(body + 4);
    if (ext < kExtendedHeaderMinSize || ext + meta_header + meta > size) {
      error = "inconsistent extended header (sizes " + std::to_string(ext) + ", " + std::to_string(meta_header) +
              ", " + std::to_string(meta) + " in a body of " + std::to_string(size) + " bytes)";
      return false;
    }
    offset = ext;
    size -= ext + meta_header + meta;
  }
  if (size % kIgtlPointElementSize != 0) {
    error = "body of " + std::to_string(size) + " bytes is not a whole number of " +
            std::to_string(kIgtlPointElementSize) + "-byte point elements";
    return false;
  }
  bool replaced = false;
  list.device_name = sanitizeIgtlText(h.device_name, replaced);
  if (replaced) {
    warnings.push_back("device name is not valid UTF-8 text; the bad bytes are replaced by U+FFFD: '" +
                       list.device_name + "'");
  }
  list.stamp.sec = static_cast<std::uint32_t>(h.timestamp >> 32);
  list.stamp.nsec = igtlNanosecondsFromFrac(static_cast<std::uint32_t>(h.timestamp & 0xffffffffu));
  list.points.clear();
  const std::size_t n = size / kIgtlPointElementSize;
  list.points.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned char* e = body + offset + i * kIgtlPointElementSize;
    IgtlPoint p;
    p.name = sanitizedField(e, 64, "name", i, warnings);
    p.group = sanitizedField(e + 64, 32, "group", i, warnings);
    std::copy(e + 96, e + 100, p.rgba.begin());
    for (int k = 0; k < 3; ++k) p.position[k] = beFloat(e + 100 + 4 * k) * 1e-3;  // mm on the wire -> m
    p.radius = beFloat(e + 112) * 1e-3;
    p.owner = sanitizedField(e + 116, 20, "owner", i, warnings);
    if (!std::isfinite(p.position[0]) || !std::isfinite(p.position[1]) || !std::isfinite(p.position[2])) {
      error = "point " + std::to_string(i) + " ('" + p.name + "') has a non-finite position";
      return false;
    }
    list.points.push_back(std::move(p));
  }
  return true;
}

std::uint32_t igtlFracFromNanoseconds(std::uint32_t nsec) {
  return static_cast<std::uint32_t>(((std::uint64_t(nsec) << 32) + 500000000u) / 1000000000u);
}

std::uint32_t igtlNanosecondsFromFrac(std::uint32_t frac) {
  return static_cast<std::uint32_t>(
      std::min<std::uint64_t>((std::uint64_t(frac) * 1000000000u + (1ull << 31)) >> 32, 999999999u));
}

}  // namespace surgnav
