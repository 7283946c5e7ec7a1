// A folder of geotagged drone photos (no flight log, no radar) as a
// pipeline::Survey: the priors every later stage needs, from each photo's
// metadata (sensor/photo_metadata.h, read with exiv2).
//
//  - Frames: the image files of the folder (.jpg/.jpeg/.tif/.tiff/.png, any
//    case; other files are skipped), ordered by EXIF capture time (ties and
//    photos without a time by file name), t_ns = capture time in ns since 1970
//    (the camera clock read as UTC). Photos without a usable GPS position, of
//    another size or camera than the majority, or unreadable are dropped with
//    a warning; fewer than min_photos usable photos is an InputError.
//  - GNSS: one GnssSample per photo at its time, position = EXIF GPS
//    (latitude, longitude; height: senseFly AltitudeWGS84, else EXIF
//    GPSAltitude, else DJI AbsoluteAltitude). Sigmas: DJI RtkStdLon/Lat/Hgt
//    for RtkFlag 50 (fixed) and 34 (float), floored; else the plain-GPS
//    sigmas of the options. The camera is the body (lever arm 0).
//    EXIF / DJI heights are above mean sea level and no geoid model is
//    installed, so they are used as ellipsoidal heights (a warning says so):
//    this shifts absolute heights (dtm.tif) by the geoid undulation and
//    nothing else (the world frame is local).
//  - Camera priors (world_from_cam, 6x6 covariance [rotation rad, position
//    m]): position = the GNSS position; rotation from
//      DJI gimbal yaw / pitch / roll (XMP, else the maker note): yaw
//        clockwise from north, pitch 0 = horizontal, -90 = nadir, applied as
//        NED_from_gimbal = Rz(yaw) Ry(pitch) Rx(roll) (aerospace Z-Y-X) with
//        the camera looking along the gimbal x axis, image right = gimbal y;
//      senseFly Heading / PitchAngle / RollAngle: airframe attitude
//        NED_from_body = Rz(heading) Ry(pitch) Rx(roll), camera fixed to the
//        airframe looking down (body z), image top = the nose (body x);
//      neither: nadir with the image top along the flight track (direction
//        to the next photo), with a wide yaw sigma.
//    Photos whose pixels were turned by 180 deg after capture (e.g. in an
//    image viewer) are found from the images and their priors turned
//    (half_turn_check.h, check_half_turns).
//    Both conventions are checked on the real photos in
//    tests/photo/photo_survey_test.cc (relative pose of two photos from the
//    priors vs the essential matrix of their verified matches).
//  - Intrinsics (a warning names the source): DJI DewarpData (fx, fy, principal
//    point = CalibratedOpticalCenter + offsets, k1 k2 p1 p2; the k3 term is
//    folded into k1, k2 by a least-squares fit over the image radius, the
//    CameraModel having no k3) unless DewarpFlag = 1 (pixels already
//    undistorted); else DJI CalibratedFocalLength + CalibratedOpticalCenter;
//    else EXIF FocalLength with the sensor width from FocalPlaneXResolution,
//    or from a table of camera models (SensorWidthMm), or from the 35 mm
//    equivalent focal length; else a 60 deg horizontal field of view.
//    Self-calibration is requested (Survey::self_calibrate) since none of
//    these is a lab calibration.
//  - Terrain: a plane (Terrain::Plane) at the ground height implied by the
//    photos (median over photos of camera height minus DJI RelativeAltitude
//    or senseFly Height above ground; else assumed_height_above_ground_m),
//    Survey::terrain_from_sfm = true (the ortho DTM comes from the SfM
//    points).
//
//   photo::PhotoSurveyOptions options;           // Validate() == ""
//   pipeline::Survey survey = photo::LoadPhotoSurvey("DJI_folder/", options);
//   for (const std::string& w : survey.warnings) std::cerr << w << "\n";
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "orthofuse/photo/half_turn_check.h"
#include "orthofuse/pipeline/pipeline.h"
#include "orthofuse/sensor/camera.h"
#include "orthofuse/sensor/photo_metadata.h"

namespace orthofuse {
namespace photo {

struct PhotoSurveyOptions {
  // Position sigmas of plain (non-RTK) GPS, m (> 0).
  double gps_sigma_horizontal_m = 3.0;
  double gps_sigma_vertical_m = 5.0;
  // Floors of the DJI RTK std devs, m (> 0): fixed (RtkFlag 50), float (34).
  double rtk_fixed_min_sigma_m = 0.02;
  double rtk_float_min_sigma_m = 0.2;
  // Attitude sigmas, deg (> 0). Tilt = about the horizontal axes, yaw = about
  // the vertical.
  double gimbal_tilt_sigma_deg = 2.0;  // DJI gimbal pitch / roll
  double gimbal_yaw_sigma_deg = 5.0;   // DJI gimbal yaw (compass-based)
  // senseFly autopilot pitch / roll: on seneca_subset the relative rotation
  // of consecutive photos from them is off the essential matrix by a median
  // 10.7 deg, no better than assuming zero tilt (9.5 deg; a scratch probe,
  // docs/photos.md): probably not sampled at the exposure.
  double airframe_tilt_sigma_deg = 10.0;
  double airframe_yaw_sigma_deg = 5.0;       // senseFly heading
  double no_attitude_tilt_sigma_deg = 10.0;  // photos without attitude: assumed nadir
  double no_attitude_yaw_sigma_deg = 30.0;   // ... image top along the track
  // Features are extracted from the photos downscaled to at most this width,
  // px (>= 320); the ortho uses full resolution.
  int max_extraction_width_px = 1600;
  // Camera height above the ground when no photo tells it (no DJI
  // RelativeAltitude, no senseFly Height), m (> 0).
  double assumed_height_above_ground_m = 50.0;
  int min_photos = 3;  // usable photos needed (>= 2)
  // Find photos whose pixels are turned by 180 deg relative to their
  // metadata (half_turn_check.h) and turn their priors; costs a reduced-size
  // decode, ORB features and two unguided pair matches per photo.
  bool check_half_turns = true;
  HalfTurnCheckOptions half_turn;
  bool self_calibrate = true;  // Survey::self_calibrate

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

// true if `path` names a file with an image extension LoadPhotoSurvey reads.
bool IsImageFileName(const std::string& path);

// true if `dir` is a directory without cam0/ holding at least one image file
// (what pipeline::Run treats as a photo folder).
bool IsPhotoFolder(const std::string& dir);

// Camera orientation in the world frame (ENU) from DJI gimbal angles
// (degrees, see the file comment).
Eigen::Quaterniond WorldFromCamDjiGimbal(double yaw_deg, double pitch_deg, double roll_deg);
// Camera orientation in ENU from an airframe attitude (senseFly; camera
// fixed, looking down, image top = nose), degrees.
Eigen::Quaterniond WorldFromCamAirframe(double heading_deg, double pitch_deg, double roll_deg);

// Sensor width of a camera model (EXIF Model, e.g. "FC300S"), mm, from the
// manufacturers' published sensor sizes; false if the model is not listed.
bool SensorWidthMm(const std::string& model, double* width_mm);

// Intrinsics of a photo from its metadata, by the precedence of the file
// comment; *source (may be null) says which one was used, e.g.
// "DJI DewarpData (2022-03-02)", "EXIF FocalLength 4.3 mm, FocalPlaneXResolution".
CameraModel IntrinsicsFromMetadata(const PhotoMetadata& meta, std::string* source = nullptr);

// Best (k1, k2) approximation of the radial profile k1 r^2 + k2 r^4 + k3 r^6
// over normalized radii [0, max_radius] (least squares on the displacement
// r * (profile)); *max_error (may be null) = the largest remaining
// displacement over that range, in normalized units.
Eigen::Vector2d FoldK3(double k1, double k2, double k3, double max_radius, double* max_error = nullptr);

// The Survey of a photo folder (see the file comment). Throws OptionsError
// on bad options, InputError (naming the folder or a file) if the folder
// cannot be listed or fewer than options.min_photos photos are usable.
pipeline::Survey LoadPhotoSurvey(const std::string& photo_dir, const PhotoSurveyOptions& options = {});

}  // namespace photo
}  // namespace orthofuse
