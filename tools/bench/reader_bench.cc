// Flight reader speed: writes a 70 s flight of the size (84 frames of
// 1920x1080, 14k IMU rows, 700 GNSS rows, ~350k radar rows) to a temporary
// folder and times ReadFlight on it (best of 5), with and without the frame
// header checks. Prints rows/s so runs on different machines compare.
//   reader_bench [DIR]
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/util/timer.h"

using namespace orthofuse;

int main(int argc, char** argv) {
  const std::string dir = argc > 1 ? argv[1] : (std::filesystem::temp_directory_path() / "orthofuse_reader_bench").string();
  std::filesystem::remove_all(dir);
  const int64_t kS = 1000000000;
  std::mt19937_64 rng(1);
  std::normal_distribution<double> n(0, 1);
  Flight f;
  f.name = "reader_bench";
  f.cam.model = {1920, 1080, 1430, 1430, 960, 540, -0.08, 0.02, 1e-4, -2e-4};
  f.cam.rate_hz = 1.2;
  for (int i = 0; i < 84; ++i) f.cam.frames.push_back({kS + i * kS * 68 / 84, "frame" + std::to_string(i) + ".jpg"});
  f.imu.rate_hz = 200;
  for (int64_t t = 0; t < 70 * kS; t += kS / 200) {
    f.imu.samples.push_back({t, {1e-3 * n(rng), 1e-3 * n(rng), 1e-3 * n(rng)}, {0.1 * n(rng), 0.1 * n(rng), 9.81 + 0.1 * n(rng)}});
  }
  f.gnss.rate_hz = 10;
  for (int64_t t = 0; t < 70 * kS; t += kS / 10) {
    GnssSample s;
    s.t_ns = t;
    s.position = {45.05 + 1e-6 * n(rng), 7.6 + 1e-6 * n(rng), 310 + 0.01 * n(rng)};
    s.sigma_enu_m = {0.012, 0.013, 0.025};
    s.heading_deg = 90 + 0.2 * n(rng);
    s.sigma_heading_deg = 0.25;
    s.fix = GnssFix::kRtkFixed;
    f.gnss.samples.push_back(s);
  }
  RadarSensor r;
  r.rate_hz = 20;
  for (int64_t t = 0; t < 70 * kS; t += kS / 20) {
    RadarScan scan{t, static_cast<uint32_t>(r.points.size()), 0};
    for (int k = 0; k < 250; ++k) {
      r.points.push_back({float(20 * n(rng)), float(10 * n(rng)), float(50 + n(rng)), float(n(rng)), float(20 + 5 * n(rng))});
    }
    scan.end = static_cast<uint32_t>(r.points.size());
    r.scans.push_back(scan);
  }
  f.radar = r;
  WriteFlight(f, dir);
  const cv::Mat img(1080, 1920, CV_8UC3, cv::Scalar(90, 120, 100));
  for (const CameraFrame& fr : f.cam.frames) cv::imwrite(dir + "/cam0/data/" + fr.filename, img);

  const size_t rows = f.imu.samples.size() + f.gnss.samples.size() + f.radar->points.size() + f.cam.frames.size();
  for (bool check_frames : {true, false}) {
    double best = 1e9;
    for (int rep = 0; rep < 5; ++rep) {
      Timer t;
      FlightReadOptions o;
      o.check_frames = check_frames;
      const Flight back = ReadFlight(dir, o);
      best = std::min(best, t.ElapsedSeconds());
      if (back.radar->points.size() != f.radar->points.size()) return 1;
    }
    std::printf("ReadFlight (%s): %.3f s for %zu rows (%zu radar, %zu imu, %zu gnss, %zu frames) = %.2f M rows/s\n",
                check_frames ? "frame headers checked" : "no frame check", best, rows, f.radar->points.size(),
                f.imu.samples.size(), f.gnss.samples.size(), f.cam.frames.size(), rows / best * 1e-6);
  }
  std::filesystem::remove_all(dir);
  return 0;
}
