// Tiny command-line parser shared by the orthofuse subcommands.
//
//   ArgParser p("orthofuse fuse FLIGHT OUT", "Fuses IMU and GNSS ...");
//   p.Positional("FLIGHT", "flight folder");
//   p.Option("--seed", "N", "random seed", "1");
//   p.Flag("--no-radar", "do not write radar0");
//   if (!p.Parse(argc, argv)) return p.exit_code();   // --help or usage error printed
//   std::string flight = p.Get("FLIGHT");
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace orthofuse {
namespace cli {

// Exit codes of the orthofuse command.
enum ExitCode { kOk = 0, kFailure = 1, kUsage = 2, kBadInput = 3 };

class ArgParser {
 public:
  ArgParser(std::string usage, std::string description);

  void Positional(const std::string& name, const std::string& help);
  void Option(const std::string& name, const std::string& metavar, const std::string& help,
              const std::string& default_value = "");
  void Flag(const std::string& name, const std::string& help);

  // False when the caller should return exit_code() (help shown or usage error).
  bool Parse(int argc, char** argv);
  int exit_code() const { return exit_code_; }

  std::string Get(const std::string& name) const;
  bool Has(const std::string& name) const;  // option given explicitly, or flag set
  // Numeric options; a malformed value is a usage error (throws UsageError).
  int64_t GetInt(const std::string& name, int64_t min, int64_t max) const;
  double GetDouble(const std::string& name, double min, double max) const;

  std::string Help() const;

 private:
  struct Opt {
    std::string metavar, help, value;
    bool is_flag = false, given = false;
  };
  std::string usage_, description_;
  std::vector<std::pair<std::string, std::string>> positional_;  // name, help
  std::map<std::string, std::string> positional_values_;
  std::vector<std::string> option_order_;
  std::map<std::string, Opt> options_;
  int exit_code_ = kOk;
};

// Thrown for a malformed option value; main() prints it with the usage.
struct UsageError {
  std::string message;
};

}  // namespace cli
}  // namespace orthofuse
