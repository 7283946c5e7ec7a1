#include "orthofuse/photo/photo_survey.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <map>
#include <sstream>
#include <tuple>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace photo {
namespace {

namespace fs = std::filesystem;

constexpr double kDegToRad = M_PI / 180.0;

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string Fixed(double v, int digits) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(digits);
  os << v;
  return os.str();
}

// ENU from NED (both right-handed; the matrix is its own inverse).
Eigen::Matrix3d EnuFromNed() {
  Eigen::Matrix3d m;
  m << 0, 1, 0, 1, 0, 0, 0, 0, -1;
  return m;
}

// Aerospace Z-Y-X: NED_from_body = Rz(yaw) Ry(pitch) Rx(roll).
Eigen::Matrix3d NedFromBody(double yaw_deg, double pitch_deg, double roll_deg) {
  return (Eigen::AngleAxisd(yaw_deg * kDegToRad, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(pitch_deg * kDegToRad, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll_deg * kDegToRad, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

double Median(std::vector<double> v) {
  if (v.empty()) return NAN;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  double m = v[mid];
  if (v.size() % 2 == 0) m = 0.5 * (m + *std::max_element(v.begin(), v.begin() + mid));
  return m;
}

struct SensorEntry {
  const char* model;
  double width_mm;
};

// Published sensor widths (manufacturer specifications: 1/2.3" = 6.17 mm,
// 1/2" = 6.4 mm, 1" = 13.2 mm, 4/3" = 17.3 mm, APS-C 23.5 mm, full frame
// 35.9 mm). Matched on the EXIF Model string.
constexpr SensorEntry kSensors[] = {
    {"FC300S", 6.17},     // Phantom 3 Professional / Advanced
    {"FC300X", 6.17},     // Phantom 3 Professional (4K)
    {"FC300C", 6.17},     // Phantom 3 Standard
    {"FC330", 6.17},      // Phantom 4
    {"FC6310", 13.2},     // Phantom 4 Pro
    {"FC6310S", 13.2},    // Phantom 4 Pro V2
    {"FC6310R", 13.2},    // Phantom 4 RTK
    {"FC220", 6.17},      // Mavic Pro
    {"FC2103", 6.17},     // Mavic Air
    {"FC3170", 6.4},      // Mavic Air 2
    {"FC3411", 13.2},     // Air 2S
    {"L1D-20c", 13.2},    // Mavic 2 Pro (Hasselblad)
    {"FC7203", 6.17},     // Mavic Mini
    {"FC6520", 17.3},     // Zenmuse X5S
    {"FC6540", 23.5},     // Zenmuse X7
    {"ZenmuseP1", 35.9},  // Zenmuse P1
    {"M3E", 17.3},        // Mavic 3 Enterprise
    {"Canon PowerShot ELPH 300 HS", 6.17},
    {"Canon PowerShot S100", 7.44},
    {"Canon PowerShot S110", 7.44},
};

const char* VendorName(PhotoVendor v) {
  switch (v) {
    case PhotoVendor::kDji:
      return "DJI";
    case PhotoVendor::kSenseFly:
      return "senseFly";
    default:
      return "generic";
  }
}

}  // namespace

std::string PhotoSurveyOptions::Validate() const {
  auto positive = [](double v) { return std::isfinite(v) && v > 0; };
  if (!positive(gps_sigma_horizontal_m)) return "gps_sigma_horizontal_m must be > 0";
  if (!positive(gps_sigma_vertical_m)) return "gps_sigma_vertical_m must be > 0";
  if (!positive(rtk_fixed_min_sigma_m)) return "rtk_fixed_min_sigma_m must be > 0";
  if (!positive(rtk_float_min_sigma_m)) return "rtk_float_min_sigma_m must be > 0";
  if (!positive(gimbal_tilt_sigma_deg)) return "gimbal_tilt_sigma_deg must be > 0";
  if (!positive(gimbal_yaw_sigma_deg)) return "gimbal_yaw_sigma_deg must be > 0";
  if (!positive(airframe_tilt_sigma_deg)) return "airframe_tilt_sigma_deg must be > 0";
  if (!positive(airframe_yaw_sigma_deg)) return "airframe_yaw_sigma_deg must be > 0";
  if (!positive(no_attitude_tilt_sigma_deg)) return "no_attitude_tilt_sigma_deg must be > 0";
  if (!positive(no_attitude_yaw_sigma_deg)) return "no_attitude_yaw_sigma_deg must be > 0";
  if (max_extraction_width_px < 320) return "max_extraction_width_px must be >= 320";
  if (!positive(assumed_height_above_ground_m)) return "assumed_height_above_ground_m must be > 0";
  if (min_photos < 2) return "min_photos must be >= 2";
  const std::string half_turn_problem = half_turn.Validate();
  if (!half_turn_problem.empty()) return "half_turn." + half_turn_problem;
  return "";
}

bool IsImageFileName(const std::string& path) {
  const std::string ext = Lower(fs::path(path).extension().string());
  return ext == ".jpg" || ext == ".jpeg" || ext == ".tif" || ext == ".tiff" || ext == ".png";
}

bool IsPhotoFolder(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec) || fs::exists(fs::path(dir) / "cam0", ec)) return false;
  for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) {
    if (e.is_regular_file(ec) && IsImageFileName(e.path().string())) return true;
  }
  return false;
}

Eigen::Quaterniond WorldFromCamDjiGimbal(double yaw_deg, double pitch_deg, double roll_deg) {
  // Camera axes in the gimbal frame: x (image right) = gimbal y, y (image
  // down) = gimbal z, z (optical axis) = gimbal x.
  Eigen::Matrix3d gimbal_from_cam;
  gimbal_from_cam << 0, 0, 1, 1, 0, 0, 0, 1, 0;
  return Eigen::Quaterniond(EnuFromNed() * NedFromBody(yaw_deg, pitch_deg, roll_deg) * gimbal_from_cam)
      .normalized();
}

Eigen::Quaterniond WorldFromCamAirframe(double heading_deg, double pitch_deg, double roll_deg) {
  // Camera axes in the body frame: x (image right) = body y (right wing),
  // y (image down) = -body x (tail), z (optical axis) = body z (down).
  Eigen::Matrix3d body_from_cam;
  body_from_cam << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  return Eigen::Quaterniond(EnuFromNed() * NedFromBody(heading_deg, pitch_deg, roll_deg) * body_from_cam)
      .normalized();
}

bool SensorWidthMm(const std::string& model, double* width_mm) {
  for (const SensorEntry& e : kSensors) {
    if (model == e.model) {
      *width_mm = e.width_mm;
      return true;
    }
  }
  return false;
}

Eigen::Vector2d FoldK3(double k1, double k2, double k3, double max_radius, double* max_error) {
  // Minimise sum_r (r (a r^2 + b r^4) - r (k1 r^2 + k2 r^4 + k3 r^6))^2 over
  // uniform samples of [0, max_radius]: normal equations in (a, b).
  constexpr int kSamples = 200;
  Eigen::Matrix2d ata = Eigen::Matrix2d::Zero();
  Eigen::Vector2d atb = Eigen::Vector2d::Zero();
  for (int i = 1; i <= kSamples; ++i) {
    const double r = max_radius * i / kSamples;
    const double r2 = r * r;
    const Eigen::Vector2d row(r * r2, r * r2 * r2);
    const double target = r * (k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2);
    ata += row * row.transpose();
    atb += row * target;
  }
  Eigen::Vector2d ab(k1, k2);
  if (max_radius > 0 && std::abs(ata.determinant()) > 1e-300) ab = ata.ldlt().solve(atb);
  if (max_error) {
    *max_error = 0;
    for (int i = 1; i <= kSamples; ++i) {
      const double r = max_radius * i / kSamples;
      const double r2 = r * r;
      const double e = r * ((ab[0] - k1) * r2 + (ab[1] - k2) * r2 * r2 - k3 * r2 * r2 * r2);
      *max_error = std::max(*max_error, std::abs(e));
    }
  }
  return ab;
}

CameraModel IntrinsicsFromMetadata(const PhotoMetadata& m, std::string* source) {
  CameraModel cam;
  cam.width = m.width;
  cam.height = m.height;
  cam.cx = (m.width - 1) * 0.5;
  cam.cy = (m.height - 1) * 0.5;
  std::string src;
  const bool have_cal_centre = std::isfinite(m.calibrated_cx_px) && std::isfinite(m.calibrated_cy_px) &&
                               m.calibrated_cx_px > 0 && m.calibrated_cy_px > 0 &&
                               m.calibrated_cx_px < m.width && m.calibrated_cy_px < m.height;
  if (m.dewarp.valid && m.dewarp_flag != 1) {
    const DjiDewarp& d = m.dewarp;
    cam.fx = d.fx;
    cam.fy = d.fy;
    const double cx0 = have_cal_centre ? m.calibrated_cx_px : m.width * 0.5;
    const double cy0 = have_cal_centre ? m.calibrated_cy_px : m.height * 0.5;
    cam.cx = cx0 + d.cx_offset;
    cam.cy = cy0 + d.cy_offset;
    // Normalized radius of the farthest image corner.
    const double dx = std::max(cam.cx, m.width - cam.cx), dy = std::max(cam.cy, m.height - cam.cy);
    const double r_max = std::hypot(dx / cam.fx, dy / cam.fy);
    double fold_error = 0;
    const Eigen::Vector2d k = FoldK3(d.k1, d.k2, d.k3, r_max, &fold_error);
    cam.k1 = k[0];
    cam.k2 = k[1];
    cam.p1 = d.p1;
    cam.p2 = d.p2;
    src = "DJI DewarpData (" + d.calibration_date + "): fx " + Fixed(d.fx, 1) + " px, k3 " + Fixed(d.k3, 4) +
          " folded into k1, k2 (max " + Fixed(fold_error * cam.fx, 2) + " px off at the corners)";
  } else if (std::isfinite(m.calibrated_focal_px) && m.calibrated_focal_px > 0) {
    cam.fx = cam.fy = m.calibrated_focal_px;
    if (have_cal_centre) {
      cam.cx = m.calibrated_cx_px;
      cam.cy = m.calibrated_cy_px;
    }
    src = "DJI CalibratedFocalLength " + Fixed(m.calibrated_focal_px, 1) + " px";
    if (m.dewarp_flag == 1) src += " (DewarpFlag 1: pixels already undistorted)";
  } else {
    double sensor_width_mm = NAN;
    std::string width_source;
    if (m.focal_plane_px_per_mm > 0) {
      // FocalPlaneXResolution refers to the sensor readout (PixelXDimension);
      // a photo resized afterwards keeps it.
      const int readout = m.exif_pixel_x_dimension > 0 ? m.exif_pixel_x_dimension : m.width;
      sensor_width_mm = readout / m.focal_plane_px_per_mm;
      width_source = "FocalPlaneXResolution";
    } else if (SensorWidthMm(m.model, &sensor_width_mm)) {
      width_source = "sensor table (" + m.model + ")";
    }
    if (std::isfinite(m.focal_length_mm) && sensor_width_mm > 0) {
      cam.fx = cam.fy = m.focal_length_mm * m.width / sensor_width_mm;
      src = "EXIF FocalLength " + Fixed(m.focal_length_mm, 2) + " mm, sensor width " +
            Fixed(sensor_width_mm, 2) + " mm from " + width_source + ": f " + Fixed(cam.fx, 1) + " px";
    } else if (std::isfinite(m.focal_length_35mm)) {
      // 35 mm equivalent: the same diagonal field of view as on a 36 x 24 mm frame.
      cam.fx = cam.fy = m.focal_length_35mm * std::hypot(m.width, m.height) / std::hypot(36.0, 24.0);
      src = "EXIF FocalLengthIn35mmFilm " + Fixed(m.focal_length_35mm, 1) + " mm (approximate): f " +
            Fixed(cam.fx, 1) + " px";
    } else {
      cam.fx = cam.fy = 0.5 * m.width / std::tan(30.0 * kDegToRad);
      src = "no focal length in the metadata: assumed a 60 deg horizontal field of view, f " +
            Fixed(cam.fx, 1) + " px";
    }
  }
  if (source) *source = src;
  return cam;
}

pipeline::Survey LoadPhotoSurvey(const std::string& photo_dir, const PhotoSurveyOptions& options) {
  const std::string problem = options.Validate();
  if (!problem.empty()) throw OptionsError("PhotoSurveyOptions: " + problem);
  std::error_code ec;
  const fs::path dir = fs::absolute(fs::path(photo_dir), ec).lexically_normal();
  if (!fs::is_directory(dir, ec)) throw InputError(photo_dir, 0, "not a directory");
  std::vector<std::string> warnings;

  // 1. Image files, metadata.
  std::vector<std::string> files;
  fs::directory_iterator it(dir, ec);
  if (ec) throw InputError(dir.string(), 0, "cannot list the folder: " + ec.message());
  for (const fs::directory_entry& e : it) {
    const std::string name = e.path().filename().string();
    if (!name.empty() && name[0] == '.') continue;
    if (e.is_regular_file(ec) && IsImageFileName(name)) files.push_back(name);
  }
  std::sort(files.begin(), files.end());
  std::vector<PhotoMetadata> metas;
  size_t num_unreadable = 0, num_no_gps = 0;
  for (const std::string& name : files) {
    const std::string path = (dir / name).string();
    PhotoMetadata m;
    try {
      m = ReadPhotoMetadata(path);
    } catch (const InputError& e) {
      warnings.push_back(std::string(e.what()) + "; photo dropped");
      ++num_unreadable;
      continue;
    }
    for (const std::string& w : m.warnings) warnings.push_back(name + ": " + w);
    if (!m.has_gps) {
      warnings.push_back(name + ": no usable GPS position in EXIF; photo dropped");
      ++num_no_gps;
      continue;
    }
    metas.push_back(std::move(m));
  }

  // 2. One camera: the most common (model, width, height).
  std::map<std::tuple<std::string, int, int>, size_t> cams;
  for (const PhotoMetadata& m : metas) ++cams[{m.model, m.width, m.height}];
  size_t num_other_camera = 0;
  if (cams.size() > 1) {
    const auto best = std::max_element(cams.begin(), cams.end(), [](const auto& a, const auto& b) {
                        return a.second < b.second;
                      })->first;
    std::vector<PhotoMetadata> kept;
    for (PhotoMetadata& m : metas) {
      if (std::make_tuple(m.model, m.width, m.height) == best) {
        kept.push_back(std::move(m));
      } else {
        warnings.push_back(m.filename + ": camera '" + m.model + "' " + std::to_string(m.width) + "x" +
                           std::to_string(m.height) + " differs from the survey's ('" + std::get<0>(best) +
                           "' " + std::to_string(std::get<1>(best)) + "x" +
                           std::to_string(std::get<2>(best)) + "); photo dropped");
        ++num_other_camera;
      }
    }
    metas = std::move(kept);
  }
  if (static_cast<int>(metas.size()) < options.min_photos) {
    throw InputError(dir.string(), 0,
                     std::to_string(metas.size()) + " usable photos, need at least " +
                         std::to_string(options.min_photos) + " (" + std::to_string(files.size()) +
                         " image files: " + std::to_string(num_unreadable) + " unreadable, " +
                         std::to_string(num_no_gps) + " without GPS, " + std::to_string(num_other_camera) +
                         " of another camera)");
  }

  // 3. Order and times.
  const bool all_timed = std::all_of(metas.begin(), metas.end(),
                                     [](const PhotoMetadata& m) { return std::isfinite(m.capture_time_s); });
  if (all_timed) {
    std::stable_sort(metas.begin(), metas.end(), [](const PhotoMetadata& a, const PhotoMetadata& b) {
      return a.capture_time_s != b.capture_time_s ? a.capture_time_s < b.capture_time_s
                                                  : a.filename < b.filename;
    });
  } else {
    warnings.push_back(
        "not every photo has an EXIF DateTimeOriginal: photos ordered by file name, 1 s apart");
  }
  const size_t n = metas.size();
  std::vector<int64_t> t_ns(n);
  size_t num_bumped = 0;
  for (size_t i = 0; i < n; ++i) {
    t_ns[i] = all_timed ? static_cast<int64_t>(std::llround(metas[i].capture_time_s * 1e3)) * 1000000
                        : static_cast<int64_t>(i) * 1000000000;
    if (i > 0 && t_ns[i] <= t_ns[i - 1]) {
      t_ns[i] = t_ns[i - 1] + 1000000;  // same EXIF second: 1 ms later, keeping the order
      ++num_bumped;
    }
  }
  if (num_bumped > 0) {
    warnings.push_back(std::to_string(num_bumped) +
                       " photos share their EXIF time with the previous one: spaced 1 ms apart");
  }

  // 4. Positions in the world frame (ENU at the first photo).
  const PhotoMetadata& first = metas.front();
  const PhotoVendor vendor = first.vendor;
  size_t num_height_missing = 0;
  std::vector<GeodeticPoint> geo(n);
  for (size_t i = 0; i < n; ++i) {
    const PhotoMetadata& m = metas[i];
    double h = m.sensefly_altitude_wgs84_m;
    if (!std::isfinite(h)) h = m.gps_altitude_m;
    if (!std::isfinite(h)) h = m.absolute_altitude_m;
    if (!std::isfinite(h)) {
      h = 0;
      ++num_height_missing;
    }
    geo[i] = {m.latitude_deg, m.longitude_deg, h};
  }
  if (num_height_missing > 0) {
    warnings.push_back(
        std::to_string(num_height_missing) +
        " photos have no GPS altitude: height 0 used (their vertical sigma is widened to 100 m)");
  }
  if (std::isnan(first.sensefly_altitude_wgs84_m)) {
    warnings.push_back(
        "GPS heights are above mean sea level and no geoid model is installed: used as ellipsoidal heights "
        "(absolute heights, e.g. dtm.tif, are off by the geoid undulation; positions are unaffected)");
  }
  const LocalFrame frame(geo.front());
  std::vector<Eigen::Vector3d> p_world(n);
  for (size_t i = 0; i < n; ++i) p_world[i] = frame.ToEnu(geo[i]);

  // 5. Camera.
  std::string intrinsics_source;
  const CameraModel camera = IntrinsicsFromMetadata(first, &intrinsics_source);
  warnings.push_back("intrinsics from " + intrinsics_source + "; self-calibration " +
                     (options.self_calibrate ? "on" : "off"));
  const std::string cam_problem = camera.Validate();
  if (!cam_problem.empty())
    throw InputError(first.path, 0, "camera intrinsics from the metadata: " + cam_problem);
  if (first.orientation != 1) {
    warnings.push_back(first.filename + ": EXIF Orientation " + std::to_string(first.orientation) +
                       ": pixels are used as stored (not rotated)");
  }

  // 6. GNSS samples, attitude, priors.
  Flight flight;
  flight.name = dir.filename().string();
  flight.root = dir.string();
  flight.origin_hint = geo.front();
  flight.notes = std::string(VendorName(vendor)) + " photo folder, camera " + first.make + " " + first.model;
  flight.cam.model = camera;
  flight.cam.data_dir = dir.string();
  std::vector<double> dts;
  for (size_t i = 1; i < n; ++i) dts.push_back((t_ns[i] - t_ns[i - 1]) * 1e-9);
  const double median_dt_s = Median(dts);
  flight.cam.rate_hz = median_dt_s > 0 ? 1.0 / median_dt_s : 0.0;
  flight.gnss.rate_hz = flight.cam.rate_hz;

  std::vector<fusion::PoseWithCovariance> priors(n);
  std::vector<double> ground_z;
  size_t num_rtk = 0, num_no_attitude = 0, num_makernote = 0;
  for (size_t i = 0; i < n; ++i) {
    const PhotoMetadata& m = metas[i];
    flight.cam.frames.push_back({t_ns[i], m.filename});

    GnssSample g;
    g.t_ns = t_ns[i];
    g.position = geo[i];
    g.heading_deg = NAN;
    g.sigma_heading_deg = NAN;
    const bool rtk = (m.rtk_flag == 50 || m.rtk_flag == 34) && std::isfinite(m.rtk_std_lon_m) &&
                     std::isfinite(m.rtk_std_lat_m) && std::isfinite(m.rtk_std_hgt_m);
    if (rtk) {
      const double floor_m = m.rtk_flag == 50 ? options.rtk_fixed_min_sigma_m : options.rtk_float_min_sigma_m;
      g.sigma_enu_m = Eigen::Vector3d(m.rtk_std_lon_m, m.rtk_std_lat_m, m.rtk_std_hgt_m).cwiseMax(floor_m);
      g.fix = m.rtk_flag == 50 ? GnssFix::kRtkFixed : GnssFix::kRtkFloat;
      ++num_rtk;
    } else {
      g.sigma_enu_m = Eigen::Vector3d(options.gps_sigma_horizontal_m, options.gps_sigma_horizontal_m,
                                      options.gps_sigma_vertical_m);
      g.fix = GnssFix::kSingle;
    }
    if (!std::isfinite(m.sensefly_altitude_wgs84_m) && !std::isfinite(m.gps_altitude_m) &&
        !std::isfinite(m.absolute_altitude_m)) {
      g.sigma_enu_m.z() = 100.0;
    }
    flight.gnss.samples.push_back(g);

    // Attitude.
    Eigen::Quaterniond world_from_cam;
    double tilt_sigma_deg, yaw_sigma_deg;
    if (std::isfinite(m.gimbal_yaw_deg) && std::isfinite(m.gimbal_pitch_deg)) {
      world_from_cam = WorldFromCamDjiGimbal(m.gimbal_yaw_deg, m.gimbal_pitch_deg,
                                             std::isfinite(m.gimbal_roll_deg) ? m.gimbal_roll_deg : 0.0);
      tilt_sigma_deg = options.gimbal_tilt_sigma_deg;
      yaw_sigma_deg = options.gimbal_yaw_sigma_deg;
      if (std::isnan(m.relative_altitude_m) && m.has_makernote_attitude) ++num_makernote;
    } else if (std::isfinite(m.sensefly_heading_deg) && std::isfinite(m.sensefly_pitch_deg)) {
      world_from_cam = WorldFromCamAirframe(m.sensefly_heading_deg, m.sensefly_pitch_deg,
                                            std::isfinite(m.sensefly_roll_deg) ? m.sensefly_roll_deg : 0.0);
      tilt_sigma_deg = options.airframe_tilt_sigma_deg;
      yaw_sigma_deg = options.airframe_yaw_sigma_deg;
    } else {
      // Nadir, image top along the track (towards the next photo; the last
      // one: from the previous).
      Eigen::Vector3d d = Eigen::Vector3d::UnitY();
      if (i + 1 < n) {
        d = p_world[i + 1] - p_world[i];
      } else if (i > 0) {
        d = p_world[i] - p_world[i - 1];
      }
      const double heading_deg = std::atan2(d.x(), d.y()) / kDegToRad;  // clockwise from north
      world_from_cam = WorldFromCamDjiGimbal(heading_deg, -90.0, 0.0);
      tilt_sigma_deg = options.no_attitude_tilt_sigma_deg;
      yaw_sigma_deg = options.no_attitude_yaw_sigma_deg;
      ++num_no_attitude;
    }

    fusion::PoseWithCovariance& p = priors[i];
    p.t_ns = t_ns[i];
    p.world_from_x = Rigid3d(world_from_cam, p_world[i]);
    if (std::isfinite(m.speed_x_mps) && std::isfinite(m.speed_y_mps) && std::isfinite(m.speed_z_mps) &&
        (m.speed_x_mps != 0 || m.speed_y_mps != 0 || m.speed_z_mps != 0)) {
      p.velocity_in_world = Eigen::Vector3d(m.speed_y_mps, m.speed_x_mps, -m.speed_z_mps);  // NED -> ENU
    } else if (n >= 2) {
      const size_t a = i == 0 ? 0 : i - 1, b = i + 1 < n ? i + 1 : i;
      const double dt_s = (t_ns[b] - t_ns[a]) * 1e-9;
      if (dt_s > 0) p.velocity_in_world = (p_world[b] - p_world[a]) / dt_s;
    }
    p.covariance.setZero();
    const double tilt = tilt_sigma_deg * kDegToRad, yaw = yaw_sigma_deg * kDegToRad;
    p.covariance.diagonal() << tilt * tilt, tilt * tilt, yaw * yaw, g.sigma_enu_m.cwiseProduct(g.sigma_enu_m);

    // Ground below the camera.
    double agl = m.relative_altitude_m;
    if (!std::isfinite(agl)) agl = m.sensefly_height_agl_m;
    if (std::isfinite(agl) && agl > 0) ground_z.push_back(p_world[i].z() - agl);
  }
  if (num_no_attitude > 0) {
    warnings.push_back(
        std::to_string(num_no_attitude) +
        " photos have no camera attitude (no DJI gimbal / senseFly angles): assumed nadir, image top "
        "along the flight track");
  }
  if (num_makernote > 0) {
    warnings.push_back(std::to_string(num_makernote) + " photos: attitude from the DJI maker note (no XMP)");
  }
  warnings.push_back(std::to_string(n) + " photos (" + VendorName(vendor) + "); position priors: " +
                     std::to_string(num_rtk) + " RTK, " + std::to_string(n - num_rtk) + " plain GPS");

  // 7. Ground plane.
  double ground_height_m = Median(ground_z);
  double max_agl_m = options.assumed_height_above_ground_m;
  if (std::isfinite(ground_height_m)) {
    for (size_t i = 0; i < n; ++i) max_agl_m = std::max(max_agl_m, p_world[i].z() - ground_height_m);
    if (ground_z.size() < n) {
      warnings.push_back(std::to_string(n - ground_z.size()) +
                         " photos have no height above ground; the ground plane comes from the others");
    }
  } else {
    std::vector<double> z;
    for (const Eigen::Vector3d& p : p_world) z.push_back(p.z());
    ground_height_m = Median(z) - options.assumed_height_above_ground_m;
    warnings.push_back(
        "no photo gives its height above ground (DJI RelativeAltitude, senseFly Height): ground "
        "plane assumed " +
        Fixed(options.assumed_height_above_ground_m, 1) + " m below the median camera height");
  }
  terrain::Bounds2d bounds{p_world[0].x(), p_world[0].y(), p_world[0].x(), p_world[0].y()};
  for (const Eigen::Vector3d& p : p_world) {
    bounds.x_min_m = std::min(bounds.x_min_m, p.x());
    bounds.y_min_m = std::min(bounds.y_min_m, p.y());
    bounds.x_max_m = std::max(bounds.x_max_m, p.x());
    bounds.y_max_m = std::max(bounds.y_max_m, p.y());
  }
  // Footprints reach about AGL x tan(half field of view) beyond the cameras;
  // 2 x AGL covers fields of view up to 126 deg and tilts.
  const double margin_m = 2.0 * max_agl_m + 20.0;
  bounds.x_min_m -= margin_m;
  bounds.y_min_m -= margin_m;
  bounds.x_max_m += margin_m;
  bounds.y_max_m += margin_m;

  pipeline::Survey survey;
  survey.kind = "photos";
  survey.flight = std::move(flight);
  survey.frame = frame;
  survey.camera_priors = std::move(priors);
  survey.terrain = terrain::Terrain::Plane(ground_height_m, bounds);
  survey.terrain_source = pipeline::TerrainSource::kPlane;
  survey.ground_height_m = ground_height_m;
  survey.terrain_from_sfm = true;
  survey.self_calibrate = options.self_calibrate;
  survey.extraction_width_px = std::min(camera.width, options.max_extraction_width_px);
  survey.warnings = std::move(warnings);
  if (options.check_half_turns) {
    const HalfTurnCheckResult check = CheckHalfTurns(&survey, options.half_turn);
    survey.warnings.insert(survey.warnings.end(), check.warnings.begin(), check.warnings.end());
  }
  return survey;
}

}  // namespace photo
}  // namespace orthofuse
