// An append-only scratch file: records written with pwrite at its end (one
// writer at a time), read with pread anywhere (any thread, also while the
// writer appends). The streaming API's spill stores (features, pair
// matches, radar returns) keep their records in one each. And CRC-32, which
// they use to tell a damaged record from a good one.
#pragma once

#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <string>
#include <utility>

namespace orthofuse {

// CRC-32 (IEEE 802.3, reflected, as zlib's crc32) of `bytes` at `data`,
// continuing from `crc` (0 to start).
uint32_t Crc32(const void* data, size_t bytes, uint32_t crc = 0);

class AppendFile {
 public:
  // `what` names the file in messages ("feature spill file").
  explicit AppendFile(std::string what) : what_(std::move(what)) {}
  ~AppendFile();  // Remove()
  AppendFile(const AppendFile&) = delete;
  AppendFile& operator=(const AppendFile&) = delete;

  // Creates (truncates) `path`. Throws std::runtime_error "cannot create
  // the <what> <path>: <reason>".
  void Open(const std::string& path);
  bool is_open() const { return fd_ >= 0; }
  const std::string& path() const { return path_; }
  const std::string& what() const { return what_; }
  uint64_t size() const { return end_; }  // bytes appended so far (the writer's view)

  // Appends the parts back to back; returns the offset of the first byte.
  // Throws std::runtime_error "cannot write the <what> <path> at offset N:
  // <reason>" on an I/O error; the end then stays where it was (the next
  // append writes at the same place, the records before stay valid).
  struct Part {
    const void* data;
    size_t bytes;
  };
  uint64_t Append(std::initializer_list<Part> parts);
  // Reads `bytes` at `offset` into dst. Throws std::runtime_error "cannot
  // read the <what> <path>: <where>: <reason>" on an I/O error or a file
  // that ends before (truncated).
  void Read(uint64_t offset, void* dst, size_t bytes, const std::string& where) const;

  // Closes and deletes the file (no other thread may use it); no-op when not open.
  void Remove();

 private:
  std::string what_;
  int fd_ = -1;
  std::string path_;
  uint64_t end_ = 0;
};

}  // namespace orthofuse
