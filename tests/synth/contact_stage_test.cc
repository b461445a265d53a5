// Contact transfer's amounts (synth/contact_stage.h) against hand-computed values.
#include "synth/contact_stage.h"

#include <gtest/gtest.h>

namespace fingersynth::synth {
namespace {

double Smoothstep(double x) { return x * x * (3 - 2 * x); }

TEST(ContactAmounts, OneInsideThePhaseRampedOutsideZeroElsewhere) {
  //                          0    1    2    3    4    5    6    7    8    9   10   11
  const std::vector<float> v = {0, 0.2f, 0, 0, 0.5f, 0.9f, 1, 0.4f, 0, 0, 0, 0};
  const std::vector<double> a = ContactAmounts(v, 0.5, 2);
  ASSERT_EQ(a.size(), v.size());
  // Phase: frames 4–6 (votes ≥ 0.5). Ramp of 2 frames: distance 1 → smoothstep(2/3), 2 →
  // smoothstep(1/3), beyond → 0.
  const double r1 = Smoothstep(2.0 / 3), r2 = Smoothstep(1.0 / 3);
  const std::vector<double> expected = {0, 0, r2, r1, 1, 1, 1, r1, r2, 0, 0, 0};
  for (size_t t = 0; t < a.size(); ++t) EXPECT_NEAR(a[t], expected[t], 1e-12) << "frame " << t;
}

TEST(ContactAmounts, NoRampNoPhaseAndPhasesAtTheEnds) {
  const std::vector<float> v = {1, 0, 0, 0, 1};
  EXPECT_EQ(ContactAmounts(v, 0.5, 0), (std::vector<double>{1, 0, 0, 0, 1}));
  const std::vector<double> a = ContactAmounts(v, 0.5, 1);
  EXPECT_NEAR(a[1], Smoothstep(0.5), 1e-12);
  EXPECT_EQ(a[2], 0);
  EXPECT_NEAR(a[3], Smoothstep(0.5), 1e-12);
  EXPECT_EQ(ContactAmounts({0.1f, 0.2f}, 0.5, 5), (std::vector<double>{0, 0}));
  EXPECT_TRUE(ContactAmounts({}, 0.5, 3).empty());
}

}  // namespace
}  // namespace fingersynth::synth
