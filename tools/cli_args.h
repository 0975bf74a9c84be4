// Command-line parsing for the ossify CLI: positionals plus --flag / --flag VALUE options, checked
// against each command's list so that a typo is a usage error (exit 2), not a silent default.
#pragma once

#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace ossify::cli {

struct UsageError {
  std::string message;
};

class Args {
 public:
  // `with_value`: options that take a value; `switches`: options that do not.
  static std::optional<Args> parse(int argc, char** argv, int first, const std::set<std::string>& with_value,
                                   const std::set<std::string>& switches, std::string& error) {
    Args a;
    for (int n = first; n < argc; ++n) {
      std::string s = argv[n];
      if (s.size() > 1 && s[0] == '-' && !(s.size() > 1 && (std::isdigit(static_cast<unsigned char>(s[1])) || s[1] == '.'))) {
        std::string name = s, inline_value;
        bool has_inline = false;
        if (auto eq = s.find('='); eq != std::string::npos) {
          name = s.substr(0, eq), inline_value = s.substr(eq + 1), has_inline = true;
        }
        if (with_value.count(name)) {
          if (!has_inline && n + 1 >= argc) { error = name + " needs a value"; return std::nullopt; }
          const std::string value = has_inline ? inline_value : std::string(argv[++n]);
          a.values_[name] = value;
          a.all_values_[name].push_back(value);
        } else if (switches.count(name) && !has_inline) {
          a.switches_.insert(name);
        } else {
          error = "unknown option " + name;
          return std::nullopt;
        }
      } else {
        a.positional_.push_back(s);
      }
    }
    return a;
  }

  const std::vector<std::string>& positional() const { return positional_; }
  // Every value an option was given, in order (get() returns the last).
  std::vector<std::string> get_all(const std::string& name) const {
    auto it = all_values_.find(name);
    return it == all_values_.end() ? std::vector<std::string>{} : it->second;
  }
  bool has(const std::string& name) const { return values_.count(name) || switches_.count(name); }
  std::string get(const std::string& name, const std::string& fallback = "") const {
    auto it = values_.find(name);
    return it == values_.end() ? fallback : it->second;
  }
  // Parses a numeric option; throws UsageError with a message naming the option when malformed.
  double number(const std::string& name, double fallback, double lo, double hi) const {
    auto it = values_.find(name);
    if (it == values_.end()) return fallback;
    char* end = nullptr;
    double v = std::strtod(it->second.c_str(), &end);
    if (it->second.empty() || *end != '\0' || !(v >= lo && v <= hi))
      throw UsageError{name + " must be a number in [" + fmt(lo) + ", " + fmt(hi) + "], got '" + it->second + "'"};
    return v;
  }
  long integer(const std::string& name, long fallback, long lo, long hi) const {
    auto it = values_.find(name);
    if (it == values_.end()) return fallback;
    char* end = nullptr;
    long v = std::strtol(it->second.c_str(), &end, 10);
    if (it->second.empty() || *end != '\0' || v < lo || v > hi)
      throw UsageError{name + " must be an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got '" +
                       it->second + "'"};
    return v;
  }

 private:
  static std::string fmt(double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%g", v);
    return b;
  }
  std::vector<std::string> positional_;
  std::map<std::string, std::string> values_;
  std::map<std::string, std::vector<std::string>> all_values_;
  std::set<std::string> switches_;
};

}  // namespace ossify::cli
