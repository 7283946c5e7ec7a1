// The streaming API's pair spill store (StreamConfig::resident_pair_frames):
// one append-only file in the stream's work folder holding the matches of
// the pairs the provisional passes matched whose later frame left the
// resident window (pipeline::PairMatchCache::SpillBefore), read back by the
// SfM passes and Finish()'s match stage (PairMatchCache::Matches). Each
// record is a header (the pair, its counts, the relative pose, the timings)
// and the raw matches, with a CRC-32 over both: what is read back is the
// bytes written, so a run that spills gives the same result, bit for bit,
// as one that keeps all in memory, and a damaged record is an error naming
// the file, never other matches.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "orthofuse/matching/types.h"
#include "orthofuse/util/append_file.h"

namespace orthofuse {
namespace api {

class PairSpill {
 public:
  // Where a pair's matches were written.
  struct Entry {
    uint64_t offset = 0;  // of its record header
    uint64_t bytes = 0;   // record size: header + matches
  };

  PairSpill() = default;  // the destructor removes the file
  PairSpill(const PairSpill&) = delete;
  PairSpill& operator=(const PairSpill&) = delete;

  // Creates (truncates) `path`. Throws std::runtime_error naming it.
  void Open(const std::string& path) { file_.Open(path); }
  bool is_open() const { return file_.is_open(); }
  const std::string& path() const { return file_.path(); }
  uint64_t size() const { return file_.size(); }  // bytes written so far

  // Appends `m` (one writer thread at a time). Throws std::runtime_error
  // naming the file on an I/O error; the next append then writes at the
  // same place (the records written before stay valid).
  Entry Append(const matching::PairMatches& m);
  // Reads back the record of pair (a, b) that Append returned. Throws
  // std::runtime_error naming the file, the pair and the offset on an I/O
  // error, a short file, or a record that is not that pair's or whose CRC
  // does not match.
  matching::PairMatches Read(uint32_t a, uint32_t b, const Entry& e) const;

  // Closes and deletes the file (no other thread may use it); no-op when not open.
  void Remove() { file_.Remove(); }

 private:
  AppendFile file_{"pair spill file"};
};

}  // namespace api
}  // namespace orthofuse
