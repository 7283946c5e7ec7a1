// orthofuse info FLIGHT: what a flight contains, and any problems.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "args.h"
#include "commands.h"
#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace cli {
namespace {

struct Span {
  double first_s = 0, last_s = 0, rate_hz = 0;
  int gaps = 0;             // intervals longer than 2.5x the median interval
  double longest_gap_s = 0;
};

Span Measure(const std::vector<int64_t>& t_ns) {
  Span s;
  if (t_ns.empty()) return s;
  s.first_s = t_ns.front() * 1e-9;
  s.last_s = t_ns.back() * 1e-9;
  if (t_ns.size() < 2) return s;
  std::vector<int64_t> dt(t_ns.size() - 1);
  for (size_t i = 1; i < t_ns.size(); ++i) dt[i - 1] = t_ns[i] - t_ns[i - 1];
  std::vector<int64_t> sorted = dt;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double median = static_cast<double>(sorted[sorted.size() / 2]);
  s.rate_hz = median > 0 ? 1e9 / median : 0;
  for (int64_t d : dt) {
    if (d > 2.5 * median) {
      ++s.gaps;
      s.longest_gap_s = std::max(s.longest_gap_s, d * 1e-9);
    }
  }
  return s;
}

void PrintSpan(const char* what, const Span& s, double declared_hz) {
  std::printf("  %s: %.3f .. %.3f s (%.1f s), measured rate %.2f Hz", what, s.first_s, s.last_s,
              s.last_s - s.first_s, s.rate_hz);
  if (declared_hz > 0) std::printf(" (sensor.yaml: %.2f Hz)", declared_hz);
  std::printf("\n");
}

}  // namespace

int RunInfo(int argc, char** argv) {
  ArgParser p("orthofuse info FLIGHT [--no-frame-check]",
              "Reads a flight folder (docs/flight_format.md) and prints its sensors, rates, time spans and\n"
              "any problems. Exit code 0 if the flight is usable, 3 if it is rejected (the message names the\n"
              "file, line and problem).");
  p.Positional("FLIGHT", "flight folder (with cam0/, imu0/, gnss0/ and optionally radar0/)");
  p.Flag("--no-frame-check", "do not open the frame images (faster on slow disks)");
  if (!p.Parse(argc, argv)) return p.exit_code();

  Timer timer;
  FlightReadOptions options;
  options.check_frames = !p.Has("--no-frame-check");
  const Flight f = ReadFlight(p.Get("FLIGHT"), options);
  const double read_s = timer.ElapsedSeconds();
  std::vector<std::string> problems = f.warnings;

  std::printf("flight '%s' at %s (read in %.3f s)\n", f.name.c_str(), f.root.c_str(), read_s);
  const GeodeticPoint o = f.Origin();
  const LocalFrame frame(o);
  std::printf("  origin: %.8f, %.8f, %.3f m (%s); outputs in EPSG:%d (UTM %d%s)\n", o.lat_deg, o.lon_deg,
              o.height_m, f.origin_hint ? "flight.yaml" : "first GNSS fix", frame.utm_zone().Epsg(),
              frame.utm_zone().zone, frame.utm_zone().north ? "N" : "S");
  if (!f.notes.empty()) std::printf("  notes: %s\n", f.notes.c_str());

  const CameraModel& m = f.cam.model;
  std::vector<int64_t> t;
  for (const CameraFrame& fr : f.cam.frames) t.push_back(fr.t_ns);
  const Span cam = Measure(t);
  std::printf("cam0: %zu frames, %dx%d pinhole fx %.2f fy %.2f cx %.2f cy %.2f, radtan [%g, %g, %g, %g]\n",
              f.cam.frames.size(), m.width, m.height, m.fx, m.fy, m.cx, m.cy, m.k1, m.k2, m.p1, m.p2);
  PrintSpan("frames", cam, f.cam.rate_hz);
  std::printf("  time offset %lld ns, mask %s, body_from_cam t = [%.3f, %.3f, %.3f] m\n",
              static_cast<long long>(f.cam.time_offset_ns), f.cam.mask_path.empty() ? "none" : f.cam.mask_path.c_str(),
              f.cam.body_from_cam.translation.x(), f.cam.body_from_cam.translation.y(),
              f.cam.body_from_cam.translation.z());
  if (cam.gaps) problems.push_back("cam0: " + std::to_string(cam.gaps) + " gaps between frames (longest " +
                                   std::to_string(cam.longest_gap_s) + " s)");

  t.clear();
  for (const ImuSample& s : f.imu.samples) t.push_back(s.t_ns);
  const Span imu = Measure(t);
  std::printf("imu0: %zu samples; noise gyro %.3g rad/s/sqrt(Hz), accel %.3g m/s^2/sqrt(Hz)\n",
              f.imu.samples.size(), f.imu.noise.gyro_noise_density, f.imu.noise.accel_noise_density);
  PrintSpan("samples", imu, f.imu.rate_hz);
  if (imu.gaps) problems.push_back("imu0: " + std::to_string(imu.gaps) + " gaps (longest " +
                                   std::to_string(imu.longest_gap_s) + " s)");

  t.clear();
  std::map<GnssFix, int> fixes;
  int headings = 0;
  std::vector<double> sigma_h;
  for (const GnssSample& s : f.gnss.samples) {
    t.push_back(s.t_ns);
    ++fixes[s.fix];
    headings += s.has_heading();
    if (s.has_position()) sigma_h.push_back(std::hypot(s.sigma_enu_m.x(), s.sigma_enu_m.y()));
  }
  const Span gnss = Measure(t);
  std::printf("gnss0: %zu rows, lever arm [%.3f, %.3f, %.3f] m, baseline %.2f m\n", f.gnss.samples.size(),
              f.gnss.lever_arm_m.x(), f.gnss.lever_arm_m.y(), f.gnss.lever_arm_m.z(), f.gnss.antenna_baseline_m);
  PrintSpan("rows", gnss, f.gnss.rate_hz);
  std::printf("  fixes:");
  for (const auto& [fix, n] : fixes) std::printf(" %s %d", GnssFixName(fix), n);
  std::printf("; heading on %d rows", headings);
  if (!sigma_h.empty()) {
    std::nth_element(sigma_h.begin(), sigma_h.begin() + sigma_h.size() / 2, sigma_h.end());
    std::printf("; median horizontal sigma %.3f m", sigma_h[sigma_h.size() / 2]);
  }
  std::printf("\n");
  if (fixes[GnssFix::kNone] > 0) {
    problems.push_back("gnss0: " + std::to_string(fixes[GnssFix::kNone]) + " rows without a fix (IMU coasts there)");
  }
  if (gnss.gaps) problems.push_back("gnss0: " + std::to_string(gnss.gaps) + " gaps (longest " +
                                    std::to_string(gnss.longest_gap_s) + " s)");

  if (f.radar) {
    const RadarSensor& r = *f.radar;
    t.clear();
    for (const RadarScan& s : r.scans) t.push_back(s.t_ns);
    const Span radar = Measure(t);
    std::printf("radar0: %zu scans, %zu points (%.1f per scan), FOV %.1f x %.1f deg, range %.1f..%.1f m\n",
                r.scans.size(), r.points.size(), static_cast<double>(r.points.size()) / r.scans.size(),
                r.fov_azimuth_deg, r.fov_elevation_deg, r.min_range_m, r.max_range_m);
    PrintSpan("scans", radar, r.rate_hz);
    if (radar.gaps) problems.push_back("radar0: " + std::to_string(radar.gaps) + " gaps (longest " +
                                       std::to_string(radar.longest_gap_s) + " s)");
  } else {
    std::printf("radar0: absent\n");
  }

  if (problems.empty()) {
    std::printf("problems: none\n");
  } else {
    std::printf("problems (%zu, none fatal):\n", problems.size());
    for (const std::string& s : problems) std::printf("  - %s\n", s.c_str());
  }
  return kOk;
}

}  // namespace cli
}  // namespace orthofuse
