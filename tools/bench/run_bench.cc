// End-to-end speed of `orthofuse run` (pipeline::Run) on the flight:
// the simulated 84-frame 1920x1080 RTK road flight (sim defaults, seed 1),
// rendered with `orthofuse simulate` semantics into DIR (flight/ + truth/)
// if it is not there yet. Prints the stage breakdown (wall and process CPU
// time), the total, and the accuracy against the truth: ATE of the SfM and
// of the prior trajectory, ortho geolocation RMS (GSD and m) and coverage,
// DTM error. The evaluation is not timed as part of the run.
//   run_bench [--dir DIR] [--out OUT] [--threads N] [--runs N] [--no-evaluate]
//   (defaults: --dir /tmp/ofm_road84, --out DIR/run_bench_out, all threads, 1 run)
#include <omp.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "orthofuse/io/geotiff.h"
#include "orthofuse/ortho/evaluate.h"
#include "orthofuse/ortho/tum.h"
#include "orthofuse/pipeline/pipeline.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/util/timer.h"

using namespace orthofuse;

namespace {

int Usage() {
  std::fprintf(stderr, "usage: run_bench [--dir DIR] [--out OUT] [--threads N] [--runs N] [--no-evaluate]\n");
  return 2;
}

double LoadAverage1() {
  double l[3] = {0, 0, 0};
  return getloadavg(l, 3) >= 1 ? l[0] : -1;
}

}  // namespace

int main(int argc, char** argv) {
  std::string dir = "/tmp/ofm_road84", out;
  int threads = 0, runs = 1;
  bool evaluate = true;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--no-evaluate") {
      evaluate = false;
      continue;
    }
    if (i + 1 >= argc) return Usage();
    const char* v = argv[++i];
    if (a == "--dir")
      dir = v;
    else if (a == "--out")
      out = v;
    else if (a == "--threads")
      threads = std::atoi(v);
    else if (a == "--runs")
      runs = std::max(1, std::atoi(v));
    else
      return Usage();
  }
  if (out.empty()) out = dir + "/run_bench_out";

  if (!std::filesystem::exists(dir + "/flight/flight.yaml") || !std::filesystem::exists(dir + "/truth")) {
    sim::SimOptions o;  // the flight: road, 84 frames of 1920x1080, RTK, seed 1
    Timer t;
    sim::WriteSimulation(sim::Simulate(o), dir);
    std::printf("rendered the 84-frame road flight into %s in %.1f s\n", dir.c_str(), t.ElapsedSeconds());
  }

  pipeline::PipelineOptions options;
  options.threads = threads;
  options.progress = pipeline::PlainProgressPrinter(stdout);
  std::printf("flight %s, threads %d, load average %.2f at the start\n", (dir + "/flight").c_str(),
              threads > 0 ? threads : omp_get_max_threads(), LoadAverage1());
  pipeline::PipelineReport report;
  for (int r = 0; r < runs; ++r) {
    report = pipeline::Run(dir + "/flight", out, options);
    std::printf("run %d:\n%-8s %9s %9s  %s\n", r + 1, "stage", "wall s", "cpu s", "summary");
    for (const pipeline::StageReport& s : report.stages) {
      std::printf("%-8s %9.3f %9.3f  %s\n", s.name.c_str(), s.wall_s, s.cpu_s, s.summary.c_str());
    }
    std::printf("%-8s %9.3f %9.3f  (load average %.2f at the end)\n", "total", report.total_wall_s,
                report.total_cpu_s, LoadAverage1());
  }
  std::printf("%s", report.Summary().c_str());

  if (evaluate) {
    Timer t;
    const sim::LoadedTruth truth = sim::LoadTruth(dir + "/truth");
    const LocalFrame frame(truth.options.origin);
    for (const char* name : {"trajectory.txt", "prior_trajectory.txt"}) {
      const ortho::AteResult a =
          ortho::EvaluateTrajectory(ortho::ReadTumTrajectory(out + "/" + name), truth.truth, frame);
      std::printf(
          "ATE %-20s rms %.4f m (horizontal %.4f, vertical %.4f), max %.4f m, rotation rms %.4f deg, %zu "
          "poses\n",
          name, a.rms_m, a.rms_horizontal_m, a.rms_vertical_m, a.max_m, a.rms_rotation_deg, a.matched);
    }
    const std::string tif = out + "/ortho.tif";
    const ortho::OrthoImage img = ortho::OrthoFromGeoTiff(io::ReadGeoTiff(tif), tif);
    const ortho::MapProjection proj(frame, img.geo.epsg);
    const ortho::GeolocationResult g = ortho::EvaluateGeolocation(img, proj, *truth.scene, {});
    FlightReadOptions ro;
    ro.check_frames = false;
    const ortho::CoverageResult c = ortho::EvaluateCoverage(
        img, proj, *truth.scene, ReadFlight(dir + "/flight", ro).cam.model, truth.truth.world_from_cam, 8);
    const ortho::DtmErrorResult d = ortho::EvaluateDtm(io::ReadGeoTiff(out + "/dtm.tif"), proj, *truth.scene);
    std::printf(
        "ortho geolocation rms %.3f GSD (%.4f m), p95 %.3f GSD over %zu of %zu patches; coverage %.2f %% of "
        "the "
        "flown footprint\ndtm error rms %.3f m, mean %.3f m over %zu cells\n(evaluation %.1f s)\n",
        g.rms_px, g.rms_m, g.p95_px, g.patches_used, g.patches_tried, 100.0 * c.fraction, d.rms_m, d.mean_m,
        d.cells, t.ElapsedSeconds());
  }
  return 0;
}
