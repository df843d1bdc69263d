// The OpenIGTLink wire format as the server reads it: the 58-byte header, the per-type body caps and the POINT
// body, decoded by our own code (ROS-free and library-free: a fuzz target can call these on raw bytes).
//
// Why our own POINT decoder: OpenIGTLink 1.11's igtl_point unpacking writes '\n' instead of NUL after a 64-byte
// name and then calls strlen (a stack over-read; labels are how points pair). Here every fixed-size text
// field is read up to its first NUL or its end, never further.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "surgnav/igtl/igtl_types.h"

namespace surgnav {

constexpr std::size_t kIgtlHeaderSize = 58;
constexpr std::size_t kIgtlPointElementSize = 136;  // name 64, group 32, rgba 4, xyz 12, radius 4, owner 20
constexpr std::size_t kIgtlMaxStringBytes = 65535;  // a STRING's length field is 16 bits

/// The header, in host byte order; text fields as raw bytes up to their first NUL (at most 12 / 20 bytes).
struct IgtlHeader {
  std::uint16_t version = 0;
  std::string type;
  std::string device_name;  ///< raw bytes: may be UTF-8, or anything (see sanitizeIgtlText)
  std::uint64_t timestamp = 0;
  std::uint64_t body_size = 0;
  std::uint64_t crc = 0;
};

/// Decodes the 58 header bytes (big-endian on the wire).
IgtlHeader parseIgtlHeader(const unsigned char* raw);

/// The largest body accepted for a message type, checked BEFORE anything is allocated or read:
/// POINT 256 KiB (1927 points), STRING 128 KiB (65 535 bytes of text plus a version 2 header's metadata),
/// TRANSFORM, STATUS, CAPABILITY and the GET_/STT_/STP_/RTS_ queries 64 KiB; every other type (IMAGE,
/// POLYDATA, ...) `max_body_size`: those bodies are skipped in fixed 64 KiB chunks, never held whole.
/// The result never exceeds `max_body_size`.
std::uint64_t igtlBodySizeCap(const std::string& type, std::uint64_t max_body_size);

/// Text from the wire made safe for ROS strings and logs: valid UTF-8 is kept byte for byte; every byte
/// that is not part of a valid UTF-8 sequence, and every control character, becomes U+FFFD. `replaced`
/// tells whether anything changed.
std::string sanitizeIgtlText(const std::string& raw, bool& replaced);

/// A fixed-size text field: the bytes up to the first NUL or the field's end (never past it).
std::string igtlField(const unsigned char* field, std::size_t size);

/// `text` cut to at most `max_bytes` bytes at a UTF-8 character boundary, with `suffix` appended inside that
/// budget when it was cut (`truncated` says so).
std::string truncateIgtlText(const std::string& text, std::size_t max_bytes, const std::string& suffix,
                             bool& truncated);

/// Decodes a POINT body (`size` bytes; for a version 2 header, the extended header before and the metadata
/// after the content are stripped). Positions and radii in METRES. False with `error` for a malformed body
/// or a non-finite position. Names, groups and owners that are not valid UTF-8 are repaired
/// (sanitizeIgtlText); each repair adds a line to `warnings`. Device name and stamp come from `h`.
bool parseIgtlPointBody(const IgtlHeader& h, const unsigned char* body, std::size_t size, IgtlPointList& list,
                        std::string& error, std::vector<std::string>& warnings);

/// Exact 32.32 fixed-point conversions of the header's timestamp fraction (OpenIGTLink 1.11's are off by up
/// to tens of ns).
std::uint32_t igtlFracFromNanoseconds(std::uint32_t nsec);
std::uint32_t igtlNanosecondsFromFrac(std::uint32_t frac);

}  // namespace surgnav
