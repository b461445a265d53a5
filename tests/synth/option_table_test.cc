// The option table (synth/option_table.h) against the SynthesisOptions struct it describes: every
// row points at its own field, its test value is valid and not the default, its documented range is
// what validation enforces, and JSON round-trips every row.
#include "synth/option_table.h"

#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "synth/method.h"

namespace fingersynth::synth {
namespace {

// A copy of the defaults with one row set to its test value.
SynthesisOptions WithTestValue(const OptionSpec& s) {
  SynthesisOptions o;
  s.SetTestValue(&o);
  return o;
}

TEST(OptionTable, RowsPointAtDistinctFieldsOfTheStruct) {
  SynthesisOptions o;
  const char* begin = reinterpret_cast<const char*>(&o);
  std::set<const void*> seen;
  std::set<std::string> names, flags;
  for (const OptionSpec& s : OptionTable()) {
    SCOPED_TRACE(s.name);
    const char* p = static_cast<const char*>(s.field(o));
    EXPECT_GE(p, begin);
    EXPECT_LT(p, begin + sizeof(o));
    EXPECT_TRUE(seen.insert(p).second) << "two rows share a field";
    EXPECT_TRUE(names.insert(s.name).second);
    EXPECT_TRUE(flags.insert(s.flag).second);
    EXPECT_EQ(std::string(s.flag).rfind("--", 0), 0u);
    EXPECT_GT(std::string(s.help).size(), 10u);
  }
}

TEST(OptionTable, TestValuesAreValidAndNotTheDefaults) {
  const nlohmann::json defaults = OptionsJson(SynthesisOptions{});
  for (const OptionSpec& s : OptionTable()) {
    SCOPED_TRACE(s.name);
    const SynthesisOptions o = WithTestValue(s);
    EXPECT_TRUE(o.Validate().ok()) << o.Validate();
    EXPECT_NE(s.Json(o), defaults[s.name]);
  }
}

TEST(OptionTable, DefaultsAreWithinTheDocumentedRanges) {
  const SynthesisOptions o;
  EXPECT_TRUE(o.Validate().ok()) << o.Validate();
  EXPECT_TRUE(ValidateOptionRanges(o).ok());
}

TEST(OptionTable, ValidationEnforcesEachDocumentedRange) {
  for (const OptionSpec& s : OptionTable()) {
    if (s.type != OptionType::kInt && s.type != OptionType::kDouble) continue;
    SCOPED_TRACE(s.name);
    auto set = [&](double v) {
      SynthesisOptions o;
      if (s.type == OptionType::kInt) {
        *s.Int(o) = static_cast<int>(v);
      } else {
        *s.Double(o) = v;
      }
      return ValidateOptionRanges(o);
    };
    const double step = s.type == OptionType::kInt ? 1 : 1e-9 * std::max(1.0, std::abs(s.min));
    // Just outside each end fails and names the option; the closed ends themselves pass.
    const absl::Status below = set(s.min - step);
    EXPECT_FALSE(below.ok());
    EXPECT_NE(std::string(below.message()).find(s.name), std::string::npos) << below;
    EXPECT_EQ(set(s.min).ok(), !s.min_open);
    if (std::isfinite(s.max)) {
      EXPECT_FALSE(
          set(s.max + (s.type == OptionType::kInt ? 1 : 1e-9 * std::max(1.0, s.max))).ok());
      EXPECT_EQ(set(s.max).ok(), !s.max_open);
    }
    if (s.type == OptionType::kDouble) {
      EXPECT_FALSE(set(std::nan("")).ok());
      EXPECT_FALSE(set(std::numeric_limits<double>::infinity()).ok());
    }
  }
}

TEST(OptionTable, JsonRoundTripsEveryRow) {
  for (const OptionSpec& s : OptionTable()) {
    SCOPED_TRACE(s.name);
    const SynthesisOptions want = WithTestValue(s);
    SynthesisOptions got;
    ASSERT_TRUE(OptionsFromJson(OptionsJson(want), &got).ok());
    EXPECT_EQ(OptionsJson(got), OptionsJson(want));
  }
  SynthesisOptions o;
  EXPECT_FALSE(OptionsFromJson({{"search_kk", 3}}, &o).ok());
  const absl::Status wrong = OptionsFromJson({{"search_k", "many"}}, &o);
  EXPECT_NE(std::string(wrong.message()).find("search_k"), std::string::npos) << wrong;
}

TEST(Methods, NamesAreUniqueAndLookedUpInOnePlace) {
  std::set<std::string> names;
  for (const MethodSpec& m : Methods()) EXPECT_TRUE(names.insert(m.name).second) << m.name;
  EXPECT_EQ(std::string(Methods()[0].name), "full");
  ASSERT_TRUE(FindMethod("nearest").ok());
  EXPECT_EQ((*FindMethod("nearest"))->stages.combination, CombinationChoice::kChosenOnly);
  const auto bad = FindMethod("fulll");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(std::string(bad.status().message()).find("jhs12"), std::string::npos) << bad.status();
  SynthesisOptions o;
  o.method = "fulll";
  EXPECT_FALSE(o.Validate().ok());
}

}  // namespace
}  // namespace fingersynth::synth
