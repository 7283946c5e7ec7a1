// WriteSimulation / LoadTruth.
//
// out_dir/truth/:
//   scene.yaml         every SimOptions field, plus what followed from them
//                      (strips, field azimuth, windows of the GNSS
//                      degradations, per-frame exposure gains and strips,
//                      radar return counts, the terrain grid geometry).
//   camera_poses.txt   TUM: "t_seconds tx ty tz qx qy qz qw", world_from_cam
//                      (camera-to-world, world = ENU at the origin, m); the
//                      time is written with 9 decimals, i.e. exact ns.
//   body_states.csv    t_ns, p (m), v (m/s), q_world_from_body (w, x, y, z),
//                      gyro bias (rad/s), accel bias (m/s^2), at every IMU
//                      sample.
//   terrain.asc        ESRI ASCII grid of the bare earth, 1 m cells,
//                      xllcorner / yllcorner in world ENU metres (the corner
//                      of the south-west cell), rows north to south; heights
//                      are world ENU z (m above the origin's ellipsoidal
//                      height along its vertical, not ellipsoidal heights).
//   gnss_errors.csv    t_ns, true error of the reported antenna position
//                      (E, N, U m; nan in the dropout), per GNSS row.
//   radar_labels.csv   what each row of radar0/data.csv is (0 ground,
//                      1 vegetation, 2 structure, 3 clutter, 4 multipath).
// Numbers are written in their shortest round-trip form, so LoadTruth gets
// back exactly what was simulated.
#include <charconv>
#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <mutex>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/sim/trajectory.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/file.h"
#include "orthofuse/util/text.h"
#include "orthofuse/util/yaml.h"

namespace orthofuse {
namespace sim {
namespace {

namespace fs = std::filesystem;

// Shortest representation that reads back to the same double ("nan" for NaN).
void AppendNumber(std::string* s, double v) {
  if (std::isnan(v)) {
    *s += "nan";
    return;
  }
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);
  s->append(buf, r.ptr);
}
std::string Num(double v) {
  std::string s;
  AppendNumber(&s, v);
  return s;
}

// "1700000012.345678901" from an integer ns timestamp (exact).
std::string SecondsString(int64_t t_ns) {
  char buf[40];
  const int64_t sec = t_ns / 1000000000, frac = t_ns % 1000000000;
  if (t_ns < 0) throw std::runtime_error("negative timestamp");
  std::snprintf(buf, sizeof(buf), "%lld.%09lld", static_cast<long long>(sec), static_cast<long long>(frac));
  return buf;
}

bool ParseSecondsString(std::string_view s, int64_t* t_ns) {
  const size_t dot = s.find('.');
  int64_t sec = 0, frac = 0;
  if (dot == std::string_view::npos) {
    if (!ParseInt64(s, &sec)) return false;
  } else {
    std::string_view f = s.substr(dot + 1);
    if (f.empty() || f.size() > 9 || !ParseInt64(s.substr(0, dot), &sec) || !ParseInt64(f, &frac) || frac < 0) {
      return false;
    }
    for (size_t k = f.size(); k < 9; ++k) frac *= 10;
  }
  *t_ns = sec * 1000000000 + frac;
  return true;
}

template <typename T, typename F>
std::string List(const std::vector<T>& v, F&& f) {
  std::string s = "[";
  for (size_t i = 0; i < v.size(); ++i) {
    if (i) s += ", ";
    s += f(v[i]);
  }
  return s + "]";
}

std::string SceneYaml(const SimulatedFlight& sim) {
  const SimOptions& o = sim.options;
  const Truth& t = sim.truth;
  std::ostringstream y;
  y << "# orthofuse simulate: the options of this synthetic flight and what followed from them\n";
  y << "scene: " << SceneKindName(o.scene) << "\n";
  y << "seed: " << o.seed << "\n";
  y << "num_frames: " << o.num_frames << "\n";
  y << "width: " << o.width << "\n";
  y << "height: " << o.height << "\n";
  y << "gnss: " << (o.gnss == GnssMode::kRtk ? "rtk" : "single") << "\n";
  y << "radar: " << (o.radar ? 1 : 0) << "\n";
  y << "heading: " << (o.heading ? 1 : 0) << "\n";
  y << "speed_mps: " << Num(o.speed_mps) << "\n";
  y << "agl_m: " << Num(o.agl_m) << "\n";
  y << "trigger_distance_m: " << Num(o.trigger_distance_m) << "\n";
  y << "imu_rate_hz: " << Num(o.imu_rate_hz) << "\n";
  y << "gnss_rate_hz: " << Num(o.gnss_rate_hz) << "\n";
  y << "radar_rate_hz: " << Num(o.radar_rate_hz) << "\n";
  y << "radar_points_per_scan: " << o.radar_points_per_scan << "\n";
  y << "jpeg_quality: " << Num(o.jpeg_quality) << "\n";
  y << "origin: {latitude: " << Num(o.origin.lat_deg) << ", longitude: " << Num(o.origin.lon_deg)
    << ", height: " << Num(o.origin.height_m) << "}\n";
  y << "frames_per_strip: " << o.frames_per_strip << "\n";
  y << "side_overlap: " << Num(o.side_overlap) << "\n";
  y << "rtk_float_s: " << Num(o.rtk_float_s) << "\n";
  y << "gnss_dropout_s: " << Num(o.gnss_dropout_s) << "\n";
  y << "imu_noise: " << (o.imu_noise ? 1 : 0) << "\n";
  y << "# --- results ---\n";
  int strips = 0;
  for (int s : t.frame_strip) strips = std::max(strips, s + 1);
  y << "num_strips: " << strips << "\n";
  y << "field_azimuth_deg: " << Num(sim.scene->FieldAzimuthRad() * 180.0 / M_PI) << "\n";
  if (!t.body_t_ns.empty()) {
    y << "data_begin_ns: " << t.body_t_ns.front() << "\n";
    y << "data_end_ns: " << t.body_t_ns.back() << "\n";
    y << "duration_s: " << Num((t.body_t_ns.back() - t.body_t_ns.front()) * 1e-9) << "\n";
  }
  y << "rtk_float_ns: [" << t.rtk_float_begin_ns << ", " << t.rtk_float_end_ns << "]\n";
  y << "gnss_dropout_ns: [" << t.gnss_dropout_begin_ns << ", " << t.gnss_dropout_end_ns << "]\n";
  y << "frame_exposure_gain: " << List(t.frame_exposure_gain, [](double g) { return Num(g); }) << "\n";
  y << "frame_strip: " << List(t.frame_strip, [](int s) { return std::to_string(s); }) << "\n";
  int counts[5] = {0, 0, 0, 0, 0};
  for (Truth::RadarReturn r : t.radar_return) ++counts[static_cast<int>(r)];
  y << "radar_returns: {ground: " << counts[0] << ", vegetation: " << counts[1] << ", structure: " << counts[2]
    << ", clutter: " << counts[3] << ", multipath: " << counts[4] << "}\n";
  y << "terrain_grid: {x0_m: " << Num(t.grid_x0_m) << ", y0_m: " << Num(t.grid_y0_m)
    << ", cell_m: " << Num(t.grid_cell_m) << ", cols: " << t.grid_cols << ", rows: " << t.grid_rows << "}\n";
  y << "terrain_heights: \"world ENU z in m (above the origin's ellipsoidal height along its vertical)\"\n";
  return y.str();
}

std::string CameraPosesTum(const Truth& t) {
  std::string s = "# timestamp tx ty tz qx qy qz qw  (world_from_cam; world = ENU at the origin, m)\n";
  for (size_t i = 0; i < t.frame_t_ns.size(); ++i) {
    const Rigid3d& p = t.world_from_cam[i];
    s += SecondsString(t.frame_t_ns[i]);
    for (double v : {p.translation.x(), p.translation.y(), p.translation.z(), p.rotation.x(), p.rotation.y(),
                     p.rotation.z(), p.rotation.w()}) {
      s += ' ';
      AppendNumber(&s, v);
    }
    s += '\n';
  }
  return s;
}

std::string BodyStatesCsv(const Truth& t) {
  std::string s =
      "#t_ns,px [m],py [m],pz [m],vx [m s^-1],vy [m s^-1],vz [m s^-1],qw,qx,qy,qz,bgx [rad s^-1],bgy [rad s^-1],"
      "bgz [rad s^-1],bax [m s^-2],bay [m s^-2],baz [m s^-2]\n";
  s.reserve(t.body_t_ns.size() * 280);
  for (size_t i = 0; i < t.body_t_ns.size(); ++i) {
    const Rigid3d& p = t.world_from_body[i];
    s += std::to_string(t.body_t_ns[i]);
    const double v[16] = {p.translation.x(),   p.translation.y(),   p.translation.z(),   t.velocity_in_world[i].x(),
                          t.velocity_in_world[i].y(), t.velocity_in_world[i].z(), p.rotation.w(), p.rotation.x(),
                          p.rotation.y(),      p.rotation.z(),      t.gyro_bias[i].x(),  t.gyro_bias[i].y(),
                          t.gyro_bias[i].z(),  t.accel_bias[i].x(), t.accel_bias[i].y(), t.accel_bias[i].z()};
    for (double x : v) {
      s += ',';
      AppendNumber(&s, x);
    }
    s += '\n';
  }
  return s;
}

std::string TerrainAsc(const Truth& t) {
  std::string s;
  s += "ncols " + std::to_string(t.grid_cols) + "\n";
  s += "nrows " + std::to_string(t.grid_rows) + "\n";
  s += "xllcorner " + Num(t.grid_x0_m - 0.5 * t.grid_cell_m) + "\n";
  s += "yllcorner " + Num(t.grid_y0_m - 0.5 * t.grid_cell_m) + "\n";
  s += "cellsize " + Num(t.grid_cell_m) + "\n";
  s += "NODATA_value -9999\n";
  s.reserve(s.size() + t.grid_height_m.size() * 10);
  for (int r = t.grid_rows - 1; r >= 0; --r) {  // north first
    for (int c = 0; c < t.grid_cols; ++c) {
      if (c) s += ' ';
      char buf[32];
      const auto res = std::to_chars(buf, buf + sizeof(buf), t.grid_height_m[static_cast<size_t>(r) * t.grid_cols + c]);
      s.append(buf, res.ptr);
    }
    s += '\n';
  }
  return s;
}

std::string GnssErrorsCsv(const Flight& f, const Truth& t) {
  std::string s = "#t_ns,e [m],n [m],u [m]\n";
  for (size_t i = 0; i < t.gnss_error_enu_m.size() && i < f.gnss.samples.size(); ++i) {
    s += std::to_string(f.gnss.samples[i].t_ns);
    for (int k = 0; k < 3; ++k) {
      s += ',';
      AppendNumber(&s, t.gnss_error_enu_m[i][k]);
    }
    s += '\n';
  }
  return s;
}

std::string RadarLabelsCsv(const Truth& t) {
  std::string s = "#kind (0 ground, 1 vegetation, 2 structure, 3 clutter, 4 multipath), one row per radar0 row\n";
  s.reserve(s.size() + 2 * t.radar_return.size());
  for (Truth::RadarReturn r : t.radar_return) {
    s += static_cast<char>('0' + static_cast<int>(r));
    s += '\n';
  }
  return s;
}

// --- reading ---

std::vector<std::string_view> SplitSpaces(std::string_view line) {
  std::vector<std::string_view> out;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    const size_t b = i;
    while (i < line.size() && line[i] != ' ' && line[i] != '\t' && line[i] != '\r') ++i;
    if (i > b) out.push_back(line.substr(b, i - b));
  }
  return out;
}

const YamlNode& Require(const YamlFile& y, const std::string& key) {
  const YamlNode* n = y.root().Find(key);
  if (!n) y.Fail(0, "missing key '" + key + "'");
  return *n;
}

// Integers are parsed from the text (a double would round ns timestamps).
uint64_t NodeUint64(const YamlFile& y, const YamlNode& n, const std::string& what) {
  uint64_t v = 0;
  const std::string_view s = Trim(n.scalar);
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (n.kind != YamlNode::Kind::kScalar || r.ec != std::errc() || r.ptr != s.data() + s.size()) {
    y.Fail(n.line, what + " must be a non-negative integer");
  }
  return v;
}

std::vector<int64_t> Int64List(const YamlFile& y, const std::string& key, size_t expected_size) {
  const YamlNode& n = Require(y, key);
  if (n.kind != YamlNode::Kind::kSequence || (expected_size && n.items.size() != expected_size)) {
    y.Fail(n.line, key + " must be a list of " + std::to_string(expected_size) + " integers");
  }
  std::vector<int64_t> out;
  for (const YamlNode& item : n.items) {
    int64_t v;
    if (item.kind != YamlNode::Kind::kScalar || !ParseInt64(item.scalar, &v)) y.Fail(item.line, key + ": not an integer");
    out.push_back(v);
  }
  return out;
}

SimOptions ReadSceneYaml(const YamlFile& y, Truth* t) {
  SimOptions o;
  const std::string scene = y.StringOr("scene", "");
  if (!ParseSceneKind(scene, &o.scene)) y.Fail(Require(y, "scene").line, "unknown scene '" + scene + "'");
  o.seed = NodeUint64(y, Require(y, "seed"), "seed");
  o.num_frames = static_cast<int>(y.Int("num_frames"));
  o.width = static_cast<int>(y.Int("width"));
  o.height = static_cast<int>(y.Int("height"));
  const std::string gnss = y.StringOr("gnss", "rtk");
  if (gnss != "rtk" && gnss != "single") y.Fail(Require(y, "gnss").line, "gnss must be rtk or single");
  o.gnss = gnss == "rtk" ? GnssMode::kRtk : GnssMode::kSingle;
  o.radar = y.Int("radar") != 0;
  o.heading = y.Int("heading") != 0;
  o.speed_mps = y.Double("speed_mps");
  o.agl_m = y.Double("agl_m");
  o.trigger_distance_m = y.Double("trigger_distance_m");
  o.imu_rate_hz = y.Double("imu_rate_hz");
  o.gnss_rate_hz = y.Double("gnss_rate_hz");
  o.radar_rate_hz = y.Double("radar_rate_hz");
  o.radar_points_per_scan = static_cast<int>(y.Int("radar_points_per_scan"));
  o.jpeg_quality = y.Double("jpeg_quality");
  const YamlNode* origin = &Require(y, "origin");
  auto origin_field = [&](const char* key) {
    const YamlNode* n = origin->Find(key);
    if (!n) y.Fail(origin->line, std::string("origin: missing '") + key + "'");
    return y.NodeDouble(*n, std::string("origin.") + key);
  };
  o.origin = {origin_field("latitude"), origin_field("longitude"), origin_field("height")};
  o.frames_per_strip = static_cast<int>(y.IntOr("frames_per_strip", 0));
  o.side_overlap = y.DoubleOr("side_overlap", o.side_overlap);
  o.rtk_float_s = y.DoubleOr("rtk_float_s", o.rtk_float_s);
  o.gnss_dropout_s = y.DoubleOr("gnss_dropout_s", o.gnss_dropout_s);
  o.imu_noise = y.IntOr("imu_noise", 1) != 0;
  const std::string problem = o.Validate();
  if (!problem.empty()) y.Fail(0, problem);

  const std::vector<int64_t> fl = Int64List(y, "rtk_float_ns", 2), dr = Int64List(y, "gnss_dropout_ns", 2);
  t->rtk_float_begin_ns = fl[0];
  t->rtk_float_end_ns = fl[1];
  t->gnss_dropout_begin_ns = dr[0];
  t->gnss_dropout_end_ns = dr[1];
  t->frame_exposure_gain = y.Doubles("frame_exposure_gain", 0);
  for (double s : y.Doubles("frame_strip", 0)) t->frame_strip.push_back(static_cast<int>(s));
  return o;
}

void ReadCameraPoses(const std::string& path, Truth* t) {
  const std::string text = ReadTextFile(path);
  size_t pos = 0;
  int line_no = 0;
  while (pos < text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    const std::string_view line(text.data() + pos, end - pos);
    pos = end + 1;
    ++line_no;
    const std::string_view trimmed = Trim(line);
    if (trimmed.empty() || trimmed[0] == '#') continue;
    const std::vector<std::string_view> f = SplitSpaces(trimmed);
    if (f.size() != 8) throw InputError(path, line_no, "expected 8 fields 't tx ty tz qx qy qz qw', got " + std::to_string(f.size()));
    int64_t t_ns;
    if (!ParseSecondsString(f[0], &t_ns)) throw InputError(path, line_no, "bad timestamp '" + std::string(f[0]) + "'");
    double v[7];
    for (int k = 0; k < 7; ++k) {
      if (!ParseDouble(f[k + 1], &v[k]) || !std::isfinite(v[k])) {
        throw InputError(path, line_no, "field " + std::to_string(k + 2) + " is not a finite number");
      }
    }
    const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    if (std::abs(q.norm() - 1.0) > 1e-6) throw InputError(path, line_no, "quaternion is not unit");
    if (!t->frame_t_ns.empty() && t_ns <= t->frame_t_ns.back()) {
      throw InputError(path, line_no, "timestamps must increase");
    }
    t->frame_t_ns.push_back(t_ns);
    t->world_from_cam.emplace_back(q, Eigen::Vector3d(v[0], v[1], v[2]));
  }
}

void ReadBodyStates(const std::string& path, Truth* t) {
  CsvFile csv = CsvFile::Open(path);
  while (csv.Next()) {
    csv.ExpectFields(17);
    const int64_t t_ns = csv.Int64(0);
    if (!t->body_t_ns.empty() && t_ns <= t->body_t_ns.back()) csv.Fail("timestamps must increase");
    double v[16];
    for (int k = 0; k < 16; ++k) v[k] = csv.Double(k + 1);
    const Eigen::Quaterniond q(v[6], v[7], v[8], v[9]);
    if (std::abs(q.norm() - 1.0) > 1e-6) csv.Fail("quaternion is not unit");
    t->body_t_ns.push_back(t_ns);
    t->world_from_body.emplace_back(q, Eigen::Vector3d(v[0], v[1], v[2]));
    t->velocity_in_world.emplace_back(v[3], v[4], v[5]);
    t->gyro_bias.emplace_back(v[10], v[11], v[12]);
    t->accel_bias.emplace_back(v[13], v[14], v[15]);
  }
  if (t->body_t_ns.empty()) throw InputError(path, 0, "no body states");
}

void ReadTerrainAsc(const std::string& path, Truth* t) {
  const std::string text = ReadTextFile(path);
  size_t pos = 0;
  int line_no = 0;
  auto next_line = [&](std::string_view* line) {
    if (pos >= text.size()) return false;
    size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    *line = std::string_view(text.data() + pos, end - pos);
    pos = end + 1;
    ++line_no;
    return true;
  };
  double header[6];
  const char* keys[6] = {"ncols", "nrows", "xllcorner", "yllcorner", "cellsize", "NODATA_value"};
  for (int k = 0; k < 6; ++k) {
    std::string_view line;
    if (!next_line(&line)) throw InputError(path, line_no, std::string("missing header line '") + keys[k] + "'");
    const std::vector<std::string_view> f = SplitSpaces(line);
    if (f.size() != 2 || f[0] != keys[k] || !ParseDouble(f[1], &header[k]) || !std::isfinite(header[k])) {
      throw InputError(path, line_no, std::string("expected '") + keys[k] + " <number>'");
    }
  }
  if (header[0] < 2 || header[1] < 2 || header[0] > 1e6 || header[1] > 1e6 || !(header[4] > 0)) {
    throw InputError(path, 1, "bad grid size");
  }
  t->grid_cols = static_cast<int>(header[0]);
  t->grid_rows = static_cast<int>(header[1]);
  t->grid_cell_m = header[4];
  t->grid_x0_m = header[2] + 0.5 * header[4];
  t->grid_y0_m = header[3] + 0.5 * header[4];
  t->grid_height_m.assign(static_cast<size_t>(t->grid_cols) * t->grid_rows, 0.0f);
  for (int r = t->grid_rows - 1; r >= 0; --r) {
    std::string_view line;
    if (!next_line(&line)) throw InputError(path, line_no, "missing grid rows");
    const std::vector<std::string_view> f = SplitSpaces(line);
    if (static_cast<int>(f.size()) != t->grid_cols) {
      throw InputError(path, line_no, "expected " + std::to_string(t->grid_cols) + " values, got " + std::to_string(f.size()));
    }
    for (int c = 0; c < t->grid_cols; ++c) {
      double v;
      if (!ParseDouble(f[c], &v) || !std::isfinite(v) || v == header[5]) {
        throw InputError(path, line_no, "column " + std::to_string(c + 1) + " is not a height");
      }
      t->grid_height_m[static_cast<size_t>(r) * t->grid_cols + c] = static_cast<float>(v);
    }
  }
}

}  // namespace

void WriteSimulation(const SimulatedFlight& sim, const std::string& out_dir) {
  if (!sim.scene) throw std::invalid_argument("WriteSimulation: simulated flight has no scene");
  const std::string flight_dir = out_dir + "/flight", truth_dir = out_dir + "/truth";
  MakeDirectories(flight_dir);
  MakeDirectories(truth_dir);
  WriteFlight(sim.flight, flight_dir);
  const std::string data_dir = flight_dir + "/cam0/data";
  MakeDirectories(data_dir);

  // Frames: one frame per thread (each frame renders serially inside).
  const std::vector<int> params = {cv::IMWRITE_JPEG_QUALITY, static_cast<int>(std::lround(sim.options.jpeg_quality))};
  std::exception_ptr error;
  std::mutex error_mutex;
  const long n = static_cast<long>(sim.flight.cam.frames.size());
#pragma omp parallel for schedule(dynamic, 1)
  for (long i = 0; i < n; ++i) {
    try {
      {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (error) continue;
      }
      const cv::Mat image = RenderFrame(sim, static_cast<size_t>(i));
      std::vector<uint8_t> jpeg;
      if (!cv::imencode(".jpg", image, jpeg, params)) throw std::runtime_error("JPEG encoding failed");
      WriteTextFileAtomically(data_dir + "/" + sim.flight.cam.frames[i].filename,
                              std::string(reinterpret_cast<const char*>(jpeg.data()), jpeg.size()));
    } catch (...) {
      std::lock_guard<std::mutex> lock(error_mutex);
      if (!error) error = std::current_exception();
    }
  }
  if (error) std::rethrow_exception(error);

  WriteTextFileAtomically(truth_dir + "/scene.yaml", SceneYaml(sim));
  WriteTextFileAtomically(truth_dir + "/camera_poses.txt", CameraPosesTum(sim.truth));
  WriteTextFileAtomically(truth_dir + "/body_states.csv", BodyStatesCsv(sim.truth));
  WriteTextFileAtomically(truth_dir + "/terrain.asc", TerrainAsc(sim.truth));
  WriteTextFileAtomically(truth_dir + "/gnss_errors.csv", GnssErrorsCsv(sim.flight, sim.truth));
  if (sim.flight.radar) WriteTextFileAtomically(truth_dir + "/radar_labels.csv", RadarLabelsCsv(sim.truth));
}

LoadedTruth LoadTruth(const std::string& truth_dir) {
  LoadedTruth out;
  const YamlFile yaml = YamlFile::Load(truth_dir + "/scene.yaml");
  out.options = ReadSceneYaml(yaml, &out.truth);
  out.scene = std::make_shared<Scene>(out.options.scene, out.options.seed);
  ReadCameraPoses(truth_dir + "/camera_poses.txt", &out.truth);
  ReadBodyStates(truth_dir + "/body_states.csv", &out.truth);
  ReadTerrainAsc(truth_dir + "/terrain.asc", &out.truth);
  const std::string cam_path = truth_dir + "/camera_poses.txt";
  if (out.truth.frame_exposure_gain.size() != out.truth.frame_t_ns.size() ||
      out.truth.frame_strip.size() != out.truth.frame_t_ns.size()) {
    throw InputError(truth_dir + "/scene.yaml", 0,
                     "frame_exposure_gain / frame_strip have " + std::to_string(out.truth.frame_exposure_gain.size()) +
                         " / " + std::to_string(out.truth.frame_strip.size()) + " entries but " + cam_path + " has " +
                         std::to_string(out.truth.frame_t_ns.size()) + " frames");
  }
  if (fs::exists(truth_dir + "/gnss_errors.csv")) {
    CsvFile csv = CsvFile::Open(truth_dir + "/gnss_errors.csv");
    while (csv.Next()) {
      csv.ExpectFields(4);
      out.truth.gnss_error_enu_m.emplace_back(csv.DoubleOrNan(1), csv.DoubleOrNan(2), csv.DoubleOrNan(3));
    }
  }
  if (fs::exists(truth_dir + "/radar_labels.csv")) {
    CsvFile csv = CsvFile::Open(truth_dir + "/radar_labels.csv");
    while (csv.Next()) {
      csv.ExpectFields(1);
      const int64_t k = csv.Int64(0);
      if (k < 0 || k > 4) csv.Fail("radar label must be 0..4");
      out.truth.radar_return.push_back(static_cast<Truth::RadarReturn>(k));
    }
  }
  return out;
}

}  // namespace sim
}  // namespace orthofuse
