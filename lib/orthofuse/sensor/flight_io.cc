#include "orthofuse/sensor/flight_io.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "orthofuse/sensor/image_header.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/file.h"
#include "orthofuse/util/text.h"
#include "orthofuse/util/yaml.h"

namespace orthofuse {
namespace fs = std::filesystem;
namespace {

// ---------------------------------------------------------------- helpers

std::string Join(const std::string& a, const std::string& b) { return (fs::path(a) / b).string(); }

void RequireDir(const std::string& dir) {
  if (!fs::is_directory(dir)) throw InputError(dir, 0, "missing folder");
}

void RequireFile(const std::string& path) {
  if (!fs::is_regular_file(path)) throw InputError(path, 0, "missing file");
}

// The header (first comment line) must name at least `n` columns.
void CheckHeader(const CsvFile& csv, size_t n, const char* expected) {
  if (csv.header().empty()) return;  // headerless files are accepted; rows are still checked
  if (csv.header().size() < n) {
    throw InputError(csv.path(), 0,
                     "missing column: the header names " + std::to_string(csv.header().size()) +
                         " columns, expected " + std::to_string(n) + " (" + expected + ")");
  }
}

Rigid3d ReadTbs(const YamlFile& y) {
  const Eigen::Matrix4d m = y.Matrix4("T_BS");
  Rigid3d t;
  if (!Rigid3dFromMatrix(m, &t, 1e-4)) {
    const YamlNode* n = y.root().Find("T_BS");
    y.Fail(n ? n->line : 0,
           "T_BS is not a rigid transform (rotation block must be orthonormal with det +1 and the "
           "last row 0 0 0 1)");
  }
  return t;
}

void CheckIncreasing(const CsvFile& csv, int64_t prev, int64_t t, bool allow_equal) {
  if (t < prev || (!allow_equal && t == prev)) {
    csv.Fail("non-monotonic timestamp " + std::to_string(t) + " after " + std::to_string(prev));
  }
}

// ------------------------------------------------------------ flight.yaml

void ReadFlightYaml(const std::string& dir, Flight* flight) {
  const std::string path = Join(dir, "flight.yaml");
  flight->name = fs::path(dir).filename().string();
  if (!fs::exists(path)) {
    flight->warnings.push_back("flight.yaml missing: name taken from the folder, origin from the first GNSS fix");
    return;
  }
  const YamlFile y = YamlFile::Load(path);
  flight->name = y.StringOr("name", flight->name);
  flight->notes = y.StringOr("notes", "");
  const YamlNode* o = y.root().Find("origin");
  if (o && o->kind != YamlNode::Kind::kNull) {
    GeodeticPoint g;
    if (o->kind == YamlNode::Kind::kMap) {
      const YamlNode* lat = o->Find("latitude");
      const YamlNode* lon = o->Find("longitude");
      const YamlNode* h = o->Find("height");
      if (!lat || !lon || !h) y.Fail(o->line, "origin needs latitude, longitude and height");
      g.lat_deg = y.NodeDouble(*lat, "origin.latitude");
      g.lon_deg = y.NodeDouble(*lon, "origin.longitude");
      g.height_m = y.NodeDouble(*h, "origin.height");
    } else {
      const std::vector<double> v = y.NodeDoubles(*o, "origin", 3);
      g = {v[0], v[1], v[2]};
    }
    if (std::abs(g.lat_deg) > 90 || std::abs(g.lon_deg) > 180) {
      y.Fail(o->line, "origin latitude/longitude out of range");
    }
    flight->origin_hint = g;
  }
}

// ------------------------------------------------------------------- cam0

void ReadCamera(const std::string& dir, const FlightReadOptions& options, CameraSensor* cam) {
  const std::string sdir = Join(dir, "cam0");
  RequireDir(sdir);
  const std::string ypath = Join(sdir, "sensor.yaml");
  RequireFile(ypath);
  const YamlFile y = YamlFile::Load(ypath);
  const std::string type = y.StringOr("sensor_type", "camera");
  if (type != "camera") y.Fail(y.root().Find("sensor_type")->line, "sensor_type must be 'camera', found '" + type + "'");
  const std::string model = y.StringOr("camera_model", "pinhole");
  if (model != "pinhole") {
    y.Fail(y.root().Find("camera_model")->line, "camera_model '" + model + "' is not supported (pinhole only)");
  }
  const std::vector<double> res = y.Doubles("resolution", 2);
  const std::vector<double> k = y.Doubles("intrinsics", 4);
  cam->model.width = static_cast<int>(res[0]);
  cam->model.height = static_cast<int>(res[1]);
  cam->model.fx = k[0];
  cam->model.fy = k[1];
  cam->model.cx = k[2];
  cam->model.cy = k[3];
  const std::string dmodel = y.StringOr("distortion_model", "radial-tangential");
  if (dmodel == "radial-tangential" || dmodel == "radtan") {
    const std::vector<double> d = y.Doubles("distortion_coefficients", 4);
    cam->model.k1 = d[0];
    cam->model.k2 = d[1];
    cam->model.p1 = d[2];
    cam->model.p2 = d[3];
  } else if (dmodel != "none") {
    y.Fail(y.root().Find("distortion_model")->line,
           "distortion_model '" + dmodel + "' is not supported (radial-tangential or none)");
  }
  const std::string why = cam->model.Validate();
  if (!why.empty()) y.Fail(y.root().Find("intrinsics")->line, why);
  if (res[0] != std::floor(res[0]) || res[1] != std::floor(res[1])) {
    y.Fail(y.root().Find("resolution")->line, "resolution must be whole pixels");
  }
  cam->rate_hz = y.DoubleOr("rate_hz", 0);
  cam->time_offset_ns = y.IntOr("time_offset_ns", 0);
  cam->body_from_cam = ReadTbs(y);
  cam->data_dir = Join(sdir, "data");
  const std::string mask = y.StringOr("mask", "");
  if (!mask.empty()) {
    cam->mask_path = Join(sdir, mask);
    const int line = y.root().Find("mask")->line;
    if (!fs::is_regular_file(cam->mask_path)) y.Fail(line, "mask image '" + cam->mask_path + "' is missing");
    const cv::Mat m = cv::imread(cam->mask_path, cv::IMREAD_GRAYSCALE);
    if (m.empty()) y.Fail(line, "mask image '" + cam->mask_path + "' is unreadable");
    if (m.cols != cam->model.width || m.rows != cam->model.height) {
      y.Fail(line, "mask image is " + std::to_string(m.cols) + "x" + std::to_string(m.rows) +
                       ", the camera resolution is " + std::to_string(cam->model.width) + "x" +
                       std::to_string(cam->model.height));
    }
  }

  const std::string cpath = Join(sdir, "data.csv");
  RequireFile(cpath);
  CsvFile csv = CsvFile::Open(cpath);
  int64_t prev = INT64_MIN;
  while (csv.Next()) {
    CheckHeader(csv, 2, "timestamp, filename");
    csv.ExpectFields(2);
    const int64_t t = csv.Int64(0);
    CheckIncreasing(csv, prev, t, false);
    prev = t;
    const std::string name(csv.Field(1));
    if (name.empty()) csv.Fail("empty filename");
    if (options.check_frames) {
      const std::string path = Join(cam->data_dir, name);
      if (!fs::is_regular_file(path)) csv.Fail("frame '" + name + "' is missing (" + path + ")");
      ImageHeader h;
      const std::string problem = ReadImageHeader(path, &h);
      if (!problem.empty()) csv.Fail("frame '" + name + "' is unreadable: " + problem);
      if (h.width != cam->model.width || h.height != cam->model.height) {
        csv.Fail("frame '" + name + "' is " + std::to_string(h.width) + "x" + std::to_string(h.height) +
                 ", sensor.yaml says " + std::to_string(cam->model.width) + "x" +
                 std::to_string(cam->model.height));
      }
    }
    cam->frames.push_back({t + cam->time_offset_ns, name});
  }
  if (cam->frames.empty()) throw InputError(cpath, 0, "no frames listed");
}

// ------------------------------------------------------------------- imu0

void ReadImu(const std::string& dir, ImuSensor* imu) {
  const std::string sdir = Join(dir, "imu0");
  RequireDir(sdir);
  const std::string ypath = Join(sdir, "sensor.yaml");
  RequireFile(ypath);
  const YamlFile y = YamlFile::Load(ypath);
  if (y.Has("T_BS")) {
    const Rigid3d t = ReadTbs(y);
    if (t.translation.norm() > 1e-6 || RotationDistanceRad(t.rotation, Eigen::Quaterniond::Identity()) > 1e-6) {
      y.Fail(y.root().Find("T_BS")->line, "imu0 T_BS must be the identity: the body frame is the IMU frame");
    }
  }
  imu->rate_hz = y.DoubleOr("rate_hz", 0);
  ImuNoise& n = imu->noise;
  n.gyro_noise_density = y.DoubleOr("gyroscope_noise_density", n.gyro_noise_density);
  n.gyro_random_walk = y.DoubleOr("gyroscope_random_walk", n.gyro_random_walk);
  n.accel_noise_density = y.DoubleOr("accelerometer_noise_density", n.accel_noise_density);
  n.accel_random_walk = y.DoubleOr("accelerometer_random_walk", n.accel_random_walk);
  for (const char* key : {"gyroscope_noise_density", "gyroscope_random_walk", "accelerometer_noise_density",
                          "accelerometer_random_walk"}) {
    if (y.Has(key) && y.Double(key) <= 0) y.Fail(y.root().Find(key)->line, std::string(key) + " must be positive");
  }

  const std::string cpath = Join(sdir, "data.csv");
  RequireFile(cpath);
  CsvFile csv = CsvFile::Open(cpath);
  int64_t prev = INT64_MIN;
  while (csv.Next()) {
    CheckHeader(csv, 7, "timestamp, w_x, w_y, w_z, a_x, a_y, a_z");
    csv.ExpectFields(7);
    ImuSample s;
    s.t_ns = csv.Int64(0);
    CheckIncreasing(csv, prev, s.t_ns, false);
    prev = s.t_ns;
    s.gyro_radps = {csv.Double(1), csv.Double(2), csv.Double(3)};
    s.accel_mps2 = {csv.Double(4), csv.Double(5), csv.Double(6)};
    imu->samples.push_back(s);
  }
  if (imu->samples.size() < 2) throw InputError(cpath, 0, "fewer than two IMU samples");
}

// ------------------------------------------------------------------ gnss0

void ReadGnss(const std::string& dir, GnssSensor* gnss) {
  const std::string sdir = Join(dir, "gnss0");
  RequireDir(sdir);
  const std::string ypath = Join(sdir, "sensor.yaml");
  RequireFile(ypath);
  const YamlFile y = YamlFile::Load(ypath);
  const char* lever_key = y.Has("lever_arm_m") ? "lever_arm_m" : "lever_arm";
  if (y.Has(lever_key)) {
    const std::vector<double> l = y.Doubles(lever_key, 3);
    gnss->lever_arm_m = {l[0], l[1], l[2]};
  }
  gnss->antenna_baseline_m = y.DoubleOr("antenna_baseline_m", 0);
  gnss->rate_hz = y.DoubleOr("rate_hz", 0);

  const std::string cpath = Join(sdir, "data.csv");
  RequireFile(cpath);
  CsvFile csv = CsvFile::Open(cpath);
  int64_t prev = INT64_MIN;
  while (csv.Next()) {
    CheckHeader(csv, 10, "timestamp, latitude, longitude, height, sigma_e, sigma_n, sigma_u, heading, "
                         "sigma_heading, fix");
    csv.ExpectFields(10);
    GnssSample s;
    s.t_ns = csv.Int64(0);
    CheckIncreasing(csv, prev, s.t_ns, false);
    prev = s.t_ns;
    const int64_t fix = csv.Int64(9);
    if (fix != 0 && fix != 1 && fix != 2 && fix != 4 && fix != 5) {
      csv.Fail("column 'fix': " + std::to_string(fix) + " is not a known fix code (0, 1, 2, 4, 5)");
    }
    s.fix = static_cast<GnssFix>(fix);
    if (s.has_position()) {
      s.position = {csv.Double(1), csv.Double(2), csv.Double(3)};
      if (std::abs(s.position.lat_deg) > 90) csv.Fail("latitude out of range [-90, 90]");
      if (std::abs(s.position.lon_deg) > 180) csv.Fail("longitude out of range [-180, 180]");
      s.sigma_enu_m = {csv.Double(4), csv.Double(5), csv.Double(6)};
      if ((s.sigma_enu_m.array() <= 0).any()) csv.Fail("position sigmas must be positive");
    } else {
      s.position = {NAN, NAN, NAN};
      s.sigma_enu_m.setConstant(NAN);
    }
    s.heading_deg = csv.DoubleOrNan(7);
    s.sigma_heading_deg = csv.DoubleOrNan(8);
    if (std::isfinite(s.heading_deg)) {
      if (!std::isfinite(s.sigma_heading_deg) || s.sigma_heading_deg <= 0) {
        csv.Fail("heading given without a positive sigma_heading");
      }
      if (s.heading_deg < -360 || s.heading_deg > 360) csv.Fail("heading out of range [-360, 360]");
    }
    gnss->samples.push_back(s);
  }
  if (gnss->samples.empty()) throw InputError(cpath, 0, "no GNSS rows");
  bool any = false;
  for (const GnssSample& s : gnss->samples) any |= s.has_position();
  if (!any) throw InputError(cpath, 0, "no GNSS row has a position fix (all rows have fix 0)");
}

// ----------------------------------------------------------------- radar0

void ReadRadar(const std::string& dir, RadarSensor* radar) {
  const std::string sdir = Join(dir, "radar0");
  const std::string ypath = Join(sdir, "sensor.yaml");
  RequireFile(ypath);
  const YamlFile y = YamlFile::Load(ypath);
  radar->body_from_radar = ReadTbs(y);
  radar->rate_hz = y.DoubleOr("rate_hz", 0);
  if (y.Has("fov_deg")) {
    const std::vector<double> f = y.Doubles("fov_deg", 2);
    if (f[0] <= 0 || f[0] > 180 || f[1] <= 0 || f[1] > 180) {
      y.Fail(y.root().Find("fov_deg")->line, "fov_deg must be two full angles in (0, 180]");
    }
    radar->fov_azimuth_deg = f[0];
    radar->fov_elevation_deg = f[1];
  }
  if (y.Has("range_limits_m")) {
    const std::vector<double> r = y.Doubles("range_limits_m", 2);
    if (r[0] < 0 || r[1] <= r[0]) y.Fail(y.root().Find("range_limits_m")->line, "range_limits_m must be [min, max] with 0 <= min < max");
    radar->min_range_m = r[0];
    radar->max_range_m = r[1];
  }

  const std::string cpath = Join(sdir, "data.csv");
  RequireFile(cpath);
  CsvFile csv = CsvFile::Open(cpath);
  int64_t prev = INT64_MIN;
  while (csv.Next()) {
    CheckHeader(csv, 6, "timestamp, x, y, z, doppler, snr");
    csv.ExpectFields(6);
    const int64_t t = csv.Int64(0);
    CheckIncreasing(csv, prev, t, true);
    if (t != prev) {
      if (!radar->scans.empty()) radar->scans.back().end = static_cast<uint32_t>(radar->points.size());
      radar->scans.push_back({t, static_cast<uint32_t>(radar->points.size()), 0});
    }
    prev = t;
    RadarPoint p;
    p.x = static_cast<float>(csv.Double(1));
    p.y = static_cast<float>(csv.Double(2));
    p.z = static_cast<float>(csv.Double(3));
    p.doppler_mps = static_cast<float>(csv.Double(4));
    p.snr_db = static_cast<float>(csv.Double(5));
    radar->points.push_back(p);
  }
  if (radar->scans.empty()) throw InputError(cpath, 0, "no radar rows");
  radar->scans.back().end = static_cast<uint32_t>(radar->points.size());
}

// A sensor must span the frames, within one sample period.
void CheckCoverage(const std::string& file, const char* sensor, int64_t first, int64_t last, double rate_hz,
                   const CameraSensor& cam) {
  const int64_t slack = rate_hz > 0 ? static_cast<int64_t>(1e9 / rate_hz) : 0;
  const int64_t f0 = cam.frames.front().t_ns, f1 = cam.frames.back().t_ns;
  auto secs = [](int64_t ns) { return std::to_string(ns * 1e-9); };
  if (first > f0 + slack || last < f1 - slack) {
    throw InputError(file, 0,
                     std::string(sensor) + " time span [" + secs(first) + ", " + secs(last) +
                         "] s does not cover the images [" + secs(f0) + ", " + secs(f1) + "] s");
  }
}

// ---------------------------------------------------------------- writing

class Out {
 public:
  Out& operator<<(const std::string& s) {
    s_ += s;
    return *this;
  }
  Out& operator<<(const char* s) {
    s_ += s;
    return *this;
  }
  Out& operator<<(char c) {
    s_ += c;
    return *this;
  }
  Out& operator<<(int64_t v) {
    char b[32];
    s_.append(b, std::to_chars(b, b + sizeof(b), v).ptr);
    return *this;
  }
  Out& operator<<(int v) { return *this << static_cast<int64_t>(v); }
  // Shortest round-trip representation; NaN as "nan".
  Out& operator<<(double v) {
    if (std::isnan(v)) {
      s_ += "nan";
      return *this;
    }
    char b[32];
    s_.append(b, std::to_chars(b, b + sizeof(b), v).ptr);
    return *this;
  }
  Out& operator<<(float v) {
    char b[32];
    s_.append(b, std::to_chars(b, b + sizeof(b), v).ptr);
    return *this;
  }
  const std::string& str() const { return s_; }

 private:
  std::string s_;
};

void WriteTbs(Out& o, const Rigid3d& t) {
  const Eigen::Matrix4d m = t.ToMatrix();
  o << "T_BS:\n  rows: 4\n  cols: 4\n  data: [";
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) {
      o << m(r, c);
      if (r * 4 + c < 15) o << ", ";
    }
    if (r < 3) o << "\n         ";
  }
  o << "]\n";
}

std::string Quote(const std::string& s) {
  std::string q = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') q += '\\';
    q += c;
  }
  return q + "\"";
}

}  // namespace

Flight ReadFlight(const std::string& dir_in, const FlightReadOptions& options) {
  if (!fs::is_directory(dir_in)) throw InputError(dir_in, 0, "flight folder does not exist");
  const std::string dir = fs::absolute(dir_in).lexically_normal().string();
  Flight flight;
  flight.root = dir;
  ReadFlightYaml(dir, &flight);
  ReadCamera(dir, options, &flight.cam);
  ReadImu(dir, &flight.imu);
  ReadGnss(dir, &flight.gnss);
  if (fs::exists(Join(dir, "radar0"))) {
    flight.radar.emplace();
    ReadRadar(dir, &*flight.radar);
  } else {
    flight.warnings.push_back("no radar0: the terrain falls back to SfM points or a plane at the GNSS-derived ground height");
  }
  if (!flight.HasHeading()) {
    flight.warnings.push_back("gnss0 has no heading: yaw is initialised from the GNSS track once moving");
  }

  const auto& imu = flight.imu.samples;
  CheckCoverage(Join(dir, "imu0/data.csv"), "imu0", imu.front().t_ns, imu.back().t_ns, flight.imu.rate_hz,
                flight.cam);
  const auto& gnss = flight.gnss.samples;
  CheckCoverage(Join(dir, "gnss0/data.csv"), "gnss0", gnss.front().t_ns, gnss.back().t_ns, flight.gnss.rate_hz,
                flight.cam);
  if (flight.radar) {
    const auto& scans = flight.radar->scans;
    CheckCoverage(Join(dir, "radar0/data.csv"), "radar0", scans.front().t_ns, scans.back().t_ns,
                  flight.radar->rate_hz, flight.cam);
  }
  return flight;
}

void WriteFlight(const Flight& flight, const std::string& dir) {
  MakeDirectories(dir);
  {
    Out o;
    o << "# orthofuse flight, format version 1\nname: " << Quote(flight.name) << "\n";
    if (flight.origin_hint) {
      o << "origin: {latitude: " << flight.origin_hint->lat_deg << ", longitude: " << flight.origin_hint->lon_deg
        << ", height: " << flight.origin_hint->height_m << "}\n";
    }
    if (!flight.notes.empty()) o << "notes: " << Quote(flight.notes) << "\n";
    WriteTextFileAtomically(Join(dir, "flight.yaml"), o.str());
  }
  {
    const CameraSensor& c = flight.cam;
    const std::string sdir = Join(dir, "cam0");
    MakeDirectories(Join(sdir, "data"));
    Out y;
    y << "sensor_type: camera\nrate_hz: " << c.rate_hz << "\nresolution: [" << c.model.width << ", "
      << c.model.height << "]\ncamera_model: pinhole\nintrinsics: [" << c.model.fx << ", " << c.model.fy << ", "
      << c.model.cx << ", " << c.model.cy << "]\ndistortion_model: radial-tangential\ndistortion_coefficients: ["
      << c.model.k1 << ", " << c.model.k2 << ", " << c.model.p1 << ", " << c.model.p2
      << "]\ntime_offset_ns: " << c.time_offset_ns << "\n";
    WriteTbs(y, c.body_from_cam);
    y << "mask: " << Quote(c.mask_path.empty() ? "" : fs::path(c.mask_path).filename().string()) << "\n";
    WriteTextFileAtomically(Join(sdir, "sensor.yaml"), y.str());
    Out d;
    d << "#timestamp [ns],filename\n";
    for (const CameraFrame& f : c.frames) d << (f.t_ns - c.time_offset_ns) << ',' << f.filename << '\n';
    WriteTextFileAtomically(Join(sdir, "data.csv"), d.str());
  }
  {
    const ImuSensor& imu = flight.imu;
    const std::string sdir = Join(dir, "imu0");
    MakeDirectories(sdir);
    Out y;
    y << "sensor_type: imu\nrate_hz: " << imu.rate_hz << "\ngyroscope_noise_density: " << imu.noise.gyro_noise_density
      << "\ngyroscope_random_walk: " << imu.noise.gyro_random_walk
      << "\naccelerometer_noise_density: " << imu.noise.accel_noise_density
      << "\naccelerometer_random_walk: " << imu.noise.accel_random_walk << "\n";
    WriteTbs(y, Rigid3d());
    WriteTextFileAtomically(Join(sdir, "sensor.yaml"), y.str());
    Out d;
    d << "#timestamp [ns],w_x [rad s^-1],w_y [rad s^-1],w_z [rad s^-1],a_x [m s^-2],a_y [m s^-2],a_z [m s^-2]\n";
    for (const ImuSample& s : imu.samples) {
      d << s.t_ns << ',' << s.gyro_radps.x() << ',' << s.gyro_radps.y() << ',' << s.gyro_radps.z() << ','
        << s.accel_mps2.x() << ',' << s.accel_mps2.y() << ',' << s.accel_mps2.z() << '\n';
    }
    WriteTextFileAtomically(Join(sdir, "data.csv"), d.str());
  }
  {
    const GnssSensor& g = flight.gnss;
    const std::string sdir = Join(dir, "gnss0");
    MakeDirectories(sdir);
    Out y;
    y << "sensor_type: gnss\nrate_hz: " << g.rate_hz << "\nlever_arm_m: [" << g.lever_arm_m.x() << ", "
      << g.lever_arm_m.y() << ", " << g.lever_arm_m.z() << "]\nantenna_baseline_m: " << g.antenna_baseline_m << "\n";
    WriteTextFileAtomically(Join(sdir, "sensor.yaml"), y.str());
    Out d;
    d << "#timestamp [ns],latitude [deg],longitude [deg],height [m],sigma_e [m],sigma_n [m],sigma_u [m],"
         "heading [deg],sigma_heading [deg],fix\n";
    for (const GnssSample& s : g.samples) {
      d << s.t_ns << ',';
      if (s.has_position()) {
        d << s.position.lat_deg << ',' << s.position.lon_deg << ',' << s.position.height_m << ','
          << s.sigma_enu_m.x() << ',' << s.sigma_enu_m.y() << ',' << s.sigma_enu_m.z() << ',';
      } else {
        d << "nan,nan,nan,nan,nan,nan,";
      }
      d << s.heading_deg << ',' << s.sigma_heading_deg << ',' << static_cast<int>(s.fix) << '\n';
    }
    WriteTextFileAtomically(Join(sdir, "data.csv"), d.str());
  }
  if (flight.radar) {
    const RadarSensor& r = *flight.radar;
    const std::string sdir = Join(dir, "radar0");
    MakeDirectories(sdir);
    Out y;
    y << "sensor_type: radar\nrate_hz: " << r.rate_hz << "\nfov_deg: [" << r.fov_azimuth_deg << ", "
      << r.fov_elevation_deg << "]\nrange_limits_m: [" << r.min_range_m << ", " << r.max_range_m << "]\n";
    WriteTbs(y, r.body_from_radar);
    WriteTextFileAtomically(Join(sdir, "sensor.yaml"), y.str());
    Out d;
    d << "#timestamp [ns],x [m],y [m],z [m],doppler [m s^-1],snr [dB]\n";
    for (const RadarScan& s : r.scans) {
      for (uint32_t i = s.begin; i < s.end; ++i) {
        const RadarPoint& p = r.points[i];
        d << s.t_ns << ',' << p.x << ',' << p.y << ',' << p.z << ',' << p.doppler_mps << ',' << p.snr_db << '\n';
      }
    }
    WriteTextFileAtomically(Join(sdir, "data.csv"), d.str());
  }
}

}  // namespace orthofuse
