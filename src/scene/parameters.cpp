// Scene parsing and validation against the parameter table.
#include "scene/parameters.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <set>
#include <sstream>

#include "base/error.h"

namespace banyan::scene {
namespace {

std::string full_key(std::string_view section, std::string_view key) {
  std::string s(section);
  s += ':';
  s += key;
  return s;
}

void note_read(std::string_view section, std::string_view key);

const ParamSpec* lookup(std::string_view section, std::string_view key) {
  for (const auto& p : parameter_table())
    if (p.section == section && p.key == key) return &p;
  return nullptr;
}

std::vector<std::string> split_choices(std::string_view choices) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start <= choices.size()) {
    std::size_t bar = choices.find('|', start);
    if (bar == std::string_view::npos) bar = choices.size();
    out.emplace_back(choices.substr(start, bar - start));
    start = bar + 1;
  }
  return out;
}

std::vector<std::string> sections() {
  std::vector<std::string> out;
  for (const auto& p : parameter_table())
    if (std::find(out.begin(), out.end(), p.section) == out.end()) out.emplace_back(p.section);
  return out;
}

std::vector<std::string> keys_of(std::string_view section) {
  std::vector<std::string> out;
  for (const auto& p : parameter_table())
    if (p.section == section) out.emplace_back(p.key);
  return out;
}

std::string join(const std::vector<std::string>& v, std::string_view sep) {
  std::string s;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (i) s += sep;
    s += v[i];
  }
  return s;
}

std::string range_text(const ParamSpec& p) {
  std::ostringstream os;
  os.precision(17);
  if (p.type == ParamType::boolean) return "true or false";
  if (p.type == ParamType::choice) return "one of " + join(split_choices(p.choices), ", ");
  if (p.type == ParamType::string) return "a string";
  os << (p.type == ParamType::integer ? "an integer" : "a real number");
  if (p.min > -1e307 && p.max < 1e307)
    os << " in [" << p.min << ", " << p.max << "]";
  else if (p.min > -1e307)
    os << " >= " << p.min;
  else if (p.max < 1e307)
    os << " <= " << p.max;
  return os.str();
}

/// Validates `text` for `spec`; returns the normalised text or an error message.
bool normalise(const ParamSpec& spec, const std::string& text, std::string& out,
               std::string& error) {
  switch (spec.type) {
    case ParamType::boolean: {
      std::string t = text;
      std::transform(t.begin(), t.end(), t.begin(), ::tolower);
      if (t == "true" || t == "yes" || t == "on" || t == "1") {
        out = "true";
        return true;
      }
      if (t == "false" || t == "no" || t == "off" || t == "0") {
        out = "false";
        return true;
      }
      error = "'" + text + "' is not a boolean; allowed: true or false";
      return false;
    }
    case ParamType::integer:
    case ParamType::real: {
      errno = 0;
      char* end = nullptr;
      double v = std::strtod(text.c_str(), &end);
      if (text.empty() || end == text.c_str() || *end != '\0' || errno == ERANGE ||
          !std::isfinite(v)) {
        error = "'" + text + "' is not " + range_text(spec);
        return false;
      }
      if (spec.type == ParamType::integer && (v != std::floor(v) || std::fabs(v) > 9e15)) {
        error = "'" + text + "' is not an integer; allowed: " + range_text(spec);
        return false;
      }
      if (v < spec.min || v > spec.max) {
        error = "'" + text + "' is out of range; allowed: " + range_text(spec);
        return false;
      }
      if (spec.type == ParamType::integer) {
        out = std::to_string(static_cast<long long>(v));
      } else {
        out = text;
      }
      return true;
    }
    case ParamType::choice: {
      auto options = split_choices(spec.choices);
      if (std::find(options.begin(), options.end(), text) != options.end()) {
        out = text;
        return true;
      }
      error = "'" + text + "' is not allowed; allowed: " + join(options, ", ");
      if (auto s = did_you_mean(text, options)) error += " (did you mean '" + *s + "'?)";
      return false;
    }
    case ParamType::string:
      out = text;
      return true;
  }
  return false;
}

std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      std::size_t sub = prev[j - 1] + (::tolower(a[i - 1]) == ::tolower(b[j - 1]) ? 0 : 1);
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, sub});
    }
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

struct Collector {
  std::vector<std::string> errors;
  void add(const std::string& where, const std::string& what) { errors.push_back(where + ": " + what); }
};

}  // namespace

std::optional<std::string> did_you_mean(std::string_view word,
                                        const std::vector<std::string>& candidates) {
  std::optional<std::string> best;
  std::size_t best_d = std::max<std::size_t>(2, word.size() / 3) + 1;
  for (const auto& c : candidates) {
    std::size_t d = edit_distance(word, c);
    if (d < best_d) {
      best_d = d;
      best = c;
    }
  }
  return best;
}

Parameters Parameters::from_file(const std::filesystem::path& file,
                                 const std::vector<std::string>& overrides) {
  std::ifstream in(file);
  if (!in) throw InputError(file.string() + ": cannot open scene file");
  std::stringstream ss;
  ss << in.rdbuf();
  return from_string(ss.str(), file.string(), overrides);
}

Parameters Parameters::from_string(const std::string& yaml, const std::string& origin,
                                   const std::vector<std::string>& overrides) {
  Parameters params;
  params.origin_ = origin;
  Collector errs;

  YAML::Node root;
  try {
    root = YAML::Load(yaml);
  } catch (const YAML::Exception& e) {
    throw InputError(origin + ":" + std::to_string(e.mark.line + 1) + ": YAML syntax error: " + e.msg);
  }
  auto where = [&](const YAML::Node& n) {
    return origin + ":" + std::to_string(n.Mark().line + 1);
  };

  if (root && !root.IsNull()) {
    if (!root.IsMap()) throw InputError(origin + ": a scene is a map of sections (Section: {key: value})");
    const auto known_sections = sections();
    for (auto sit = root.begin(); sit != root.end(); ++sit) {
      const std::string section = sit->first.as<std::string>();
      if (std::find(known_sections.begin(), known_sections.end(), section) == known_sections.end()) {
        std::string msg = "unknown section '" + section + "'";
        if (auto s = did_you_mean(section, known_sections)) msg += " (did you mean '" + *s + "'?)";
        msg += "; known sections: " + join(known_sections, ", ");
        errs.add(where(sit->first), msg);
        continue;
      }
      if (sit->second.IsNull()) continue;
      if (!sit->second.IsMap()) {
        errs.add(where(sit->first), "section '" + section + "' must be a map of key: value");
        continue;
      }
      const auto known_keys = keys_of(section);
      for (auto kit = sit->second.begin(); kit != sit->second.end(); ++kit) {
        const std::string key = kit->first.as<std::string>();
        const ParamSpec* spec = lookup(section, key);
        const std::string at = where(kit->first) + ": " + section + ":" + key;
        if (!spec) {
          std::string msg = "unknown key";
          if (auto s = did_you_mean(key, known_keys)) msg += " (did you mean '" + *s + "'?)";
          msg += "; keys of " + section + ": " + join(known_keys, ", ");
          errs.errors.push_back(at + ": " + msg);
          continue;
        }
        if (!kit->second.IsScalar()) {
          errs.errors.push_back(at + ": expected " + range_text(*spec) + ", got a list or map");
          continue;
        }
        std::string norm, error;
        if (!normalise(*spec, kit->second.Scalar(), norm, error)) {
          errs.errors.push_back(at + ": " + error);
          continue;
        }
        params.values_[full_key(section, key)] = {norm, true};
      }
    }
  }

  for (const auto& o : overrides) {
    auto c1 = o.find(':');
    auto c2 = c1 == std::string::npos ? std::string::npos : o.find(':', c1 + 1);
    if (c2 == std::string::npos) {
      errs.errors.push_back("-P " + o + ": expected Section:key:value");
      continue;
    }
    std::string section = o.substr(0, c1), key = o.substr(c1 + 1, c2 - c1 - 1), value = o.substr(c2 + 1);
    const ParamSpec* spec = lookup(section, key);
    if (!spec) {
      std::vector<std::string> all;
      for (const auto& p : parameter_table()) all.push_back(full_key(p.section, p.key));
      std::string msg = "-P " + o + ": unknown parameter " + section + ":" + key;
      if (auto s = did_you_mean(section + ":" + key, all)) msg += " (did you mean '" + *s + "'?)";
      errs.errors.push_back(msg);
      continue;
    }
    std::string norm, error;
    if (!normalise(*spec, value, norm, error)) {
      errs.errors.push_back("-P " + o + ": " + error);
      continue;
    }
    params.values_[full_key(section, key)] = {norm, true};
  }

  // Keys the scene leaves out take the accuracy preset's value where it has one, else the
  // table's default; keys the scene or an override gives win over both.
  const auto accuracy = params.values_.find(full_key("Scene", "accuracy"));
  note_read("Scene", "accuracy");
  const std::string preset = accuracy == params.values_.end() ? "default" : accuracy->second.text;
  auto preset_value = [&](const ParamSpec& p) -> const PresetValue* {
    for (const auto& v : accuracy_presets())
      if (v.preset == preset && v.section == p.section && v.key == p.key) return &v;
    return nullptr;
  };
  for (const auto& p : parameter_table()) {
    auto k = full_key(p.section, p.key);
    if (params.values_.count(k)) continue;
    if (const PresetValue* v = preset_value(p)) {
      params.values_[k] = {std::string(v->value), false};
    } else if (p.required) {
      errs.errors.push_back(origin + ": " + k + ": missing required key (" + std::string(p.help) + "; " +
                            range_text(p) + ")");
    } else if (!p.default_value.empty()) {
      params.values_[k] = {std::string(p.default_value), false};
    }
  }

  if (!errs.errors.empty()) throw InputError(join(errs.errors, "\n"));
  return params;
}

const Parameters::Value* Parameters::find(std::string_view section, std::string_view key) const {
  auto it = values_.find(full_key(section, key));
  return it == values_.end() ? nullptr : &it->second;
}

bool Parameters::has(std::string_view section, std::string_view key) const {
  return find(section, key) != nullptr;
}

bool Parameters::given(std::string_view section, std::string_view key) const {
  auto v = find(section, key);
  return v && v->given;
}

namespace {
[[noreturn]] void missing(std::string_view section, std::string_view key) {
  throw InputError("parameter " + full_key(section, key) + " is not set and has no default");
}

// One flag per table row; getters may run on any thread.
constexpr std::size_t kMaxParameters = 512;
std::array<std::atomic<bool>, kMaxParameters> g_read{};

void note_read(std::string_view section, std::string_view key) {
  const auto table = parameter_table();
  for (std::size_t i = 0; i < table.size() && i < kMaxParameters; ++i)
    if (table[i].key == key && table[i].section == section) {
      g_read[i].store(true, std::memory_order_relaxed);
      return;
    }
}
}  // namespace

std::vector<std::string> keys_read() {
  std::vector<std::string> out;
  const auto table = parameter_table();
  if (table.size() > kMaxParameters) throw std::logic_error("parameter table larger than kMaxParameters");
  for (std::size_t i = 0; i < table.size(); ++i)
    if (g_read[i].load(std::memory_order_relaxed)) out.push_back(full_key(table[i].section, table[i].key));
  return out;
}

void reset_keys_read() {
  for (auto& f : g_read) f.store(false, std::memory_order_relaxed);
}

bool Parameters::get_bool(std::string_view section, std::string_view key) const {
  auto v = find(section, key);
  note_read(section, key);
  if (!v) missing(section, key);
  return v->text == "true";
}

long long Parameters::get_int(std::string_view section, std::string_view key) const {
  auto v = find(section, key);
  note_read(section, key);
  if (!v) missing(section, key);
  return std::stoll(v->text);
}

double Parameters::get_real(std::string_view section, std::string_view key) const {
  auto v = find(section, key);
  note_read(section, key);
  if (!v) missing(section, key);
  return std::strtod(v->text.c_str(), nullptr);
}

std::string Parameters::get_string(std::string_view section, std::string_view key) const {
  auto v = find(section, key);
  note_read(section, key);
  if (!v) missing(section, key);
  return v->text;
}

std::optional<double> Parameters::get_real_opt(std::string_view section, std::string_view key) const {
  auto v = find(section, key);
  note_read(section, key);
  if (!v) return std::nullopt;
  return std::strtod(v->text.c_str(), nullptr);
}

std::optional<std::string> Parameters::get_string_opt(std::string_view section,
                                                      std::string_view key) const {
  auto v = find(section, key);
  note_read(section, key);
  if (!v || v->text.empty()) return std::nullopt;
  return v->text;
}

void Parameters::set(std::string_view section, std::string_view key, const std::string& value) {
  const ParamSpec* spec = lookup(section, key);
  if (!spec) throw InputError("unknown parameter " + full_key(section, key));
  std::string norm, error;
  if (!normalise(*spec, value, norm, error)) throw InputError(full_key(section, key) + ": " + error);
  auto& v = values_[full_key(section, key)];
  v.text = norm;
}

std::vector<std::pair<std::string, std::string>> Parameters::all() const {
  std::vector<std::pair<std::string, std::string>> out;
  for (const auto& p : parameter_table()) {
    auto k = full_key(p.section, p.key);
    auto it = values_.find(k);
    if (it != values_.end()) out.emplace_back(k, it->second.text);
  }
  return out;
}

std::string Parameters::to_yaml() const {
  std::ostringstream os;
  os << "# Every parameter of this run, defaults included (Banyan).\n";
  std::string_view current;
  for (const auto& p : parameter_table()) {
    auto it = values_.find(full_key(p.section, p.key));
    if (it == values_.end()) continue;
    if (p.section != current) {
      os << p.section << ":\n";
      current = p.section;
    }
    std::string text = it->second.text;
    if (p.type == ParamType::string || p.type == ParamType::choice) {
      YAML::Emitter e;
      e << YAML::DoubleQuoted << text;
      text = e.c_str();
    }
    os << "  " << p.key << ": " << text << "\n";
  }
  return os.str();
}

std::string parameter_reference_markdown() {
  std::ostringstream os;
  std::string_view current;
  for (const auto& p : parameter_table()) {
    if (p.section != current) {
      os << "\n### " << p.section << "\n\n| key | type | default | allowed | meaning |\n|---|---|---|---|---|\n";
      current = p.section;
    }
    static const char* names[] = {"bool", "int", "real", "string", "choice"};
    os << "| `" << p.key << "` | " << names[static_cast<int>(p.type)] << " | "
       << (p.required ? "**required**" : (p.default_value.empty() ? "—" : std::string(p.default_value)))
       << " | " << range_text(p) << " | " << p.help << " |\n";
  }
  // The presets of Scene:accuracy, one column each ("default" is the table's defaults).
  std::vector<std::string> presets;
  for (const auto& v : accuracy_presets())
    if (std::find(presets.begin(), presets.end(), v.preset) == presets.end()) presets.emplace_back(v.preset);
  std::vector<std::string> keys;
  for (const auto& p : parameter_table())
    for (const auto& v : accuracy_presets())
      if (v.section == p.section && v.key == p.key &&
          std::find(keys.begin(), keys.end(), full_key(p.section, p.key)) == keys.end())
        keys.push_back(full_key(p.section, p.key));
  os << "\n### Scene:accuracy presets\n\nA scene that sets `Scene:accuracy` gets these values for the keys it does "
        "not give itself; keys given in the scene or with -P win over the preset. `default` is the "
        "table's defaults.\n\n| key | default |";
  for (const auto& name : presets) os << " " << name << " |";
  os << "\n|---|---|";
  for (std::size_t i = 0; i < presets.size(); ++i) os << "---|";
  os << "\n";
  for (const auto& k : keys) {
    const auto colon = k.find(':');
    const ParamSpec* spec = lookup(k.substr(0, colon), k.substr(colon + 1));
    os << "| `" << k << "` | " << spec->default_value << " |";
    for (const auto& name : presets) {
      std::string value = std::string(spec->default_value);
      for (const auto& v : accuracy_presets())
        if (v.preset == name && full_key(v.section, v.key) == k) value = std::string(v.value);
      os << " " << value << " |";
    }
    os << "\n";
  }
  return os.str();
}

}  // namespace banyan::scene
