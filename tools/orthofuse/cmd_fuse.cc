// orthofuse fuse FLIGHT OUT: GNSS/IMU EKF + smoother -> camera prior poses.
#include <cstdio>
#include <string>

#include "args.h"
#include "commands.h"
#include "orthofuse/fusion/fusion.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/util/log.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace cli {

int RunFuse(int argc, char** argv) {
  ArgParser p(
      "orthofuse fuse FLIGHT OUT [options]",
      "Fuses the IMU and GNSS of a flight (error-state EKF, then RTS smoothing) and writes the prior\n"
      "camera pose of every frame: OUT/prior_trajectory.txt (TUM: t_seconds tx ty tz qx qy qz qw,\n"
      "camera-to-world, world = ENU at the flight origin) and OUT/prior_sigmas.csv (1-sigma position\n"
      "and rotation per frame).");
  p.Positional("FLIGHT", "flight folder (docs: flight_format.md)");
  p.Positional("OUT", "output folder (created if missing)");
  p.Flag("--online", "forward filter only, no backward smoothing pass");
  p.Flag("--no-heading", "ignore the dual-antenna heading (yaw from the GNSS track)");
  p.Flag("--no-gating", "fuse every fix (no chi-square innovation gate)");
  p.Option("--gnss-sigma-scale", "X", "multiply the per-fix GNSS sigmas by X", "1");
  p.Flag("--quiet", "print errors only");
  if (!p.Parse(argc, argv)) return p.exit_code();
  if (p.Has("--quiet")) SetLogLevel(LogLevel::kError);

  fusion::FusionOptions options;
  options.online = p.Has("--online");
  options.gnss.use_heading = !p.Has("--no-heading");
  options.gating.enabled = !p.Has("--no-gating");
  options.gnss.sigma_scale = p.GetDouble("--gnss-sigma-scale", 0.1, 1000);

  Timer timer;
  FlightReadOptions read_options;
  read_options.check_frames = false;  // the poses do not need the pixels
  const Flight flight = ReadFlight(p.Get("FLIGHT"), read_options);
  const LocalFrame frame(flight.Origin());
  fusion::FusionReport report;
  const fusion::FusedTrajectory trajectory = fusion::FuseFlight(flight, frame, options, &report);
  const std::vector<fusion::PoseWithCovariance> cams = fusion::CameraPriors(flight, trajectory);
  const std::string out = p.Get("OUT");
  fusion::WriteCameraPriors(flight, frame, cams, out);

  if (!p.Has("--quiet")) {
    std::printf("%s\n", report.Summary().c_str());
    std::printf("wrote %zu camera priors to %s/%s and %s/%s (%.3f s total)\n", cams.size(), out.c_str(),
                fusion::kPriorTrajectoryFile, out.c_str(), fusion::kPriorSigmasFile, timer.ElapsedSeconds());
  }
  return kOk;
}

}  // namespace cli
}  // namespace orthofuse
