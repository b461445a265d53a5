// What the service's integration tests share: a real fingersynth-server process on an ephemeral
// loopback port, the demo database of the ctest fixture (FINGERSYNTH_DEMO_DB), and the in-process
// results the server's answers are compared with.
#pragma once

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "clients/cpp/client.h"
#include "core/take.h"
#include "index/database.h"
#include "proto/convert.h"
#include "synth/synthesize.h"
#include "tests/test_paths.h"

namespace fingersynth::testing_service {

namespace pb = ::fingersynth::v1;
namespace fsys = std::filesystem;

inline std::string Env(const char* name) {
  const char* v = std::getenv(name);
  return v ? v : "";
}

inline std::string TempDir(const std::string& name) {
  const fsys::path p =
      fsys::temp_directory_path() / ("fingersynth_service_test_" + std::to_string(getpid())) / name;
  fsys::create_directories(p);
  return p.string();
}

// A server process: started with its arguments, stopped with SIGTERM (exit code checked by the
// tests that care).
class ServerProcess {
 public:
  ServerProcess(const std::string& db, std::vector<std::string> extra = {}) {
    log_ = TempDir("logs") + "/server_" + std::to_string(counter_++) + ".log";
    int out[2];
    if (pipe(out) != 0) return;
    pid_ = fork();
    if (pid_ == 0) {
      dup2(out[1], 1);
      const int err = open(log_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      dup2(err, 2);
      close(out[0]);
      std::vector<std::string> args = {FINGERSYNTH_SERVER_BIN, "--db", db, "--threads", "4"};
      if (std::find(extra.begin(), extra.end(), "--listen") == extra.end()) {
        args.insert(args.end(), {"--listen", "127.0.0.1:0"});
      }
      args.insert(args.end(), extra.begin(), extra.end());
      std::vector<char*> argv;
      for (std::string& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    close(out[1]);
    // "listening on 127.0.0.1:PORT" (bounded wait: 60 s).
    FILE* f = fdopen(out[0], "r");
    char line[256] = {0};
    const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (std::chrono::steady_clock::now() < end && fgets(line, sizeof line, f) != nullptr) {
      const std::string s(line);
      const size_t at = s.rfind(':');
      if (s.rfind("listening on ", 0) == 0 && at != std::string::npos) {
        port_ = std::stoi(s.substr(at + 1));
        break;
      }
    }
    fclose(f);
  }
  ~ServerProcess() {
    if (pid_ > 0 && !reaped_) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  // Bound and SERVING within the timeout.
  bool WaitServing(double timeout_s) const {
    return port_ > 0 && client::Client(address()).WaitUntilServing(timeout_s);
  }
  int port() const { return port_; }
  pid_t pid() const { return pid_; }
  // SIGTERM, then the exit status (or -1 when it did not exit within the timeout).
  int Terminate(double timeout_s = 30) {
    kill(pid_, SIGTERM);
    return Wait(timeout_s);
  }
  // The exit status once it exits by itself (or -1 after the timeout).
  int Wait(double timeout_s) {
    const auto end = std::chrono::steady_clock::now() +
                     std::chrono::microseconds(static_cast<int64_t>(timeout_s * 1e6));
    while (std::chrono::steady_clock::now() < end) {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        reaped_ = true;
        return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return -1;
  }
  std::string Log() const {
    std::ifstream f(log_);
    std::stringstream ss;
    ss << f.rdbuf();
    return ss.str();
  }

 private:
  static inline int counter_ = 0;
  pid_t pid_ = -1;
  int port_ = 0;
  bool reaped_ = false;
  std::string log_;
};

inline std::string DemoDb() { return Env("FINGERSYNTH_DEMO_DB"); }
inline std::string DemoTakePath(const std::string& name) {
  std::string dir = DemoDb();
  dir = dir.substr(0, dir.size() - 3);  // "<dir>.h5" → "<dir>"
  return dir + "/takes/" + name + ".take.json";
}

// The in-process engine's output for a take, loaded as `fingersynth synthesize` loads it.
inline std::vector<Motion> InProcess(const std::string& db_path, const std::string& take_path) {
  auto db = Database::Open(db_path);
  EXPECT_TRUE(db.ok()) << db.status();
  auto engine = synth::Synthesizer::Create(*db);
  EXPECT_TRUE(engine.ok());
  TakeLoadOptions load;
  load.geometry.distance_grid = true;
  load.geometry.grid.cell_m = 0.002;
  auto take = LoadTake(take_path, load);
  EXPECT_TRUE(take.ok()) << take.status();
  auto result = (*engine)->Run(*take);
  EXPECT_TRUE(result.ok()) << result.status();
  return result.ok() ? result->motions : std::vector<Motion>{};
}

inline pb::SynthesizeRequest RequestFor(const Take& take) {
  pb::SynthesizeRequest r;
  proto::TakeToProto(take, r.mutable_take());
  return r;
}

// The first `frames` frames of a take (motions and tracks cut).
inline Take Trim(Take take, int frames) {
  for (TakeMotion& m : take.motions) {
    auto cut = std::make_shared<Motion>(*m.motion);
    cut->mutable_channels().conservativeResize(frames, Eigen::NoChange);
    m.motion = cut;
  }
  for (Collider& c : take.colliders) {
    if (c.pose.track) {
      auto cut = std::make_shared<Motion>(*c.pose.track);
      cut->mutable_channels().conservativeResize(frames, Eigen::NoChange);
      c.pose.track = cut;
    }
  }
  return take;
}

// The first 30 frames of the demo take 029_grasp_ball (an empty take when it does not load).
inline Take ShortDemoTake() {
  auto take = LoadTake(DemoTakePath("029_grasp_ball"));
  EXPECT_TRUE(take.ok()) << take.status();
  return take.ok() ? Trim(*take, 30) : Take{};
}

inline void ExpectSameMotions(const std::vector<Motion>& a, const std::vector<Motion>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i].channels().rows(), b[i].channels().rows());
    ASSERT_EQ(a[i].channels().cols(), b[i].channels().cols());
    EXPECT_TRUE(a[i].channels() == b[i].channels())
        << "motion " << i
        << " differs; max |Δ| = " << (a[i].channels() - b[i].channels()).cwiseAbs().maxCoeff();
  }
}

}  // namespace fingersynth::testing_service
