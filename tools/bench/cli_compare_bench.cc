// Two builds of the CLI on the same input in one run: `BASE run INPUT OUT`
// and `NEW run INPUT OUT` alternated (base, new, base, new, ...) so that
// both see the same machine load. Per run: the stage walls and CPU times
// from its report.json (sfm, ortho, total) and the process's peak RSS and
// CPU (wait4); then the medians, the ratios new / base, and whether the
// outputs are the same bytes (ortho.tif, trajectory.txt, dtm.tif of the last
// run of each). Each run's log is OUT/<base|new>_<run>.log.
//   cli_compare_bench --base BIN --new BIN [--input DIR] [--out DIR] [--runs N] [--threads N]
//   (defaults: --input /tmp/ofm_road84/flight, --out /tmp/cli_compare_bench, 3 runs, all threads)
// E.g. main's build against a branch's, at a fixed priority:
//   nice -n -10 build/tools/bench/cli_compare_bench --base /work/main/build/tools/orthofuse/orthofuse \
//       --new build/tools/orthofuse/orthofuse
#include <fcntl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "orthofuse/report/json.h"

using namespace orthofuse;

namespace {

int Usage() {
  std::fprintf(
      stderr,
      "usage: cli_compare_bench --base BIN --new BIN [--input DIR] [--out DIR] [--runs N] [--threads N]\n");
  return 2;
}

double LoadAverage1() {
  double l[3] = {0, 0, 0};
  return getloadavg(l, 3) >= 1 ? l[0] : -1;
}

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

struct RunResult {
  bool ok = false;
  double total_wall_s = 0, total_cpu_s = 0;
  std::map<std::string, double> wall, cpu;  // by stage
  std::string ortho_summary;
  double max_rss_mb = 0, process_cpu_s = 0, process_wall_s = 0;
};

// Runs `bin run input out [--threads N]`, stdout + stderr into log.
RunResult RunOnce(const std::string& bin, const std::string& input, const std::string& out, int threads,
                  const std::string& log) {
  RunResult r;
  std::vector<std::string> args = {bin, "run", input, out};
  if (threads > 0) {
    args.push_back("--threads");
    args.push_back(std::to_string(threads));
  }
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  timespec t0{}, t1{};
  clock_gettime(CLOCK_MONOTONIC, &t0);
  const pid_t pid = fork();
  if (pid < 0) return r;
  if (pid == 0) {
    const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      dup2(fd, 1);
      dup2(fd, 2);
      close(fd);
    }
    execv(bin.c_str(), argv.data());
    _exit(127);
  }
  int status = 0;
  rusage ru{};
  if (wait4(pid, &status, 0, &ru) != pid) return r;
  clock_gettime(CLOCK_MONOTONIC, &t1);
  r.process_wall_s = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
  r.max_rss_mb = ru.ru_maxrss / 1024.0;  // KB on Linux
  r.process_cpu_s =
      ru.ru_utime.tv_sec + 1e-6 * ru.ru_utime.tv_usec + ru.ru_stime.tv_sec + 1e-6 * ru.ru_stime.tv_usec;
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    std::fprintf(stderr, "%s failed (status %d), see %s\n", bin.c_str(), status, log.c_str());
    return r;
  }
  const report::JsonValue v = report::ParseJson(Slurp(out + "/report.json"), out + "/report.json");
  r.total_wall_s = v["total_wall_s"].NumberOr(0);
  r.total_cpu_s = v["total_cpu_s"].NumberOr(0);
  for (const report::JsonValue& s : v["stages"].items()) {
    const std::string name = s["name"].StringOr("");
    r.wall[name] += s["wall_s"].NumberOr(0);
    r.cpu[name] += s["cpu_s"].NumberOr(0);
    if (name == "ortho") r.ortho_summary = s["summary"].StringOr("");
  }
  r.ok = true;
  return r;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

int main(int argc, char** argv) {
  std::string base, fresh, input = "/tmp/ofm_road84/flight", out = "/tmp/cli_compare_bench";
  int runs = 3, threads = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (i + 1 >= argc) return Usage();
    const char* v = argv[++i];
    if (a == "--base")
      base = v;
    else if (a == "--new")
      fresh = v;
    else if (a == "--input")
      input = v;
    else if (a == "--out")
      out = v;
    else if (a == "--runs")
      runs = std::max(1, std::atoi(v));
    else if (a == "--threads")
      threads = std::atoi(v);
    else
      return Usage();
  }
  if (base.empty() || fresh.empty()) return Usage();
  std::filesystem::create_directories(out);
  errno = 0;
  const int prio = getpriority(PRIO_PROCESS, 0);
  std::printf("input %s, %d runs each (alternated), threads %d, nice %d, load average %.2f at the start\n",
              input.c_str(), runs, threads, errno ? 0 : prio, LoadAverage1());
  std::printf("base %s\nnew  %s\n", base.c_str(), fresh.c_str());

  const char* labels[2] = {"base", "new"};
  const std::string bins[2] = {base, fresh};
  std::vector<RunResult> results[2];
  std::printf("%-4s %3s %8s %8s %8s %8s %8s %8s %9s %9s\n", "", "run", "sfm", "sfm cpu", "ortho", "ortho cpu",
              "total", "tot cpu", "proc wall", "peak RSS");
  for (int r = 0; r < runs; ++r) {
    for (int k = 0; k < 2; ++k) {
      const std::string dir = out + "/" + labels[k];
      const std::string log = out + "/" + labels[k] + "_" + std::to_string(r + 1) + ".log";
      const RunResult x = RunOnce(bins[k], input, dir, threads, log);
      if (!x.ok) return 1;
      results[k].push_back(x);
      std::printf("%-4s %3d %8.3f %8.3f %8.3f %8.3f %8.3f %8.3f %9.3f %6.0f MB\n", labels[k], r + 1,
                  x.wall.count("sfm") ? x.wall.at("sfm") : 0, x.cpu.count("sfm") ? x.cpu.at("sfm") : 0,
                  x.wall.count("ortho") ? x.wall.at("ortho") : 0,
                  x.cpu.count("ortho") ? x.cpu.at("ortho") : 0, x.total_wall_s, x.total_cpu_s,
                  x.process_wall_s, x.max_rss_mb);
    }
  }
  auto med = [&](int k, auto get) {
    std::vector<double> v;
    for (const RunResult& x : results[k]) v.push_back(get(x));
    return Median(v);
  };
  struct Row {
    const char* name;
    double (*get)(const RunResult&);
  };
  const Row rows[] = {
      {"sfm wall s", [](const RunResult& x) { return x.wall.count("sfm") ? x.wall.at("sfm") : 0.0; }},
      {"sfm cpu s", [](const RunResult& x) { return x.cpu.count("sfm") ? x.cpu.at("sfm") : 0.0; }},
      {"ortho wall s", [](const RunResult& x) { return x.wall.count("ortho") ? x.wall.at("ortho") : 0.0; }},
      {"ortho cpu s", [](const RunResult& x) { return x.cpu.count("ortho") ? x.cpu.at("ortho") : 0.0; }},
      {"total wall s", [](const RunResult& x) { return x.total_wall_s; }},
      {"total cpu s", [](const RunResult& x) { return x.total_cpu_s; }},
      {"process wall s", [](const RunResult& x) { return x.process_wall_s; }},
      {"peak RSS MB", [](const RunResult& x) { return x.max_rss_mb; }},
  };
  std::printf("medians of %d runs:\n%-16s %9s %9s %9s\n", runs, "", "base", "new", "new/base");
  for (const Row& row : rows) {
    const double b = med(0, row.get), n = med(1, row.get);
    std::printf("%-16s %9.3f %9.3f %9.3f\n", row.name, b, n, b > 0 ? n / b : 0.0);
  }
  std::printf("ortho (new, last run): %s\n", results[1].back().ortho_summary.c_str());
  int different = 0;
  for (const char* f : {"ortho.tif", "trajectory.txt", "dtm.tif"}) {
    const bool same = Slurp(out + "/base/" + f) == Slurp(out + "/new/" + f);
    different += !same;
    std::printf("%-15s %s\n", f, same ? "same bytes" : "DIFFERENT");
  }
  std::printf("load average %.2f at the end\n", LoadAverage1());
  return different ? 3 : 0;
}
