#include "orthofuse/ortho/tum.h"

#include <algorithm>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include "orthofuse/util/error.h"
#include "orthofuse/util/file.h"
#include "orthofuse/util/text.h"

namespace orthofuse {
namespace ortho {
namespace {

// Parses "lat <v> deg, lon <v> deg, h <v> m" after "ENU at" in a header line.
std::optional<GeodeticPoint> ParseOrigin(const std::string& line) {
  const size_t at = line.find("ENU at");
  if (at == std::string::npos) return std::nullopt;
  GeodeticPoint g;
  if (std::sscanf(line.c_str() + at, "ENU at lat %lf deg, lon %lf deg, h %lf m", &g.lat_deg, &g.lon_deg,
                  &g.height_m) != 3) {
    return std::nullopt;
  }
  if (!std::isfinite(g.lat_deg) || !std::isfinite(g.lon_deg) || !std::isfinite(g.height_m))
    return std::nullopt;
  return g;
}

std::string FormatSeconds(int64_t t_ns) {
  const bool neg = t_ns < 0;
  const uint64_t a = neg ? static_cast<uint64_t>(-(t_ns + 1)) + 1 : static_cast<uint64_t>(t_ns);
  char buf[48];
  std::snprintf(buf, sizeof(buf), "%s%" PRIu64 ".%09" PRIu64, neg ? "-" : "", a / uint64_t{1000000000},
                a % uint64_t{1000000000});
  return buf;
}

}  // namespace

bool ParseSecondsToNs(const std::string& text, int64_t* t_ns) {
  size_t i = 0;
  bool neg = false;
  if (i < text.size() && (text[i] == '-' || text[i] == '+')) neg = text[i++] == '-';
  uint64_t whole = 0, frac = 0;
  int int_digits = 0, frac_digits = 0;
  for (; i < text.size() && text[i] >= '0' && text[i] <= '9'; ++i, ++int_digits) {
    if (whole > 9000000000ULL) return false;  // > ~285 years in ns would overflow
    whole = whole * 10 + (text[i] - '0');
  }
  if (i < text.size() && text[i] == '.') {
    for (++i; i < text.size() && text[i] >= '0' && text[i] <= '9'; ++i, ++frac_digits) {
      if (frac_digits < 9) frac = frac * 10 + (text[i] - '0');
    }
  }
  if (i != text.size() || int_digits + frac_digits == 0) return false;
  for (int k = std::min(frac_digits, 9); k < 9; ++k) frac *= 10;
  const int64_t v = static_cast<int64_t>(whole * 1000000000ULL + frac);
  *t_ns = neg ? -v : v;
  return true;
}

TumTrajectory ReadTumTrajectory(const std::string& path) {
  const std::string text = ReadTextFile(path);
  TumTrajectory out;
  size_t pos = 0;
  int line_no = 0;
  std::vector<std::string> tok;
  while (pos < text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    const std::string line(Trim(std::string_view(text).substr(pos, end - pos)));
    pos = end + 1;
    ++line_no;
    if (line.empty()) continue;
    if (line[0] == '#') {
      if (!out.origin) out.origin = ParseOrigin(line);
      continue;
    }
    tok.clear();
    std::istringstream ss(line);
    for (std::string t; ss >> t;) tok.push_back(t);
    if (tok.size() != 8) {
      throw InputError(path, line_no,
                       "expected 8 fields 't tx ty tz qx qy qz qw', got " + std::to_string(tok.size()));
    }
    TumPose p;
    if (!ParseSecondsToNs(tok[0], &p.t_ns)) throw InputError(path, line_no, "bad timestamp '" + tok[0] + "'");
    double v[7];
    for (int k = 0; k < 7; ++k) {
      if (!ParseDouble(tok[k + 1], &v[k]) || !std::isfinite(v[k])) {
        throw InputError(path, line_no, "bad number '" + tok[k + 1] + "' in field " + std::to_string(k + 2));
      }
    }
    const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    if (std::abs(q.norm() - 1.0) > 1e-5) {
      throw InputError(path, line_no,
                       "quaternion (qx qy qz qw) is not unit (norm " + std::to_string(q.norm()) + ")");
    }
    if (!out.poses.empty() && p.t_ns <= out.poses.back().t_ns) {
      throw InputError(path, line_no, "timestamp " + tok[0] + " does not increase");
    }
    p.world_from_x = Rigid3d(q, Eigen::Vector3d(v[0], v[1], v[2]));
    out.poses.push_back(p);
  }
  if (out.poses.empty()) throw InputError(path, 0, "no pose in the file");
  return out;
}

void WriteTumTrajectory(const std::string& path, const TumTrajectory& trajectory,
                        const std::string& comment) {
  std::string s;
  char line[512];
  if (!comment.empty()) s += "# " + comment + "\n";
  if (trajectory.origin) {
    std::snprintf(line, sizeof(line),
                  "# camera-to-world (world_from_cam); world = ENU at lat %.9f deg, lon %.9f deg, h %.4f m "
                  "(WGS84 ellipsoidal)\n",
                  trajectory.origin->lat_deg, trajectory.origin->lon_deg, trajectory.origin->height_m);
    s += line;
  }
  s += "# t_seconds tx ty tz qx qy qz qw\n";
  for (const TumPose& p : trajectory.poses) {
    Eigen::Quaterniond q = p.world_from_x.rotation.normalized();
    if (q.w() < 0) q.coeffs() = -q.coeffs();
    const Eigen::Vector3d& t = p.world_from_x.translation;
    std::snprintf(line, sizeof(line), "%s %.6f %.6f %.6f %.9f %.9f %.9f %.9f\n",
                  FormatSeconds(p.t_ns).c_str(), t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w());
    s += line;
  }
  WriteTextFileAtomically(path, s);
}

std::vector<Rigid3d> PosesAtTimes(const TumTrajectory& trajectory, const std::vector<int64_t>& t_ns,
                                  int64_t tolerance_ns, bool interpolate, int64_t max_gap_ns) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<TumPose>& p = trajectory.poses;
  std::vector<Rigid3d> out;
  out.reserve(t_ns.size());
  for (int64_t t : t_ns) {
    Rigid3d pose;
    pose.translation = Eigen::Vector3d::Constant(nan);
    auto it = std::lower_bound(p.begin(), p.end(), t, [](const TumPose& a, int64_t v) { return a.t_ns < v; });
    const TumPose* nearest = nullptr;
    int64_t best = std::numeric_limits<int64_t>::max();
    for (auto jt : {it, it == p.begin() ? p.end() : it - 1}) {
      if (jt == p.end()) continue;
      const int64_t d = std::abs(jt->t_ns - t);
      if (d < best) {
        best = d;
        nearest = &*jt;
      }
    }
    if (nearest && best <= tolerance_ns) {
      pose = nearest->world_from_x;
    } else if (interpolate && it != p.begin() && it != p.end() && it->t_ns - (it - 1)->t_ns <= max_gap_ns) {
      const double alpha =
          static_cast<double>(t - (it - 1)->t_ns) / static_cast<double>(it->t_ns - (it - 1)->t_ns);
      pose = Interpolate((it - 1)->world_from_x, it->world_from_x, alpha);
    }
    out.push_back(pose);
  }
  return out;
}

}  // namespace ortho
}  // namespace orthofuse
