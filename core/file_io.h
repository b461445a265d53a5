// Whole-file reads with a size bound, and atomic writes.
//
// Atomic write: the contents go to a uniquely named temporary file in the destination's folder,
// which is flushed (fsync), closed and renamed over the destination; then the folder is fsynced. A
// crash at any point leaves either the old file or the new one under the final name, never a
// partial file.
#pragma once

#include <functional>
#include <string>
#include <string_view>

#include "core/status.h"

namespace fingersynth {

absl::StatusOr<std::string> ReadTextFile(const std::string& path,
                                         size_t max_bytes = size_t{1} << 31);

absl::Status WriteFileAtomically(const std::string& path, std::string_view contents);

// For writers that produce the file themselves (e.g. HDF5): `write(temp_path)` creates the
// temporary file; on success it is fsynced and renamed over `path`, on failure it is removed.
absl::Status CommitFileAtomically(
    const std::string& path,
    const std::function<absl::Status(const std::string& temp_path)>& write);

// Directory part of a path ("." when there is none), and a path joined to a base folder unless
// absolute.
std::string DirName(const std::string& path);
std::string ResolvePath(const std::string& base_dir, const std::string& path);

}  // namespace fingersynth
