#include "orthofuse/sfm/reconstruction_io.h"

#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <vector>

#include "orthofuse/fusion/priors.h"
#include "orthofuse/util/file.h"
#include "orthofuse/util/text.h"

namespace orthofuse {
namespace sfm {
namespace {

// A FILE* that is closed on every path; Close() reports write errors.
class OutFile {
 public:
  explicit OutFile(const std::string& path) : path_(path), f_(std::fopen(path.c_str(), "wb")) {
    if (!f_) throw std::runtime_error("cannot open " + path + " for writing: " + std::strerror(errno));
  }
  ~OutFile() {
    if (f_) std::fclose(f_);
  }
  FILE* get() { return f_; }
  void Close() {
    const bool bad = std::ferror(f_) != 0;
    const int rc = std::fclose(f_);
    f_ = nullptr;
    if (bad || rc != 0) throw std::runtime_error("error writing " + path_);
  }

 private:
  std::string path_;
  FILE* f_;
};

std::string OriginComment(const LocalFrame& frame) {
  char buf[200];
  std::snprintf(buf, sizeof(buf), "world = ENU at lat %.9f deg, lon %.9f deg, h %.4f m (WGS84 ellipsoidal)",
                frame.origin().lat_deg, frame.origin().lon_deg, frame.origin().height_m);
  return buf;
}

}  // namespace

void WriteTumTrajectory(const Reconstruction& rec, const LocalFrame& frame, const std::string& path) {
  WriteFileAtomically(path, [&](const std::string& tmp) {
    OutFile out(tmp);
    FILE* f = out.get();
    std::fprintf(f, "# orthofuse sfm trajectory (TUM): t[s] tx ty tz qx qy qz qw, world_from_cam\n");
    std::fprintf(f, "# %s\n", OriginComment(frame).c_str());
    std::string flagged;
    size_t n_flagged = 0;
    for (const Image& im : rec.images()) {
      if (!im.registered) {
        flagged += " " + std::to_string(im.image_id);
        ++n_flagged;
      }
    }
    std::fprintf(f, "# frames not registered (prior pose written): %zu%s\n", n_flagged, flagged.c_str());
    for (const Image& im : rec.images()) {
      const Rigid3d w = im.world_from_cam();
      const Eigen::Quaterniond& q = w.rotation;
      std::fprintf(f, "%s %.6f %.6f %.6f %.12f %.12f %.12f %.12f\n",
                   fusion::FormatSecondsExact(im.t_ns).c_str(), w.translation.x(), w.translation.y(),
                   w.translation.z(), q.x(), q.y(), q.z(), q.w());
    }
    out.Close();
  });
}

void WriteColmapText(const Reconstruction& rec, const std::string& dir) {
  MakeDirectories(dir);
  WriteFileAtomically(dir + "/cameras.txt", [&](const std::string& tmp) {
    OutFile out(tmp);
    FILE* f = out.get();
    std::fprintf(f,
                 "# Camera list with one line of data per camera:\n"
                 "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
                 "# Number of cameras: %zu\n",
                 rec.NumCameras());
    for (const Camera& c : rec.cameras()) {
      const CameraModel& m = c.model;
      std::fprintf(f, "%u OPENCV %d %d %.10g %.10g %.10g %.10g %.10g %.10g %.10g %.10g\n", c.camera_id,
                   m.width, m.height, m.fx, m.fy, m.cx + 0.5, m.cy + 0.5, m.k1, m.k2, m.p1, m.p2);
    }
    out.Close();
  });
  WriteFileAtomically(dir + "/images.txt", [&](const std::string& tmp) {
    OutFile out(tmp);
    FILE* f = out.get();
    size_t n_obs = 0;
    const size_t n_reg = rec.NumRegisteredImages();
    for (const Image& im : rec.images()) n_obs += im.registered ? im.num_points3D() : 0;
    std::fprintf(f,
                 "# Image list with two lines of data per image:\n"
                 "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
                 "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
                 "# Number of images: %zu, mean observations per image: %.6f\n",
                 n_reg, n_reg ? static_cast<double>(n_obs) / n_reg : 0.0);
    std::string line;
    for (const Image& im : rec.images()) {
      if (!im.registered) continue;
      const Eigen::Quaterniond& q = im.cam_from_world.rotation;
      const Eigen::Vector3d& t = im.cam_from_world.translation;
      std::fprintf(f, "%u %.15g %.15g %.15g %.15g %.10f %.10f %.10f %u %s\n", im.image_id + 1, q.w(), q.x(),
                   q.y(), q.z(), t.x(), t.y(), t.z(), im.camera_id, im.name.c_str());
      // The points' line ("%.4f %.4f %lld" each, space-separated) built with
      // to_chars: printf's format parsing was most of the report stage.
      line.clear();
      for (const Point2D& p : im.points2D) {
        if (!line.empty()) line += ' ';
        AppendFixed(&line, p.xy.x() + 0.5, 4);
        line += ' ';
        AppendFixed(&line, p.xy.y() + 0.5, 4);
        line += ' ';
        AppendInt(&line, p.HasPoint3D() ? static_cast<long long>(p.point3D_id) : -1LL);
      }
      line += '\n';
      std::fwrite(line.data(), 1, line.size(), f);
    }
    out.Close();
  });
  WriteFileAtomically(dir + "/points3D.txt", [&](const std::string& tmp) {
    OutFile out(tmp);
    FILE* f = out.get();
    std::fprintf(f,
                 "# 3D point list with one line of data per point:\n"
                 "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
                 "# Number of points: %zu, mean track length: %.6f\n",
                 rec.NumPoints3D(), rec.ComputeMeanTrackLength());
    // "%llu %.6f %.6f %.6f %u %u %u %.6f" and " %u %u" per track element,
    // built with to_chars (as images.txt).
    std::string line;
    for (point3D_t id : rec.Point3DIds()) {
      const Point3D& p = rec.point3D(id);
      line.clear();
      AppendUint(&line, static_cast<unsigned long long>(id));
      for (int k = 0; k < 3; ++k) {
        line += ' ';
        AppendFixed(&line, p.xyz[k], 6);
      }
      for (int k = 0; k < 3; ++k) {
        line += ' ';
        AppendUint(&line, p.color[k]);
      }
      line += ' ';
      AppendFixed(&line, p.error_px < 0 ? 0.0 : p.error_px, 6);
      for (const TrackElement& e : p.track) {
        line += ' ';
        AppendUint(&line, e.image_id + 1);
        line += ' ';
        AppendUint(&line, e.point2D_idx);
      }
      line += '\n';
      std::fwrite(line.data(), 1, line.size(), f);
    }
    out.Close();
  });
}

void WritePointsPly(const Reconstruction& rec, const LocalFrame& frame, const std::string& path) {
  static_assert(sizeof(double) == 8, "PLY doubles are 8 bytes");
  {
    const uint16_t probe = 1;
    uint8_t low;
    std::memcpy(&low, &probe, 1);
    if (low != 1) throw std::runtime_error("WritePointsPly: big-endian hosts are not supported");
  }
  WriteFileAtomically(path, [&](const std::string& tmp) {
    OutFile out(tmp);
    FILE* f = out.get();
    std::fprintf(f,
                 "ply\nformat binary_little_endian 1.0\ncomment orthofuse sfm points, %s\n"
                 "element vertex %zu\nproperty double x\nproperty double y\nproperty double z\n"
                 "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
                 OriginComment(frame).c_str(), rec.NumPoints3D());
    std::vector<uint8_t> record(27);
    for (point3D_t id : rec.Point3DIds()) {
      const Point3D& p = rec.point3D(id);
      std::memcpy(record.data(), p.xyz.data(), 24);
      std::memcpy(record.data() + 24, p.color.data(), 3);
      std::fwrite(record.data(), 1, record.size(), f);
    }
    out.Close();
  });
}

}  // namespace sfm
}  // namespace orthofuse
