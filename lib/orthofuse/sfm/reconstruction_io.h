// Outputs of the SfM stage, each written atomically (util/file.h).
//
//  - TUM trajectory (Sturm et al., IROS 2012): "t tx ty tz qx qy qz qw" per
//    frame, camera-to-world (world_from_cam), world = ENU at the origin, t in
//    seconds exact to the nanosecond. Every frame is written: registered ones
//    with the estimate, the others with their prior pose; '#' lines name the
//    origin and list the frames that are not registered.
//  - COLMAP text model (cameras.txt, images.txt, points3D.txt; the format of
//    colmap/src/colmap/scene/reconstruction_io.cc, readable by
//    `colmap model_analyzer`): camera model OPENCV "fx fy cx cy k1 k2 p1 p2",
//    images with "qw qx qy qz tx ty tz" = cam_from_world, registered images
//    only. COLMAP puts the pixel origin at the corner of the top-left pixel,
//    we at its centre: principal points and keypoints are written +0.5 px.
//    IMAGE_ID = frame index + 1 (COLMAP ids start at 1).
//  - PLY (binary little endian): double x, y, z (world, m), uchar r, g, b.
#pragma once

#include <string>

#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/sfm/reconstruction.h"

namespace orthofuse {
namespace sfm {

void WriteTumTrajectory(const Reconstruction& rec, const LocalFrame& frame, const std::string& path);

// Writes dir/cameras.txt, dir/images.txt, dir/points3D.txt (dir is created).
void WriteColmapText(const Reconstruction& rec, const std::string& dir);

void WritePointsPly(const Reconstruction& rec, const LocalFrame& frame, const std::string& path);

}  // namespace sfm
}  // namespace orthofuse
