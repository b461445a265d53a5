// fingersynth: finger motion synthesis with interactions — command line.
#include <CLI/CLI.hpp>
#include <cstdio>

#include "core/exit_codes.h"
#include "core/file_io.h"
#include "core/version.h"
#include "tools/fingersynth/commands.h"

int main(int argc, char** argv) {
  fingersynth::InstallTempFileCleanup();  // SIGTERM/SIGINT remove unfinished outputs
  CLI::App app{"fingersynth: data-driven finger motion synthesis with interactions"};
  app.set_version_flag("--version", fingersynth::VersionLine("fingersynth"));
  app.require_subcommand(1);
  fingersynth::cli::RegisterCoreCommands(app);
  fingersynth::cli::RegisterSynthCommands(app);
  fingersynth::cli::RegisterEvalCommands(app);
  fingersynth::cli::RegisterRemoteCommands(app);
  fingersynth::cli::RegisterConvertCommands(app);
  fingersynth::cli::RegisterViewCommands(app);
  return fingersynth::ExitCodeOf("fingersynth", [&] {
    try {
      app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
      return fingersynth::UsageExit(app.exit(e));
    }
    return fingersynth::kExitOk;
  });
}
