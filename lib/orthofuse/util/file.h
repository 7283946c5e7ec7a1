// Atomic output: write to "<path>.tmp.<pid>" then rename over <path>, so a
// crash or an error never leaves a half-written file in place of a good one.
#pragma once

#include <functional>
#include <string>

namespace orthofuse {

// Calls write(tmp_path), which must create tmp_path; on success renames it
// to `path`; on any exception removes tmp_path and rethrows.
void WriteFileAtomically(const std::string& path, const std::function<void(const std::string&)>& write);

// Convenience for text outputs.
void WriteTextFileAtomically(const std::string& path, const std::string& contents);

// Creates a directory and its parents; throws std::runtime_error on failure.
void MakeDirectories(const std::string& path);

}  // namespace orthofuse
