#include "surgnav/core/format.h"

#include <sstream>

#include "surgnav/core/time.h"

namespace surgnav {

std::string fmt(double v, int precision) {
  std::ostringstream s;
  s.precision(precision);
  s << v;
  return s.str();
}

std::string toString(Stamp t) {
  if (!t.valid()) return "invalid";
  const std::int64_t ns = t.ns();
  const std::int64_t sec = ns / 1000000000, rem = ns % 1000000000;
  std::string frac = std::to_string(rem < 0 ? -rem : rem);
  frac.insert(0, 9 - frac.size(), '0');
  return (ns < 0 && sec == 0 ? "-" : "") + std::to_string(sec) + "." + frac;
}

std::ostream& operator<<(std::ostream& out, Stamp t) { return out << toString(t); }

}  // namespace surgnav
