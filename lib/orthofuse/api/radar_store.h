// The streaming API's radar returns (StreamConfig::resident_radar_scans):
// the returns of the latest scans in memory, those of older scans in one
// append-only spill file in the stream's work folder, read back (from the
// page cache) by whoever needs a range of scans: the preview's and the
// provisional passes' kept radar grids (a window of recent scans, older ones
// only when the fusion moved them) and Finish() (all, once). The radar
// returns are the bulk of a stream's samples (~110 kB per frame on the
// simulated flights: 250 returns per scan at 10 Hz, 1 Hz frames); with the
// store a stream holds a window of them, not the flight.
//
// The scans' times and point ranges stay in the flight (RadarSensor::scans,
// 16 bytes per scan); the store holds the returns, indexed like
// RadarSensor::points. Returns are stored raw: what is read back is what was
// pushed, bit for bit, so a stream that spills gives the same result as one
// that does not. Each spilled scan's bytes carry a CRC-32 checked on every
// read: a damaged or truncated file is an error naming it, never silently
// different returns.
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <mutex>
#include <string>
#include <vector>

#include "orthofuse/sensor/flight.h"
#include "orthofuse/util/append_file.h"

namespace orthofuse {
namespace api {

class RadarStore {
 public:
  RadarStore() = default;
  ~RadarStore();  // Remove()
  RadarStore(const RadarStore&) = delete;
  RadarStore& operator=(const RadarStore&) = delete;

  // Starts empty. resident_scans > 0: the returns of the scans older than
  // the latest resident_scans go to `spill_path` (created, truncated; throws
  // std::runtime_error naming it); 0: everything stays in memory (no file).
  void Open(const std::string& spill_path, size_t resident_scans);

  // Appends one scan's returns (the writer: one thread at a time), then
  // spills the scans beyond the window. An I/O error while spilling stops
  // the spilling (the returns stay in memory, the result is the same) and is
  // kept for spill_error(). Returns the index of the scan's first return.
  size_t Append(std::vector<RadarPoint> returns);

  // Returns [begin, end) of scans [first_scan, last_scan) as the sensor
  // `settings` (its fields other than points and scans) with those scans
  // only, rebased to index its own points: what terrain::BuildRadarTerrain
  // and RadarPointsInWorld take. `scans` are the flight's scan records
  // (times and point ranges of this store). Any thread, also while the
  // writer appends (the file is read outside the store's lock: a reader
  // does not hold up the writer). Throws std::runtime_error naming the file on an I/O
  // error or a scan whose bytes fail their check, InputError on a scan
  // range outside the store.
  RadarSensor Range(const RadarSensor& settings, const std::vector<RadarScan>& scans, size_t first_scan,
                    size_t last_scan) const;

  size_t num_points() const;       // returns appended so far
  size_t num_scans() const;        // scans appended so far (including those without returns)
  size_t resident_points() const;  // of them, in memory
  size_t resident_points_max() const;
  size_t spilled_scans() const;
  std::string spill_error() const;  // why spilling stopped ("" = it did not)

  // Closes and deletes the file (no other thread may use the store); keeps
  // nothing. No-op when not open.
  void Remove();

 private:
  struct Spilled {
    uint64_t offset = 0;  // bytes, in the file
    uint32_t points = 0;
    uint32_t crc = 0;
  };
  // Appends the oldest resident scan to the file and drops it from memory
  // (under mu_); false (and spill_error_ set) on an I/O error.
  bool SpillOldest();
  void ReadSpilled(size_t scan, const Spilled& s, RadarPoint* out) const;

  mutable std::mutex mu_;
  AppendFile file_{"radar spill file"};
  size_t window_ = 0;
  std::vector<Spilled> spilled_;                  // scans [0, spilled_.size()) are in the file
  std::deque<std::vector<RadarPoint>> resident_;  // scans [spilled_.size(), num_scans)
  size_t num_points_ = 0, resident_points_ = 0, resident_points_max_ = 0;
  bool spill_failed_ = false;
  std::string spill_error_;
};

}  // namespace api
}  // namespace orthofuse
