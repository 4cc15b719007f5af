// The scene's parameters: one table (section, key, type, default, range, help) from which
// validation, used_parameters.yml, the /Parameters group of snapshots and `banyan params`
// all come. Section and key names follow SWIFT's where SWIFT has one.
#pragma once

#include <filesystem>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace banyan::scene {

enum class ParamType { boolean, integer, real, string, choice };

/// One entry of the parameter table.
struct ParamSpec {
  std::string_view section;
  std::string_view key;
  ParamType type;
  /// Default value as YAML text; empty means "no default" (see `required`).
  std::string_view default_value;
  /// A required key must be given by the scene; an optional key without default may be absent.
  bool required = false;
  double min = -1e308;  ///< inclusive lower bound for integer and real
  double max = 1e308;   ///< inclusive upper bound for integer and real
  /// Allowed values of a choice, separated by '|'.
  std::string_view choices = {};
  std::string_view help = {};
};

/// Every parameter Banyan knows, grouped by section, in documentation order.
std::span<const ParamSpec> parameter_table();

/// One value of a named accuracy preset (Scene:accuracy): the value `section:key` takes under
/// `preset` when the scene and the overrides do not give the key. Preset "default" is the
/// table's defaults and has no entries.
struct PresetValue {
  std::string_view preset;
  std::string_view section;
  std::string_view key;
  std::string_view value;
};

/// Every preset value, grouped by preset (the choices of Scene:accuracy other than "default").
std::span<const PresetValue> accuracy_presets();

/// Markdown reference of every parameter (`banyan params --markdown`).
std::string parameter_reference_markdown();

/// Validated parameter values: every key of the table with a default is present.
class Parameters {
 public:
  /// Reads and validates a scene file; `overrides` are "Section:key:value" strings (-P).
  /// Throws InputError naming file, line, key and the allowed values.
  static Parameters from_file(const std::filesystem::path& file,
                              const std::vector<std::string>& overrides = {});
  /// Same, from YAML text; `origin` names the text in error messages.
  static Parameters from_string(const std::string& yaml, const std::string& origin,
                                const std::vector<std::string>& overrides = {});

  bool has(std::string_view section, std::string_view key) const;
  /// True when the scene file or an override gave the key (not a default).
  bool given(std::string_view section, std::string_view key) const;

  bool get_bool(std::string_view section, std::string_view key) const;
  long long get_int(std::string_view section, std::string_view key) const;
  double get_real(std::string_view section, std::string_view key) const;
  std::string get_string(std::string_view section, std::string_view key) const;
  std::optional<double> get_real_opt(std::string_view section, std::string_view key) const;
  std::optional<std::string> get_string_opt(std::string_view section, std::string_view key) const;

  /// Sets a value (validated like an override), e.g. the box size taken from an IC file.
  void set(std::string_view section, std::string_view key, const std::string& value);

  /// Every (section, key) -> value text, defaults included, in table order.
  std::vector<std::pair<std::string, std::string>> all() const;
  /// used_parameters.yml: every key, defaults included.
  std::string to_yaml() const;
  /// Where the parameters came from (the scene file's path).
  const std::string& origin() const { return origin_; }

 private:
  struct Value {
    std::string text;
    bool given = false;
  };
  const Value* find(std::string_view section, std::string_view key) const;
  std::map<std::string, Value> values_;  // "Section:key" -> value
  std::string origin_;
};

/// Every "Section:key" that a typed getter (get_bool, get_int, get_real, get_string and their
/// optional forms) has returned since the program started or since reset_keys_read(): what the
/// code paths run so far read. has(), given(), all() and to_yaml() do not count: they list keys,
/// they do not use them. A key of the table that no code path reads is accepted and ignored;
/// tests/scene walks the table with this.
std::vector<std::string> keys_read();
/// Forgets the keys read so far.
void reset_keys_read();

/// The closest of `candidates` to `word` by edit distance, if close enough to suggest.
std::optional<std::string> did_you_mean(std::string_view word,
                                        const std::vector<std::string>& candidates);

}  // namespace banyan::scene
