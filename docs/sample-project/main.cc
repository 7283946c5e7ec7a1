// orthofuse_sample FLIGHT OUT [--stream]
//
// Batch: Pipeline::Run on a flight folder. --stream: the same flight pushed
// sample by sample and frame by frame from a producer thread, as a ground
// station would deliver it live (read here from the flight's data.csv files),
// then Finish(). Prints the result either way. Uses only the installed
// public header orthofuse/orthofuse.h.
#include <orthofuse/orthofuse.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace {

// Rows of a flight data.csv (comment lines skipped), split at commas.
std::vector<std::vector<std::string>> ReadCsv(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::vector<std::string>> rows;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    rows.push_back(cells);
  }
  return rows;
}

double D(const std::string& s) { return std::strtod(s.c_str(), nullptr); }
int64_t T(const std::string& s) { return std::strtoll(s.c_str(), nullptr, 10); }

// Pushes every sensor row and frame of `flight` in time order.
void Produce(orthofuse::Pipeline& p, const std::string& flight) {
  struct Event {
    int64_t t_ns;
    int kind;  // 0 imu, 1 gnss, 2 radar, 3 frame
    size_t row;
  };
  const auto imu = ReadCsv(flight + "/imu0/data.csv");
  const auto gnss = ReadCsv(flight + "/gnss0/data.csv");
  const auto radar = ReadCsv(flight + "/radar0/data.csv");  // empty without radar
  const auto cam = ReadCsv(flight + "/cam0/data.csv");
  std::vector<Event> events;
  for (size_t i = 0; i < imu.size(); ++i) events.push_back({T(imu[i][0]), 0, i});
  for (size_t i = 0; i < gnss.size(); ++i) events.push_back({T(gnss[i][0]), 1, i});
  for (size_t i = 0; i < radar.size(); ++i) {
    if (i == 0 || radar[i][0] != radar[i - 1][0]) events.push_back({T(radar[i][0]), 2, i});  // one per scan
  }
  for (size_t i = 0; i < cam.size(); ++i) events.push_back({T(cam[i][0]), 3, i});
  std::stable_sort(events.begin(), events.end(), [](const Event& a, const Event& b) {
    return a.t_ns != b.t_ns ? a.t_ns < b.t_ns : a.kind < b.kind;
  });
  std::vector<orthofuse::RadarReturn> scan;
  for (const Event& e : events) {
    if (e.kind == 0) {
      const auto& r = imu[e.row];
      p.PushImu({e.t_ns, {D(r[1]), D(r[2]), D(r[3])}, {D(r[4]), D(r[5]), D(r[6])}});
    } else if (e.kind == 1) {
      const auto& r = gnss[e.row];
      orthofuse::GnssReading g;
      g.t_ns = e.t_ns;
      g.latitude_deg = D(r[1]);
      g.longitude_deg = D(r[2]);
      g.height_m = D(r[3]);
      g.sigma_enu_m[0] = D(r[4]);
      g.sigma_enu_m[1] = D(r[5]);
      g.sigma_enu_m[2] = D(r[6]);
      g.heading_deg = D(r[7]);  // "nan" parses as NaN
      g.sigma_heading_deg = D(r[8]);
      g.fix = std::atoi(r[9].c_str());
      p.PushGnss(g);
    } else if (e.kind == 2) {
      scan.clear();
      for (size_t i = e.row; i < radar.size() && radar[i][0] == radar[e.row][0]; ++i) {
        const auto& r = radar[i];
        scan.push_back({static_cast<float>(D(r[1])), static_cast<float>(D(r[2])), static_cast<float>(D(r[3])),
                        static_cast<float>(D(r[4])), static_cast<float>(D(r[5]))});
      }
      p.PushRadarScan(e.t_ns, scan.data(), scan.size());
    } else {
      p.PushFrame(e.t_ns, flight + "/cam0/data/" + cam[e.row][1]);
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: orthofuse_sample FLIGHT OUT [--stream]\n");
    return 2;
  }
  const std::string flight = argv[1], out = argv[2];
  const bool stream = argc > 3 && std::string(argv[3]) == "--stream";
  std::printf("orthofuse %s, %s run of %s\n", orthofuse::VersionString(), stream ? "streaming" : "batch",
              flight.c_str());
  try {
    orthofuse::Options options;
    options.progress = [](const orthofuse::Progress& p) {
      if (p.fraction == 1.0) std::printf("  %-8s done  %s\n", p.stage.c_str(), p.message.c_str());
    };
    orthofuse::Pipeline pipeline(options);
    orthofuse::Result r;
    if (stream) {
      orthofuse::StreamConfig config = orthofuse::StreamConfigFromFlight(flight);
      config.output_dir = out;
      pipeline.Start(config);
      std::thread producer([&] { Produce(pipeline, flight); });
      producer.join();
      r = pipeline.Finish();
    } else {
      r = pipeline.Run(flight, out);
    }
    std::printf("%zu of %zu frames registered, %zu points, ortho %dx%d px at %.3f m (EPSG:%d)\n",
                r.num_registered, r.num_frames, r.num_points3D, r.ortho_width, r.ortho_height, r.ortho_gsd_m,
                r.ortho_epsg);
    std::printf("ortho: %s\n", r.ortho_path.c_str());
    if (stream)
      std::printf("Finish(): %.2f s after the last frame, %d previews\n", r.finish_wall_s, r.num_previews);
    return r.ortho_path.empty() ? 1 : 0;
  } catch (const orthofuse::InputError& e) {
    std::fprintf(stderr, "input error: %s\n", e.what());
  } catch (const orthofuse::OptionsError& e) {
    std::fprintf(stderr, "options error: %s\n", e.what());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
  }
  return 1;
}
