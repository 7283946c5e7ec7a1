#include "orthofuse/fusion/priors.h"

#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "orthofuse/fusion/ekf.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/file.h"
#include "orthofuse/util/text.h"

namespace orthofuse {
namespace fusion {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

// Parses "[-]S[.F]" seconds into exact nanoseconds (at most 9 fraction digits).
bool ParseSecondsExact(std::string_view s, int64_t* t_ns) {
  s = Trim(s);
  bool negative = false;
  if (!s.empty() && (s[0] == '-' || s[0] == '+')) {
    negative = s[0] == '-';
    s.remove_prefix(1);
  }
  const size_t dot = s.find('.');
  const std::string_view whole = s.substr(0, dot);
  const std::string_view frac = dot == std::string_view::npos ? std::string_view() : s.substr(dot + 1);
  if (whole.empty() || frac.size() > 9 || whole.size() > 10) return false;
  int64_t sec = 0, ns = 0;
  for (char c : whole) {
    if (c < '0' || c > '9') return false;
    sec = sec * 10 + (c - '0');
  }
  for (size_t i = 0; i < 9; ++i) {
    const char c = i < frac.size() ? frac[i] : '0';
    if (c < '0' || c > '9') return false;
    ns = ns * 10 + (c - '0');
  }
  *t_ns = (negative ? -1 : 1) * (sec * 1000000000LL + ns);
  return true;
}

}  // namespace

std::string FormatSecondsExact(int64_t t_ns) {
  const bool negative = t_ns < 0;
  // Magnitude as unsigned so that INT64_MIN is safe.
  const uint64_t mag = negative ? static_cast<uint64_t>(-(t_ns + 1)) + 1 : static_cast<uint64_t>(t_ns);
  const uint64_t sec = mag / 1000000000ULL;
  const uint64_t ns = mag % 1000000000ULL;
  char buf[48];
  std::snprintf(buf, sizeof(buf), "%s%" PRIu64 ".%09" PRIu64, negative ? "-" : "", sec, ns);
  return buf;
}

PoseWithCovariance SensorPose(const FusedTrajectory& trajectory, int64_t t_ns,
                              const Rigid3d& body_from_sensor) {
  const PoseWithCovariance body = trajectory.BodyAt(t_ns);
  PoseWithCovariance out;
  out.t_ns = t_ns;
  out.world_from_x = body.world_from_x * body_from_sensor;
  const Eigen::Vector3d lever_in_world = body.world_from_x.rotation * body_from_sensor.translation;
  out.velocity_in_world =
      body.velocity_in_world + trajectory.AngularVelocityInWorld(t_ns).cross(lever_in_world);
  Eigen::Matrix<double, 6, 6> j = Eigen::Matrix<double, 6, 6>::Identity();
  j.block<3, 3>(3, 0) = -Skew(lever_in_world);
  out.covariance = j * body.covariance * j.transpose();
  return out;
}

std::vector<PoseWithCovariance> CameraPriors(const Flight& flight, const FusedTrajectory& trajectory) {
  std::vector<PoseWithCovariance> out;
  out.reserve(flight.cam.frames.size());
  for (const CameraFrame& f : flight.cam.frames) {
    out.push_back(SensorPose(trajectory, f.t_ns, flight.cam.body_from_cam));
  }
  return out;
}

std::vector<PoseWithCovariance> RadarPriors(const Flight& flight, const FusedTrajectory& trajectory) {
  std::vector<PoseWithCovariance> out;
  if (!flight.radar) return out;
  out.reserve(flight.radar->scans.size());
  for (const RadarScan& s : flight.radar->scans) {
    out.push_back(SensorPose(trajectory, s.t_ns, flight.radar->body_from_radar));
  }
  return out;
}

void WriteCameraPriors(const Flight& flight, const LocalFrame& frame,
                       const std::vector<PoseWithCovariance>& cams, const std::string& out_dir) {
  if (cams.size() != flight.cam.frames.size()) {
    throw std::invalid_argument("WriteCameraPriors: " + std::to_string(cams.size()) + " poses for " +
                                std::to_string(flight.cam.frames.size()) + " frames");
  }
  MakeDirectories(out_dir);
  const GeodeticPoint& o = frame.origin();
  char line[512];
  std::string tum;
  tum.reserve(96 * cams.size() + 512);
  std::snprintf(line, sizeof(line),
                "# orthofuse prior camera trajectory of flight '%s' (GNSS/IMU EKF)\n"
                "# camera-to-world (world_from_cam); world = ENU at lat %.9f deg, lon %.9f deg, h %.4f m "
                "(WGS84 ellipsoidal)\n"
                "# t_seconds tx ty tz qx qy qz qw\n",
                flight.name.c_str(), o.lat_deg, o.lon_deg, o.height_m);
  tum += line;
  std::string csv =
      "#frame,timestamp [ns],filename,sigma_e [m],sigma_n [m],sigma_u [m],sigma_rot_e [deg],sigma_rot_n "
      "[deg],"
      "sigma_rot_u [deg]\n";
  csv.reserve(csv.size() + 128 * cams.size());
  for (size_t i = 0; i < cams.size(); ++i) {
    const PoseWithCovariance& c = cams[i];
    Eigen::Quaterniond q = c.world_from_x.rotation.normalized();
    if (q.w() < 0) q.coeffs() = -q.coeffs();
    const Eigen::Vector3d& t = c.world_from_x.translation;
    std::snprintf(line, sizeof(line), "%s %.6f %.6f %.6f %.9f %.9f %.9f %.9f\n",
                  FormatSecondsExact(c.t_ns).c_str(), t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w());
    tum += line;
    const Eigen::Matrix<double, 6, 1> d = c.covariance.diagonal().cwiseMax(0.0).cwiseSqrt();
    std::snprintf(line, sizeof(line), "%zu,%" PRId64 ",%s,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f\n", i, c.t_ns,
                  flight.cam.frames[i].filename.c_str(), d(3), d(4), d(5), d(0) * kRadToDeg, d(1) * kRadToDeg,
                  d(2) * kRadToDeg);
    csv += line;
  }
  WriteTextFileAtomically(out_dir + "/" + kPriorTrajectoryFile, tum);
  WriteTextFileAtomically(out_dir + "/" + kPriorSigmasFile, csv);
}

std::vector<PoseWithCovariance> ReadCameraPriors(const std::string& out_dir) {
  const std::string tum_path = out_dir + "/" + kPriorTrajectoryFile;
  const std::string csv_path = out_dir + "/" + kPriorSigmasFile;
  std::vector<PoseWithCovariance> out;
  {
    const std::string text = ReadTextFile(tum_path);
    size_t pos = 0;
    int line_no = 0;
    std::vector<std::string_view> tok;
    while (pos < text.size()) {
      size_t end = text.find('\n', pos);
      if (end == std::string::npos) end = text.size();
      const std::string_view line = Trim(std::string_view(text).substr(pos, end - pos));
      pos = end + 1;
      ++line_no;
      if (line.empty() || line[0] == '#') continue;
      tok.clear();
      size_t i = 0;
      while (i < line.size()) {
        while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
        size_t j = i;
        while (j < line.size() && line[j] != ' ' && line[j] != '\t') ++j;
        if (j > i) tok.push_back(line.substr(i, j - i));
        i = j;
      }
      if (tok.size() != 8) {
        throw InputError(tum_path, line_no,
                         "expected 8 fields 't tx ty tz qx qy qz qw', got " + std::to_string(tok.size()));
      }
      PoseWithCovariance p;
      if (!ParseSecondsExact(tok[0], &p.t_ns))
        throw InputError(tum_path, line_no, "bad timestamp '" + std::string(tok[0]) + "'");
      double v[7];
      for (int k = 0; k < 7; ++k) {
        if (!ParseDouble(tok[k + 1], &v[k]) || !std::isfinite(v[k])) {
          throw InputError(tum_path, line_no, "bad number '" + std::string(tok[k + 1]) + "'");
        }
      }
      const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
      if (std::abs(q.norm() - 1.0) > 1e-6) throw InputError(tum_path, line_no, "quaternion is not unit");
      p.world_from_x = Rigid3d(q, Eigen::Vector3d(v[0], v[1], v[2]));
      p.covariance.setZero();
      out.push_back(p);
    }
  }
  CsvFile csv = CsvFile::Open(csv_path);
  size_t row = 0;
  while (csv.Next()) {
    csv.ExpectFields(9);
    if (row >= out.size()) csv.Fail("more rows than " + tum_path + " has poses");
    if (csv.Int64(0) != static_cast<int64_t>(row))
      csv.Fail("frame index " + std::to_string(row) + " expected");
    if (csv.Int64(1) != out[row].t_ns) csv.Fail("timestamp differs from " + tum_path);
    for (int k = 0; k < 6; ++k) {
      const double s = csv.Double(3 + k);
      if (s < 0) csv.Fail("negative sigma");
      // Columns: position e, n, u then rotation e, n, u (deg).
      const int idx = k < 3 ? 3 + k : k - 3;
      const double sr = k < 3 ? s : s / kRadToDeg;
      out[row].covariance(idx, idx) = sr * sr;
    }
    ++row;
  }
  if (row != out.size()) {
    throw InputError(
        csv_path, 0,
        std::to_string(row) + " rows for " + std::to_string(out.size()) + " poses in " + tum_path);
  }
  return out;
}

}  // namespace fusion
}  // namespace orthofuse
