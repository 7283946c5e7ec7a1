// TUM trajectory files ("t_seconds tx ty tz qx qy qz qw", Hamilton
// quaternion, '#' comments), as `orthofuse fuse` (prior_trajectory.txt) and
// `orthofuse sfm` (trajectory.txt) write them: camera-to-world poses
// (world_from_cam) of the frames, world = ENU at the origin named in a
// header line "... world = ENU at lat <deg> deg, lon <deg> deg, h <m> m ...".
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/geometry/rigid3.h"

namespace orthofuse {
namespace ortho {

struct TumPose {
  int64_t t_ns = 0;      // exact: the seconds field is parsed as decimal digits
  Rigid3d world_from_x;  // x = camera for our files
};

struct TumTrajectory {
  std::vector<TumPose> poses;           // file order
  std::optional<GeodeticPoint> origin;  // from the header, when it names one
};

// Throws InputError naming the file and line for a malformed line (field
// count, number, non-unit quaternion, timestamps not increasing).
TumTrajectory ReadTumTrajectory(const std::string& path);

// Writes a trajectory (atomically) with the header line naming the origin.
void WriteTumTrajectory(const std::string& path, const TumTrajectory& trajectory, const std::string& comment);

// The pose of every frame time: the trajectory pose whose time is within
// tolerance_ns of it, else (when interpolate) the interpolation between the
// two poses around it if they are at most max_gap_ns apart, else a pose with
// NaN translation (the frame counts as not registered).
std::vector<Rigid3d> PosesAtTimes(const TumTrajectory& trajectory, const std::vector<int64_t>& t_ns,
                                  int64_t tolerance_ns = 1000000, bool interpolate = false,
                                  int64_t max_gap_ns = 2000000000);

// "12.000000345" -> 12000000345; false if not a decimal number of seconds.
bool ParseSecondsToNs(const std::string& text, int64_t* t_ns);

}  // namespace ortho
}  // namespace orthofuse
