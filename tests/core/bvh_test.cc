#include "core/bvh.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "tests/test_data.h"

namespace fingersynth {
namespace {

namespace fs = std::filesystem;
using ::fingersynth::testing::DataPath;

// A 3-joint arm with a non-commutative channel order (Z X Y), known offsets and 90° rotations.
constexpr char kArm[] = R"(HIERARCHY
ROOT Hips
{
	OFFSET 1 2 3
	CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
	JOINT Shoulder
	{
		OFFSET 0 1 0
		CHANNELS 3 Zrotation Xrotation Yrotation
		JOINT Elbow
		{
			OFFSET 2 0 0
			CHANNELS 3 Zrotation Xrotation Yrotation
			End Site
			{
				OFFSET 0 3 0
			}
		}
	}
}
MOTION
Frames: 3
Frame Time: 0.5
10 20 30 0 0 0 0 0 0 0 0 0
10 20 30 90 0 0 0 0 90 0 90 0
0 0 0 90 90 0 0 0 0 0 0 0
)";
// Line numbers in kArm: 1 HIERARCHY, 2 ROOT, 5 CHANNELS (root), 9 CHANNELS (Shoulder), 13 CHANNELS
// (Elbow), 16 End Site OFFSET, 21 MOTION, 22 Frames, 23 Frame Time, 24..26 frames 0..2.

absl::StatusOr<Motion> Parse(std::string_view text, const BvhReadOptions& options = {}) {
  return ParseBvh(text, "arm.bvh", options);
}

void ExpectVecNear(const Vec3& actual, const Vec3& expected, double tol, const std::string& what) {
  EXPECT_LT((actual - expected).norm(), tol)
      << what << ": got " << actual.transpose() << ", expected " << expected.transpose();
}

// Replaces line `line` (1-based) of `text` with `replacement`.
std::string ReplaceLine(const std::string& text, int line, const std::string& replacement) {
  std::vector<std::string> lines = absl::StrSplit(text, '\n');
  lines.at(line - 1) = replacement;
  return absl::StrJoin(lines, "\n");
}

// Expects a parse error whose message starts with "arm.bvh:LINE:" and contains `needle`.
void ExpectError(std::string_view text, int line, const std::string& needle,
                 const BvhReadOptions& options = {}) {
  const absl::StatusOr<Motion> m = Parse(text, options);
  ASSERT_FALSE(m.ok()) << "expected an error containing '" << needle << "'";
  const std::string msg(m.status().message());
  EXPECT_EQ(msg.rfind(absl::StrCat("arm.bvh:", line, ": "), 0), 0u) << msg;
  EXPECT_NE(msg.find(needle), std::string::npos) << msg;
}

void ExpectSameSkeleton(const Skeleton& a, const Skeleton& b, const std::string& what) {
  ASSERT_EQ(a.num_joints(), b.num_joints()) << what;
  ASSERT_EQ(a.num_channels(), b.num_channels()) << what;
  for (int i = 0; i < a.num_joints(); ++i) {
    const Joint& x = a.joint(i);
    const Joint& y = b.joint(i);
    EXPECT_EQ(x.name, y.name) << what;
    EXPECT_EQ(x.parent, y.parent) << what << " " << x.name;
    EXPECT_EQ(x.channels, y.channels) << what << " " << x.name;
    EXPECT_EQ(x.first_channel, y.first_channel) << what << " " << x.name;
    EXPECT_EQ(x.offset, y.offset) << what << " " << x.name;
    ASSERT_EQ(x.end_site.has_value(), y.end_site.has_value()) << what << " " << x.name;
    if (x.end_site) {
      EXPECT_EQ(*x.end_site, *y.end_site) << what << " " << x.name;
    }
  }
}

// Largest |a - b| / max(1, |a|) over all values.
double MaxRelativeDifference(const Motion::ChannelMatrix& a, const Motion::ChannelMatrix& b) {
  double worst = 0;
  for (Eigen::Index i = 0; i < a.size(); ++i) {
    const double x = a.data()[i], y = b.data()[i];
    worst = std::max(worst, std::abs(x - y) / std::max(1.0, std::abs(x)));
  }
  return worst;
}

// A fresh empty directory under the test temp dir.
fs::path MakeTempDir(const std::string& tag) {
  static int counter = 0;
  const fs::path dir = fs::path(::testing::TempDir()) /
                       absl::StrCat("bvh_test_", tag, "_", ::getpid(), "_", counter++);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::vector<std::string> ListDir(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

std::string ReadText(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// -------------------------------------------------------------------------------------------------
// 1. Forward kinematics against a hand-computed chain.

TEST(BvhReadTest, ForwardKinematicsMatchesHandComputedChain) {
  const absl::StatusOr<Motion> m = Parse(kArm);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->num_frames(), 3);
  EXPECT_EQ(m->frame_time(), 0.5);
  const Skeleton& sk = m->skeleton();
  ASSERT_EQ(sk.num_joints(), 3);
  ASSERT_EQ(sk.num_channels(), 12);
  EXPECT_EQ(sk.joint(1).parent, 0);
  EXPECT_EQ(sk.joint(2).parent, 1);
  EXPECT_EQ(sk.joint(2).first_channel, 9);
  EXPECT_EQ(sk.joint(0).RotationAxes(), (std::vector<Axis>{2, 0, 1}));
  ASSERT_TRUE(sk.joint(2).end_site.has_value());
  EXPECT_FALSE(sk.joint(0).end_site.has_value());

  std::vector<Iso3> w;
  const Vec3 tip(0, 3, 0);
  // Frame 0: no rotation; the root's position channels replace its offset (1 2 3).
  m->GlobalTransforms(0, &w);
  ExpectVecNear(w[0].translation(), Vec3(10, 20, 30), 1e-12, "f0 hips");
  ExpectVecNear(w[1].translation(), Vec3(10, 21, 30), 1e-12, "f0 shoulder");
  ExpectVecNear(w[2].translation(), Vec3(12, 21, 30), 1e-12, "f0 elbow");
  ExpectVecNear(w[2] * tip, Vec3(12, 24, 30), 1e-12, "f0 tip");

  // Frame 1: root Rz(90), shoulder Ry(90), elbow Rx(90). By hand:
  //   shoulder = (10,20,30) + Rz90 (0,1,0) = (9,20,30)
  //   elbow    = shoulder + Rz90 Ry90 (2,0,0) = (9,20,30) + Rz90 (0,0,-2) = (9,20,28)
  //   Rz90 Ry90 Rx90 maps x -> -z, y -> y, z -> x; the tip is elbow + (0,3,0) = (9,23,28).
  m->GlobalTransforms(1, &w);
  ExpectVecNear(w[1].translation(), Vec3(9, 20, 30), 1e-12, "f1 shoulder");
  ExpectVecNear(w[2].translation(), Vec3(9, 20, 28), 1e-12, "f1 elbow");
  ExpectVecNear(w[2] * tip, Vec3(9, 23, 28), 1e-12, "f1 tip");
  Eigen::Matrix3d expected;
  expected.col(0) = Vec3(0, 0, -1);
  expected.col(1) = Vec3(0, 1, 0);
  expected.col(2) = Vec3(1, 0, 0);
  EXPECT_TRUE(w[2].linear().isApprox(expected, 1e-12)) << w[2].linear();
  EXPECT_TRUE(m->GlobalTransform(1, 2).isApprox(w[2], 1e-12));

  // Frame 2: root "Zrotation 90, Xrotation 90" is Rz90 * Rx90 (listed order), which maps y -> z;
  // the reversed product would map y -> -x.
  m->GlobalTransforms(2, &w);
  ExpectVecNear(w[1].translation(), Vec3(0, 0, 1), 1e-12, "f2 shoulder");
  ExpectVecNear(w[2].translation(), Vec3(0, 2, 1), 1e-12, "f2 elbow");
}

TEST(BvhReadTest, UnitScaleAppliesToOffsetsAndPositionsNotRotations) {
  BvhReadOptions options;
  options.unit_scale = 0.01;
  const absl::StatusOr<Motion> m = Parse(kArm, options);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->source_unit_scale(), 0.01);
  EXPECT_EQ(m->skeleton().joint(0).offset, Vec3(1, 2, 3) * 0.01);
  EXPECT_EQ(*m->skeleton().joint(2).end_site, Vec3(0, 3, 0) * 0.01);
  EXPECT_EQ(m->channels()(1, 0), 10 * 0.01);
  EXPECT_EQ(m->channels()(1, 3), 90.0);  // degrees, untouched
  std::vector<Iso3> w;
  m->GlobalTransforms(1, &w);
  ExpectVecNear(w[2].translation(), Vec3(0.09, 0.20, 0.28), 1e-12, "scaled elbow");
  // Written back in file units.
  const absl::StatusOr<Motion> back = Parse(FormatBvh(*m), options);
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectSameSkeleton(m->skeleton(), back->skeleton(), "scaled");
  EXPECT_EQ(back->channels(), m->channels());
  EXPECT_NE(FormatBvh(*m).find("OFFSET 1 2 3"), std::string::npos) << FormatBvh(*m);
}

TEST(BvhReadTest, FlexibleHierarchies) {
  // Two ROOTs, CHANNELS 0, position channels on a child, two rotation channels, a leaf without End
  // Site, lower-case keywords and channel names, a name with a space, a UTF-8 BOM.
  const std::string text =
      "\xEF\xBB\xBFhierarchy\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 0\n JOINT B c\n {\n  OFFSET 1 0 "
      "0\n"
      "  CHANNELS 2 zposition Xrotation\n  End site\n  {\n   OFFSET 0 1 0\n  }\n }\n JOINT D\n {\n"
      "  OFFSET 0 0 1\n }\n}\nROOT E\n{\n OFFSET 5 5 5\n CHANNELS 1 Yrotation\n}\n"
      "MOTION\nframes: 2\nframe time: 0.25\n1 2 3\n4 5 6\n";
  const absl::StatusOr<Motion> m = Parse(text);
  ASSERT_TRUE(m.ok()) << m.status();
  const Skeleton& sk = m->skeleton();
  ASSERT_EQ(sk.num_joints(), 4);
  EXPECT_EQ(sk.joint(1).name, "B c");
  EXPECT_EQ(sk.joint(2).name, "D");
  EXPECT_EQ(sk.joint(2).parent, 0);
  EXPECT_EQ(sk.joint(3).parent, -1);
  EXPECT_TRUE(sk.joint(0).channels.empty());
  EXPECT_EQ(sk.joint(1).channels,
            (std::vector<ChannelType>{ChannelType::kZposition, ChannelType::kXrotation}));
  EXPECT_FALSE(sk.joint(2).end_site.has_value());
  EXPECT_EQ(sk.num_channels(), 3);
  EXPECT_EQ(m->channels()(1, 2), 6.0);
  EXPECT_EQ(m->LocalTranslation(1, 1), Vec3(1, 0, 4));

  const std::string written = FormatBvh(*m);
  const absl::StatusOr<Motion> back = Parse(written);
  ASSERT_TRUE(back.ok()) << back.status() << "\n" << written;
  ExpectSameSkeleton(sk, back->skeleton(), "flexible");
  EXPECT_EQ(back->channels(), m->channels());
  EXPECT_EQ(FormatBvh(*back), written);
}

TEST(BvhWriteTest, WritesInDepthFirstOrderWhateverTheJointOrder) {
  // Parents precede children, but B's child D comes after B's sibling C: the file must list A B D
  // C.
  std::vector<Joint> joints(4);
  const char* names[] = {"A", "B", "C", "D"};
  const int parents[] = {-1, 0, 0, 1};
  for (int i = 0; i < 4; ++i) {
    joints[i].name = names[i];
    joints[i].parent = parents[i];
    joints[i].offset = Vec3(i, 0, 0);
    joints[i].channels = {ChannelType::kZrotation};
  }
  joints[3].end_site = Vec3(0, 0.5, 0);
  Motion::ChannelMatrix values(1, 4);
  values << 10, 20, 30, 40;
  const Motion m(Skeleton(joints), 1.0 / 30, values);
  const std::string text = FormatBvh(m);
  const absl::StatusOr<Motion> back = Parse(text);
  ASSERT_TRUE(back.ok()) << back.status() << "\n" << text;
  const Skeleton& sk = back->skeleton();
  ASSERT_EQ(sk.num_joints(), 4);
  EXPECT_EQ(sk.joint(2).name, "D");
  EXPECT_EQ(sk.joint(2).parent, 1);
  EXPECT_EQ(sk.joint(3).name, "C");
  EXPECT_EQ(back->frame_time(), 1.0 / 30);
  for (const char* n : names) {
    const int a = m.skeleton().Find(n), b = sk.Find(n);
    EXPECT_EQ(back->channels()(0, sk.joint(b).first_channel), values(0, a)) << n;
    EXPECT_EQ(sk.joint(b).offset, m.skeleton().joint(a).offset) << n;
  }
  EXPECT_EQ(*sk.joint(2).end_site, Vec3(0, 0.5, 0));
}

// -------------------------------------------------------------------------------------------------
// 2. Read → write → read of every real BVH.

struct DataFile {
  std::string rel;
  double unit_scale;
};

std::vector<DataFile> AllDataBvh() {
  std::vector<DataFile> files;
  const fs::path manipnet = DataPath("manipnet");
  if (fs::is_directory(manipnet)) {
    for (const auto& take : fs::directory_iterator(manipnet)) {
      if (!take.is_directory()) continue;
      for (const auto& f : fs::directory_iterator(take.path())) {
        if (f.path().extension() == ".bvh") {
          files.push_back({fs::relative(f.path(), DataPath("")).string(), 0.1});
        }
      }
    }
  }
  files.push_back({"edge/jesse_dance.bvh", 0.01});
  std::sort(files.begin(), files.end(), [](const auto& a, const auto& b) { return a.rel < b.rel; });
  return files;
}

TEST(BvhRoundTripTest, EveryRealFileReadWriteReadIsIdentical) {
  FS_REQUIRE_DATA("manipnet/cup1/rightHand.bvh");
  FS_REQUIRE_DATA("edge/jesse_dance.bvh");
  const std::vector<DataFile> files = AllDataBvh();
  EXPECT_EQ(files.size(), 13u);  // 4 takes × (2 hands + object) + jesse_dance
  const fs::path dir = MakeTempDir("roundtrip");
  for (const DataFile& f : files) {
    SCOPED_TRACE(f.rel);
    BvhReadOptions options;
    options.unit_scale = f.unit_scale;
    const absl::StatusOr<Motion> a = ReadBvh(DataPath(f.rel), options);
    ASSERT_TRUE(a.ok()) << a.status();
    const fs::path out = dir / absl::StrReplaceAll(f.rel, {{"/", "_"}});
    ASSERT_TRUE(WriteBvh(*a, out.string()).ok());
    const absl::StatusOr<Motion> b = ReadBvh(out.string(), options);
    ASSERT_TRUE(b.ok()) << b.status();
    ExpectSameSkeleton(a->skeleton(), b->skeleton(), f.rel);
    EXPECT_EQ(a->frame_time(), b->frame_time());
    EXPECT_EQ(b->source_unit_scale(), f.unit_scale);
    ASSERT_EQ(a->num_frames(), b->num_frames());
    ASSERT_EQ(a->channels().cols(), b->channels().cols());
    EXPECT_LE(MaxRelativeDifference(a->channels(), b->channels()), 1e-6);
    // The writer's guarantee is stronger: every stored double comes back exactly.
    EXPECT_EQ(a->channels(), b->channels());
    // And writing again gives the same text.
    EXPECT_EQ(FormatBvh(*b), ReadText(out));

    // Against the original file read without scaling: the written text holds the same numbers.
    const absl::StatusOr<Motion> raw = ReadBvh(DataPath(f.rel));
    const absl::StatusOr<Motion> raw_back = ReadBvh(out.string());
    ASSERT_TRUE(raw.ok() && raw_back.ok());
    EXPECT_LE(MaxRelativeDifference(raw->channels(), raw_back->channels()), 1e-12);
  }
  EXPECT_EQ(ListDir(dir).size(), files.size()) << "only the written files, no temporary ones";
  fs::remove_all(dir);
}

TEST(BvhRoundTripTest, KnownFrameCountsAndFrameTimes) {
  FS_REQUIRE_DATA("manipnet/cup1/rightHand.bvh");
  FS_REQUIRE_DATA("edge/jesse_dance.bvh");
  BvhReadOptions manipnet;
  manipnet.unit_scale = 0.1;
  const absl::StatusOr<Motion> cup = ReadBvh(DataPath("manipnet/cup1/rightHand.bvh"), manipnet);
  ASSERT_TRUE(cup.ok()) << cup.status();
  EXPECT_EQ(cup->num_frames(), 4000);
  EXPECT_EQ(cup->frame_time(), 0.008333334);
  EXPECT_EQ(cup->skeleton().num_joints(), 17);
  EXPECT_EQ(cup->skeleton().num_channels(), 6 + 16 * 3);

  BvhReadOptions jesse_options;
  jesse_options.unit_scale = 0.01;
  const absl::StatusOr<Motion> jesse = ReadBvh(DataPath("edge/jesse_dance.bvh"), jesse_options);
  ASSERT_TRUE(jesse.ok()) << jesse.status();
  EXPECT_EQ(jesse->num_frames(), 1007);
  EXPECT_EQ(jesse->frame_time(), 0.01);
  EXPECT_EQ(jesse->skeleton().num_joints(), 60);
  EXPECT_NEAR(jesse->skeleton().joint(0).offset.y(), 0.94, 1e-12);  // Hips 94 cm above the origin
}

TEST(BvhRoundTripTest, ParseTimeOfTheLargestManipNetFile) {
  FS_REQUIRE_DATA("manipnet/cup1/rightHand.bvh");
  fs::path largest;
  uintmax_t size = 0;
  for (const DataFile& f : AllDataBvh()) {
    const fs::path p = DataPath(f.rel);
    if (fs::exists(p) && fs::file_size(p) > size && f.rel.rfind("manipnet", 0) == 0) {
      size = fs::file_size(p);
      largest = p;
    }
  }
  const std::string text = ReadText(largest);
  BvhReadOptions options;
  options.unit_scale = 0.1;
  double best = 1e9;
  for (int i = 0; i < 3; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    const absl::StatusOr<Motion> m = ParseBvh(text, largest.string(), options);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    ASSERT_TRUE(m.ok()) << m.status();
    best = std::min(best, s);
  }
  const absl::StatusOr<Motion> m = ParseBvh(text, largest.string(), options);
  const auto t0 = std::chrono::steady_clock::now();
  const std::string written = FormatBvh(*m);
  const double format_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::cout << "[ timing ] ParseBvh " << largest << " (" << size / 1e6 << " MB, " << m->num_frames()
            << " frames): " << best * 1e3 << " ms; FormatBvh: " << format_s * 1e3 << " ms\n";
}

// -------------------------------------------------------------------------------------------------
// 3. ManipNet conventions.

TEST(BvhManipNetTest, UnitScaleGivesMetres) {
  FS_REQUIRE_DATA("manipnet/cup1/rightHand.bvh");
  FS_REQUIRE_DATA("manipnet/cup1/cup1.bvh");
  BvhReadOptions options;
  options.unit_scale = 0.1;
  const absl::StatusOr<Motion> hand = ReadBvh(DataPath("manipnet/cup1/rightHand.bvh"), options);
  ASSERT_TRUE(hand.ok()) << hand.status();
  const Skeleton& sk = hand->skeleton();
  EXPECT_EQ(hand->source_unit_scale(), 0.1);
  EXPECT_EQ(sk.joint(0).name, "WRIST");
  EXPECT_EQ(sk.joint(0).channels.size(), 6u);
  EXPECT_EQ(sk.joint(0).RotationAxes(), (std::vector<Axis>{1, 0, 2}));  // Y X Z
  const int mcp = sk.Find("MIDDLE_MCP");
  ASSERT_GE(mcp, 0);
  EXPECT_EQ(sk.joint(mcp).parent, 0);
  const double bone = sk.joint(mcp).offset.norm();
  EXPECT_GT(bone, 0.08);
  EXPECT_LT(bone, 0.13);  // about 10 cm
  // Fingertip End Sites have zero offsets in ManipNet files.
  const int dip = sk.Find("MIDDLE_DIP_FE");
  ASSERT_GE(dip, 0);
  ASSERT_TRUE(sk.joint(dip).end_site.has_value());
  EXPECT_EQ(*sk.joint(dip).end_site, Vec3::Zero());

  std::vector<Iso3> w;
  hand->GlobalTransforms(0, &w);
  EXPECT_NEAR((w[mcp].translation() - w[0].translation()).norm(), bone, 1e-12);
  const Vec3 wrist = w[0].translation();
  EXPECT_LT(wrist.norm(), 2.0);  // metres, not decimetres

  // The object track shares the world frame: the cup is within arm's reach of the wrist.
  const absl::StatusOr<Motion> cup = ReadBvh(DataPath("manipnet/cup1/cup1.bvh"), options);
  ASSERT_TRUE(cup.ok()) << cup.status();
  EXPECT_EQ(cup->skeleton().num_joints(), 1);
  EXPECT_EQ(cup->num_frames(), hand->num_frames());
  const Vec3 cup_pos = cup->GlobalTransform(0, 0).translation();
  EXPECT_LT((cup_pos - wrist).norm(), 0.5);
}

// -------------------------------------------------------------------------------------------------
// 4. Bad input: file name and line in the message; never a crash.

TEST(BvhErrorTest, MessagesNameFileAndLine) {
  ExpectError("", 1, "empty file");
  ExpectError("  \n\n", 1, "empty file");
  ExpectError("HIERARCH\n", 1, "expected HIERARCHY");
  // Truncated at several points.
  const std::string arm(kArm);
  auto cut_after_line = [&](int line) {
    size_t pos = 0;
    for (int i = 0; i < line; ++i) pos = arm.find('\n', pos) + 1;
    return arm.substr(0, pos);
  };
  ExpectError(cut_after_line(1), 1, "expected ROOT");
  ExpectError(cut_after_line(3), 3, "missing '}' closing joint 'Hips' (opened at line 2)");
  ExpectError(cut_after_line(12), 12, "missing '}' closing joint 'Elbow' (opened at line 10)");
  ExpectError(cut_after_line(15), 15, "expected OFFSET in the End Site of joint 'Elbow'");
  ExpectError(cut_after_line(16), 16, "missing '}' closing the End Site of joint 'Elbow'");
  ExpectError(cut_after_line(19), 19, "missing '}' closing joint 'Hips'");
  ExpectError(cut_after_line(20), 20, "missing MOTION");
  ExpectError(cut_after_line(21), 21, "missing 'Frames:'");
  ExpectError(cut_after_line(22), 22, "missing 'Frame Time:'");
  ExpectError(cut_after_line(23), 23, "frame 0 of 3 has 0 of 12 values");
  ExpectError(cut_after_line(25), 25, "frame 2 of 3 has 0 of 12 values (2 complete frames)");
  ExpectError(arm.substr(0, arm.size() - 5), 26, "frame 2 of 3 has 10 of 12 values");
  // Hierarchy errors.
  ExpectError(ReplaceLine(arm, 9, "CHANNELS 3 Zrotation Xrotation"), 9,
              "CHANNELS 3 of joint 'Shoulder' lists only 2 channel names");
  ExpectError(ReplaceLine(arm, 9, "CHANNELS 2 Zrotation Xrotation Yrotation"), 9,
              "lists more channel names than declared");
  ExpectError(ReplaceLine(arm, 13, "CHANNELS 3 Zrotation Xrotation Wrotation"), 13,
              "unknown channel name 'Wrotation'");
  ExpectError(ReplaceLine(arm, 13, "CHANNELS 3 Zrotation Xrotation Zrotation"), 13,
              "channel Zrotation repeated in joint 'Elbow'");
  ExpectError(ReplaceLine(arm, 13, "CHANNELS 7 Zrotation"), 13, "at most 6");
  ExpectError(ReplaceLine(arm, 13, "CHANNELS -1"), 13, "needs a count");
  ExpectError(ReplaceLine(arm, 11, "{ junk"), 11, "unexpected 'junk' in joint 'Elbow'");
  ExpectError(ReplaceLine(arm, 12, "OFFSET 2 0 zero"), 12,
              "OFFSET of joint 'Elbow' needs 3 numbers");
  ExpectError(ReplaceLine(arm, 12, "OFFSET 2 0 nan"), 12, "not finite");
  ExpectError(ReplaceLine(arm, 12, ""), 18, "joint 'Elbow' (opened at line 10) has no OFFSET");
  ExpectError(ReplaceLine(arm, 10, "JOINT Hips"), 10,
              "duplicate joint name 'Hips' (first at line 2)");
  ExpectError(ReplaceLine(arm, 6, "JOINT"), 6, "JOINT without a joint name");
  ExpectError(ReplaceLine(arm, 21, "MOTON"), 21, "expected ROOT or MOTION, found 'MOTON'");
  // MOTION header errors.
  ExpectError(ReplaceLine(arm, 22, "Frames: 0"), 22, "Frames: 0 (an empty clip is refused)");
  ExpectError(ReplaceLine(arm, 22, "Frames: -3"), 22, "non-negative integer");
  ExpectError(ReplaceLine(arm, 22, "Frames: 2.5"), 22, "non-negative integer");
  ExpectError(ReplaceLine(arm, 22, "Frame: 3"), 22, "expected 'Frames:'");
  ExpectError(ReplaceLine(arm, 23, ""), 24, "expected 'Frame Time:', found '10'");
  ExpectError(ReplaceLine(arm, 23, "Frame Time: 0"), 23, "must be finite and > 0");
  ExpectError(ReplaceLine(arm, 23, "Frame Time: -0.01"), 23, "must be finite and > 0");
  ExpectError(ReplaceLine(arm, 23, "Frame Time: inf"), 23, "must be finite and > 0");
  ExpectError(ReplaceLine(arm, 23, "Frame Time: fast"), 23, "needs a number");
  // Frame values.
  ExpectError(ReplaceLine(arm, 25, "10 20 30 90 0 0 0 0 90 0 nan 0"), 25,
              "frame 1, channel Elbow.Xrotation: value 'nan' is not finite");
  ExpectError(ReplaceLine(arm, 25, "10 20 30 90 0 0 0 0 90 0 90 -inf"), 25,
              "frame 1, channel Elbow.Yrotation: value '-inf' is not finite");
  ExpectError(ReplaceLine(arm, 26, "0 1e999 0 90 90 0 0 0 0 0 0 0"), 26,
              "frame 2, channel Hips.Yposition: value '1e999' is not finite");
  ExpectError(ReplaceLine(arm, 24, "10 20 30 0 0 0 0 0 0 0 0 x0"), 24,
              "frame 0, channel Elbow.Yrotation: 'x0' is not a number");
  ExpectError(ReplaceLine(arm, 24, "10 20 30 0 0 0 0 0 0 0 0 1,5"), 24, "'1,5' is not a number");
  ExpectError(ReplaceLine(arm, 24, "10 20 30 0 0 0 0 0 0 0 0 ++1"), 24, "'++1' is not a number");
  ExpectError(absl::StrCat(arm, "7\n"), 27, "unexpected '7' after the last frame");
  ExpectError(ReplaceLine(arm, 22, "Frames: 2"), 26, "unexpected '0' after the last frame");
  // Unprintable bytes are escaped in messages.
  ExpectError(ReplaceLine(arm, 24, std::string("10 20 30 0 0 0 0 0 0 0 0 \x01\xff", 27)), 24,
              "'\\x01\\xff' is not a number");
}

TEST(BvhErrorTest, LimitsAndOptions) {
  BvhReadOptions options;
  options.max_frames = 2;
  absl::StatusOr<Motion> m = Parse(kArm, options);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(m.status().message().find("arm.bvh:22: Frames: 3 exceeds the limit of 2"),
            std::string::npos)
      << m.status();
  options = {};
  options.max_joints = 2;
  m = Parse(kArm, options);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(m.status().message().find("arm.bvh:10: more than 2 joints"), std::string::npos)
      << m.status();

  for (double bad : {0.0, -1.0, std::nan(""), HUGE_VAL}) {
    options = {};
    options.unit_scale = bad;
    EXPECT_FALSE(options.Validate().ok());
    m = Parse(kArm, options);
    ASSERT_FALSE(m.ok());
    EXPECT_EQ(m.status().message().rfind("arm.bvh: BvhReadOptions.unit_scale", 0), 0u)
        << m.status();
  }
  options = {};
  options.max_frames = 0;
  EXPECT_FALSE(options.Validate().ok());
  EXPECT_TRUE(BvhReadOptions{}.Validate().ok());

  const absl::StatusOr<Motion> missing = ReadBvh("/nonexistent/dir/x.bvh");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(missing.status().message().rfind("/nonexistent/dir/x.bvh: ", 0), 0u)
      << missing.status();
  const absl::StatusOr<Motion> directory = ReadBvh(::testing::TempDir());
  ASSERT_FALSE(directory.ok());
  EXPECT_EQ(directory.status().message().rfind(::testing::TempDir(), 0), 0u) << directory.status();
}

TEST(BvhErrorTest, HugeFrameCountInASmallFileDoesNotAllocate) {
  // 10 million frames of 12 channels would be ~1 GB; the file holds one frame, so the reader
  // reports the short frame without allocating.
  const std::string text = ReplaceLine(kArm, 22, "Frames: 10000000");
  ExpectError(text, 26, "frame 3 of 10000000 has 0 of 12 values");
}

// Found by fuzz/fuzz_bvh.cc (fuzz/regressions/fuzz_bvh/joint_name_invalid_utf8): a joint name
// that is not UTF-8 was read, and the JSON of the hand found in it (HandMapToJson, as `fingersynth
// inspect --report` writes it) threw nlohmann::json's type_error 316: an abort. The reader refuses
// such a name, naming the line and the byte.
TEST(BvhErrorTest, FuzzJointNameThatIsNotUtf8IsRefused) {
  const std::string arm(kArm);
  ExpectError(ReplaceLine(arm, 10, "JOINT Elb\xffow"), 10,
              "joint name 'Elb\\xffow' is not valid UTF-8 (byte 3)");
  ExpectError(ReplaceLine(arm, 2, "ROOT Hips\xc3"), 2, "is not valid UTF-8 (byte 4)");  // cut short
  ExpectError(ReplaceLine(arm, 6, "JOINT \xed\xa0\x80"), 6, "(byte 0)");      // a surrogate
  ExpectError(ReplaceLine(arm, 6, "JOINT a\xc0\xaf"), 6, "(byte 1)");         // overlong '/'
  ExpectError(ReplaceLine(arm, 6, "JOINT \xf4\x90\x80\x80"), 6, "(byte 0)");  // above U+10FFFF
  // Well-formed multi-byte names still read.
  const absl::StatusOr<Motion> m =
      Parse(ReplaceLine(arm, 10, "JOINT Ellbogen_\xc3\xbc_\xe8\x82\x98"));
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->skeleton().joint(2).name, "Ellbogen_\xc3\xbc_\xe8\x82\x98");
  // The fuzzer's input: the demo body clip with one finger joint renamed.
  const std::string input = ReadText(
      ::fingersynth::testing::SourcePath("fuzz/regressions/fuzz_bvh/joint_name_invalid_utf8"));
  const absl::StatusOr<Motion> fuzzed = ParseBvh(input, "joint_name_invalid_utf8");
  ASSERT_FALSE(fuzzed.ok());
  EXPECT_EQ(fuzzed.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(fuzzed.status().message().find("is not valid UTF-8"), std::string::npos)
      << fuzzed.status();
}

TEST(BvhErrorTest, TruncationAtEveryByteNeverCrashes) {
  const std::string arm(kArm);
  const size_t last_token = arm.find_last_not_of("\n");
  const size_t last_token_begin = arm.find_last_of(' ', last_token) + 1;
  int ok = 0;
  for (size_t n = 0; n <= arm.size(); ++n) {
    const absl::StatusOr<Motion> m = Parse(std::string_view(arm).substr(0, n));
    if (m.ok()) {
      ++ok;
      // Only cuts inside or after the last value can still be complete clips.
      EXPECT_GT(n, last_token_begin) << "cut at " << n;
    } else {
      EXPECT_EQ(m.status().message().rfind("arm.bvh:", 0), 0u) << m.status();
    }
  }
  EXPECT_GE(ok, 2);  // "...0 0" and "...0 0\n"
}

TEST(BvhErrorTest, RandomCorruptionNeverCrashes) {
  std::mt19937 rng(1234);
  const std::string arm(kArm);
  const std::string alphabet = "{}\n\r\t -+.e0123456789JOINTEndSiteOFFSETCHANNELSXrotation\0\xff";
  for (int iter = 0; iter < 20000; ++iter) {
    std::string s = arm;
    const int edits = 1 + static_cast<int>(rng() % 4);
    for (int e = 0; e < edits; ++e) {
      const size_t pos = rng() % s.size();
      switch (rng() % 3) {
        case 0:
          s[pos] = alphabet[rng() % alphabet.size()];
          break;
        case 1:
          s.erase(pos, 1 + rng() % 8);
          break;
        default:
          s.insert(pos, 1, alphabet[rng() % alphabet.size()]);
          break;
      }
      if (s.empty()) s = "x";
    }
    const absl::StatusOr<Motion> m = Parse(s);
    if (!m.ok()) {
      ASSERT_EQ(m.status().message().rfind("arm.bvh:", 0), 0u) << m.status();
    } else {
      // Whatever parsed must be consistent and writable back.
      ASSERT_EQ(m->channels().cols(), m->skeleton().num_channels());
      const absl::StatusOr<Motion> back = Parse(FormatBvh(*m));
      ASSERT_TRUE(back.ok()) << back.status() << "\n" << s;
      ASSERT_EQ(back->channels(), m->channels());
    }
  }
  // Pure binary garbage.
  for (int iter = 0; iter < 2000; ++iter) {
    std::string s(rng() % 300, '\0');
    for (char& c : s) c = static_cast<char>(rng());
    if (iter % 2) s = "HIERARCHY\nROOT a\n{\n" + s;
    EXPECT_FALSE(Parse(s).ok());
  }
}

// -------------------------------------------------------------------------------------------------
// 5. CRLF, tabs, scientific notation and wrapped frame lines.

TEST(BvhReadTest, MessyFormattingParsesToTheSameValues) {
  const absl::StatusOr<Motion> clean = Parse(kArm);
  ASSERT_TRUE(clean.ok()) << clean.status();
  const std::string messy =
      "HIERARCHY\r\n"
      "ROOT\tHips\r\n"
      "{\r\n"
      "\t\tOFFSET\t1.0e0  +2   0.3E+1 \r\n"
      "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\r\n"
      "\tJOINT Shoulder\r\n"
      "\t{ OFFSET 0 1 0\r\n"
      "\t  CHANNELS 3 Zrotation Xrotation Yrotation\r\n"
      "\t  JOINT Elbow {\r\n"
      "\t\tOFFSET 2e0 0 0 CHANNELS 3 Zrotation Xrotation Yrotation\r\n"
      "\t\tEnd Site { OFFSET 0 3 0 }\r\n"
      "\t}}\r\n"
      "}\r\n"
      "MOTION\r\n"
      "Frames:\t3\r\n"
      "Frame Time:\t5e-1\r\n"
      "1e1 2.0E+01\r\n\r\n3e1 0 0 0\t0 0 0 0 0 0 1.0e+1 +20 30 9.0e+01 0 0 0 0 0x5Ap0\r\n"
      "0 90E0 0 \t\r\n"
      "0\r\n0\r\n0 9e1 0.9e2 -0 0 0 0 0 0 0\r\n";
  const absl::StatusOr<Motion> m = Parse(messy);
  ASSERT_TRUE(m.ok()) << m.status();
  ExpectSameSkeleton(clean->skeleton(), m->skeleton(), "messy");
  EXPECT_EQ(m->frame_time(), clean->frame_time());
  EXPECT_EQ(m->channels(), clean->channels());

  // Error lines count CRLF, LF and lone CR line ends alike.
  ExpectError("HIERARCHY\r\nROOT a\r\n{\r\n\r\nbad", 5, "unexpected 'bad'");
  ExpectError("HIERARCHY\rROOT a\r{\r\rbad", 5, "unexpected 'bad'");
}

TEST(BvhReadTest, RealFileWithCrlfAndWrappedFramesParsesIdentically) {
  FS_REQUIRE_DATA("edge/jesse_dance.bvh");
  const std::string original = ReadText(DataPath("edge/jesse_dance.bvh"));
  const size_t motion = original.find("MOTION");
  ASSERT_NE(motion, std::string::npos);
  // CRLF everywhere, tabs for the hierarchy indentation, frame values wrapped every 7 tokens.
  std::string messy =
      absl::StrReplaceAll(original.substr(0, motion), {{"\n", "\r\n"}, {"  ", "\t"}});
  const std::string frames = original.substr(motion);
  int in_line = 0;
  bool in_header = true;
  int newlines = 0;
  for (const absl::string_view line : absl::StrSplit(frames, '\n')) {
    if (in_header) {
      absl::StrAppend(&messy, line, "\r\n");
      if (++newlines == 3) in_header = false;
      continue;
    }
    for (const absl::string_view t : absl::StrSplit(line, ' ', absl::SkipEmpty())) {
      absl::StrAppend(&messy, t, ++in_line % 7 == 0 ? "\r\n" : "\t ");
    }
  }
  BvhReadOptions options;
  options.unit_scale = 0.01;
  const absl::StatusOr<Motion> a = ParseBvh(original, "jesse", options);
  const absl::StatusOr<Motion> b = ParseBvh(messy, "jesse_messy", options);
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  ExpectSameSkeleton(a->skeleton(), b->skeleton(), "jesse messy");
  EXPECT_EQ(a->channels(), b->channels());
}

// -------------------------------------------------------------------------------------------------
// 6. WriteBvh is atomic.

TEST(BvhWriteTest, AtomicWrite) {
  const absl::StatusOr<Motion> m = Parse(kArm);
  ASSERT_TRUE(m.ok()) << m.status();
  const fs::path dir = MakeTempDir("atomic");

  // A missing folder: a clean error naming the path, nothing left behind.
  const std::string missing = (dir / "no_such_dir" / "arm.bvh").string();
  absl::Status s = WriteBvh(*m, missing);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message().rfind(missing, 0), 0u) << s;
  EXPECT_TRUE(ListDir(dir).empty());

  // Over an existing file: replaced.
  const fs::path target = dir / "arm.bvh";
  { std::ofstream(target) << "old contents\n"; }
  s = WriteBvh(*m, target.string());
  ASSERT_TRUE(s.ok()) << s;
  const absl::StatusOr<Motion> back = ReadBvh(target.string());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->channels(), m->channels());
  EXPECT_EQ(ReadText(target), FormatBvh(*m));
  EXPECT_EQ(ListDir(dir), std::vector<std::string>{"arm.bvh"});

  // Over a directory: refused, the temporary file removed.
  fs::create_directory(dir / "sub");
  s = WriteBvh(*m, (dir / "sub").string());
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message().rfind((dir / "sub").string(), 0), 0u) << s;
  EXPECT_EQ(ListDir(dir), (std::vector<std::string>{"arm.bvh", "sub"}));

  // Clips the reader would refuse are not written; the old file stays.
  Motion bad = *m;
  bad.mutable_channels()(1, 4) = std::nan("");
  s = WriteBvh(bad, target.string());
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("frame 1, channel Hips.Xrotation is not finite"), std::string::npos)
      << s;
  EXPECT_EQ(s.message().rfind(target.string(), 0), 0u) << s;
  Motion empty = m->Slice(0, 0);
  EXPECT_FALSE(WriteBvh(empty, target.string()).ok());
  Motion renamed = *m;
  renamed.mutable_skeleton() = Skeleton([&] {
    std::vector<Joint> j = m->skeleton().joints();
    j[1].name = "has\nnewline";
    return j;
  }());
  EXPECT_FALSE(WriteBvh(renamed, target.string()).ok());
  EXPECT_EQ(ReadText(target), FormatBvh(*m));
  EXPECT_EQ(ListDir(dir), (std::vector<std::string>{"arm.bvh", "sub"}));

  // A relative path (folder ".") works too.
  const fs::path cwd = fs::current_path();
  fs::current_path(dir / "sub");
  s = WriteBvh(*m, "rel.bvh");
  fs::current_path(cwd);
  ASSERT_TRUE(s.ok()) << s;
  EXPECT_EQ(ListDir(dir / "sub"), std::vector<std::string>{"rel.bvh"});
  fs::remove_all(dir);
}

// -------------------------------------------------------------------------------------------------
// 7. SetLocalRotation round trip on a real clip with values beyond 180°.

// True if the joint's three rotation channels are at gimbal lock (middle angle ±90°) at this frame:
// then only the sum or difference of the outer angles is defined by the rotation.
bool AtGimbalLock(const Motion& m, int frame, const Joint& joint) {
  const std::vector<int> idx = joint.RotationChannelIndices();
  if (idx.size() != 3) return false;
  const double middle = m.channels()(frame, joint.first_channel + idx[1]) * kDegToRad;
  return std::abs(std::cos(middle)) < 1e-6;
}

// jesse_dance.bvh at 0.01 m per unit, or a failed assertion.
Motion ReadJesse() {
  BvhReadOptions options;
  options.unit_scale = 0.01;
  absl::StatusOr<Motion> m = ReadBvh(DataPath("edge/jesse_dance.bvh"), options);
  EXPECT_TRUE(m.ok()) << m.status();
  return m.ok() ? *std::move(m) : Motion();
}

// Sets every joint's LocalRotation to itself at `frame` and checks the channels of the joints
// `select` accepts: unchanged to 1e-7 deg, and the same rotation to 1e-9 rad. Returns the number of
// joints checked.
template <typename Select>
int ExpectSetLocalRotationIsIdentity(Motion* m, int frame, Select select) {
  const Motion original = *m;
  const Skeleton& sk = m->skeleton();
  for (int j = 0; j < sk.num_joints(); ++j)
    m->SetLocalRotation(frame, j, m->LocalRotation(frame, j));
  int checked = 0;
  for (int j = 0; j < sk.num_joints(); ++j) {
    const Joint& joint = sk.joint(j);
    if (!select(original, frame, joint)) continue;
    ++checked;
    EXPECT_LT(GeodesicAngle(m->LocalRotation(frame, j), original.LocalRotation(frame, j)), 1e-9)
        << "frame " << frame << ", " << joint.name;
    for (size_t c = 0; c < joint.channels.size(); ++c) {
      const int col = joint.first_channel + static_cast<int>(c);
      EXPECT_NEAR(m->channels()(frame, col), original.channels()(frame, col), 1e-7)
          << "frame " << frame << ", " << joint.name << "." << ChannelName(joint.channels[c]);
    }
  }
  return checked;
}

TEST(BvhMotionTest, SetLocalRotationToItselfKeepsJesseChannels) {
  FS_REQUIRE_DATA("edge/jesse_dance.bvh");
  Motion m = ReadJesse();
  const Skeleton& sk = m.skeleton();
  // In jesse_dance.bvh every value beyond 180° (up to 295°) sits on a gimbal-locked joint (the
  // feet: Xrotation = 90 in Y X Z order), tested below. To exercise the branch hint beyond ±180° on
  // well-conditioned joints, shift the first rotation channel of every other joint by ±360° at the
  // tested frames: the same rotation, so SetLocalRotation must keep the shifted values.
  const std::set<int> frames = {0, 250, 500, m.num_frames() - 1};
  for (int f : frames) {
    for (int j = 1; j < sk.num_joints(); j += 2) {
      const Joint& joint = sk.joint(j);
      if (joint.RotationChannelIndices().empty() || AtGimbalLock(m, f, joint)) continue;
      m.mutable_channels()(f, joint.first_channel + joint.RotationChannelIndices()[0]) +=
          j % 4 == 1 ? 360.0 : -360.0;
    }
  }
  int checked = 0;
  for (int f : frames) {
    checked += ExpectSetLocalRotationIsIdentity(
        &m, f, [](const Motion& mm, int ff, const Joint& j) { return !AtGimbalLock(mm, ff, j); });
  }
  EXPECT_GE(checked, 4 * 55);
}

TEST(BvhMotionTest, SetLocalRotationToItselfKeepsJesseGimbalLockedFeet) {
  FS_REQUIRE_DATA("edge/jesse_dance.bvh");
  Motion m = ReadJesse();
  // The frame with the largest rotation value (286°-style values, which need the branch hint).
  double largest = 0;
  int largest_frame = 0;
  for (const Joint& j : m.skeleton().joints()) {
    for (int c : j.RotationChannelIndices()) {
      for (int f = 0; f < m.num_frames(); ++f) {
        const double v = std::abs(m.channels()(f, j.first_channel + c));
        if (v > largest) largest = v, largest_frame = f;
      }
    }
  }
  EXPECT_GT(largest, 270.0);
  int checked = 0;
  for (int f : std::set<int>{0, 500, largest_frame, m.num_frames() - 1}) {
    checked += ExpectSetLocalRotationIsIdentity(&m, f, AtGimbalLock);
  }
  EXPECT_GE(checked, 8);  // LeftFoot and RightFoot at each frame
}

}  // namespace
}  // namespace fingersynth
