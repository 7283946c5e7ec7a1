// Metadata of a geotagged drone photo (no flight log): EXIF GPS and camera
// fields, DJI XMP (drone-dji), senseFly XMP, and the DJI maker note, read
// with exiv2. Fields a photo does not carry are NaN (numbers) or empty.
//
// Angles are degrees as written by the vendor:
//  - DJI Gimbal*/Flight*: yaw clockwise from north, pitch -90 = nadir, roll
//    (aerospace Z-Y-X order in the NED frame);
//  - senseFly Heading / PitchAngle / RollAngle: airframe attitude, the camera
//    being fixed to the airframe looking down.
// Altitudes: EXIF GPSAltitude and DJI AbsoluteAltitude are above mean sea
// level; DJI RelativeAltitude is above the take-off point; senseFly
// AltitudeWGS84 is ellipsoidal, Height is above ground.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

namespace orthofuse {

enum class PhotoVendor { kGeneric, kDji, kSenseFly };

struct DjiDewarp {
  bool valid = false;
  std::string calibration_date;
  double fx = 0, fy = 0;          // pixels
  double cx_offset = 0, cy_offset = 0;  // pixels, relative to the image centre
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;
};

struct PhotoMetadata {
  std::string path;
  std::string filename;
  int width = 0, height = 0;  // pixels
  std::string make, model;
  PhotoVendor vendor = PhotoVendor::kGeneric;
  double focal_length_mm = NAN;
  double focal_length_35mm = NAN;
  // EXIF FocalPlaneXResolution converted to pixels per mm, and the
  // PixelXDimension it refers to (the sensor readout width; a photo resized
  // after capture keeps the original value, so the sensor width is
  // exif_pixel_x_dimension / focal_plane_px_per_mm, whatever `width` is).
  double focal_plane_px_per_mm = NAN;
  int exif_pixel_x_dimension = 0;
  int orientation = 1;  // EXIF Orientation (1 = as stored; others are rotated / mirrored views)
  // Capture time: EXIF DateTimeOriginal (+ SubSecTimeOriginal), as seconds
  // since 1970 read as UTC (the camera clock's zone is unknown; only
  // differences matter for ordering and speed). NaN if absent.
  double capture_time_s = NAN;

  bool has_gps = false;
  double latitude_deg = NAN, longitude_deg = NAN;
  double gps_altitude_m = NAN;       // EXIF, above mean sea level (negative if GPSAltitudeRef = 1)

  // DJI XMP.
  double absolute_altitude_m = NAN;  // above mean sea level
  double relative_altitude_m = NAN;  // above the take-off point
  double gimbal_yaw_deg = NAN, gimbal_pitch_deg = NAN, gimbal_roll_deg = NAN;
  double flight_yaw_deg = NAN, flight_pitch_deg = NAN, flight_roll_deg = NAN;
  double speed_x_mps = NAN, speed_y_mps = NAN, speed_z_mps = NAN;  // DJI: x north, y east, z down
  double calibrated_focal_px = NAN;
  double calibrated_cx_px = NAN, calibrated_cy_px = NAN;
  DjiDewarp dewarp;
  int dewarp_flag = -1;              // DJI DewarpFlag: 1 = pixels already undistorted; -1 absent
  int rtk_flag = -1;                 // 50 = RTK fixed, 34 = float, 16 = single, 0 = none; -1 absent
  double rtk_std_lon_m = NAN, rtk_std_lat_m = NAN, rtk_std_hgt_m = NAN;
  // From the DJI maker note, when present (used if XMP lacks the angles).
  bool has_makernote_attitude = false;

  // senseFly XMP.
  double sensefly_heading_deg = NAN, sensefly_pitch_deg = NAN, sensefly_roll_deg = NAN;
  double sensefly_altitude_wgs84_m = NAN;  // ellipsoidal
  double sensefly_height_agl_m = NAN;

  std::vector<std::string> warnings;  // malformed tags that were ignored

  bool HasCameraAttitude() const;   // gimbal (DJI) or airframe (senseFly) angles
};

// Reads one image. Throws InputError(path, 0, ...) if the file cannot be
// opened or is not an image exiv2 understands. A malformed tag is skipped
// with a warning naming the tag, never fatal.
PhotoMetadata ReadPhotoMetadata(const std::string& path);

// Decodes the DJI maker note IFD (exiv2 0.27 leaves it opaque): tags 3-5
// speed x/y/z, 6-8 airframe pitch/yaw/roll, 9-11 camera pitch/yaw/roll,
// little-endian FLOAT entries. Fills the fields that XMP left NaN. Returns
// false (fields untouched) if the bytes are not a DJI maker note.
bool DecodeDjiMakerNote(const std::vector<uint8_t>& bytes, PhotoMetadata* meta);

}  // namespace orthofuse
