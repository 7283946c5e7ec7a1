#include "args.h"

#include <cstdio>
#include <sstream>

#include "orthofuse/util/text.h"

namespace orthofuse {
namespace cli {

ArgParser::ArgParser(std::string usage, std::string description)
    : usage_(std::move(usage)), description_(std::move(description)) {}

void ArgParser::Positional(const std::string& name, const std::string& help) {
  positional_.emplace_back(name, help);
}

void ArgParser::Option(const std::string& name, const std::string& metavar, const std::string& help,
                       const std::string& default_value) {
  option_order_.push_back(name);
  options_[name] = Opt{metavar, help, default_value, false, false};
}

void ArgParser::Flag(const std::string& name, const std::string& help) {
  option_order_.push_back(name);
  options_[name] = Opt{"", help, "", true, false};
}

std::string ArgParser::Help() const {
  std::ostringstream s;
  s << "usage: " << usage_ << "\n\n" << description_ << "\n";
  if (!positional_.empty()) {
    s << "\narguments:\n";
    for (const auto& p : positional_) s << "  " << p.first << "\n      " << p.second << "\n";
  }
  s << "\noptions:\n";
  for (const auto& name : option_order_) {
    const Opt& o = options_.at(name);
    s << "  " << name << (o.is_flag ? "" : " " + o.metavar) << "\n      " << o.help;
    if (!o.is_flag && !o.value.empty()) s << " (default: " << o.value << ")";
    s << "\n";
  }
  s << "  --help\n      show this help\n";
  return s.str();
}

bool ArgParser::Parse(int argc, char** argv) {
  size_t next_positional = 0;
  auto usage_error = [&](const std::string& msg) {
    std::fprintf(stderr, "orthofuse: %s\nusage: %s\n(try --help)\n", msg.c_str(), usage_.c_str());
    exit_code_ = kUsage;
    return false;
  };
  for (int i = 0; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(Help().c_str(), stdout);
      exit_code_ = kOk;
      return false;
    }
    if (a.size() > 2 && a.rfind("--", 0) == 0) {
      std::string value;
      bool has_inline = false;
      const size_t eq = a.find('=');
      if (eq != std::string::npos) {
        value = a.substr(eq + 1);
        a = a.substr(0, eq);
        has_inline = true;
      }
      auto it = options_.find(a);
      if (it == options_.end()) return usage_error("unknown option '" + a + "'");
      Opt& o = it->second;
      if (o.is_flag) {
        if (has_inline) return usage_error("option '" + a + "' takes no value");
        o.given = true;
        continue;
      }
      if (!has_inline) {
        if (i + 1 >= argc) return usage_error("option '" + a + "' needs a value (" + o.metavar + ")");
        value = argv[++i];
      }
      o.value = value;
      o.given = true;
      continue;
    }
    if (next_positional >= positional_.size()) return usage_error("unexpected argument '" + a + "'");
    positional_values_[positional_[next_positional++].first] = a;
  }
  if (next_positional < positional_.size()) {
    return usage_error("missing argument " + positional_[next_positional].first);
  }
  return true;
}

std::string ArgParser::Get(const std::string& name) const {
  auto p = positional_values_.find(name);
  if (p != positional_values_.end()) return p->second;
  auto o = options_.find(name);
  return o == options_.end() ? std::string() : o->second.value;
}

bool ArgParser::Has(const std::string& name) const {
  auto o = options_.find(name);
  return o != options_.end() && o->second.given;
}

int64_t ArgParser::GetInt(const std::string& name, int64_t min, int64_t max) const {
  int64_t v;
  const std::string s = Get(name);
  if (!ParseInt64(s, &v)) throw UsageError{"option " + name + ": '" + s + "' is not an integer"};
  if (v < min || v > max) {
    throw UsageError{"option " + name + ": " + s + " is outside [" + std::to_string(min) + ", " +
                     std::to_string(max) + "]"};
  }
  return v;
}

double ArgParser::GetDouble(const std::string& name, double min, double max) const {
  double v;
  const std::string s = Get(name);
  if (!ParseDouble(s, &v)) throw UsageError{"option " + name + ": '" + s + "' is not a number"};
  if (v < min || v > max) {
    throw UsageError{"option " + name + ": " + s + " is outside [" + std::to_string(min) + ", " +
                     std::to_string(max) + "]"};
  }
  return v;
}

}  // namespace cli
}  // namespace orthofuse
