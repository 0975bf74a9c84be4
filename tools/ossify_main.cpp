// The ossify command-line tool. Contract (docs/DESIGN.md §3): with --json, stdout carries exactly one
// JSON object; human messages go to stderr. Exit 0 on success, 2 on a usage error, 1 on bad input
// or failure, with a one-line message naming the file and the problem.
#include <cstdio>
#include <cstring>
#include <string>

#include "cli_args.h"
#include "commands.h"

namespace {

const char* kUsage =
    "usage: ossify COMMAND [options]\n"
    "  info    INPUT [--rest REST.obj] [--fps F] [--clip NAME|INDEX] [--weld] [--json]\n"
    "  convert INPUT [--rest REST.obj] [--fps F] [--clip ...] [--weld] -o (X.pc2 | X.mdd | DIR/) [--json]\n"
    "  encode  INPUT [--rest REST.obj] [--bones N | --tolerance E] [--max-influences 1..4] [--refine ITERS]\n"
    "          [--threads N] [--fps F] [--clip ...] [--weld] [--no-locality] [--thorough] [--reseed N] [--support-steps N] [--polish N] [--polish-keep-bones] [--keep-idle-bones] [--joint-regularization R]\n"
    "          [--attach-joints] [--stop-after clustering]\n"
    "          [-o OUT.oss [--lossless | --position-tolerance T --rotation-bits B --translation-tolerance T\n"
    "          --weight-bits B]] [--json]\n"
    "  eval    OUT.oss INPUT [--rest REST.obj] [--fps F] [--clip ...] [--gpu | --cpu] [--egl-platform auto|device|surfaceless]\n"
    "          [--threads N] [--json]\n"
    "  export  OUT.oss [--gltf X.glb|X.gltf] [--maya X.py] [--blender X.py] [--obj DIR/] [--pc2 X.pc2] [--json]\n"
    "  render  OUT.oss --frame K -o X.png [--size WxH] [--color-by bone|error] [--input INPUT [--side-by-side]]\n"
    "          [--no-skeleton] [--egl-platform auto|device|surfaceless] [--json]\n"
    "INPUT: a folder of .obj frames, a .pc2 or .mdd (with --rest), a .gltf/.glb, or an .oss rig (info).\n";

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h") || !std::strcmp(argv[1], "help")) {
    std::fputs(kUsage, argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  std::string command = argv[1];
  try {
    if (command == "info") return ossify::cli::run_info(argc, argv);
    if (command == "convert") return ossify::cli::run_convert(argc, argv);
    if (command == "encode") return ossify::cli::run_encode(argc, argv);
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
  std::fprintf(stderr, "ossify: unknown command '%s'\n%s", command.c_str(), kUsage);
  return 2;
}
