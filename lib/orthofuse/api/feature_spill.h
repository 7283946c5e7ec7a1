// The streaming API's feature spill store (StreamConfig::resident_feature_frames):
// one append-only file in the stream's work folder holding the feature sets
// of the frames that left the resident window, read back (from the page
// cache) by the provisional passes and Finish(). The bytes read back are the
// bytes written: keypoints and descriptors are stored raw, so a run that
// spills gives the same result, bit for bit, as one that keeps all in memory.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "orthofuse/feature/types.h"
#include "orthofuse/util/append_file.h"

namespace orthofuse {
namespace api {

// Bytes of a feature set's keypoints and descriptors (what the resident
// figures of the stream count).
size_t FeatureBytes(const feature::FeatureSet& f);

class FeatureSpill {
 public:
  // Where a feature set was written.
  struct Entry {
    uint64_t offset = 0;  // of its record header
    uint64_t bytes = 0;   // record size: header + keypoints + descriptors
  };

  FeatureSpill() = default;  // the destructor removes the file
  FeatureSpill(const FeatureSpill&) = delete;
  FeatureSpill& operator=(const FeatureSpill&) = delete;

  // Creates (truncates) `path`. Throws std::runtime_error naming it.
  void Open(const std::string& path) { file_.Open(path); }
  bool is_open() const { return file_.is_open(); }
  const std::string& path() const { return file_.path(); }
  uint64_t size() const { return file_.size(); }  // bytes written so far (the writer's view)

  // Appends `f` (one writer thread at a time). Throws std::runtime_error
  // naming the file on an I/O error; the file then stays as it was before
  // the call, for the records already written.
  Entry Append(const feature::FeatureSet& f);
  // Reads a record Append returned (any thread, also while another appends).
  // Throws std::runtime_error naming the file and offset on an I/O error or
  // a record that does not match `e`.
  feature::FeatureSet Read(const Entry& e) const;

  // Closes and deletes the file (no other thread may use it); no-op when not open.
  void Remove() { file_.Remove(); }

 private:
  AppendFile file_{"feature spill file"};
};

}  // namespace api
}  // namespace orthofuse
