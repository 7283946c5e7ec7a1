// RadarStore (radar_store.h): spilled scans are raw RadarPoint records in an
// AppendFile, each scan's bytes checked against the CRC-32 taken when it
// was written.
#include "orthofuse/api/radar_store.h"

#include <algorithm>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace api {

namespace {

static_assert(std::is_trivially_copyable<RadarPoint>::value, "returns are stored raw");
static_assert(sizeof(RadarPoint) == 20, "the spill layout assumes 20-byte returns");

}  // namespace

RadarStore::~RadarStore() { Remove(); }

void RadarStore::Open(const std::string& spill_path, size_t resident_scans) {
  Remove();
  std::lock_guard<std::mutex> lock(mu_);
  window_ = resident_scans;
  if (window_ > 0) file_.Open(spill_path);
}

size_t RadarStore::Append(std::vector<RadarPoint> returns) {
  std::lock_guard<std::mutex> lock(mu_);
  const size_t first = num_points_, n = returns.size();
  resident_.push_back(std::move(returns));
  num_points_ += n;
  resident_points_ += n;
  resident_points_max_ = std::max(resident_points_max_, resident_points_);
  while (window_ > 0 && !spill_failed_ && resident_.size() > window_) {
    if (!SpillOldest()) break;
  }
  return first;
}

bool RadarStore::SpillOldest() {
  const std::vector<RadarPoint>& scan = resident_.front();
  const size_t bytes = scan.size() * sizeof(RadarPoint);
  Spilled s;
  try {
    s.offset = file_.Append({{scan.data(), bytes}});
  } catch (const std::exception& e) {
    spill_failed_ = true;
    spill_error_ = std::string(e.what()) + " (the later radar returns stayed in memory)";
    return false;
  }
  s.points = static_cast<uint32_t>(scan.size());
  s.crc = Crc32(scan.data(), bytes);
  spilled_.push_back(s);
  resident_points_ -= scan.size();
  resident_.pop_front();
  return true;
}

// (Without the lock: `s` is a copy, the record below the file's end.)
void RadarStore::ReadSpilled(size_t scan, const Spilled& s, RadarPoint* out) const {
  const size_t bytes = size_t{s.points} * sizeof(RadarPoint);
  file_.Read(s.offset, out, bytes, "scan " + std::to_string(scan) + " at offset " + std::to_string(s.offset));
  if (Crc32(out, bytes) != s.crc) {
    throw std::runtime_error("radar spill file " + file_.path() + ": scan " + std::to_string(scan) + " at offset " +
                             std::to_string(s.offset) + " is corrupt (overwritten while the stream ran?)");
  }
}

RadarSensor RadarStore::Range(const RadarSensor& settings, const std::vector<RadarScan>& scans, size_t first_scan,
                              size_t last_scan) const {
  RadarSensor out = RadarSettings(settings);
  // Under the lock: the checks, the resident scans' returns and the spilled
  // scans' records; the file is read after it.
  std::vector<std::pair<size_t, Spilled>> from_file;  // (scan, record)
  std::unique_lock<std::mutex> lock(mu_);
  const size_t stored = spilled_.size() + resident_.size();
  if (first_scan > last_scan || last_scan > stored || last_scan > scans.size()) {
    throw InputError("radar0", 0,
                     "scans [" + std::to_string(first_scan) + ", " + std::to_string(last_scan) + ") requested, " +
                         std::to_string(std::min(stored, scans.size())) + " stored");
  }
  size_t total = 0;
  for (size_t i = first_scan; i < last_scan; ++i) total += scans[i].end - scans[i].begin;
  out.points.resize(total);
  out.scans.reserve(last_scan - first_scan);
  size_t at = 0;
  for (size_t i = first_scan; i < last_scan; ++i) {
    const size_t n = i < spilled_.size() ? spilled_[i].points : resident_[i - spilled_.size()].size();
    if (scans[i].end < scans[i].begin || scans[i].end - scans[i].begin != n) {
      throw InputError("radar0", 0,
                       "scan " + std::to_string(i) + " records " + std::to_string(scans[i].end - scans[i].begin) +
                           " returns, the store holds " + std::to_string(n));
    }
    if (i < spilled_.size()) {
      from_file.emplace_back(i, spilled_[i]);
    } else {
      const std::vector<RadarPoint>& r = resident_[i - spilled_.size()];
      std::copy(r.begin(), r.end(), out.points.begin() + static_cast<std::ptrdiff_t>(at));
    }
    out.scans.push_back({scans[i].t_ns, static_cast<uint32_t>(at), static_cast<uint32_t>(at + n)});
    at += n;
  }
  lock.unlock();
  for (const auto& [i, record] : from_file) {
    ReadSpilled(i, record, out.points.data() + out.scans[i - first_scan].begin);
  }
  return out;
}

size_t RadarStore::num_points() const {
  std::lock_guard<std::mutex> lock(mu_);
  return num_points_;
}
size_t RadarStore::num_scans() const {
  std::lock_guard<std::mutex> lock(mu_);
  return spilled_.size() + resident_.size();
}
size_t RadarStore::resident_points() const {
  std::lock_guard<std::mutex> lock(mu_);
  return resident_points_;
}
size_t RadarStore::resident_points_max() const {
  std::lock_guard<std::mutex> lock(mu_);
  return resident_points_max_;
}
size_t RadarStore::spilled_scans() const {
  std::lock_guard<std::mutex> lock(mu_);
  return spilled_.size();
}
std::string RadarStore::spill_error() const {
  std::lock_guard<std::mutex> lock(mu_);
  return spill_error_;
}

void RadarStore::Remove() {
  std::lock_guard<std::mutex> lock(mu_);
  file_.Remove();
  window_ = 0;
  spilled_.clear();
  resident_.clear();
  num_points_ = resident_points_ = resident_points_max_ = 0;
  spill_failed_ = false;
  spill_error_.clear();
}

}  // namespace api
}  // namespace orthofuse
