// The exit codes of every fingersynth binary (docs/cli.md), for scripts and pipelines:
//   0 success (also --help and --version);
//   1 the work failed: bad input (the message names the file, line or field), a refusal by the
//     server, a failed write;
//   2 usage: an unknown or missing flag, a value out of range, a bad option combination;
//   3 a server that cannot be reached or did not answer in time (health, info, query, remote
//     synthesize): worth retrying, unlike 1.
#pragma once

namespace fingersynth {

inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitUsage = 2;
inline constexpr int kExitUnreachable = 3;

// CLI11's App::exit(error) returns its own codes (0 for --help / --version, 100+ for the kinds of
// parse error): every parse error becomes kExitUsage.
inline int UsageExit(int cli11_code) { return cli11_code == 0 ? kExitOk : kExitUsage; }

}  // namespace fingersynth
