// BVH (Biovision Hierarchy) motion files: reading into a Motion and writing a Motion back.
//
// What: a hand-written, line-tracking tokenizer and parser for the HIERARCHY / MOTION text format,
// and a writer that reproduces the hierarchy, names, channel order, End Sites and every channel
// value. Why: BVH is how the capture data (ManipNet hands and object tracks, body clips such as
// jesse_dance.bvh) enters fingersynth and how synthesized clips leave it. Input files are
// untrusted: the reader never crashes or hangs, refuses anything it cannot represent exactly, and
// names the file and line at fault ("path:LINE: message"; frame numbers in messages are 0-based
// rows of Motion::channels()).
//
// Units (see core/motion.h):
// - OFFSETs, End Site offsets and position channels are multiplied by BvhReadOptions::unit_scale
//   at read, so a Motion holds metres; Motion::source_unit_scale() records the factor so the
//   writer divides it back out and writes file units again.
// - Rotation channels stay in degrees, exactly as read.
// - Frame Time is in seconds.
//
// Accepted input: any order and subset of channels per joint (each channel at most once, `CHANNELS
// 0` included), position channels on any joint, one or several ROOT hierarchies, End Sites, LF /
// CRLF / CR line endings, tabs and any whitespace, frame values wrapped over any number of lines,
// numbers as strtod reads them (leading '+', scientific notation, hexadecimal floats), keywords and
// channel names in any letter case, joint names with inner spaces (the rest of the line), a UTF-8
// byte order mark. Refused (InvalidArgument unless noted): truncation anywhere, missing MOTION /
// Frames / Frame Time, `Frames: 0`, Frame Time ≤ 0, CHANNELS counts that do not match the listed
// names, unknown channel names, repeated channels, duplicate joint names, joint names that are not
// valid UTF-8 (names go into JSON: reports, hand maps, the database), non-numeric tokens, NaN / Inf
// values, fewer or more frame values than Frames × channels, files over the size limits
// (ResourceExhausted).
#pragma once

#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/motion.h"

namespace fingersynth {

struct BvhReadOptions {
  // Metres per file unit, applied to OFFSETs, End Site offsets and position channels (rotation
  // channels are never scaled). Default 1 (file in metres); ManipNet files are in decimetres (0.1),
  // jesse_dance.bvh in centimetres (0.01). Must be finite and > 0.
  double unit_scale = 1.0;
  // Largest accepted `Frames:` count; larger files are refused with ResourceExhausted. Must be > 0.
  int max_frames = 10'000'000;
  // Largest accepted number of joints (ROOTs and JOINTs; End Sites are not joints); larger
  // hierarchies are refused with ResourceExhausted. Must be > 0.
  int max_joints = 10'000;
  // Largest accepted file (bytes), checked before it is read; ResourceExhausted above. Only
  // regular files are read (core/file_io.h ReadTextFile).
  int64_t max_file_bytes = int64_t{4} << 30;

  // InvalidArgument naming the offending field, or OK.
  absl::Status Validate() const;
};

// Reads and parses a BVH file. Every error message starts with `path` (I/O errors use the errno
// code).
absl::StatusOr<Motion> ReadBvh(const std::string& path, const BvhReadOptions& options = {});

// Parses BVH text; `name` (usually the path) prefixes error messages as "name:LINE: message".
absl::StatusOr<Motion> ParseBvh(std::string_view text, const std::string& name,
                                const BvhReadOptions& options = {});

// BVH text for a clip: tab-indented hierarchy in depth-first order, one line per frame. Offsets and
// position channels are divided by source_unit_scale() (1 is used if it is not finite and > 0).
// Every number is written with the fewest significant digits that read back, after unit scaling, to
// exactly the stored double (17 digits, within an ulp, in the rare case that no decimal does), so
// ParseBvh(FormatBvh(m)) with the same unit_scale reproduces m's values (exactly, on all the real
// data). Precondition (checked by WriteBvh, not here):
//   channels().cols() == skeleton().num_channels(),
// values finite, names non-empty without whitespace-breaking characters; otherwise the text may
// not parse back.
std::string FormatBvh(const Motion& motion);

// Writes FormatBvh(motion) to `path` atomically: a uniquely named temporary file in the same folder
// is written, fsynced and closed, then renamed over `path`, and the folder is fsynced. On any
// failure the temporary file is removed, `path` is left as it was, and the error names `path`.
// Refuses (InvalidArgument) clips the reader would refuse: no frames, Frame Time ≤ 0 or not finite,
// non-finite values, a channel matrix that does not match the skeleton, empty or unwritable joint
// names, repeated channels.
absl::Status WriteBvh(const Motion& motion, const std::string& path);

}  // namespace fingersynth
