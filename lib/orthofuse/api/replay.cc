#include "orthofuse/api/replay.h"

#include <chrono>
#include <cstdint>
#include <limits>
#include <thread>
#include <vector>

namespace orthofuse {
namespace api {

void ReplayFlight(const Flight& flight, Pipeline& pipeline, const ReplayOptions& options) {
  const auto& imu = flight.imu.samples;
  const auto& gnss = flight.gnss.samples;
  const auto& frames = flight.cam.frames;
  const std::vector<RadarScan> no_scans;
  const auto& scans = flight.radar ? flight.radar->scans : no_scans;
  size_t i = 0, g = 0, r = 0, f = 0;
  constexpr int64_t kEnd = std::numeric_limits<int64_t>::max();
  const auto wall_start = std::chrono::steady_clock::now();
  int64_t t0 = kEnd;
  std::vector<RadarReturn> returns;
  for (;;) {
    const int64_t ti = i < imu.size() ? imu[i].t_ns : kEnd;
    const int64_t tg = g < gnss.size() ? gnss[g].t_ns : kEnd;
    const int64_t tr = r < scans.size() ? scans[r].t_ns : kEnd;
    const int64_t tf = f < frames.size() ? frames[f].t_ns : kEnd;
    const int64_t t = std::min(std::min(ti, tg), std::min(tr, tf));
    if (t == kEnd) break;
    if (t0 == kEnd) t0 = t;
    if (options.speed > 0) {
      const auto due = wall_start + std::chrono::nanoseconds(static_cast<int64_t>((t - t0) / options.speed));
      std::this_thread::sleep_until(due);
    }
    // Equal times: sensors before the frame, so the frame's time is covered.
    if (ti == t) {
      ImuReading s;
      s.t_ns = ti;
      for (int k = 0; k < 3; ++k) {
        s.gyro_radps[k] = imu[i].gyro_radps[k];
        s.accel_mps2[k] = imu[i].accel_mps2[k];
      }
      pipeline.PushImu(s);
      ++i;
    } else if (tg == t) {
      const GnssSample& in = gnss[g];
      GnssReading s;
      s.t_ns = in.t_ns;
      s.fix = static_cast<int>(in.fix);
      s.latitude_deg = in.position.lat_deg;
      s.longitude_deg = in.position.lon_deg;
      s.height_m = in.position.height_m;
      for (int k = 0; k < 3; ++k) s.sigma_enu_m[k] = in.sigma_enu_m[k];
      s.heading_deg = in.heading_deg;
      s.sigma_heading_deg = in.sigma_heading_deg;
      pipeline.PushGnss(s);
      ++g;
    } else if (tr == t) {
      const RadarScan& scan = scans[r];
      returns.clear();
      for (uint32_t k = scan.begin; k < scan.end; ++k) {
        const RadarPoint& p = flight.radar->points[k];
        returns.push_back({p.x, p.y, p.z, p.doppler_mps, p.snr_db});
      }
      pipeline.PushRadarScan(scan.t_ns, returns.data(), returns.size());
      ++r;
    } else {
      pipeline.PushFrame(frames[f].t_ns - flight.cam.time_offset_ns, flight.cam.FramePath(f));
      if (options.after_frame) options.after_frame(f);
      ++f;
    }
  }
}

}  // namespace api
}  // namespace orthofuse
