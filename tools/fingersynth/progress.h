// A one-line progress display on a terminal (stderr); silent when stderr is not a TTY.
#pragma once

#include <chrono>
#include <string>

namespace fingersynth {

class Progress {
 public:
  Progress(std::string label, long total);
  ~Progress();
  void Update(long done);
  void Finish();

 private:
  std::string label_;
  long total_;
  bool tty_;
  bool finished_ = false;
  std::chrono::steady_clock::time_point start_, last_;
};

}  // namespace fingersynth
