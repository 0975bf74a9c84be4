// One function per CLI command; each returns the process exit code.
#pragma once

#include <cctype>
#include <cstdio>
#include <string>

#include "cli_args.h"
#include "cli_options.h"
#include "ossify/formats/load_animation.h"

namespace ossify::cli {

int run_info(int argc, char** argv);
int run_convert(int argc, char** argv);
int run_encode(int argc, char** argv);
int run_add_clip(int argc, char** argv);
int run_eval(int argc, char** argv);
int run_export(int argc, char** argv);
int run_render(int argc, char** argv);

// Parses the command's arguments against its options in cli_options.h; on a usage error prints it
// and returns nullopt (exit 2).
inline std::optional<Args> parse_or_report(const char* command, int argc, char** argv) {
  std::set<std::string> values, switches;
  if (const CommandSpec* spec = find_command(command)) option_sets(*spec, values, switches);
  std::string error;
  auto a = Args::parse(argc, argv, 2, values, switches, error);
  if (!a) std::fprintf(stderr, "ossify %s: %s\n", command, error.c_str());
  return a;
}

inline LoadOptions load_options(const Args& a) {
  LoadOptions o;
  o.rest_obj = a.get("--rest");
  o.fps = float(a.number("--fps", 30.0, 1e-3, 10000.0));
  o.clip = a.get("--clip");
  o.weld = a.has("--weld");
  return o;
}

// File-name prefix for written OBJ frames: the source name with anything unsafe replaced.
inline std::string obj_prefix(std::string name) {
  if (name.empty()) return "frame";
  for (char& c : name)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '_') c = '-';
  return name;
}

inline int fail(const char* command, const std::string& message) {
  std::fprintf(stderr, "ossify %s: %s\n", command, message.c_str());
  return 1;
}

}  // namespace ossify::cli
