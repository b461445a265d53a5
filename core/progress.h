// A one-line progress display on a terminal (stderr); silent when stderr is not a TTY.
//
// Thread-safe: Update, Message and Finish may be called from several worker threads. Messages are
// printed above the bar (on a terminal only), so a long job can report each finished item.
#pragma once

#include <chrono>
#include <mutex>
#include <string>

namespace fingersynth {

class Progress {
 public:
  Progress(std::string label, long total);
  ~Progress();
  // `done` of `total`; `detail` (optional) is shown after the bar. Redraws at most every 100 ms.
  void Update(long done, const std::string& detail = "");
  // Changes the total (work discovered as it goes).
  void SetTotal(long total);
  // Prints a line above the bar.
  void Message(const std::string& line);
  void Finish();
  bool tty() const { return tty_; }

 private:
  void Draw(long done, const std::string& detail);
  std::string label_;
  long total_;
  bool tty_;
  bool finished_ = false;
  long done_ = 0;
  std::string detail_;
  std::mutex mu_;
  std::chrono::steady_clock::time_point start_, last_;
};

}  // namespace fingersynth
