// Every ossify command's options in one table: the parser accepts exactly these (so a typo is a
// usage error) and `ossify COMMAND --help` prints them, so the two cannot drift apart.
#pragma once

#include <algorithm>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "json_writer.h"

namespace ossify::cli {

struct OptionSpec {
  const char* name;   // "--bones", or "-o"
  const char* value;  // the value's placeholder ("N"), or nullptr for a switch
  const char* help;   // one line; defaults in parentheses
};

struct CommandSpec {
  const char* name;      // "encode"
  const char* operands;  // "INPUT", "OUT.oss INPUT"
  const char* summary;   // what the command does, one line
  std::vector<OptionSpec> options;
  // Of `options`, the research switches (docs/encoder.md): accepted like any other, listed only
  // by `--help all`.
  std::vector<std::string_view> research = {};
  bool is_research(std::string_view option) const {
    return std::find(research.begin(), research.end(), option) != research.end();
  }
};

namespace detail {

inline std::vector<OptionSpec> with_input(std::vector<OptionSpec> own) {
  own.insert(own.end(), {{"--rest", "REST.obj", "the rest mesh: triangles for a .pc2/.mdd, or a separate bind pose for OBJ frames"},
                         {"--fps", "F", "frames per second a glTF animation is baked at (default 30)"},
                         {"--clip", "NAME|INDEX|all", "the glTF animation to bake (default the first); give it again for more clips, or all"},
                         {"--weld", nullptr, "merge coincident input vertices first (glTF meshes split them at seams)"}});
  return own;
}

inline std::vector<OptionSpec> with_output_flags(std::vector<OptionSpec> own) {
  own.insert(own.end(), {{"--json", nullptr, "print one JSON object on stdout, and nothing else there"},
                         {"--quiet", nullptr, "no progress bar on stderr"}});
  return own;
}

}  // namespace detail

// The commands, in the order the general usage lists them.
inline const std::vector<CommandSpec>& command_specs() {
  using detail::with_input;
  using detail::with_output_flags;
  static const std::vector<CommandSpec> specs = {
      {"info", "INPUT | RIG.oss", "describe a mesh animation, or an .oss rig and its sections",
       with_output_flags(with_input({}))},
      {"convert", "INPUT -o (X.pc2 | X.mdd | DIR/)", "write a mesh animation as a point cache or as a folder of OBJ frames",
       with_output_flags(with_input({{"-o", "PATH", "the output: a .pc2 or .mdd file, or a folder (ending in /) for OBJ frames"}}))},
      {"encode", "INPUT...", "fit a skeletal rig (bones, weights, hierarchy, joints) to a mesh animation and report its error",
       with_output_flags(with_input({
           {"--bones", "N", "exactly N bones"},
           {"--tolerance", "E", "the fewest bones (up to 64) whose rig reaches erms E (default 1.5, without --bones)"},
           {"--max-influences", "K", "bones per vertex, 1..4 (default 4)"},
           {"--effort", "fast|default|best", "how long to work on the fit: fast (about half the time), default, or best (closest)"},
           {"--refine", "ITERS", "alternation iterations per phase (default 40); 0 gives the paper's pipeline alone"},
           {"--threads", "N", "worker threads (default: every core); the rig does not depend on it"},
           {"--no-locality", nullptr, "let a vertex take weight from bones its mesh region does not reach"},
           {"--thorough", nullptr, "refine first without the locality rule, then with it: closer fits, about twice the time"},
           {"--reseed", "N", "rounds of bone re-seeding kept after the refinement, one rejected round more tried (default 1; 0 turns it off)"},
           {"--support-steps", "N", "cheap steps on each vertex's own bones between two full weight steps (default 0)"},
           {"--polish", "N", "polish steps after the skeleton (default 20; 0 turns the polish off)"},
           {"--polish-keep-bones", nullptr, "the polish never gives a vertex another bone"},
           {"--polish-plain", nullptr, "polish steps without their extrapolation (the step carried on along its last change)"},
           {"--keep-idle-bones", nullptr, "do not restart bones left with less weight than one vertex"},
           {"--finish-once", nullptr, "one full refinement after the idle restarts and the re-seeding, not one after each"},
           {"--extrapolate", nullptr, "carry each kept weight step on along its last change, kept where it fits better"},
           {"--merge-failed-steps", nullptr, "merge a weight step that locality made worse into the weights before it, instead of ending"},
           {"--joint-regularization", "R", "the joints' pull toward their shared vertices, a fraction of the largest eigenvalue (default 0.03)"},
           {"--attach-joints", nullptr, "keep every child's joint on its parent in every frame (fixed bone lengths), at some cost in error"},
           {"--stop-after", "clustering", "stop after the clustering: one rigid bone per vertex"},
           {"-o", "OUT.oss", "write the rig file, reload it and report the file's error beside the float rig's"},
           {"--lossless", nullptr, "store the rig bit for bit (float32 everywhere)"},
           {"--quant-budget", "B", "the file's erms may exceed the float rig's by this fraction (default 0.02)"},
           {"--position-tolerance", "T", "start the quantization search at this rest-position step, a fraction of the diagonal"},
           {"--rotation-bits", "B", "start the quantization search at this many bits per rotation component, 4..16"},
           {"--translation-tolerance", "T", "start the quantization search at this translation step, a fraction of the diagonal"},
           {"--weight-bits", "B", "start the quantization search at this many bits per skin weight, 1..16"},
       })),
       {"--refine", "--no-locality", "--thorough", "--reseed", "--support-steps", "--polish", "--polish-keep-bones", "--polish-plain",
        "--keep-idle-bones", "--finish-once", "--extrapolate", "--merge-failed-steps", "--joint-regularization", "--stop-after", "--position-tolerance", "--rotation-bits",
        "--translation-tolerance", "--weight-bits"}},
      {"add-clip", "RIG.oss INPUT... -o OUT.oss", "add clips to a finished rig: fit their bone motion with its mesh, skin and skeleton held",
       with_output_flags(with_input({
           {"-o", "OUT.oss", "the rig file with the new clips after its own"},
           {"--threads", "N", "worker threads (default: every core)"},
       }))},
      {"eval", "OUT.oss INPUT...", "skin a rig over the input's frames (one input per clip) and report its error, ratio and speed",
       with_output_flags(with_input({
           {"--gpu", nullptr, "skin on the GPU only (an error where EGL or GL 4.3 is missing)"},
           {"--cpu", nullptr, "skin on the CPU fast path only"},
           {"--egl-platform", "auto|device|surfaceless", "the EGL platform (default auto: an NVIDIA EGL device, else any with GL 4.3, else surfaceless)"},
           {"--threads", "N", "CPU skinning threads (default: every core)"},
       }))},
      {"export", "OUT.oss", "write a rig for other tools; several targets may be given at once",
       with_output_flags({
           {"--gltf", "X.glb|X.gltf", "a skinned glTF 2.0 mesh with its skeleton and animation"},
           {"--maya", "X.py", "a Maya Python script that builds the rig"},
           {"--blender", "X.py", "a Blender Python script that builds the rig"},
           {"--obj", "DIR/", "the skinned frames as OBJ files"},
           {"--pc2", "X.pc2", "the skinned frames as a point cache"},
           {"--source", "FILE", "the character's own mesh (.glb, .gltf, .obj) whose UVs, normals, materials and textures "
                                "the glTF and scripts keep (default: the file the rig was encoded from, if unchanged)"},
           {"--bare", nullptr, "export the rig's own mesh only, without the source's look"},
       })},
      {"render", "OUT.oss --frame K -o X.png", "draw one frame of a rig on the GPU, coloured by bone or by error",
       with_output_flags(with_input({
           {"--frame", "K", "the frame to draw, from 0 (of the --clip, which also picks a glTF --input's animation)"},
           {"-o", "X.png", "the image to write"},
           {"--size", "WxH", "image size, 16..8192 each (default 800x600)"},
           {"--color-by", "bone|error", "colour each vertex by its heaviest bone (default) or by its error against --input"},
           {"--input", "INPUT", "the animation the rig was encoded from, for --color-by error and --side-by-side"},
           {"--side-by-side", nullptr, "draw the input's frame beside the rig's"},
           {"--blend", "NAME|INDEX", "crossfade from --clip to this clip, --weight of the way (both sampled at the frame's time)"},
           {"--weight", "W", "how far the --blend crossfade has gone, 0..1 (default 0.5)"},
           {"--no-skeleton", nullptr, "leave out the joints and bones"},
           {"--egl-platform", "auto|device|surfaceless", "the EGL platform to open (default auto)"},
       }))},
  };
  return specs;
}

// The spec of `name`, or nullptr for an unknown command.
inline const CommandSpec* find_command(std::string_view name) {
  for (const CommandSpec& c : command_specs())
    if (name == c.name) return &c;
  return nullptr;
}

// Whether `name` is one of argv[first..].
inline bool has_argument(int argc, char** argv, int first, std::string_view name) {
  for (int n = first; n < argc; ++n)
    if (name == argv[n]) return true;
  return false;
}

// Whether argv[first..] asks for help (-h or --help anywhere: it wins over every other argument).
inline bool asks_for_help(int argc, char** argv, int first) {
  return has_argument(argc, argv, first, "--help") || has_argument(argc, argv, first, "-h");
}

// `ossify COMMAND --help`: the synopsis, the summary, then one line per option; the research
// switches only with `all` (`ossify COMMAND --help all`), else a line saying how to list them.
inline std::string command_help(const CommandSpec& c, bool all = false) {
  std::string out = std::string("usage: ossify ") + c.name + " " + c.operands + " [options]\n" + c.summary + "\n\noptions:\n";
  size_t width = 0, hidden = 0;
  auto label = [](const OptionSpec& o) { return std::string(o.name) + (o.value ? std::string(" ") + o.value : ""); };
  for (const OptionSpec& o : c.options) width = std::max(width, label(o).size());
  for (const OptionSpec& o : c.options) {
    if (c.is_research(o.name) && !all) {
      ++hidden;
      continue;
    }
    const std::string l = label(o);
    out += "  " + l + std::string(width - l.size() + 2, ' ') + o.help + (c.is_research(o.name) ? " [research]" : "") + "\n";
  }
  if (hidden > 0) {
    out += '\n';
    out += std::to_string(hidden);
    out += " research switches (what --effort presets, one by one): 'ossify ";
    out += c.name;
    out += " --help all' and docs/encoder.md\n";
  }
  return out;
}

// `ossify COMMAND --help --json`: {"command", "usage", "summary", "options": [{"name", "value"
// (null for a switch), "help", "research"}]}, every option.
inline std::string command_help_json(const CommandSpec& c) {
  JsonWriter j;
  j.begin_object().field("command", c.name).field("usage", std::string("ossify ") + c.name + " " + c.operands + " [options]");
  j.field("summary", c.summary).key("options").begin_array();
  for (const OptionSpec& o : c.options) {
    j.begin_object().field("name", o.name).key("value");
    if (o.value)
      j.value(o.value);
    else
      j.null();
    j.field("help", o.help).field("research", c.is_research(o.name)).end_object();
  }
  j.end_array().end_object();
  return j.str();
}

// `ossify --help`: every command's synopsis, and where its options are.
inline std::string general_usage() {
  std::string out = "usage: ossify COMMAND [options]\n";
  for (const CommandSpec& c : command_specs()) {
    const std::string n = c.name;
    out += "  " + n + std::string(9 - n.size(), ' ') + c.operands + "\n" + std::string(11, ' ') + c.summary + "\n";
  }
  out += "INPUT: a folder of .obj frames, a .pc2 or .mdd (with --rest), or a .gltf/.glb (baked at --fps).\n"
         "'ossify COMMAND --help' lists the command's options. Exit codes: 0 success, 2 usage error, 1 bad input or failure.\n";
  return out;
}

// The options of `c` that take a value, and its switches: what Args::parse accepts.
inline void option_sets(const CommandSpec& c, std::set<std::string>& values, std::set<std::string>& switches) {
  for (const OptionSpec& o : c.options) (o.value ? values : switches).insert(o.name);
}

}  // namespace ossify::cli
