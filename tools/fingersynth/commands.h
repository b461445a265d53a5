// Subcommands of the `fingersynth` command line. Each registers itself on the CLI11 app.
#pragma once

#include <CLI/CLI.hpp>

namespace fingersynth::cli {

// `fingersynth inspect TAKE.json`: the take, its hands and colliders, segmentation and the
// capture's own finger penetration. `fingersynth correct TAKE.json --out DIR`: collision correction
// of the captured fingers against the take's colliders; writes corrected BVH files and report.json.
void RegisterCoreCommands(CLI::App& app);

}  // namespace fingersynth::cli
