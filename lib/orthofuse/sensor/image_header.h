// Reads the pixel size of a JPEG or PNG file from its header alone (no
// decoding), so that a flight reader can check hundreds of frames quickly.
#pragma once

#include <string>

namespace orthofuse {

struct ImageHeader {
  int width = 0;
  int height = 0;
  int channels = 0;
};

// Returns "" on success, else the problem ("not a JPEG or PNG file",
// "truncated JPEG header", "cannot open file", ...).
std::string ReadImageHeader(const std::string& path, ImageHeader* header);

}  // namespace orthofuse
