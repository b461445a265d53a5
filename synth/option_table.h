// The one definition of the synthesis options as data: for every field of SynthesisOptions
// (synth/options.h) a row with its name, type, unit, range, command-line flag and help. From this
// table come
//  - the command-line flags of `fingersynth synthesize` and `eval` (tools/fingersynth),
//  - the range checks of SynthesisOptions::Validate (cross-field rules stay in code),
//  - the "options" object of the synthesis report (OptionsJson),
//  - the wire protocol's SynthesisOptions message: one optional field of the same name and type
//    per row, converted by reflection in proto/convert (tests/synth/option_table_test.cc and
//    tests/proto check the message and the table agree field by field),
// so a new option is one struct field plus one row here plus one proto field, and a flag that
// does not reach the server cannot exist (tests/service checks each flag in process and remote).
//
// The default is the struct's initializer (SynthesisOptions{}); values are in the engine's units
// (metres, seconds, radians); a flag may show another unit (flag_scale: engine = flag × scale).
// The database-parameter overrides (segmentation, correction, hand_model) are structs of their own
// and are not rows: unset, they are the database's.
#pragma once

#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "synth/options.h"

namespace fingersynth::synth {

enum class OptionType { kInt, kDouble, kBool, kString };

struct OptionSpec {
  const char* name;  // snake_case: the report's JSON key and the protocol's field name
  OptionType type;
  const char* unit;  // of the engine value: "m", "s", "1/m", "" (a count or a ratio)
  double min, max;   // range of the engine value (int and double); doubles must also be finite
  bool min_open;     // (min, …] instead of [min, …]
  bool max_open;     // […, max) instead of […, max]
  const char*
      flag;  // command-line flag, e.g. "--max-penetration-mm" ("--no-smooth" for a negated bool)
  double flag_scale;  // engine value = flag value × flag_scale
  const char* help;
  double test_value;  // a valid non-default value (parity tests); for kString an index into choices
  void* (*field)(SynthesisOptions&);
  // kString: the allowed values (null: the method names).
  const std::vector<const char*>& (*choice_list)() = nullptr;

  int* Int(SynthesisOptions& o) const { return static_cast<int*>(field(o)); }
  double* Double(SynthesisOptions& o) const { return static_cast<double*>(field(o)); }
  bool* Bool(SynthesisOptions& o) const { return static_cast<bool*>(field(o)); }
  std::string* String(SynthesisOptions& o) const { return static_cast<std::string*>(field(o)); }
  // The value as a number (kInt, kDouble, kBool) of a const struct.
  double Number(const SynthesisOptions& o) const;
  // The value as JSON (numbers in engine units).
  nlohmann::json Json(const SynthesisOptions& o) const;
  // Sets the value from JSON of the right type; InvalidArgument naming the option otherwise.
  absl::Status SetJson(const nlohmann::json& value, SynthesisOptions* o) const;
  // The flag's help line: help, unit, range (the default is added by the CLI).
  std::string FlagHelp() const;
  // kString: the allowed values.
  std::span<const char* const> choices() const;
  // Sets the row to its test_value (for the parity and round-trip tests).
  void SetTestValue(SynthesisOptions* o) const;
};

std::span<const OptionSpec> OptionTable();
const OptionSpec* FindOption(const std::string& name);  // null when absent

// Every row's range (and, for strings, choice) check; InvalidArgument naming the option.
absl::Status ValidateOptionRanges(const SynthesisOptions& options);

// {name: value} for every row.
nlohmann::json OptionsJson(const SynthesisOptions& options);
// Sets the rows named in `json` (an object); unknown names and wrong types are errors naming them.
absl::Status OptionsFromJson(const nlohmann::json& json, SynthesisOptions* options);

}  // namespace fingersynth::synth
