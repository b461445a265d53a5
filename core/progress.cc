#include "core/progress.h"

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

void Progress::Draw(long done, const std::string& detail) {
  const auto now = std::chrono::steady_clock::now();
  last_ = now;
  const double s = std::chrono::duration<double>(now - start_).count();
  const double frac = static_cast<double>(done) / total_;
  const int width = 30, filled = static_cast<int>(frac * width);
  std::fprintf(stderr, "\r\033[K%-20s [%.*s%*s] %5.1f%%  %6.1fs  %.40s", label_.c_str(), filled,
               "##############################", width - filled, "", 100 * frac, s, detail.c_str());
  std::fflush(stderr);
}

void Progress::SetTotal(long total) {
  std::lock_guard<std::mutex> lock(mu_);
  total_ = total > 0 ? total : 1;
}

void Progress::Update(long done, const std::string& detail) {
  if (!tty_) return;
  std::lock_guard<std::mutex> lock(mu_);
  if (finished_) return;
  done_ = done;
  if (!detail.empty()) detail_ = detail;
  const auto now = std::chrono::steady_clock::now();
  if (done < total_ && now - last_ < std::chrono::milliseconds(100)) return;
  Draw(done_, detail_);
}

void Progress::Message(const std::string& line) {
  if (!tty_) return;
  std::lock_guard<std::mutex> lock(mu_);
  if (finished_) return;
  std::fprintf(stderr, "\r\033[K%s\n", line.c_str());
  Draw(done_, detail_);
}

void Progress::Finish() {
  if (!tty_) return;
  std::lock_guard<std::mutex> lock(mu_);
  if (finished_) return;
  finished_ = true;
  Draw(total_, detail_);
  std::fprintf(stderr, "\n");
}

}  // namespace fingersynth
