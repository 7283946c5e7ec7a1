#include "orthofuse/util/file.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <stdexcept>

#include "orthofuse/util/text.h"

namespace orthofuse {
namespace {

TEST(WriteFileAtomically, FailedWriteKeepsThePreviousFile) {
  const std::string dir = (std::filesystem::temp_directory_path() / "orthofuse_file_test").string();
  std::filesystem::remove_all(dir);
  MakeDirectories(dir);
  const std::string path = dir + "/out.txt";
  WriteTextFileAtomically(path, "good");
  EXPECT_THROW(WriteFileAtomically(path,
                                   [](const std::string& tmp) {
                                     WriteTextFileAtomically(tmp, "half");
                                     throw std::runtime_error("disk full");
                                   }),
               std::runtime_error);
  EXPECT_EQ(ReadTextFile(path), "good");
  size_t n = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) n += e.is_regular_file();
  EXPECT_EQ(n, 1u) << "temporary file left behind";
  WriteTextFileAtomically(path, "better");
  EXPECT_EQ(ReadTextFile(path), "better");
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace orthofuse
