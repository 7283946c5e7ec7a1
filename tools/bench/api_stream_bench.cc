// Streaming latency of the public API: a flight folder replayed into
// orthofuse::Pipeline in (scaled) real time from a producer thread, then
// Finish(). Prints the time from the last pushed frame to Finish() returning
// (wall and process CPU), the previews written during the stream, and a
// batch Run() of the same folder for comparison.
//   api_stream_bench FLIGHT OUT [--speed X] [--preview-every N] [--no-batch]
//   (--speed 1 = real time, 0 = as fast as possible; default 4)
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <thread>

#include "orthofuse/api/replay.h"
#include "orthofuse/orthofuse.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/util/timer.h"

namespace {

double CpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

double LoadAverage() {
  double l = 0;
  if (std::FILE* f = std::fopen("/proc/loadavg", "r")) {
    if (std::fscanf(f, "%lf", &l) != 1) l = 0;
    std::fclose(f);
  }
  return l;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: api_stream_bench FLIGHT OUT [--speed X] [--preview-every N] [--no-batch]\n");
    return 2;
  }
  const std::string flight_dir = argv[1], out = argv[2];
  double speed = 4;
  int preview_every = 10;
  bool batch = true;
  for (int i = 3; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--speed" && i + 1 < argc) {
      speed = std::atof(argv[++i]);
    } else if (a == "--preview-every" && i + 1 < argc) {
      preview_every = std::atoi(argv[++i]);
    } else if (a == "--no-batch") {
      batch = false;
    } else {
      std::fprintf(stderr, "api_stream_bench: unknown argument '%s'\n", a.c_str());
      return 2;
    }
  }
  try {
    const orthofuse::Flight flight = orthofuse::ReadFlight(flight_dir);
    orthofuse::Options options;
    orthofuse::Options stream_options = options;
    stream_options.progress = [](const orthofuse::Progress& p) {
      if (p.stage == "preview") {
        std::printf("  preview %d at %.2f s: %d frames pushed, %s\n", p.stage_index, p.elapsed_s, p.frames_received,
                    p.message.c_str());
      }
    };
    orthofuse::Pipeline pipeline(stream_options);
    orthofuse::StreamConfig config = orthofuse::StreamConfigFromFlight(flight_dir);
    config.output_dir = out + "/stream";
    config.preview_every_frames = preview_every;
    std::printf("api_stream_bench: %s, %zu frames %dx%d, speed %.1fx, preview every %d frames, load %.1f\n",
                flight_dir.c_str(), flight.cam.frames.size(), flight.cam.model.width, flight.cam.model.height,
                speed, preview_every, LoadAverage());
    orthofuse::Timer stream_timer;
    const double cpu0 = CpuSeconds();
    pipeline.Start(config);
    orthofuse::api::ReplayOptions replay;
    replay.speed = speed;
    std::thread producer([&] { orthofuse::api::ReplayFlight(flight, pipeline, replay); });
    producer.join();
    const double stream_s = stream_timer.ElapsedSeconds(), cpu_stream = CpuSeconds() - cpu0;
    const orthofuse::StreamStatus st = pipeline.Status();
    orthofuse::Timer finish_timer;
    const double cpu1 = CpuSeconds();
    const orthofuse::Result r = pipeline.Finish();
    const double finish_s = finish_timer.ElapsedSeconds(), cpu_finish = CpuSeconds() - cpu1;
    std::printf("stream: %.2f s wall / %.2f s CPU for the playback (incl. %d previews, last error '%s')\n",
                stream_s, cpu_stream, st.previews, st.last_preview_error.c_str());
    std::printf("last frame -> Finish() returned: %.2f s wall, %.2f s CPU (load %.1f); %zu/%zu registered\n",
                finish_s, cpu_finish, LoadAverage(), r.num_registered, r.num_frames);
    for (const orthofuse::StageTiming& s : r.stages) {
      std::printf("  %-8s %6.2f s wall %6.2f s CPU\n", s.name.c_str(), s.wall_s, s.cpu_s);
    }
    if (batch) {
      orthofuse::Pipeline b(options);
      orthofuse::Timer t;
      const double c0 = CpuSeconds();
      const orthofuse::Result rb = b.Run(flight_dir, out + "/batch");
      std::printf("batch Run(): %.2f s wall, %.2f s CPU; %zu/%zu registered\n", t.ElapsedSeconds(),
                  CpuSeconds() - c0, rb.num_registered, rb.num_frames);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "api_stream_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
