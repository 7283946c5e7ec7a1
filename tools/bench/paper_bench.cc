// The paper's Tables 2-4 on a simulated flight folder (`orthofuse simulate`
// output: DIR/flight + DIR/truth), and the helpers of the COLMAP side-by-side
// run (tools/bench/colmap/run_colmap.sh).
//
// Default mode, for each variant (matcher x homogenisation):
//  - shared stages, timed once: read the flight, GNSS/IMU fusion (camera
//    priors), radar DTM, pair selection, feature extraction (both cores);
//  - per variant: matching + verification (MatchFlight), incremental mapper +
//    BA (sfm::IncrementalMapper with the sensor and terrain priors), then ATE
//    against the simulator's truth (camera centres and rotations of the
//    registered frames, in the georeferenced world frame: no alignment);
//  - Table 4: the orthophoto (ortho::BuildOrthophoto on the mapper's poses,
//    unregistered frames at their prior) for the --ortho variants, and the
//    total time from reading the flight to the written GeoTIFF.
// Prints Markdown tables (wall s and process CPU s of every stage; the
// machine may be shared), the peak resident memory, and per stage the peak
// resident memory within it, the resident memory and the malloc'd bytes at
// its end (the memory lines). --batch-frames sets
// MatchFlightOptions::batch_frames (0: every frame prepared at once);
// --malloc-trim 1 calls malloc_trim(0) at every stage boundary (how much of
// the resident memory is freed heap that glibc keeps; the pipeline does not);
// --sequential-window sets PairSelectionOptions::sequential_window.
//
//   paper_bench --data DIR [--name road] [--features orb|sift]
//               [--variants bf:4,bf:0,flann:4,flann:0,bf-noprior,flann-noprior]
//               [--ortho bf:4] [--out DIR] [--seed S] [--threads N] [--batch-frames N] [--malloc-trim 0|1]
//               [--sequential-window N]
//               [--max-features N] [--fast T] [--orb-levels N] [--orb-patch PX] [--grid PX]
//   (extractor options, feature/extractor.h; defaults otherwise)
//
// COLMAP helpers (same --data):
//   paper_bench --data DIR --colmap-priors OUT_DIR
//       writes OUT_DIR/positions_enu.txt ("name x y z": the fused GNSS/IMU
//       camera centre of every frame, world ENU m, the frame model_aligner
//       aligns COLMAP's model to) and OUT_DIR/camera.txt (the OPENCV camera
//       parameters in COLMAP's pixel convention: centre of the first pixel at
//       0.5, ours at 0).
//   paper_bench --data DIR --colmap-ate MODEL_TXT_DIR [--label NAME]
//       reads COLMAP's images.txt (aligned model, text format) and prints the
//       registered-frame count and ATE vs the truth, as a Markdown row.
#include <malloc.h>
#include <sys/resource.h>
#include <time.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <omp.h>

#include "orthofuse/feature/extractor.h"
#include "orthofuse/fusion/fusion.h"
#include "orthofuse/matching/match_flight.h"
#include "orthofuse/ortho/frame_image.h"
#include "orthofuse/ortho/orthophoto.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/sfm/incremental_mapper.h"
#include "orthofuse/sfm/sensor_priors.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/terrain/radar_terrain.h"
#include "orthofuse/util/log.h"
#include "orthofuse/util/timer.h"

using namespace orthofuse;

namespace {

double CpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

// Memory per stage. Mark() returns the peak resident set since the previous
// Mark() (VmHWM of /proc/self/status, then reset by writing 5 to
// /proc/self/clear_refs) and keeps the overall peak (the reset also resets
// getrusage's ru_maxrss, so PeakRssMb() takes the larger of the two).
class MemoryMarks {
 public:
  struct Sample {
    double peak_mb = -1;  // peak RSS since the previous mark (-1: no reset possible)
    double rss_mb = 0;    // RSS now
    double heap_mb = 0;   // bytes allocated by malloc and not freed, now
  };
  bool trim = false;  // malloc_trim(0) before reading (see --malloc-trim)
  Sample Mark() {
    Sample s;
    if (trim) {
      std::ifstream f("/proc/self/status");  // the peak before trimming
      std::string line;
      while (std::getline(f, line)) {
        if (line.rfind("VmHWM:", 0) == 0) pre_trim_peak_mb_ = std::atof(line.c_str() + 6) / 1024.0;
      }
      malloc_trim(0);
    }
    std::ifstream f("/proc/self/status");
    std::string line;
    while (std::getline(f, line)) {
      if (line.rfind("VmHWM:", 0) == 0) s.peak_mb = std::atof(line.c_str() + 6) / 1024.0;
      if (line.rfind("VmRSS:", 0) == 0) s.rss_mb = std::atof(line.c_str() + 6) / 1024.0;
    }
    if (trim) s.peak_mb = std::max(s.peak_mb, pre_trim_peak_mb_);
    overall_mb_ = std::max(overall_mb_, s.peak_mb);
    const struct mallinfo2 mi = mallinfo2();
    s.heap_mb = (mi.uordblks + mi.hblkhd) / 1048576.0;
    std::ofstream clear("/proc/self/clear_refs");
    clear << "5";
    clear.flush();
    if (!clear) s.peak_mb = -1;
    return s;
  }
  double OverallMb() const { return overall_mb_; }

 private:
  double overall_mb_ = 0;
  double pre_trim_peak_mb_ = 0;
};
MemoryMarks g_memory;

double PeakRssMb() {
  g_memory.Mark();
  rusage ru;
  getrusage(RUSAGE_SELF, &ru);
  return std::max(g_memory.OverallMb(), ru.ru_maxrss / 1024.0);  // ru_maxrss is in KiB on Linux
}

// "name peak/rss/heap" of a stage, MB.
std::string FmtMemory(const char* name, const MemoryMarks::Sample& s) {
  char buf[128];
  if (s.peak_mb < 0) {
    std::snprintf(buf, sizeof(buf), "%s -/%.0f/%.0f", name, s.rss_mb, s.heap_mb);
  } else {
    std::snprintf(buf, sizeof(buf), "%s %.0f/%.0f/%.0f", name, s.peak_mb, s.rss_mb, s.heap_mb);
  }
  return buf;
}

std::string LoadAverage() {
  std::ifstream f("/proc/loadavg");
  std::string a, b, c;
  f >> a >> b >> c;
  return a + " " + b + " " + c;
}

std::vector<std::string> SplitList(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

// Wall and CPU time of a stage.
struct Span {
  double wall_s = 0, cpu_s = 0;
  Span& operator+=(const Span& o) {
    wall_s += o.wall_s;
    cpu_s += o.cpu_s;
    return *this;
  }
};

class Stopwatch {
 public:
  Stopwatch() : cpu0_(CpuSeconds()) {}
  Span Stop() const { return {timer_.ElapsedSeconds(), CpuSeconds() - cpu0_}; }

 private:
  Timer timer_;
  double cpu0_;
};

std::string Fmt(const Span& s) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.2f (%.2f)", s.wall_s, s.cpu_s);
  return buf;
}

// A matcher variant "bf:4" = guided BF with homogenisation 4 per block;
// "bf-noprior" = unguided (no homogenisation: it needs the prior's blocks).
struct Variant {
  std::string name;  // as given
  matching::MatcherKind kind = matching::MatcherKind::kGuidedBruteForce;
  int homogenize = 0;
};

Variant ParseVariant(const std::string& s) {
  Variant v;
  v.name = s;
  const size_t colon = s.find(':');
  const std::string matcher = s.substr(0, colon);
  if (!matching::ParseMatcherKind(matcher, &v.kind)) {
    throw std::invalid_argument("unknown matcher '" + matcher + "' in variant '" + s + "'");
  }
  if (colon != std::string::npos) {
    v.homogenize = std::atoi(s.c_str() + colon + 1);
    if (v.homogenize < 0) throw std::invalid_argument("negative homogenisation in variant '" + s + "'");
    if (!matching::IsGuided(v.kind) && v.homogenize > 0) {
      throw std::invalid_argument("variant '" + s + "': homogenisation needs a guided matcher");
    }
  }
  return v;
}

std::string VariantLabel(const Variant& v) {
  std::string label = v.name.substr(0, v.name.find(':'));
  if (matching::IsGuided(v.kind)) {
    label += v.homogenize ? ", homog. " + std::to_string(v.homogenize) : ", no homog.";
  }
  return label;
}

// ATE of poses against the truth (same frame ids): RMSE of camera centres
// (m) and rotation angles (deg).
struct Ate {
  size_t n = 0;
  double trans_rmse_m = 0, rot_rmse_deg = 0, trans_max_m = 0;
};

void AddAte(const Rigid3d& est, const Rigid3d& truth, Ate* a) {
  const double dt = (est.translation - truth.translation).norm();
  const double dr = RotationDistanceRad(est.rotation, truth.rotation) * 180.0 / M_PI;
  a->trans_rmse_m += dt * dt;
  a->rot_rmse_deg += dr * dr;
  a->trans_max_m = std::max(a->trans_max_m, dt);
  ++a->n;
}

void FinishAte(Ate* a) {
  if (a->n == 0) return;
  a->trans_rmse_m = std::sqrt(a->trans_rmse_m / a->n);
  a->rot_rmse_deg = std::sqrt(a->rot_rmse_deg / a->n);
}

struct Args {
  std::string data, name, out, colmap_priors, colmap_ate, label = "colmap";
  std::string features = "orb";
  std::vector<std::string> variants{"bf:4", "bf:0", "flann:4", "flann:0", "bf-noprior", "flann-noprior"};
  std::vector<std::string> ortho{"bf:4"};
  uint64_t seed = 1;
  int threads = 0;
  int batch_frames = -1;  // MatchFlightOptions::batch_frames; -1: its default
  bool malloc_trim = false;  // malloc_trim(0) at every memory mark
  int sequential_window = -1;  // PairSelectionOptions::sequential_window; -1: its default
  feature::ExtractorOptions extractor;  // kind from `features`; the flags below override defaults
};

[[noreturn]] void Usage(int code) {
  std::fprintf(code ? stderr : stdout,
               "usage: paper_bench --data DIR [--name NAME] [--features orb|sift] [--variants V,...]\n"
               "                   [--ortho V,...|none] [--out DIR] [--seed S] [--threads N] [--batch-frames N]\n"
               "                   [--malloc-trim 0|1] [--sequential-window N]\n"
               "                   [--max-features N] [--fast T] [--orb-levels N] [--orb-patch PX] [--grid PX]\n"
               "       paper_bench --data DIR --colmap-priors OUT_DIR\n"
               "       paper_bench --data DIR --colmap-ate MODEL_TXT_DIR [--label NAME]\n"
               "variants: bf, flann (guided) with :H homogenisation per block (bf:4, bf:0), bf-noprior,\n"
               "flann-noprior (unguided)\n");
  std::exit(code);
}

Args Parse(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    if (k == "--help") Usage(0);
    if (i + 1 >= argc) {
      std::fprintf(stderr, "paper_bench: %s needs a value\n", k.c_str());
      Usage(2);
    }
    const std::string v = argv[++i];
    if (k == "--data") a.data = v;
    else if (k == "--name") a.name = v;
    else if (k == "--features") a.features = v;
    else if (k == "--variants") a.variants = SplitList(v);
    else if (k == "--ortho") a.ortho = v == "none" ? std::vector<std::string>{} : SplitList(v);
    else if (k == "--out") a.out = v;
    else if (k == "--seed") a.seed = std::strtoull(v.c_str(), nullptr, 10);
    else if (k == "--threads") a.threads = std::atoi(v.c_str());
    else if (k == "--batch-frames") a.batch_frames = std::atoi(v.c_str());
    else if (k == "--malloc-trim") a.malloc_trim = v == "1";
    else if (k == "--sequential-window") a.sequential_window = std::atoi(v.c_str());
    else if (k == "--colmap-priors") a.colmap_priors = v;
    else if (k == "--colmap-ate") a.colmap_ate = v;
    else if (k == "--label") a.label = v;
    else if (k == "--max-features") a.extractor.max_features = std::atoi(v.c_str());
    else if (k == "--fast") a.extractor.orb.fast_threshold = std::atoi(v.c_str());
    else if (k == "--orb-levels") a.extractor.orb.num_levels = std::atoi(v.c_str());
    else if (k == "--orb-patch") a.extractor.orb.patch_size = std::atoi(v.c_str());
    else if (k == "--grid") a.extractor.grid_cell_px = std::atoi(v.c_str());
    else {
      std::fprintf(stderr, "paper_bench: unknown option %s\n", k.c_str());
      Usage(2);
    }
  }
  if (a.data.empty()) Usage(2);
  if (a.name.empty()) a.name = std::filesystem::path(a.data).filename().string();
  if (a.out.empty()) a.out = (std::filesystem::temp_directory_path() / ("paper_bench_" + a.name)).string();
  return a;
}

int WriteColmapPriors(const Args& args) {
  const Flight flight = ReadFlight(args.data + "/flight");
  const LocalFrame frame(flight.Origin());
  const fusion::FusedTrajectory traj = fusion::FuseFlight(flight, frame, fusion::FusionOptions(), nullptr);
  const std::vector<fusion::PoseWithCovariance> cams = fusion::CameraPriors(flight, traj);
  std::filesystem::create_directories(args.colmap_priors);
  std::ofstream pos(args.colmap_priors + "/positions_enu.txt");
  pos.precision(10);
  for (size_t i = 0; i < cams.size(); ++i) {
    const Eigen::Vector3d& c = cams[i].world_from_x.translation;
    pos << flight.cam.frames[i].filename << ' ' << c.x() << ' ' << c.y() << ' ' << c.z() << '\n';
  }
  const CameraModel& m = flight.cam.model;
  std::ofstream cam(args.colmap_priors + "/camera.txt");
  cam.precision(12);
  cam << m.fx << ',' << m.fy << ',' << m.cx + 0.5 << ',' << m.cy + 0.5 << ',' << m.k1 << ',' << m.k2 << ',' << m.p1
      << ',' << m.p2 << '\n';
  if (!pos || !cam) {
    std::fprintf(stderr, "paper_bench: cannot write %s\n", args.colmap_priors.c_str());
    return 1;
  }
  std::printf("wrote %zu positions and the camera to %s\n", cams.size(), args.colmap_priors.c_str());
  return 0;
}

// COLMAP images.txt: per image "IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME"
// (cam_from_world) then one line of 2D points.
int ColmapAte(const Args& args) {
  const Flight flight = ReadFlight(args.data + "/flight");
  const sim::LoadedTruth truth = sim::LoadTruth(args.data + "/truth");
  std::map<std::string, size_t> index;
  for (size_t i = 0; i < flight.cam.frames.size(); ++i) index[flight.cam.frames[i].filename] = i;
  const std::string path = args.colmap_ate + "/images.txt";
  std::ifstream f(path);
  if (!f) {
    std::fprintf(stderr, "paper_bench: cannot read %s\n", path.c_str());
    return 1;
  }
  std::string line;
  Ate ate;
  int line_no = 0;
  bool header_line = true;
  while (std::getline(f, line)) {
    ++line_no;
    if (line.empty() || line[0] == '#') continue;
    if (!header_line) {  // the 2D points of the previous image
      header_line = true;
      continue;
    }
    header_line = false;
    std::istringstream ss(line);
    long id, cam_id;
    double qw, qx, qy, qz, tx, ty, tz;
    std::string name;
    if (!(ss >> id >> qw >> qx >> qy >> qz >> tx >> ty >> tz >> cam_id >> name)) {
      std::fprintf(stderr, "paper_bench: %s:%d: not an image line\n", path.c_str(), line_no);
      return 1;
    }
    const auto it = index.find(name);
    if (it == index.end()) {
      std::fprintf(stderr, "paper_bench: %s:%d: image '%s' is not a frame of the flight\n", path.c_str(), line_no,
                   name.c_str());
      return 1;
    }
    Rigid3d cam_from_world;
    cam_from_world.rotation = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
    cam_from_world.translation = Eigen::Vector3d(tx, ty, tz);
    AddAte(cam_from_world.Inverse(), truth.truth.world_from_cam[it->second], &ate);
  }
  FinishAte(&ate);
  std::printf("| %s | %zu/%zu | %.2f | %.2f | %.4f |\n", args.label.c_str(), ate.n, flight.cam.frames.size(),
              100 * ate.trans_rmse_m, 100 * ate.trans_max_m, ate.rot_rmse_deg);
  return 0;
}

struct VariantResult {
  Variant v;
  Span match, mapper, ortho;
  size_t verified_pairs = 0, inliers = 0, points = 0, registered = 0, observations = 0;
  double rmse_px = 0;
  Ate ate;
  bool has_ortho = false;
  double ortho_coverage = 0;
  int ortho_w = 0, ortho_h = 0;
  size_t ortho_frames_alive_max = 0, ortho_band_frames_max = 0;  // OrthoReport
  std::string error;  // non-empty if the variant failed
  matching::MatchFlightStats match_stats;
  std::string verify_breakdown;
  std::vector<std::string> memory;  // FmtMemory of the variant's stages
};

int RunTables(const Args& args) {
  SetLogLevel(LogLevel::kWarning);
  if (args.threads > 0) omp_set_num_threads(args.threads);
  g_memory.trim = args.malloc_trim;
  std::vector<Variant> variants;
  for (const std::string& s : args.variants) variants.push_back(ParseVariant(s));
  for (const std::string& s : args.ortho) ParseVariant(s);  // validate early
  const double cpu_start = CpuSeconds();
  Timer total_timer;
  std::printf("paper_bench: %s (%s), features %s, %d threads; load average %s\n", args.name.c_str(),
              args.data.c_str(), args.features.c_str(), omp_get_max_threads(), LoadAverage().c_str());

  // Shared stages.
  std::vector<std::string> memory_log;  // per stage: peak within / RSS at the end / malloc'd at the end, MB
  memory_log.push_back(FmtMemory("start", g_memory.Mark()));
  Stopwatch sw;
  const Flight flight = ReadFlight(args.data + "/flight");
  const Span read_span = sw.Stop();
  memory_log.push_back(FmtMemory("read", g_memory.Mark()));
  sw = Stopwatch();
  const LocalFrame frame(flight.Origin());
  fusion::FusionReport fusion_report;
  const fusion::FusedTrajectory traj = fusion::FuseFlight(flight, frame, fusion::FusionOptions(), &fusion_report);
  const std::vector<fusion::PoseWithCovariance> cams = fusion::CameraPriors(flight, traj);
  const Span fuse_span = sw.Stop();
  memory_log.push_back(FmtMemory("fusion", g_memory.Mark()));
  sw = Stopwatch();
  terrain::RadarTerrainReport treport;
  const terrain::Terrain dtm = terrain::BuildRadarTerrain(
      *flight.radar, [&](int64_t t) { return traj.WorldFromBody(t); }, terrain::RadarTerrainOptions(), &treport);
  const Span dtm_span = sw.Stop();
  memory_log.push_back(FmtMemory("radar DTM", g_memory.Mark()));

  const sim::LoadedTruth truth = sim::LoadTruth(args.data + "/truth");
  if (truth.truth.world_from_cam.size() != flight.cam.frames.size()) {
    std::fprintf(stderr, "paper_bench: truth has %zu camera poses, the flight %zu frames\n",
                 truth.truth.world_from_cam.size(), flight.cam.frames.size());
    return 1;
  }
  Ate prior_ate;
  std::vector<matching::CameraPrior> mpriors(cams.size());
  for (size_t i = 0; i < cams.size(); ++i) {
    mpriors[i].world_from_cam = cams[i].world_from_x;
    mpriors[i].covariance = cams[i].covariance;
    AddAte(cams[i].world_from_x, truth.truth.world_from_cam[i], &prior_ate);
  }
  FinishAte(&prior_ate);
  const double fallback_h = 0.5 * (dtm.min_height_m() + dtm.max_height_m());
  const matching::Ground ground{&dtm, fallback_h};

  memory_log.push_back(FmtMemory("truth + priors", g_memory.Mark()));
  sw = Stopwatch();
  matching::PairSelectionOptions popt;
  if (args.sequential_window >= 0) popt.sequential_window = args.sequential_window;
  const std::vector<matching::ImagePair> pairs = matching::SelectPairs(mpriors, flight.cam.model, ground, popt);
  const Span pairs_span = sw.Stop();
  memory_log.push_back(FmtMemory("pairs", g_memory.Mark()));

  feature::ExtractorOptions eopt = args.extractor;
  if (!feature::ParseFeatureKind(args.features, &eopt.kind)) {
    std::fprintf(stderr, "paper_bench: unknown feature kind '%s'\n", args.features.c_str());
    return 2;
  }
  sw = Stopwatch();
  feature::ExtractionStats es;
  const std::vector<feature::FeatureSet> features = feature::ExtractFlightFeatures(flight, eopt, &es);
  const Span extract_span = sw.Stop();
  memory_log.push_back(FmtMemory("extraction", g_memory.Mark()));
  {
    std::string mem;
    for (const std::string& m : memory_log) mem += (mem.empty() ? "" : ", ") + m;
    std::printf("shared memory MB (peak within / RSS at end / malloc'd at end): %s\n", mem.c_str());
  }
  std::printf("shared: read %s, fuse %s, radar DTM %s, pairs %s (%zu pairs), extraction %s (%.0f features/frame); "
              "wall (CPU) s\n",
              Fmt(read_span).c_str(), Fmt(fuse_span).c_str(), Fmt(dtm_span).c_str(), Fmt(pairs_span).c_str(),
              pairs.size(), Fmt(extract_span).c_str(),
              static_cast<double>(es.num_features) / std::max<size_t>(1, es.num_frames));

  const std::vector<sfm::ImagePrior> priors = sfm::MakeImagePriors(flight, frame, cams, {});
  const terrain::Terrain* dtm_ptr = &dtm;
  const sfm::TerrainHeightFn terrain_fn = [dtm_ptr](double x, double y) { return dtm_ptr->Height(x, y); };
  std::filesystem::create_directories(args.out);

  std::vector<VariantResult> results;
  for (const Variant& v : variants) {
    VariantResult r;
    r.v = v;
    try {
      matching::MatchFlightOptions mopt;
      mopt.seed = args.seed;
      mopt.matcher.kind = v.kind;
      mopt.matcher.guided.homogenize_per_block = v.homogenize;
      if (args.batch_frames >= 0) mopt.batch_frames = args.batch_frames;
      matching::MatchFlightStats ms;
      sw = Stopwatch();
      const std::vector<matching::PairMatches> matches =
          matching::MatchFlight(features, mpriors, flight.cam.model, ground, pairs, mopt, &ms);
      r.match = sw.Stop();
      r.verified_pairs = ms.num_verified;
      r.inliers = ms.num_inliers;
      r.match_stats = ms;
      {
        // Where verification time goes (thread seconds, summed per pair).
        double sec[2][2] = {{0, 0}, {0, 0}};  // [sequential][verified]
        size_t cnt[2][2] = {{0, 0}, {0, 0}}, few = 0;
        for (size_t k = 0; k < matches.size(); ++k) {
          const int sq = pairs[k].sequential ? 1 : 0, ok = matches[k].verified ? 1 : 0;
          sec[sq][ok] += matches[k].verify_seconds;
          ++cnt[sq][ok];
          few += matches[k].num_putative < static_cast<uint32_t>(mopt.verify.min_inliers);
        }
        char buf[512];
        std::snprintf(buf, sizeof(buf),
                      "verify thread-s (pairs): sequential verified %.2f (%zu), sequential unverified %.2f (%zu), "
                      "cross-strip verified %.2f (%zu), cross-strip unverified %.2f (%zu); %zu pairs with fewer "
                      "putative matches than verify.min_inliers",
                      sec[1][1], cnt[1][1], sec[1][0], cnt[1][0], sec[0][1], cnt[0][1], sec[0][0], cnt[0][0], few);
        r.verify_breakdown = buf;
        // Sequential pairs by frame offset: unverified / all, putative matches per pair, verify thread-s.
        std::map<uint32_t, std::array<double, 4>> by_offset;
        for (size_t k = 0; k < matches.size(); ++k) {
          if (!pairs[k].sequential) continue;
          std::array<double, 4>& o = by_offset[pairs[k].b - pairs[k].a];
          o[0] += !matches[k].verified;
          o[1] += 1;
          o[2] += matches[k].num_putative;
          o[3] += matches[k].verify_seconds;
        }
        r.verify_breakdown += "; sequential by offset (unverified/pairs, putative per pair, verify thread-s):";
        for (const auto& [off, o] : by_offset) {
          std::snprintf(buf, sizeof(buf), " +%u %.0f/%.0f %.0f %.2f", off, o[0], o[1], o[2] / o[1], o[3]);
          r.verify_breakdown += buf;
        }
      }
      r.memory.push_back(FmtMemory("matching", g_memory.Mark()));

      sfm::IncrementalMapperOptions mo;
      mo.seed = args.seed;
      mo.num_threads = omp_get_max_threads();
      sw = Stopwatch();
      sfm::Reconstruction rec = sfm::MakeReconstruction(flight, features, priors);
      sfm::IncrementalMapper mapper(mo, terrain_fn);
      const sfm::MapperSummary summary = mapper.Run(matches, &rec);
      r.mapper = sw.Stop();
      r.memory.push_back(FmtMemory("mapper", g_memory.Mark()));
      r.points = summary.num_points3D;
      r.observations = summary.num_observations;
      r.registered = summary.num_registered;
      r.rmse_px = summary.reprojection_rmse_px;
      std::vector<Rigid3d> world_from_cam(rec.NumImages());
      for (const sfm::Image& im : rec.images()) {
        world_from_cam[im.image_id] = im.world_from_cam();
        if (im.registered) AddAte(im.world_from_cam(), truth.truth.world_from_cam[im.image_id], &r.ate);
      }
      FinishAte(&r.ate);

      if (std::find(args.ortho.begin(), args.ortho.end(), v.name) != args.ortho.end()) {
        sw = Stopwatch();
        const std::string tif = args.out + "/ortho_" + v.name.substr(0, v.name.find(':')) + "_h" +
                                std::to_string(v.homogenize) + ".tif";
        const ortho::OrthoReport orep = ortho::BuildOrthophoto(ortho::FramesFromFlight(flight.cam), flight.cam.model,
                                                               world_from_cam, dtm, frame, ortho::OrthoOptions(), tif);
        r.ortho = sw.Stop();
        r.memory.push_back(FmtMemory("orthophoto", g_memory.Mark()));
        r.has_ortho = true;
        r.ortho_coverage = orep.coverage;
        r.ortho_frames_alive_max = orep.frames_alive_max;
        r.ortho_band_frames_max = orep.band_frames_max;
        r.ortho_w = orep.width;
        r.ortho_h = orep.height;
      }
    } catch (const std::exception& e) {
      r.error = e.what();
    }
    std::printf("  %-24s match %s, mapper %s, %zu/%zu pairs verified, %zu inliers, %zu points, %zu/%zu registered, "
                "ATE %.2f cm / %.4f deg%s%s\n",
                VariantLabel(v).c_str(), Fmt(r.match).c_str(), Fmt(r.mapper).c_str(), r.verified_pairs, pairs.size(),
                r.inliers, r.points, r.registered, flight.cam.frames.size(), 100 * r.ate.trans_rmse_m,
                r.ate.rot_rmse_deg, r.error.empty() ? "" : "; FAILED: ", r.error.c_str());
    r.memory.push_back(FmtMemory("variant end", g_memory.Mark()));
    std::string mem;
    for (const std::string& m : r.memory) mem += (mem.empty() ? "" : ", ") + m;
    std::printf("    memory MB (peak within / RSS at end / malloc'd at end): %s; matching: %zu batches, peak %zu "
                "prepared frames (%.1f MB), %zu putative matches; prepare %.2f s, match %.2f s, verify %.2f s wall\n",
                mem.c_str(), r.match_stats.num_batches, r.match_stats.peak_prepared_frames,
                r.match_stats.peak_prepared_bytes / 1e6, r.match_stats.peak_putative_matches,
                r.match_stats.prepare_seconds, r.match_stats.match_seconds, r.match_stats.verify_seconds);
    std::printf("    %s\n", r.verify_breakdown.c_str());
    if (r.has_ortho) {
      std::printf("    orthophoto %dx%d px: frames alive at most %zu, frames of one band at most %zu\n", r.ortho_w,
                  r.ortho_h, r.ortho_frames_alive_max, r.ortho_band_frames_max);
    }
    std::fflush(stdout);
    results.push_back(r);
  }

  const size_t n = flight.cam.frames.size();
  std::printf("\nload average at the end: %s; peak resident memory %.0f MB; whole run %.1f s wall, %.1f s CPU\n\n",
              LoadAverage().c_str(), PeakRssMb(), total_timer.ElapsedSeconds(), CpuSeconds() - cpu_start);

  std::printf("Table 2 (%s, %zu frames %dx%d, %s features): wall s (process CPU s); total = extraction + matching "
              "+ mapper\n\n",
              args.name.c_str(), n, flight.cam.model.width, flight.cam.model.height, args.features.c_str());
  std::printf("| variant | extraction s | matching + verification s | mapper + BA s | total s | verified pairs | "
              "inliers | 3D points | registered |\n|---|---|---|---|---|---|---|---|---|\n");
  for (const VariantResult& r : results) {
    Span total = extract_span;
    total += r.match;
    total += r.mapper;
    if (!r.error.empty()) {
      std::printf("| %s | failed: %s |||||||\n", VariantLabel(r.v).c_str(), r.error.c_str());
      continue;
    }
    std::printf("| %s | %s | %s | %s | %s | %zu/%zu | %zu | %zu | %zu/%zu |\n", VariantLabel(r.v).c_str(),
                Fmt(extract_span).c_str(), Fmt(r.match).c_str(), Fmt(r.mapper).c_str(), Fmt(total).c_str(),
                r.verified_pairs, pairs.size(), r.inliers, r.points, r.registered, n);
  }

  std::printf("\nTable 3 (%s): ATE of the registered frames against the simulator's truth, georeferenced (no "
              "alignment)\n\n",
              args.name.c_str());
  std::printf("| variant | registered | ATE translation RMSE cm | max cm | ATE rotation RMSE deg | reprojection RMSE "
              "px |\n|---|---|---|---|---|---|\n");
  std::printf("| GNSS/IMU priors only | %zu/%zu | %.2f | %.2f | %.4f | - |\n", prior_ate.n, n,
              100 * prior_ate.trans_rmse_m, 100 * prior_ate.trans_max_m, prior_ate.rot_rmse_deg);
  for (const VariantResult& r : results) {
    if (!r.error.empty()) continue;
    std::printf("| %s | %zu/%zu | %.2f | %.2f | %.4f | %.3f |\n", VariantLabel(r.v).c_str(), r.ate.n, n,
                100 * r.ate.trans_rmse_m, 100 * r.ate.trans_max_m, r.ate.rot_rmse_deg, r.rmse_px);
  }

  Span prep = read_span;
  prep += fuse_span;
  prep += dtm_span;
  prep += pairs_span;
  std::printf("\nTable 4 (%s): time to a finished orthophoto (GeoTIFF written), wall s (process CPU s); "
              "inputs = read + fusion + radar DTM + pair selection; coverage = covered fraction of the output raster "
              "(its bounding rectangle, not the flown footprint)\n\n",
              args.name.c_str());
  std::printf("| variant | inputs s | extraction s | matching s | mapper s | orthophoto s | total s | per frame s | "
              "orthophoto px | coverage |\n|---|---|---|---|---|---|---|---|---|---|\n");
  for (const VariantResult& r : results) {
    if (!r.has_ortho) continue;
    Span total = prep;
    total += extract_span;
    total += r.match;
    total += r.mapper;
    total += r.ortho;
    std::printf("| %s | %s | %s | %s | %s | %s | %s | %.3f | %dx%d | %.3f |\n", VariantLabel(r.v).c_str(),
                Fmt(prep).c_str(), Fmt(extract_span).c_str(), Fmt(r.match).c_str(), Fmt(r.mapper).c_str(),
                Fmt(r.ortho).c_str(), Fmt(total).c_str(), total.wall_s / n, r.ortho_w, r.ortho_h, r.ortho_coverage);
  }
  // One row of the scaling table (run_paper_tables.sh: one process per flight
  // length, so the peak memory is this length's): the first --ortho variant.
  for (const VariantResult& r : results) {
    if (!r.has_ortho || !r.error.empty()) continue;
    Span total = prep;
    total += extract_span;
    total += r.match;
    total += r.mapper;
    total += r.ortho;
    const double ms = 1e3 / n;
    std::printf("\nscaling row: | %zu | %dx%d | %s | %.1f | %.1f | %.1f | %.1f | %.1f | %.1f | %.1f | %.0f | %zu/%zu | %.2f |\n",
                n, flight.cam.model.width, flight.cam.model.height, VariantLabel(r.v).c_str(), prep.wall_s * ms,
                extract_span.wall_s * ms, r.match.wall_s * ms, r.mapper.wall_s * ms, r.ortho.wall_s * ms,
                total.wall_s * ms, total.cpu_s * ms, PeakRssMb(), r.registered, n, 100 * r.ate.trans_rmse_m);
    break;
  }
  for (const VariantResult& r : results) {
    if (!r.error.empty()) return 1;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const Args args = Parse(argc, argv);
  try {
    if (!args.colmap_priors.empty()) return WriteColmapPriors(args);
    if (!args.colmap_ate.empty()) return ColmapAte(args);
    return RunTables(args);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "paper_bench: %s\n", e.what());
    return 1;
  }
}
