// Special files (issue 18, item 4): reads take regular files only, without blocking on a FIFO or
// reading a device without end; atomic writes never replace a FIFO, device, directory or
// symbolic link; temporary files do not outlive a killed or signalled writer.
#include "core/file_io.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include "core/bvh.h"
#include "core/mesh.h"

namespace fingersynth {
namespace {

namespace fsys = std::filesystem;

std::string TempDir(const std::string& name) {
  const fsys::path p =
      fsys::temp_directory_path() / ("fingersynth_file_io_test_" + std::to_string(getpid())) / name;
  fsys::remove_all(p);
  fsys::create_directories(p);
  return p.string();
}

std::string Slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

// The files in a folder whose name starts with `prefix`.
int CountStartingWith(const std::string& dir, const std::string& prefix) {
  int n = 0;
  for (const auto& e : fsys::directory_iterator(dir)) {
    n += e.path().filename().string().rfind(prefix, 0) == 0;
  }
  return n;
}

// A child process whose atomic write of `out` (in `dir`) has created its temporary file and then
// waits forever; returned once the temporary file is there (-1 if it never came).
pid_t StartStuckWriter(const std::string& dir, const std::string& out, bool cleanup) {
  const pid_t child = fork();
  if (child == 0) {
    if (cleanup) InstallTempFileCleanup();
    (void)CommitFileAtomically(out, [](const std::string& tmp) {
      std::ofstream(tmp) << "partial";
      pause();
      return absl::OkStatus();
    });
    _exit(0);
  }
  const std::string prefix = "." + fsys::path(out).filename().string() + ".tmp-";
  for (int i = 0; i < 500 && CountStartingWith(dir, prefix) == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  if (child > 0 && CountStartingWith(dir, prefix) == 1) return child;
  if (child > 0) {
    kill(child, SIGKILL);
    waitpid(child, nullptr, 0);
  }
  return -1;
}

TEST(FileIo, ReadsRefuseFifosDevicesAndDirectoriesByName) {
  const std::string dir = TempDir("read");
  const std::string fifo = dir + "/clip.bvh";
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  // Refused at once (a blocking open would wait here forever for a writer).
  const auto t0 = std::chrono::steady_clock::now();
  auto r = ReadTextFile(fifo);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("a FIFO, not a regular file"), std::string::npos)
      << r.status();
  auto bvh = ReadBvh(fifo);
  ASSERT_FALSE(bvh.ok());
  EXPECT_NE(bvh.status().message().find(fifo), std::string::npos);
  const std::string obj_fifo = dir + "/x.obj";
  ASSERT_EQ(mkfifo(obj_fifo.c_str(), 0600), 0);
  auto mesh = LoadMesh(obj_fifo);
  ASSERT_FALSE(mesh.ok());
  EXPECT_NE(mesh.status().message().find("FIFO"), std::string::npos) << mesh.status();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(5));
  // Devices that would be read without end, and a folder.
  for (const char* dev : {"/dev/zero", "/dev/urandom"}) {
    auto d = ReadBvh(dev);
    ASSERT_FALSE(d.ok()) << dev;
    EXPECT_NE(d.status().message().find("a character device"), std::string::npos) << d.status();
  }
  auto folder = ReadTextFile(dir);
  ASSERT_FALSE(folder.ok());
  EXPECT_NE(folder.status().message().find("a directory"), std::string::npos);
  // A regular file over the limit: refused from its size, before it is read.
  const std::string big = dir + "/big.bvh";
  std::ofstream(big) << std::string(1000, 'x');
  auto over = ReadTextFile(big, 999);
  EXPECT_EQ(over.status().code(), absl::StatusCode::kResourceExhausted) << over.status();
  EXPECT_TRUE(ReadTextFile(big, 1000).ok());
  BvhReadOptions small;
  small.max_file_bytes = 10;
  EXPECT_EQ(ReadBvh(big, small).status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_TRUE(absl::IsNotFound(ReadTextFile(dir + "/missing").status()));
}

TEST(FileIo, AtomicWritesReplaceOnlyRegularFiles) {
  const std::string dir = TempDir("write");
  const std::string fifo = dir + "/port";
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  const std::string target = dir + "/target.txt";
  std::ofstream(target) << "keep";
  const std::string link = dir + "/link.txt";
  fsys::create_symlink(target, link);
  const std::string sub = dir + "/sub";
  fsys::create_directory(sub);
  std::vector<std::string> refused = {fifo, link, sub};
  // A character device of our own (the null device's numbers), where the test may make one.
  const std::string dev = dir + "/null";
  if (mknod(dev.c_str(), S_IFCHR | 0600, makedev(1, 3)) == 0) refused.push_back(dev);
  for (const std::string& path : refused) {
    const absl::Status s = WriteFileAtomically(path, "new");
    ASSERT_FALSE(s.ok()) << path;
    EXPECT_NE(s.message().find("refusing to replace"), std::string::npos) << s;
  }
  struct stat st {};
  ASSERT_EQ(lstat(fifo.c_str(), &st), 0);
  EXPECT_TRUE(S_ISFIFO(st.st_mode));
  ASSERT_EQ(lstat(link.c_str(), &st), 0);
  EXPECT_TRUE(S_ISLNK(st.st_mode));
  EXPECT_EQ(Slurp(target), "keep");
  if (refused.size() == 4) {
    ASSERT_EQ(lstat(dev.c_str(), &st), 0);
    EXPECT_TRUE(S_ISCHR(st.st_mode));
  }
  EXPECT_EQ(CountStartingWith(dir, "."), 0) << "no temporary file left";
  // A regular file is replaced; when told, a symbolic link is too (not its target).
  ASSERT_TRUE(WriteFileAtomically(target, "new").ok());
  EXPECT_EQ(Slurp(target), "new");
  setenv("FINGERSYNTH_REPLACE_SPECIAL", "1", 1);
  const absl::Status told = WriteFileAtomically(link, "link");
  unsetenv("FINGERSYNTH_REPLACE_SPECIAL");
  ASSERT_TRUE(told.ok()) << told;
  ASSERT_EQ(lstat(link.c_str(), &st), 0);
  EXPECT_TRUE(S_ISREG(st.st_mode));
  EXPECT_EQ(Slurp(target), "new");
}

TEST(FileIo, TemporaryFilesOfDeadWritersAreRemovedByTheNextWrite) {
  const std::string dir = TempDir("stale");
  const std::string out = dir + "/db.h5";
  // A writer killed with SIGKILL mid-write: its temporary file stays, under its PID.
  const pid_t child = StartStuckWriter(dir, out, /*cleanup=*/false);
  ASSERT_GT(child, 0);
  kill(child, SIGKILL);
  waitpid(child, nullptr, 0);
  EXPECT_EQ(CountStartingWith(dir, ".db.h5.tmp-"), 1);
  // A live writer's temporary file (this process's PID) is left alone.
  const std::string live = dir + "/.db.h5.tmp-" + std::to_string(getpid()) + "-1";
  std::ofstream(live) << "mine";
  ASSERT_TRUE(WriteFileAtomically(out, "whole").ok());
  EXPECT_EQ(Slurp(out), "whole");
  EXPECT_EQ(CountStartingWith(dir, ".db.h5.tmp-"), 1);
  EXPECT_TRUE(fsys::exists(live));
}

TEST(FileIo, SigtermAndSigintRemoveTheTemporaryFileOfAWriteInProgress) {
  for (int sig : {SIGTERM, SIGINT}) {
    const std::string dir = TempDir("signal" + std::to_string(sig));
    const std::string out = dir + "/db.h5";
    const pid_t child = StartStuckWriter(dir, out, /*cleanup=*/true);
    ASSERT_GT(child, 0);
    kill(child, sig);
    int status = 0;
    waitpid(child, &status, 0);
    EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == sig) << status;
    EXPECT_EQ(CountStartingWith(dir, ".db.h5.tmp-"), 0) << "signal " << sig;
    EXPECT_FALSE(fsys::exists(out));
  }
}

// Output files named after a take or a motion stay in the folder they were given (a take named
// "../escaped" used to write beside it; found by scripts/probe_reliability.py).
TEST(FileIo, OutputNamesAreOnePathComponent) {
  auto ok = FileInFolder("out", "take_1", ".glb", "take name");
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(*ok, "out/take_1.glb");
  for (const std::string& bad :
       {std::string("../escaped"), std::string("/etc/x"), std::string(".."), std::string("."),
        std::string(""), std::string("a/b"), std::string("a\0b", 3)}) {
    auto r = FileInFolder("out", bad, ".bvh", "motion id");
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_NE(r.status().message().find("motion id"), std::string::npos) << r.status();
  }
}

}  // namespace
}  // namespace fingersynth
