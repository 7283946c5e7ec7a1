#include "orthofuse/util/append_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace orthofuse {

namespace {

std::string Errno() { return std::strerror(errno); }

// Slicing-by-8 tables (Kounavis and Berry, "A systematic approach to
// building high performance software-based CRC generators", ISCC 2005):
// t[0] is the byte-at-a-time table, t[k][i] the CRC of byte i followed by k
// zero bytes, so that 8 bytes are folded per step (~4x the byte loop: a
// 1080p-class stream's radar read-back checks ~8 MB per 84 frames).
using CrcTables = std::array<std::array<uint32_t, 256>, 8>;
const CrcTables& Tables() {
  static const CrcTables tables = [] {
    CrcTables t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[0][i] = c;
    }
    for (int k = 1; k < 8; ++k) {
      for (uint32_t i = 0; i < 256; ++i) t[k][i] = (t[k - 1][i] >> 8) ^ t[0][t[k - 1][i] & 0xffu];
    }
    return t;
  }();
  return tables;
}

uint32_t LoadLittleEndian32(const unsigned char* p) {
  return uint32_t{p[0]} | uint32_t{p[1]} << 8 | uint32_t{p[2]} << 16 | uint32_t{p[3]} << 24;
}

}  // namespace

uint32_t Crc32(const void* data, size_t bytes, uint32_t crc) {
  const CrcTables& t = Tables();
  const unsigned char* p = static_cast<const unsigned char*>(data);
  uint32_t c = ~crc;
  for (; bytes >= 8; bytes -= 8, p += 8) {
    const uint32_t one = LoadLittleEndian32(p) ^ c, two = LoadLittleEndian32(p + 4);
    c = t[7][one & 0xffu] ^ t[6][(one >> 8) & 0xffu] ^ t[5][(one >> 16) & 0xffu] ^ t[4][one >> 24] ^
        t[3][two & 0xffu] ^ t[2][(two >> 8) & 0xffu] ^ t[1][(two >> 16) & 0xffu] ^ t[0][two >> 24];
  }
  for (; bytes > 0; --bytes, ++p) c = t[0][(c ^ *p) & 0xffu] ^ (c >> 8);
  return ~c;
}

AppendFile::~AppendFile() { Remove(); }

void AppendFile::Open(const std::string& path) {
  Remove();
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error("cannot create the " + what_ + " " + path + ": " + Errno());
  fd_ = fd;
  path_ = path;
  end_ = 0;
}

uint64_t AppendFile::Append(std::initializer_list<Part> parts) {
  if (fd_ < 0) throw std::runtime_error(what_ + ": not open");
  const uint64_t first = end_;
  uint64_t at = end_;
  for (const Part& part : parts) {
    const char* p = static_cast<const char*>(part.data);
    size_t left = part.bytes;
    while (left > 0) {
      const ssize_t n = ::pwrite(fd_, p, left, static_cast<off_t>(at));
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        const std::string why = n < 0 ? Errno() : "nothing written";
        throw std::runtime_error("cannot write the " + what_ + " " + path_ + " at offset " + std::to_string(at) +
                                 ": " + why);
      }
      p += n;
      left -= static_cast<size_t>(n);
      at += static_cast<uint64_t>(n);
    }
  }
  end_ = at;  // only now: a failed append leaves the next one at the same place
  return first;
}

void AppendFile::Read(uint64_t offset, void* dst, size_t bytes, const std::string& where) const {
  if (fd_ < 0) throw std::runtime_error(what_ + ": not open");
  char* p = static_cast<char*>(dst);
  uint64_t at = offset;
  while (bytes > 0) {
    const ssize_t n = ::pread(fd_, p, bytes, static_cast<off_t>(at));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      throw std::runtime_error("cannot read the " + what_ + " " + path_ + ": " + where + ": " +
                               (n < 0 ? Errno() : "the file ends at byte " + std::to_string(at) + " (truncated?)"));
    }
    p += n;
    bytes -= static_cast<size_t>(n);
    at += static_cast<uint64_t>(n);
  }
}

void AppendFile::Remove() {
  if (fd_ < 0) return;
  ::close(fd_);
  fd_ = -1;
  ::unlink(path_.c_str());
  end_ = 0;
}

}  // namespace orthofuse
