#include "orthofuse/sensor/image_header.h"

#include <cstdint>
#include <cstdio>
#include <algorithm>
#include <memory>

namespace orthofuse {
namespace {

struct FileCloser {
  void operator()(FILE* f) const { std::fclose(f); }
};

std::string ReadJpeg(FILE* f, ImageHeader* h) {
  // Walk the marker segments up to the first SOFn (baseline/progressive...).
  while (true) {
    int c = std::fgetc(f);
    if (c == EOF) return "truncated JPEG (no frame header)";
    if (c != 0xFF) return "corrupt JPEG marker stream";
    int marker;
    do marker = std::fgetc(f);
    while (marker == 0xFF);
    if (marker == EOF) return "truncated JPEG header";
    if (marker == 0xD8 || (marker >= 0xD0 && marker <= 0xD7) || marker == 0x01) continue;  // no length
    if (marker == 0xD9 || marker == 0xDA) return "JPEG has no frame header before its scan data";
    uint8_t len_bytes[2];
    if (std::fread(len_bytes, 1, 2, f) != 2) return "truncated JPEG header";
    const int len = (len_bytes[0] << 8) | len_bytes[1];
    if (len < 2) return "corrupt JPEG segment length";
    const bool sof = marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
    if (sof) {
      uint8_t b[6];
      if (len < 8 || std::fread(b, 1, 6, f) != 6) return "truncated JPEG frame header";
      h->height = (b[1] << 8) | b[2];
      h->width = (b[3] << 8) | b[4];
      h->channels = b[5];
      if (h->width <= 0 || h->height <= 0) return "JPEG frame header has a zero size";
      return "";
    }
    if (std::fseek(f, len - 2, SEEK_CUR) != 0) return "truncated JPEG header";
  }
}

std::string ReadPng(FILE* f, ImageHeader* h) {
  uint8_t b[25];  // signature (8) already read; length(4) "IHDR"(4) w(4) h(4) depth(1) colour(1)
  if (std::fread(b, 1, 18, f) != 18) return "truncated PNG header";
  if (b[4] != 'I' || b[5] != 'H' || b[6] != 'D' || b[7] != 'R') return "PNG has no IHDR chunk";
  h->width = static_cast<int>((uint32_t(b[8]) << 24) | (uint32_t(b[9]) << 16) | (uint32_t(b[10]) << 8) | b[11]);
  h->height = static_cast<int>((uint32_t(b[12]) << 24) | (uint32_t(b[13]) << 16) | (uint32_t(b[14]) << 8) | b[15]);
  static const int kChannels[7] = {1, 0, 3, 1, 2, 0, 4};
  h->channels = b[17] <= 6 ? kChannels[b[17]] : 0;
  if (h->width <= 0 || h->height <= 0 || h->channels == 0) return "PNG header is invalid";
  return "";
}

}  // namespace

std::string ReadImageHeader(const std::string& path, ImageHeader* header) {
  std::unique_ptr<FILE, FileCloser> f(std::fopen(path.c_str(), "rb"));
  if (!f) return "cannot open file";
  uint8_t sig[8];
  const size_t n = std::fread(sig, 1, 8, f.get());
  if (n >= 3 && sig[0] == 0xFF && sig[1] == 0xD8 && sig[2] == 0xFF) {
    std::fseek(f.get(), 2, SEEK_SET);
    return ReadJpeg(f.get(), header);
  }
  static const uint8_t kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  if (n == 8 && std::equal(sig, sig + 8, kPng)) return ReadPng(f.get(), header);
  if (n == 0) return "file is empty";
  return "not a JPEG or PNG file";
}

}  // namespace orthofuse
