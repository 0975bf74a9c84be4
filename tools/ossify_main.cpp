// The ossify command-line tool. Contract (docs/DESIGN.md §3): with --json, stdout carries exactly one
// JSON object; human messages go to stderr. Exit 0 on success, 2 on a usage error, 1 on bad input
// or failure, with a one-line message naming the file and the problem.
#include <cstdio>
#include <cstring>
#include <string>

#include "cli_args.h"
#include "cli_options.h"
#include "commands.h"

int main(int argc, char** argv) {
  using ossify::cli::general_usage;
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h") || !std::strcmp(argv[1], "help")) {
    // `ossify help encode` is `ossify encode --help`.
    const ossify::cli::CommandSpec* spec = argc >= 3 && !std::strcmp(argv[1], "help") ? ossify::cli::find_command(argv[2]) : nullptr;
    const bool all = argc >= 4 && !std::strcmp(argv[3], "all");  // `ossify help encode all`
    std::fputs(spec ? ossify::cli::command_help(*spec, all).c_str() : general_usage().c_str(), argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  std::string command = argv[1];
  if (const ossify::cli::CommandSpec* spec = ossify::cli::find_command(command); spec && ossify::cli::asks_for_help(argc, argv, 2)) {
    // With --json the contract holds: one object on stdout, the option table for tools.
    const bool json = ossify::cli::has_argument(argc, argv, 2, "--json");
    const bool all = ossify::cli::has_argument(argc, argv, 2, "all");
    std::fputs(json ? (ossify::cli::command_help_json(*spec) + "\n").c_str() : ossify::cli::command_help(*spec, all).c_str(), stdout);
    return 0;
  }
  try {
    if (command == "info") return ossify::cli::run_info(argc, argv);
    if (command == "convert") return ossify::cli::run_convert(argc, argv);
    if (command == "encode") return ossify::cli::run_encode(argc, argv);
    if (command == "add-clip") return ossify::cli::run_add_clip(argc, argv);
    if (command == "eval") return ossify::cli::run_eval(argc, argv);
    if (command == "export") return ossify::cli::run_export(argc, argv);
    if (command == "render") return ossify::cli::run_render(argc, argv);
  } catch (const ossify::cli::UsageError& e) {
    std::fprintf(stderr, "ossify %s: %s\n", command.c_str(), e.message.c_str());
    return 2;
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "ossify %s: out of memory\n", command.c_str());
    return 1;
  }
  std::fprintf(stderr, "ossify: unknown command '%s'\n%s", command.c_str(), general_usage().c_str());
  return 2;
}
