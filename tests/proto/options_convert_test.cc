// The wire protocol's SynthesisOptions message against the option table (synth/option_table.h):
// one optional field of the same name and type per row and no field without a row, and the
// reflection-based conversion round-trips every row.
#include <gtest/gtest.h>

#include <set>

#include "fingersynth/v1/fingersynth.pb.h"
#include "proto/convert.h"
#include "synth/option_table.h"

namespace fingersynth::proto {
namespace {

namespace gp = google::protobuf;
using synth::OptionSpec;
using synth::OptionType;

gp::FieldDescriptor::CppType CppTypeOf(OptionType t) {
  switch (t) {
    case OptionType::kInt:
      return gp::FieldDescriptor::CPPTYPE_INT32;
    case OptionType::kDouble:
      return gp::FieldDescriptor::CPPTYPE_DOUBLE;
    case OptionType::kBool:
      return gp::FieldDescriptor::CPPTYPE_BOOL;
    case OptionType::kString:
      return gp::FieldDescriptor::CPPTYPE_STRING;
  }
  return gp::FieldDescriptor::CPPTYPE_MESSAGE;
}

TEST(OptionsMessage, HasOneOptionalFieldPerRowAndNoOther) {
  const gp::Descriptor* d = pb::SynthesisOptions::descriptor();
  std::set<std::string> rows;
  for (const OptionSpec& s : synth::OptionTable()) {
    SCOPED_TRACE(s.name);
    rows.insert(s.name);
    const gp::FieldDescriptor* f = d->FindFieldByName(s.name);
    ASSERT_NE(f, nullptr) << "the protocol has no field for this option";
    EXPECT_EQ(f->cpp_type(), CppTypeOf(s.type));
    EXPECT_TRUE(f->has_presence()) << "must be optional (unset = the server's default)";
    EXPECT_FALSE(f->is_repeated());
  }
  for (int i = 0; i < d->field_count(); ++i) {
    EXPECT_TRUE(rows.count(d->field(i)->name()))
        << d->field(i)->name() << " has no row in the option table";
  }
}

TEST(OptionsMessage, EveryRowRoundTripsAndOnlyChangedOnesTravel) {
  const synth::SynthesisOptions defaults;
  for (const OptionSpec& s : synth::OptionTable()) {
    SCOPED_TRACE(s.name);
    synth::SynthesisOptions want;
    s.SetTestValue(&want);
    pb::SynthesisOptions msg;
    SynthesisOptionsToProto(want, &defaults, &msg);
    std::vector<const gp::FieldDescriptor*> set;
    msg.GetReflection()->ListFields(msg, &set);
    ASSERT_EQ(set.size(), 1u);
    EXPECT_EQ(set[0]->name(), s.name);
    synth::SynthesisOptions got;
    ASSERT_TRUE(SynthesisOptionsFromProto(msg, &got).ok());
    EXPECT_EQ(synth::OptionsJson(got), synth::OptionsJson(want));
  }
  pb::SynthesisOptions all;
  SynthesisOptionsToProto(defaults, nullptr, &all);
  std::vector<const gp::FieldDescriptor*> set;
  all.GetReflection()->ListFields(all, &set);
  EXPECT_EQ(set.size(), synth::OptionTable().size());
}

TEST(OptionsMessage, InvalidValuesAreRefusedNamingTheField) {
  pb::SynthesisOptions msg;
  msg.set_keep_k(0);
  synth::SynthesisOptions o;
  absl::Status s = SynthesisOptionsFromProto(msg, &o);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(std::string(s.message()).find("keep_k"), std::string::npos) << s;
  msg.Clear();
  msg.set_method("hold_still");
  o = {};
  s = SynthesisOptionsFromProto(msg, &o);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(std::string(s.message()).find("method"), std::string::npos) << s;
}

}  // namespace
}  // namespace fingersynth::proto
