// fingersynth-democap: writes the procedural demo capture session.
//   fingersynth-democap --out DIR [--seed S] [--takes N] [--threads T]
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>

#include "core/exit_codes.h"
#include "core/file_io.h"
#include "core/version.h"
#include "democap/generator.h"

int main(int argc, char** argv) {
  fingersynth::InstallTempFileCleanup();  // SIGTERM/SIGINT remove unfinished outputs
  CLI::App app{"fingersynth-democap: generate the procedural demo capture session"};
  app.set_version_flag("--version", fingersynth::VersionLine("fingersynth-democap"));
  std::string out;
  fingersynth::democap::SessionOptions o;
  app.add_option("--out", out, "Output folder")->required();
  app.add_option("--seed", o.seed, "Random seed (same seed, same bytes)")->capture_default_str();
  app.add_option("--takes", o.takes, "Number of takes")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  app.add_option("--threads", o.threads, "Worker threads")
      ->capture_default_str()
      ->check(CLI::Range(1, 256));
  app.add_option("--eval-fraction", o.eval_fraction, "Fraction of takes held out for evaluation")
      ->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return fingersynth::UsageExit(app.exit(e));
  }
  const bool tty = ::isatty(STDERR_FILENO) == 1;
  const auto t0 = std::chrono::steady_clock::now();
  auto summary = fingersynth::democap::GenerateSession(out, o, [&](int done, int total) {
    if (tty) std::fprintf(stderr, "\r[democap] %d/%d takes", done, total);
  });
  if (tty) std::fprintf(stderr, "\n");
  if (!summary.ok()) {
    std::fprintf(stderr, "fingersynth-democap: %s\n",
                 std::string(summary.status().message()).c_str());
    return 1;
  }
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "demo capture: %d takes (%d eval), %ld frames, max ground-truth finger penetration %.3f mm, "
      "%.1f s -> %s\n",
      summary->takes, summary->eval_takes, summary->frames, summary->max_penetration_m * 1e3, s,
      out.c_str());
  int over = 0;
  for (const auto& [name, depth] : summary->penetration_by_take) {
    if (depth > o.penetration_tolerance_m) {
      if (over++ < 10)
        std::printf("  %s: max finger penetration %.2f mm\n", name.c_str(), depth * 1e3);
    }
  }
  if (over > 0)
    std::printf("  %d takes above the %.2f mm tolerance\n", over, o.penetration_tolerance_m * 1e3);
  return 0;
}
