// Internal: conversions between the public API's plain structs
// (orthofuse/orthofuse.h) and the library's types. Not installed as part of
// the embedding interface's contract (it includes Eigen-based headers).
#pragma once

#include <string>

#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/orthofuse.h"
#include "orthofuse/sensor/flight.h"

namespace orthofuse {
namespace api {

// T (4x4 row-major) -> Rigid3d; throws OptionsError naming `field` if it is
// not a rigid transform (tolerance 1e-6, like the flight reader's 1e-4 but tighter).
Rigid3d RigidFromTransform(const Transform& t, const std::string& field);
Transform TransformFromRigid(const Rigid3d& r);

// An empty in-memory flight (sensors set up, no samples, no frames) of a
// config that passed Check(); cam.data_dir = frames_dir.
Flight EmptyFlightFromConfig(const StreamConfig& config, const std::string& frames_dir);

}  // namespace api
}  // namespace orthofuse
