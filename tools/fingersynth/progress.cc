#include "tools/fingersynth/progress.h"

#include <unistd.h>

#include <cstdio>

namespace fingersynth {

Progress::Progress(std::string label, long total)
    : label_(std::move(label)),
      total_(total > 0 ? total : 1),
      tty_(::isatty(STDERR_FILENO) == 1),
      start_(std::chrono::steady_clock::now()),
      last_(start_) {}

Progress::~Progress() { Finish(); }

void Progress::Update(long done) {
  if (!tty_) return;
  const auto now = std::chrono::steady_clock::now();
  if (done < total_ && now - last_ < std::chrono::milliseconds(100)) return;
  last_ = now;
  const double s = std::chrono::duration<double>(now - start_).count();
  const double frac = static_cast<double>(done) / total_;
  const int width = 30, filled = static_cast<int>(frac * width);
  std::fprintf(stderr, "\r%-28s [%.*s%*s] %5.1f%%  %6.1fs", label_.c_str(), filled,
               "##############################", width - filled, "", 100 * frac, s);
  std::fflush(stderr);
}

void Progress::Finish() {
  if (finished_) return;
  finished_ = true;
  if (tty_) {
    Update(total_);
    std::fprintf(stderr, "\n");
  }
}

}  // namespace fingersynth
