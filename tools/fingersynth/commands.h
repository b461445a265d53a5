// Subcommands of the `fingersynth` command line. Each registers itself on the CLI11 app.
#pragma once

#include <CLI/CLI.hpp>
#include <cstdio>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/cord.h"
#include "absl/strings/str_cat.h"
#include "core/exit_codes.h"
#include "core/geometry.h"
#include "core/graft.h"
#include "synth/synthesize.h"

namespace fingersynth::cli {

// A mistake in the command line itself (a flag combination, a flag's value out of range): an
// InvalidArgument status marked so that Fail exits with kExitUsage. Every other error, a malformed
// input file included, is a failure of the work (kExitFailure), as docs/cli.md says.
inline constexpr char kUsagePayload[] = "type.fingersynth/usage";
inline absl::Status UsageError(const std::string& message) {
  absl::Status s = absl::InvalidArgumentError(message);
  s.SetPayload(kUsagePayload, absl::Cord("1"));
  return s;
}
// `s` with its message prefixed by "context: " and its usage mark kept (WithContext drops
// payloads).
inline absl::Status AsUsage(const absl::Status& s, const std::string& context) {
  return s.ok() ? s : UsageError(absl::StrCat(context, ": ", s.message()));
}

// Prints "fingersynth: <message>" and returns the exit code (core/exit_codes.h): usage (2) for a
// UsageError, failure (1) otherwise.
inline int Fail(const absl::Status& s) {
  std::fprintf(stderr, "fingersynth: %s\n", std::string(s.message()).c_str());
  return s.GetPayload(kUsagePayload).has_value() ? kExitUsage : kExitFailure;
}

// `fingersynth inspect TAKE.json`: the take, its hands and colliders, segmentation and the
// capture's own finger penetration. `fingersynth correct TAKE.json --out DIR`: collision correction
// of the captured fingers against the take's colliders; writes corrected BVH files and report.json.
void RegisterCoreCommands(CLI::App& app);

// `fingersynth synthesize --db DB --take TAKE --out DIR`.
void RegisterSynthCommands(CLI::App& app);

// `fingersynth eval --manifest M --leave-one-out --out DIR` and `--db DB --takes ...`.
void RegisterEvalCommands(CLI::App& app);

// `fingersynth convert IN OUT`: BVH ↔ glTF, a take to GLB.
void RegisterConvertCommands(CLI::App& app);

// `fingersynth view DIR`: a self-contained HTML page playing a synthesis output or a take.
void RegisterViewCommands(CLI::App& app);

// `fingersynth health|info|query --server ADDR`.
void RegisterRemoteCommands(CLI::App& app);

// Synthesis options shared by synthesize and eval: one flag per row of synth/option_table.h.
struct SynthesizeFlags {
  std::string db, take, out;
  synth::SynthesisOptions options;
  std::vector<double> flag_values;  // flags in another unit than the engine's, before conversion
  GeometryOptions geometry = {true, {}};  // of the take's collider meshes (collider_grid_cell_m)
};
void AddSynthesisOptions(CLI::App* cmd, SynthesizeFlags* flags);

// `synthesize --server ADDR`: the take over RPC (SynthesizeStream), outputs as in process.
int RunRemoteSynthesize(const SynthesizeFlags& flags, const std::string& server, double deadline_s);

// OUT/<take>.glb: the take's motions, the synthesized ones (motions[m], one per take motion) where
// a hand was synthesized, and its colliders (core/gltf.h). Prints the path.
absl::Status WriteSynthesisGlb(const Take& take, const std::vector<Motion>& motions,
                               const std::string& out_dir);

// The hand rigs a server's database would graft onto finger-less wrists (its GetDatabaseInfo),
// indexed by their geometric side (0 left, 1 right).
absl::StatusOr<std::array<std::optional<HandRig>, 2>> RemoteGraftRigs(const std::string& server,
                                                                      double deadline_s);

}  // namespace fingersynth::cli
