// Whole-file reads with a size bound, and atomic writes.
//
// Reads (ReadTextFile, and through it every BVH, mesh, take, manifest, hand map and report the
// tools read): regular files only. The file is opened without blocking and checked with fstat
// first, so a FIFO, a device (/dev/zero, /dev/urandom), a socket or a directory is refused by name
// instead of hanging or being read without end, and its size is checked against the limit before
// anything is allocated.
//
// Atomic write: the contents go to a uniquely named temporary file in the destination's folder,
// which is flushed (fsync), closed and renamed over the destination; then the folder is fsynced. A
// crash at any point leaves either the old file or the new one under the final name, never a
// partial file. The destination must be a regular file or absent: a FIFO, device, directory or
// symbolic link there is refused (the rename would replace the node itself: `--out /dev/null` run
// as root used to replace the device) unless the environment sets FINGERSYNTH_REPLACE_SPECIAL=1.
// Temporary files are removed when the write fails, when the process gets SIGTERM or SIGINT
// during it (InstallTempFileCleanup), and, left by a process that was killed, by the next write to
// the same destination (a temporary whose process no longer runs).
#pragma once

#include <functional>
#include <string>
#include <string_view>

#include "core/status.h"

namespace fingersynth {

absl::StatusOr<std::string> ReadTextFile(const std::string& path,
                                         size_t max_bytes = size_t{1} << 31);

// Refuses anything but a regular file at `path` (InvalidArgument naming what it is); NotFound when
// nothing is there.
absl::Status CheckRegularFile(const std::string& path);

// Tools that write files call this once at start-up: SIGTERM and SIGINT then remove the temporary
// files of writes in progress before the process ends with the signal's default action.
void InstallTempFileCleanup();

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

// `folder`/`name``suffix` for an output file named after something the input names (a take, a
// motion id): `name` must be one path component (not empty, ".", "..", and without '/' or NUL), so
// that an input cannot make a tool write outside the folder it was given. Errors name `what`.
absl::StatusOr<std::string> FileInFolder(const std::string& folder, const std::string& name,
                                         const std::string& suffix, const std::string& what);

}  // namespace fingersynth
