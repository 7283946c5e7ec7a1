#include "orthofuse/sensor/photo_metadata.h"

#include <cmath>
#include <cstring>
#include <ctime>
#include <exiv2/exiv2.hpp>
#include <filesystem>
#include <mutex>

#include "orthofuse/util/error.h"
#include "orthofuse/util/text.h"

namespace orthofuse {
namespace {

void InitExiv2() {
  static std::once_flag once;
  std::call_once(once, [] {
    Exiv2::LogMsg::setLevel(Exiv2::LogMsg::mute);
    Exiv2::XmpParser::initialize();
    // Vendor namespaces exiv2 does not know; registering lets it name the keys.
    try {
      Exiv2::XmpProperties::registerNs("http://www.dji.com/drone-dji/1.0/", "drone-dji");
    } catch (...) {
    }
    try {
      Exiv2::XmpProperties::registerNs("http://ns.sensefly.com/xmp/1.0/", "sensefly");
    } catch (...) {
    }
  });
}

// A rational or numeric EXIF value as double; NaN if absent or malformed.
double ExifNumber(const Exiv2::ExifData& exif, const char* key, size_t n = 0) {
  auto it = exif.findKey(Exiv2::ExifKey(key));
  if (it == exif.end() || it->count() <= static_cast<long>(n)) return NAN;
  const Exiv2::Rational r = it->toRational(static_cast<long>(n));
  if (r.second == 0) return NAN;
  return static_cast<double>(r.first) / r.second;
}

std::string ExifString(const Exiv2::ExifData& exif, const char* key) {
  auto it = exif.findKey(Exiv2::ExifKey(key));
  if (it == exif.end()) return "";
  return std::string(Trim(it->toString()));
}

// Degrees from a GPS (deg, min, sec) rational triple and its N/S/E/W ref.
double GpsDegrees(const Exiv2::ExifData& exif, const char* key, const char* ref_key, const char* negative_ref) {
  const double d = ExifNumber(exif, key, 0), m = ExifNumber(exif, key, 1), s = ExifNumber(exif, key, 2);
  if (!std::isfinite(d) || !std::isfinite(m) || !std::isfinite(s)) return NAN;
  const double v = d + m / 60.0 + s / 3600.0;
  return ExifString(exif, ref_key) == negative_ref ? -v : v;
}

// Parses "YYYY:MM:DD HH:MM:SS" as UTC seconds since 1970.
double ParseExifTime(const std::string& s, const std::string& subsec) {
  std::tm tm{};
  if (s.size() < 19 || std::sscanf(s.c_str(), "%d:%d:%d %d:%d:%d", &tm.tm_year, &tm.tm_mon, &tm.tm_mday,
                                   &tm.tm_hour, &tm.tm_min, &tm.tm_sec) != 6) {
    return NAN;
  }
  tm.tm_year -= 1900;
  tm.tm_mon -= 1;
  const time_t t = timegm(&tm);
  double frac = 0;
  if (!subsec.empty() && subsec.find_first_not_of("0123456789") == std::string::npos) {
    frac = std::stod("0." + subsec);
  }
  return static_cast<double>(t) + frac;
}

class XmpReader {
 public:
  XmpReader(const Exiv2::XmpData& xmp, PhotoMetadata* meta) : xmp_(xmp), meta_(meta) {}
  bool Has(const std::string& key) const { return xmp_.findKey(Exiv2::XmpKey(key)) != xmp_.end(); }
  std::string String(const std::string& key) const {
    auto it = xmp_.findKey(Exiv2::XmpKey(key));
    return it == xmp_.end() ? "" : std::string(Trim(it->toString()));
  }
  // A number, or NaN with a warning when present but malformed.
  double Number(const std::string& key) const {
    const std::string s = String(key);
    if (s.empty()) return NAN;
    double v;
    if (!ParseDouble(s, &v)) {
      meta_->warnings.push_back(key + ": '" + s + "' is not a number; ignored");
      return NAN;
    }
    return v;
  }

 private:
  const Exiv2::XmpData& xmp_;
  PhotoMetadata* meta_;
};

void ReadDjiXmp(const XmpReader& x, PhotoMetadata* m) {
  const std::string ns = "Xmp.drone-dji.";
  m->absolute_altitude_m = x.Number(ns + "AbsoluteAltitude");
  m->relative_altitude_m = x.Number(ns + "RelativeAltitude");
  m->gimbal_yaw_deg = x.Number(ns + "GimbalYawDegree");
  m->gimbal_pitch_deg = x.Number(ns + "GimbalPitchDegree");
  m->gimbal_roll_deg = x.Number(ns + "GimbalRollDegree");
  m->flight_yaw_deg = x.Number(ns + "FlightYawDegree");
  m->flight_pitch_deg = x.Number(ns + "FlightPitchDegree");
  m->flight_roll_deg = x.Number(ns + "FlightRollDegree");
  m->speed_x_mps = x.Number(ns + "FlightXSpeed");
  m->speed_y_mps = x.Number(ns + "FlightYSpeed");
  m->speed_z_mps = x.Number(ns + "FlightZSpeed");
  m->calibrated_focal_px = x.Number(ns + "CalibratedFocalLength");
  m->calibrated_cx_px = x.Number(ns + "CalibratedOpticalCenterX");
  m->calibrated_cy_px = x.Number(ns + "CalibratedOpticalCenterY");
  const double dewarp_flag = x.Number(ns + "DewarpFlag");
  if (std::isfinite(dewarp_flag)) m->dewarp_flag = static_cast<int>(dewarp_flag);
  const double flag = x.Number(ns + "RtkFlag");
  if (std::isfinite(flag)) m->rtk_flag = static_cast<int>(flag);
  m->rtk_std_lon_m = x.Number(ns + "RtkStdLon");
  m->rtk_std_lat_m = x.Number(ns + "RtkStdLat");
  m->rtk_std_hgt_m = x.Number(ns + "RtkStdHgt");
  // DewarpData: "date;fx,fy,cx_offset,cy_offset,k1,k2,p1,p2,k3".
  const std::string dewarp = x.String(ns + "DewarpData");
  if (!dewarp.empty()) {
    const size_t semi = dewarp.find(';');
    std::vector<std::string_view> f;
    SplitComma(std::string_view(dewarp).substr(semi == std::string::npos ? 0 : semi + 1), &f);
    double v[9];
    bool ok = f.size() == 9;
    for (size_t i = 0; ok && i < 9; ++i) ok = ParseDouble(f[i], &v[i]) && std::isfinite(v[i]);
    if (ok && v[0] > 0 && v[1] > 0) {
      DjiDewarp& d = m->dewarp;
      d.valid = true;
      d.calibration_date = semi == std::string::npos ? "" : dewarp.substr(0, semi);
      d.fx = v[0], d.fy = v[1], d.cx_offset = v[2], d.cy_offset = v[3];
      d.k1 = v[4], d.k2 = v[5], d.p1 = v[6], d.p2 = v[7], d.k3 = v[8];
    } else {
      m->warnings.push_back("Xmp.drone-dji.DewarpData: '" + dewarp + "' is malformed; ignored");
    }
  }
}

void ReadSenseFlyXmp(const XmpReader& x, PhotoMetadata* m) {
  const std::string ns = "Xmp.sensefly.";
  m->sensefly_heading_deg = x.Number(ns + "Heading");
  m->sensefly_pitch_deg = x.Number(ns + "PitchAngle");
  m->sensefly_roll_deg = x.Number(ns + "RollAngle");
  m->sensefly_altitude_wgs84_m = x.Number(ns + "AltitudeWGS84");
  m->sensefly_height_agl_m = x.Number(ns + "Height");
}

uint16_t U16(const uint8_t* p) { return static_cast<uint16_t>(p[0] | (p[1] << 8)); }
uint32_t U32(const uint8_t* p) { return p[0] | (p[1] << 8) | (p[2] << 16) | (static_cast<uint32_t>(p[3]) << 24); }

}  // namespace

bool PhotoMetadata::HasCameraAttitude() const {
  return (std::isfinite(gimbal_yaw_deg) && std::isfinite(gimbal_pitch_deg)) ||
         (std::isfinite(sensefly_heading_deg) && std::isfinite(sensefly_pitch_deg));
}

bool DecodeDjiMakerNote(const std::vector<uint8_t>& b, PhotoMetadata* m) {
  if (b.size() < 2) return false;
  const size_t n = U16(b.data());
  if (n == 0 || n > 64 || b.size() < 2 + 12 * n) return false;
  // The first entry must be tag 1 "Make" = "DJI".
  const uint8_t* e0 = b.data() + 2;
  if (U16(e0) != 1 || U16(e0 + 2) != 2 || std::memcmp(e0 + 8, "DJI", 3) != 0) return false;
  float v[12];
  bool have[12] = {};
  for (size_t i = 0; i < n; ++i) {
    const uint8_t* e = b.data() + 2 + 12 * i;
    const uint16_t tag = U16(e), type = U16(e + 2);
    if (tag >= 3 && tag <= 11 && type == 11 && U32(e + 4) == 1) {  // FLOAT, one value, inline
      const uint32_t raw = U32(e + 8);
      std::memcpy(&v[tag], &raw, 4);
      have[tag] = std::isfinite(v[tag]);
    }
  }
  auto fill = [&](int tag, double* field) {
    if (have[tag] && std::isnan(*field)) *field = v[tag];
  };
  // Maker note speeds follow the XMP convention (x north, y east, z down).
  fill(3, &m->speed_x_mps);
  fill(4, &m->speed_y_mps);
  fill(5, &m->speed_z_mps);
  fill(6, &m->flight_pitch_deg);
  fill(7, &m->flight_yaw_deg);
  fill(8, &m->flight_roll_deg);
  fill(9, &m->gimbal_pitch_deg);
  fill(10, &m->gimbal_yaw_deg);
  fill(11, &m->gimbal_roll_deg);
  m->has_makernote_attitude = have[9] && have[10];
  return true;
}

PhotoMetadata ReadPhotoMetadata(const std::string& path) {
  InitExiv2();
  PhotoMetadata m;
  m.path = path;
  m.filename = std::filesystem::path(path).filename().string();
  Exiv2::Image::AutoPtr image;
  try {
    image = Exiv2::ImageFactory::open(path);
    image->readMetadata();
  } catch (const Exiv2::Error& e) {
    throw InputError(path, 0, std::string("cannot read image metadata: ") + e.what());
  }
  m.width = image->pixelWidth();
  m.height = image->pixelHeight();
  if (m.width <= 0 || m.height <= 0) throw InputError(path, 0, "image has no pixel size in its header");
  const Exiv2::ExifData& exif = image->exifData();
  m.make = ExifString(exif, "Exif.Image.Make");
  m.model = ExifString(exif, "Exif.Image.Model");
  m.focal_length_mm = ExifNumber(exif, "Exif.Photo.FocalLength");
  m.focal_length_35mm = ExifNumber(exif, "Exif.Photo.FocalLengthIn35mmFilm");
  if (m.focal_length_35mm <= 0) m.focal_length_35mm = NAN;
  if (!(m.focal_length_mm > 0)) m.focal_length_mm = NAN;
  // FocalPlaneResolutionUnit: 2 = inch (the default), 3 = cm, 4 = mm, 5 = um.
  const double fp_res = ExifNumber(exif, "Exif.Photo.FocalPlaneXResolution");
  double fp_unit = ExifNumber(exif, "Exif.Photo.FocalPlaneResolutionUnit");
  if (!std::isfinite(fp_unit)) fp_unit = 2;
  const double mm_per_unit = fp_unit == 2 ? 25.4 : fp_unit == 3 ? 10.0 : fp_unit == 4 ? 1.0 : fp_unit == 5 ? 1e-3 : NAN;
  if (fp_res > 0 && std::isfinite(mm_per_unit)) m.focal_plane_px_per_mm = fp_res / mm_per_unit;
  const double pixel_x = ExifNumber(exif, "Exif.Photo.PixelXDimension");
  if (pixel_x >= 1 && pixel_x < 1e6) m.exif_pixel_x_dimension = static_cast<int>(pixel_x);
  const double orientation = ExifNumber(exif, "Exif.Image.Orientation");
  if (orientation >= 1 && orientation <= 8) m.orientation = static_cast<int>(orientation);
  m.capture_time_s =
      ParseExifTime(ExifString(exif, "Exif.Photo.DateTimeOriginal"), ExifString(exif, "Exif.Photo.SubSecTimeOriginal"));

  m.latitude_deg = GpsDegrees(exif, "Exif.GPSInfo.GPSLatitude", "Exif.GPSInfo.GPSLatitudeRef", "S");
  m.longitude_deg = GpsDegrees(exif, "Exif.GPSInfo.GPSLongitude", "Exif.GPSInfo.GPSLongitudeRef", "W");
  m.has_gps = std::isfinite(m.latitude_deg) && std::isfinite(m.longitude_deg) && std::abs(m.latitude_deg) <= 90 &&
              std::abs(m.longitude_deg) <= 180 && !(m.latitude_deg == 0 && m.longitude_deg == 0);
  if (!m.has_gps && (std::isfinite(m.latitude_deg) || std::isfinite(m.longitude_deg))) {
    m.warnings.push_back("EXIF GPS position is malformed or (0, 0); ignored");
  }
  m.gps_altitude_m = ExifNumber(exif, "Exif.GPSInfo.GPSAltitude");
  if (ExifNumber(exif, "Exif.GPSInfo.GPSAltitudeRef") == 1) m.gps_altitude_m = -m.gps_altitude_m;

  const XmpReader x(image->xmpData(), &m);
  if (m.make == "DJI" || x.Has("Xmp.drone-dji.GimbalYawDegree") || x.Has("Xmp.drone-dji.AbsoluteAltitude")) {
    m.vendor = PhotoVendor::kDji;
    ReadDjiXmp(x, &m);
    auto note = exif.findKey(Exiv2::ExifKey("Exif.Photo.MakerNote"));
    if (note != exif.end() && note->size() > 0) {
      std::vector<uint8_t> bytes(note->size());
      note->copy(bytes.data(), Exiv2::littleEndian);
      DecodeDjiMakerNote(bytes, &m);
    }
  } else if (x.Has("Xmp.sensefly.Heading") || x.Has("Xmp.sensefly.Latitude")) {
    m.vendor = PhotoVendor::kSenseFly;
    ReadSenseFlyXmp(x, &m);
  }
  return m;
}

}  // namespace orthofuse
