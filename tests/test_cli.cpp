// The CLI contract (docs/DESIGN.md §3): --json prints one object, exit codes 0 / 1 / 2, errors name
// the file, and no partial output is ever left behind.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <sstream>

#include "ossify/formats/atomic_file.h"
#include "ossify/formats/gltf_export.h"
#include "ossify/formats/obj_mesh.h"
#include "ossify/formats/point_cache.h"
#include "rig_bytes.h"
#include "rig_fixture.h"
#include "test_support.h"

using namespace ossify;
using ossify::test::run_cli;
using ossify::test::ScratchDir;
using ossify::test::write_text;
namespace fs = std::filesystem;

namespace {
std::string q(const std::string& s) { return "'" + s + "'"; }

void write_tiny_sequence(const ScratchDir& dir, const std::string& sub) {
  std::filesystem::create_directories(dir.path / sub);
  for (int k = 1; k <= 3; ++k)
    write_text(dir / (sub + "/f" + std::to_string(k) + ".obj"),
               "v 0 0 0\nv 1 0 " + std::to_string(k) + "\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n");
}
}  // namespace

TEST(Cli, UsageErrorsExitTwo) {
  EXPECT_EQ(run_cli("").exit_code, 2);
  EXPECT_EQ(run_cli("frobnicate").exit_code, 2);
  auto r = run_cli("info");
  EXPECT_EQ(r.exit_code, 2);
  r = run_cli("info x --bogus");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--bogus"), std::string::npos);
  r = run_cli("info x --fps abc");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--fps"), std::string::npos);
  r = run_cli("encode x --joint-regularization -1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--joint-regularization"), std::string::npos);
  r = run_cli("encode x --reseed -1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--reseed"), std::string::npos);
  EXPECT_EQ(run_cli("--help").exit_code, 0);
}

// Every command answers --help (and -h, and `ossify help CMD`) on stdout with exit 0, whatever
// else is on the line, and every option its help lists is one its parser takes.
TEST(Cli, EveryCommandHasHelpListingOptionsItAccepts) {
  for (const std::string command : {"info", "convert", "encode", "add-clip", "eval", "export", "render"}) {
    SCOPED_TRACE(command);
    auto help = run_cli(command + " --help");
    EXPECT_EQ(help.exit_code, 0);
    EXPECT_EQ(help.err, "");
    EXPECT_EQ(help.out.rfind("usage: ossify " + command + " ", 0), 0u) << help.out;
    EXPECT_EQ(run_cli(command + " -h").out, help.out);
    EXPECT_EQ(run_cli("help " + command).out, help.out);
    // Help wins over a missing input and other options: nothing is loaded.
    auto mixed = run_cli(command + " /nonexistent/input --bogus --help");
    EXPECT_EQ(mixed.exit_code, 0);
    EXPECT_EQ(mixed.out, help.out);
    // With --json, the option table as one object (the contract of --json).
    auto json = run_cli(command + " --help --json");
    EXPECT_EQ(json.exit_code, 0);
    EXPECT_EQ(json.out.rfind("{\"command\":\"" + command + "\",\"usage\":\"ossify " + command + " ", 0), 0u) << json.out;
    EXPECT_EQ(json.out.back(), '\n');
    EXPECT_EQ(std::count(json.out.begin(), json.out.end(), '\n'), 1);
    EXPECT_NE(json.out.find("{\"name\":\"--json\",\"value\":null,"), std::string::npos) << json.out;
    size_t listed = 0;
    std::istringstream lines(help.out);
    for (std::string line; std::getline(lines, line);) {
      if (line.rfind("  -", 0) != 0) continue;
      std::istringstream words(line);
      std::string name;
      words >> name;
      // Without its value an option is a usage error too, but never an unknown one.
      auto r = run_cli(command + " " + name);
      EXPECT_EQ(r.err.find("unknown option"), std::string::npos) << name << ": " << r.err;
      ++listed;
    }
    EXPECT_GE(listed, 3u);
  }
  EXPECT_NE(run_cli("--help").out.find("'ossify COMMAND --help'"), std::string::npos);
}

// `--help` lists the options a user chooses, `--help all` adds the research switches, and the
// two together are every option the parser accepts (the --json table lists them all).
TEST(Cli, HelpAndHelpAllListEveryOptionTheParserAccepts) {
  for (const std::string command : {"info", "convert", "encode", "add-clip", "eval", "export", "render"}) {
    SCOPED_TRACE(command);
    const std::string short_help = run_cli(command + " --help").out, all = run_cli(command + " --help all").out;
    EXPECT_EQ(run_cli("help " + command + " all").out, all);
    const std::string json = run_cli(command + " --help --json").out;
    size_t options = 0, research = 0;
    for (size_t at = json.find("{\"name\":\""); at != std::string::npos; at = json.find("{\"name\":\"", at + 1)) {
      const size_t b = at + 9, e = json.find('"', b);
      const std::string name = json.substr(b, e - b);
      const bool is_research = json.find("\"research\":true", e) < json.find('}', e);
      ++options, research += is_research;
      auto listed = [&](const std::string& help) { return help.find("  " + name + " ") != std::string::npos; };
      EXPECT_TRUE(listed(all)) << name;
      EXPECT_EQ(listed(short_help), !is_research) << name;
      // The parser knows it (without its value it may be a usage error, never an unknown option).
      EXPECT_EQ(run_cli(command + " " + name).err.find("unknown option"), std::string::npos) << name;
    }
    EXPECT_GE(options, 3u);
    EXPECT_NE(run_cli(command + " --bogus-option x").err.find("unknown option"), std::string::npos);
    if (research > 0) {
      EXPECT_NE(short_help.find("'ossify " + command + " --help all'"), std::string::npos);
    }
  }
  // The encoder's research switches are the ones issue 30 names, among others.
  const std::string encode = run_cli("encode --help").out;
  for (const char* name : {"--support-steps", "--polish-keep-bones", "--polish-plain", "--keep-idle-bones", "--joint-regularization", "--reseed", "--thorough"})
    EXPECT_EQ(encode.find(std::string("  ") + name + " "), std::string::npos) << name;
  EXPECT_NE(encode.find("  --effort fast|default|best "), std::string::npos);
}

// Every effort preset encodes a small input; `best` is the closest of its three schedules, so no
// further than the default or the two schedules it tries; a name it does not know is a usage error.
TEST(Cli, EveryEffortPresetEncodes) {
  ScratchDir dir;
  write_tiny_sequence(dir, "seq");
  auto erms = [&](const std::string& flags) {
    auto r = run_cli("encode " + q(dir / "seq") + " --bones 2 --json --quiet " + flags);
    EXPECT_EQ(r.exit_code, 0) << flags << ": " << r.err;
    const size_t at = r.out.find("\"erms_float\":");
    EXPECT_NE(at, std::string::npos) << r.out;
    return at == std::string::npos ? -1.0 : std::atof(r.out.c_str() + at + 13);
  };
  const double fast = erms("--effort fast"), usual = erms("--effort default"), best = erms("--effort best");
  EXPECT_GE(fast, 0.0);
  EXPECT_DOUBLE_EQ(usual, erms(""));
  EXPECT_LE(best, usual);
  EXPECT_LE(best, erms("--reseed 2"));
  EXPECT_LE(best, erms("--reseed 2 --thorough"));
  EXPECT_NE(run_cli("encode " + q(dir / "seq") + " --bones 2 --json --quiet --effort fast").out.find("\"effort\":\"fast\""),
            std::string::npos);
  auto bad = run_cli("encode " + q(dir / "seq") + " --effort slow");
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("--effort takes fast, default or best, got 'slow'"), std::string::npos) << bad.err;
}

// A tolerance the bone-count search cannot reach is said on stderr and in the JSON; the rig is
// still written. Three corners of two triangles move three ways, which no two rigid bones blend
// exactly.
TEST(Cli, EncodeSaysWhenTheToleranceIsOutOfReach) {
  ScratchDir dir;
  std::filesystem::create_directories(dir.path / "bend");
  for (int k = 1; k <= 4; ++k)
    write_text(dir / ("bend/f" + std::to_string(k) + ".obj"), "v 0 0 0\nv 1 0 " + std::to_string(k) + "\nv 0 1 " +
                                                                  std::to_string(k * k) + "\nv 1 1 -" + std::to_string(k) +
                                                                  "\nf 1 2 3\nf 2 4 3\n");
  auto r = run_cli("encode " + q(dir / "bend") + " --tolerance 1e-9 -o " + q(dir / "t.oss") + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("\"tolerance\":1e-09,\"tolerance_met\":false"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("at 2 bones, the most the search tries, is above the tolerance 1e-09 (one bone per triangle)"),
            std::string::npos)
      << r.err;
  write_tiny_sequence(dir, "seq");
  EXPECT_TRUE(std::filesystem::exists(dir / "t.oss"));
  auto easy = run_cli("encode " + q(dir / "seq") + " --tolerance 1000 --json");
  ASSERT_EQ(easy.exit_code, 0) << easy.err;
  EXPECT_NE(easy.out.find("\"tolerance_met\":true"), std::string::npos) << easy.out;
  EXPECT_EQ(easy.err.find("above the tolerance"), std::string::npos) << easy.err;
  EXPECT_EQ(run_cli("encode " + q(dir / "seq") + " --bones 1 --json").out.find("tolerance"), std::string::npos);
}

// --reseed N reports its rounds, and the rig it writes is a valid one.
TEST(Cli, EncodeReseedReportsItsRounds) {
  ScratchDir dir;
  write_tiny_sequence(dir, "seq");
  auto r = run_cli("encode " + q(dir / "seq") + " --bones 2 --reseed 2 -o " + q(dir / "r.oss") + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("\"reseed_rounds_tried\":"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"reseed_rounds_kept\":"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"reseed\":"), std::string::npos) << r.out;
  EXPECT_EQ(run_cli("info " + q(dir / "r.oss")).exit_code, 0);
}

TEST(Cli, EncodeTakesSupportSteps) {
  ScratchDir dir;
  write_tiny_sequence(dir, "seq");
  auto r = run_cli("encode " + q(dir / "seq") + " --bones 2 --support-steps 2 --refine 30 -o " + q(dir / "r.oss") + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto info = run_cli("info " + q(dir / "r.oss"));
  EXPECT_EQ(info.exit_code, 0);
  EXPECT_NE(info.out.find("support_steps=2"), std::string::npos) << info.out;
  auto polished = run_cli("encode " + q(dir / "seq") + " --bones 2 --polish 0 -o " + q(dir / "p.oss") + " --json");
  ASSERT_EQ(polished.exit_code, 0) << polished.err;
  EXPECT_NE(polished.out.find("\"polish_iterations\":0"), std::string::npos) << polished.out;
  EXPECT_NE(run_cli("info " + q(dir / "p.oss")).out.find("polish=0"), std::string::npos);
  auto kept = run_cli("encode " + q(dir / "seq") + " --bones 2 --polish-keep-bones -o " + q(dir / "k.oss") + " --json");
  ASSERT_EQ(kept.exit_code, 0) << kept.err;
  EXPECT_NE(run_cli("info " + q(dir / "k.oss")).out.find("polish-keep-bones"), std::string::npos);
  auto plain = run_cli("encode " + q(dir / "seq") + " --bones 2 --polish-plain -o " + q(dir / "pp.oss") + " --json");
  ASSERT_EQ(plain.exit_code, 0) << plain.err;
  EXPECT_NE(run_cli("info " + q(dir / "pp.oss")).out.find("polish-plain"), std::string::npos);
  auto idle = run_cli("encode " + q(dir / "seq") + " --bones 2 --keep-idle-bones -o " + q(dir / "i.oss") + " --json");
  ASSERT_EQ(idle.exit_code, 0) << idle.err;
  EXPECT_NE(run_cli("info " + q(dir / "i.oss")).out.find("keep-idle-bones"), std::string::npos);
  auto bad = run_cli("encode " + q(dir / "seq") + " --bones 2 --support-steps -1 -o " + q(dir / "bad.oss"));
  EXPECT_EQ(bad.exit_code, 2) << bad.err;
  EXPECT_NE(bad.err.find("--support-steps"), std::string::npos) << bad.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "bad.oss"));
}

TEST(Cli, InfoJsonOnASequence) {
  ScratchDir dir;
  write_tiny_sequence(dir, "seq");
  auto r = run_cli("info " + q(dir / "seq") + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("\"frames\":3"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"vertices\":4"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"triangles\":2"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"fps\":30"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"bbox_diag\":1.732050"), std::string::npos) << r.out;
  // Exactly one JSON object on stdout.
  EXPECT_EQ(r.out.front(), '{');
  EXPECT_EQ(r.out.substr(r.out.size() - 2), "}\n");
}

TEST(Cli, BadInputExitsOneNamingTheFile) {
  ScratchDir dir;
  write_tiny_sequence(dir, "seq");
  write_text(dir / "seq/f2.obj", "v 0 0 0\nv 1 0 nan\n");
  auto r = run_cli("info " + q(dir / "seq") + " --json");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_NE(r.err.find("f2.obj:2"), std::string::npos) << r.err;
  r = run_cli("info " + q(dir / "nothing.pc2"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("nothing.pc2"), std::string::npos);
}

TEST(Cli, ConvertRoundTripsThroughPc2AndMdd) {
  ScratchDir dir;
  write_tiny_sequence(dir, "seq");
  ASSERT_EQ(run_cli("convert " + q(dir / "seq") + " -o " + q(dir / "a.pc2")).exit_code, 0);
  auto r = run_cli("convert " + q(dir / "a.pc2") + " --rest " + q(dir / "seq/f1.obj") + " -o " + q(dir / "b.mdd") + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("\"frames\":3"), std::string::npos);
  r = run_cli("convert " + q(dir / "b.mdd") + " --rest " + q(dir / "seq/f1.obj") + " -o " + q(dir / "back/"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto f3 = read_obj(dir / "back/b-0003.obj");
  ASSERT_TRUE(f3) << f3.message();
  EXPECT_FLOAT_EQ(f3->positions[5], 3.0f);
}

TEST(Cli, FailedConvertLeavesNoOutput) {
  ScratchDir dir;
  write_tiny_sequence(dir, "seq");
  write_text(dir / "seq/f3.obj", "v 0 0 0\n");  // wrong vertex count
  size_t before = dir.file_count();
  auto r = run_cli("convert " + q(dir / "seq") + " -o " + q(dir / "out.pc2"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("f3.obj"), std::string::npos) << r.err;
  EXPECT_EQ(dir.file_count(), before);
  // Writing into a folder that does not exist fails cleanly too, and leaves no temporary behind.
  write_tiny_sequence(dir, "ok");
  before = dir.file_count();
  r = run_cli("convert " + q(dir / "ok") + " -o " + q(dir / "no/such/dir/out.pc2"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("out.pc2"), std::string::npos) << r.err;
  EXPECT_EQ(dir.file_count(), before);
  r = run_cli("convert " + q(dir / "ok") + " -o " + q(dir / "x.abc"));
  EXPECT_EQ(r.exit_code, 2);
}

TEST(CliData, InfoHorseGallop) {
  OSSIFY_REQUIRE_DATA(dir, "horse-gallop", true);
  auto r = run_cli("info " + q(dir) + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("\"frames\":48"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"vertices\":8431"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"triangles\":16843"), std::string::npos) << r.out;
}

TEST(Cli, EncodeWritesARigThatInfoDescribes) {
  ScratchDir dir;
  write_tiny_sequence(dir, "seq");
  auto r = run_cli("encode " + q(dir / "seq") + " --bones 2 --joint-regularization 0.1 -o " + q(dir / "tiny.oss") + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("\"bones\":2"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"file_bytes\":"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"raw_bytes\":168"), std::string::npos) << r.out;  // 12·3·4 + 12·2
  EXPECT_NE(r.out.find("\"write\":"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"reseed_rounds_tried\":"), std::string::npos) << r.out;  // one round by default
  ASSERT_TRUE(std::filesystem::exists(dir / "tiny.oss"));

  r = run_cli("info " + q(dir / "tiny.oss") + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* field : {"\"bones\":2", "\"frames\":3", "\"vertices\":4", "\"triangles\":2", "\"root\":0",
                            "\"parents\":[-1,0]", "\"sections\":{\"META\":", "\"TRAK\":", "\"quantization\":{",
                            "\"position_bits\":", "\"fps\":30"})
    EXPECT_NE(r.out.find(field), std::string::npos) << field << " missing from " << r.out;

  // --attach-joints reports the error before attaching.
  r = run_cli("encode " + q(dir / "seq") + " --bones 2 --attach-joints --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("\"erms_unattached\":"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"attach_joints\":"), std::string::npos) << r.out;

  // A corrupt rig is refused with the file's name and the reason.
  std::string bytes = test::read_text(dir / "tiny.oss");
  bytes[bytes.size() - 1] ^= 0x55;
  write_text(dir / "bad.oss", bytes);
  r = run_cli("info " + q(dir / "bad.oss") + " --json");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_NE(r.err.find("bad.oss"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("checksum"), std::string::npos) << r.err;
}

TEST(Cli, FailedEncodeLeavesNoOutput) {
  ScratchDir dir;
  write_tiny_sequence(dir, "seq");
  auto r = run_cli("encode " + q(dir / "seq") + " --bones 2 -o " + q(dir / "no/such/dir/x.oss"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("x.oss"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "no"));
  const size_t before = dir.file_count();
  r = run_cli("encode " + q(dir / "seq") + " --bones 0 -o " + q(dir / "y.oss"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_EQ(dir.file_count(), before);
  r = run_cli("encode " + q(dir / "seq") + " --bones 2 -o " + q(dir / "rig.glb"));  // not a rig file name
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(".oss"), std::string::npos) << r.err;
  EXPECT_EQ(dir.file_count(), before);
}

namespace {
// A small animated strip that two bones fit: six quads bending at the middle over four frames.
void write_bending_strip(const ScratchDir& dir, const std::string& sub) {
  std::filesystem::create_directories(dir.path / sub);
  for (int k = 1; k <= 4; ++k) {
    std::string obj;
    const float angle = 0.2f * float(k);
    for (int i = 0; i <= 6; ++i)
      for (int side = 0; side < 2; ++side) {
        float x = float(i), y = float(side), z = 0;
        if (i > 3) {  // the right half rotates about the joint at x = 3
          const float dx = x - 3;
          x = 3 + dx * std::cos(angle), z = dx * std::sin(angle);
        }
        obj += "v " + std::to_string(x) + " " + std::to_string(y) + " " + std::to_string(z) + "\n";
      }
    for (int i = 0; i < 6; ++i) {
      const int a = 2 * i + 1, b = a + 1, c = a + 2, d = a + 3;
      obj += "f " + std::to_string(a) + " " + std::to_string(c) + " " + std::to_string(b) + "\n";
      obj += "f " + std::to_string(b) + " " + std::to_string(c) + " " + std::to_string(d) + "\n";
    }
    write_text(dir / (sub + "/f" + std::to_string(k) + ".obj"), obj);
  }
}

double json_number(const std::string& json, const std::string& key) {
  const size_t p = json.find("\"" + key + "\":");
  return p == std::string::npos ? -1 : std::atof(json.c_str() + p + key.size() + 3);
}
}  // namespace

TEST(Cli, EvalMeasuresTheRigOnCpuAndGpuAlike) {
  ScratchDir dir;
  write_bending_strip(dir, "strip");
  auto enc = run_cli("encode " + q(dir / "strip") + " --bones 2 -o " + q(dir / "s.oss") + " --json");
  ASSERT_EQ(enc.exit_code, 0) << enc.err;
  auto cpu = run_cli("eval " + q(dir / "s.oss") + " " + q(dir / "strip") + " --cpu --json");
  ASSERT_EQ(cpu.exit_code, 0) << cpu.err;
  for (const char* field : {"\"backend\":\"cpu", "\"rms\":", "\"erms\":", "\"kg\":", "\"max_err\":", "\"ratio\":", "\"bpvf\":",
                            "\"file_bytes\":", "\"raw_bytes\":", "\"baseline\":{\"bytes\":"})
    EXPECT_NE(cpu.out.find(field), std::string::npos) << field << " missing from " << cpu.out;
  // The runtime's playback measures what the encoder measured on the stored file.
  EXPECT_NEAR(json_number(cpu.out, "erms"), json_number(enc.out, "erms"), 1e-3 * json_number(enc.out, "erms") + 1e-6);
  EXPECT_EQ(json_number(cpu.out, "file_bytes"), json_number(enc.out, "file_bytes"));

  auto gpu = run_cli("eval " + q(dir / "s.oss") + " " + q(dir / "strip") + " --json");
  ASSERT_EQ(gpu.exit_code, 0) << gpu.err;
  // Both backends skin in float, whose rounding of a coordinate is up to 6e-8 of the diagonal
  // (6e-5 in erms units). This rig is near-exact (erms about 0.0055), so that rounding is a visible
  // share of it: measured, the CPU lands 6e-7 and llvmpipe 5e-6 from the encoder's double figure.
  // 1e-5 absolute is a sixth of one float step.
  if (gpu.out.find("\"backend\":\"gpu: ") != std::string::npos)
    EXPECT_NEAR(json_number(gpu.out, "erms"), json_number(cpu.out, "erms"), 1e-4 * json_number(cpu.out, "erms") + 1e-5);
  else
    ADD_FAILURE() << "no GPU backend here: " << gpu.err;
}

TEST(Cli, EvalWithoutEglFallsBackOrFailsClearly) {
  ScratchDir dir;
  write_bending_strip(dir, "strip");
  ASSERT_EQ(run_cli("encode " + q(dir / "strip") + " --bones 2 -o " + q(dir / "s.oss")).exit_code, 0);
  // GLVND finds no EGL vendor at all: exactly a machine without a GL driver.
  ::setenv("__EGL_VENDOR_LIBRARY_FILENAMES", (dir / "no-vendor.json").c_str(), 1);
  auto forced = run_cli("eval " + q(dir / "s.oss") + " " + q(dir / "strip") + " --gpu --json");
  auto fallback = run_cli("eval " + q(dir / "s.oss") + " " + q(dir / "strip") + " --json");
  ::unsetenv("__EGL_VENDOR_LIBRARY_FILENAMES");
  EXPECT_EQ(forced.exit_code, 1);
  EXPECT_TRUE(forced.out.empty()) << forced.out;
  EXPECT_NE(forced.err.find("EGL"), std::string::npos) << forced.err;
  ASSERT_EQ(fallback.exit_code, 0) << fallback.err;
  EXPECT_NE(fallback.out.find("\"backend\":\"cpu"), std::string::npos) << fallback.out;
  EXPECT_NE(fallback.err.find("CPU"), std::string::npos) << fallback.err;
}

TEST(Cli, EvalRefusesAMismatchedInput) {
  ScratchDir dir;
  write_bending_strip(dir, "strip");
  write_tiny_sequence(dir, "seq");
  ASSERT_EQ(run_cli("encode " + q(dir / "strip") + " --bones 2 -o " + q(dir / "s.oss")).exit_code, 0);
  auto r = run_cli("eval " + q(dir / "s.oss") + " " + q(dir / "seq") + " --cpu");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("s.oss"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("vertices"), std::string::npos) << r.err;
  EXPECT_EQ(run_cli("eval " + q(dir / "s.oss") + " " + q(dir / "strip") + " --cpu --gpu").exit_code, 2);
}

TEST(Cli, RenderWritesAPngOfTheRequestedSize) {
  ScratchDir dir;
  write_bending_strip(dir, "strip");
  ASSERT_EQ(run_cli("encode " + q(dir / "strip") + " --bones 2 -o " + q(dir / "s.oss")).exit_code, 0);
  auto r = run_cli("render " + q(dir / "s.oss") + " --frame 2 --size 320x200 -o " + q(dir / "f.png") + " --json");
  if (r.exit_code != 0 && r.err.find("EGL") != std::string::npos) GTEST_SKIP() << "no GL here: " << r.err;
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string png = test::read_text(dir / "f.png");
  ASSERT_GT(png.size(), 33u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  auto be32 = [&](size_t o) { return uint32_t(uint8_t(png[o])) << 24 | uint32_t(uint8_t(png[o + 1])) << 16 | uint32_t(uint8_t(png[o + 2])) << 8 | uint8_t(png[o + 3]); };
  EXPECT_EQ(be32(16), 320u);  // IHDR width
  EXPECT_EQ(be32(20), 200u);  // IHDR height
  // Error colouring needs the input; a frame past the end is refused with the file's name.
  EXPECT_EQ(run_cli("render " + q(dir / "s.oss") + " --frame 0 --color-by error -o " + q(dir / "g.png")).exit_code, 2);
  r = run_cli("render " + q(dir / "s.oss") + " --frame 0 --color-by error --input " + q(dir / "strip") + " --side-by-side -o " +
              q(dir / "g.png"));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  r = run_cli("render " + q(dir / "s.oss") + " --frame 99 -o " + q(dir / "h.png"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("s.oss"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "h.png"));
}

// A character from one glTF of two animations: --clip all gives one clip each, named after them;
// info lists them, eval measures each, and the export holds both again.
TEST(CliClips, EncodeClipAllInfoEvalAndExport) {
  ScratchDir dir;
  ASSERT_TRUE(write_gltf(dir / "two.glb", test::two_clip_rig(20, 5, 7)));
  // Baked at 24 fps: wave's 7 frames (24 fps) come back as 7, bend's 7 (30 fps, 0.2 s) as 5.
  auto enc = run_cli("encode " + q(dir / "two.glb") + " --clip all --fps 24 --bones 5 -o " + q(dir / "two.oss") + " --json --quiet");
  ASSERT_EQ(enc.exit_code, 0) << enc.err;
  EXPECT_NE(enc.out.find("\"clips\":[{\"name\":\"wave\",\"frames\":7,\"fps\":24,\"erms\":"), std::string::npos) << enc.out;
  EXPECT_NE(enc.out.find("{\"name\":\"bend\",\"frames\":5,\"fps\":24,\"erms\":"), std::string::npos) << enc.out;
  auto info = run_cli("info " + q(dir / "two.oss") + " --json");
  ASSERT_EQ(info.exit_code, 0) << info.err;
  EXPECT_NE(info.out.find("\"clips\":[{\"name\":\"wave\",\"frames\":7,\"fps\":24,\"first_frame\":0},{\"name\":\"bend\",\"frames\":5,"),
            std::string::npos)
      << info.out;
  auto eval = run_cli("eval " + q(dir / "two.oss") + " " + q(dir / "two.glb") + " --clip all --fps 24 --cpu --json");
  ASSERT_EQ(eval.exit_code, 0) << eval.err;
  EXPECT_NE(eval.out.find("\"clips\":[{\"name\":\"wave\""), std::string::npos) << eval.out;
  // One clip only does not hold the rig's frames: refused, naming the rig.
  auto part = run_cli("eval " + q(dir / "two.oss") + " " + q(dir / "two.glb") + " --clip bend --fps 24 --cpu");
  EXPECT_EQ(part.exit_code, 1);
  EXPECT_NE(part.err.find("two.oss"), std::string::npos) << part.err;
  // render --clip: frames count from the clip's start; an unknown clip or a frame past its end is
  // refused before anything is drawn.
  auto no_clip = run_cli("render " + q(dir / "two.oss") + " --clip run --frame 0 -o " + q(dir / "x.png"));
  EXPECT_EQ(no_clip.exit_code, 1);
  EXPECT_NE(no_clip.err.find("no clip run"), std::string::npos) << no_clip.err;
  auto past = run_cli("render " + q(dir / "two.oss") + " --clip bend --frame 5 -o " + q(dir / "x.png"));
  EXPECT_EQ(past.exit_code, 1);
  EXPECT_NE(past.err.find("clip bend has 5 frames"), std::string::npos) << past.err;
  auto exp = run_cli("export " + q(dir / "two.oss") + " --gltf " + q(dir / "back.glb"));
  ASSERT_EQ(exp.exit_code, 0) << exp.err;
  auto again = run_cli("encode " + q(dir / "back.glb") + " --clip all --fps 24 --bones 5 --json --quiet");
  ASSERT_EQ(again.exit_code, 0) << again.err;
  EXPECT_NE(again.out.find("{\"name\":\"bend\",\"frames\":5"), std::string::npos) << again.out;
}

// Several inputs, one clip each (named after them); inputs of another mesh are refused by name.
TEST(CliClips, SeveralInputsAreClipsOfOneMesh) {
  ScratchDir dir;
  write_tiny_sequence(dir, "walk");
  write_tiny_sequence(dir, "run");
  auto enc = run_cli("encode " + q(dir / "walk") + " " + q(dir / "run") + " --bones 2 -o " + q(dir / "both.oss") + " --json --quiet");
  ASSERT_EQ(enc.exit_code, 0) << enc.err;
  EXPECT_NE(enc.out.find("\"frames\":6,"), std::string::npos) << enc.out;
  EXPECT_NE(enc.out.find("{\"name\":\"walk\",\"frames\":3"), std::string::npos) << enc.out;
  EXPECT_NE(enc.out.find("{\"name\":\"run\",\"frames\":3"), std::string::npos) << enc.out;
  std::filesystem::create_directories(dir.path / "other");
  for (int k = 1; k <= 2; ++k) write_text(dir / ("other/f" + std::to_string(k) + ".obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  auto bad = run_cli("encode " + q(dir / "walk") + " " + q(dir / "other") + " --bones 2 -o " + q(dir / "bad.oss"));
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.err.find("other"), std::string::npos) << bad.err;
  EXPECT_FALSE(std::filesystem::exists(dir.path / "bad.oss"));
}

// add-clip fits only the new clip's bone motion: the mesh, skin and skeleton sections and the old
// clip's tracks stay byte for byte, and the new clip's error is reported, with the affine bound.
TEST(CliClips, AddClipKeepsTheRigAndReportsTheNewClip) {
  ScratchDir dir;
  ASSERT_TRUE(write_gltf(dir / "two.glb", test::two_clip_rig(20, 5, 7)));
  auto enc = run_cli("encode " + q(dir / "two.glb") + " --clip wave --fps 24 --bones 5 -o " + q(dir / "wave.oss") + " --quiet");
  ASSERT_EQ(enc.exit_code, 0) << enc.err;
  auto add = run_cli("add-clip " + q(dir / "wave.oss") + " " + q(dir / "two.glb") + " --clip bend --fps 24 -o " + q(dir / "both.oss") +
                     " --json");
  ASSERT_EQ(add.exit_code, 0) << add.err;
  EXPECT_NE(add.out.find("{\"name\":\"wave\",\"frames\":7,\"fps\":24,\"added\":false}"), std::string::npos) << add.out;
  const size_t at = add.out.find("{\"name\":\"bend\",\"frames\":5,\"fps\":24,\"added\":true,\"erms\":");
  ASSERT_NE(at, std::string::npos) << add.out;
  const double erms = std::stod(add.out.substr(add.out.find("\"erms\":", at) + 7));
  EXPECT_LT(erms, 2.0) << "the skin is the chain's own, so it carries the new motion";
  // The bound no motion of this skin gets under: at or below the fit, and reported beside it.
  const size_t bound_at = add.out.find("\"erms_affine_bound\":", at);
  ASSERT_NE(bound_at, std::string::npos) << add.out;
  const double bound = std::stod(add.out.substr(bound_at + 20));
  EXPECT_GE(bound, 0.0);
  EXPECT_LE(bound, erms);
  auto a = read_file(dir / "wave.oss"), b = read_file(dir / "both.oss");
  ASSERT_TRUE(a && b);
  const auto sa = test::sections_of(std::span(reinterpret_cast<const uint8_t*>(a->data()), a->size()));
  const auto sb = test::sections_of(std::span(reinterpret_cast<const uint8_t*>(b->data()), b->size()));
  ASSERT_EQ(sa.size(), 7u);
  ASSERT_EQ(sb.size(), 7u);
  for (size_t s : {1, 2, 3, 4, 6}) EXPECT_EQ(sa[s], sb[s]) << "section " << s;
  EXPECT_TRUE(sb[5].size() > sa[5].size() && std::equal(sa[5].begin(), sa[5].end(), sb[5].begin())) << "the old clip's tracks";
  // A mesh of other vertices is refused, naming the input; without -o it is a usage error.
  write_tiny_sequence(dir, "tiny");
  auto bad = run_cli("add-clip " + q(dir / "wave.oss") + " " + q(dir / "tiny") + " -o " + q(dir / "bad.oss"));
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.err.find("tiny"), std::string::npos) << bad.err;
  EXPECT_FALSE(std::filesystem::exists(dir.path / "bad.oss"));
  EXPECT_EQ(run_cli("add-clip " + q(dir / "wave.oss") + " " + q(dir / "two.glb")).exit_code, 2);
}

// export carries the source's look when the rig's source is still there; a moved or changed
// source is named on stderr and the bare mesh written; --source points at a copy; --bare skips it.
TEST(CliSource, ExportKeepsTheSourcesLookAndSaysWhenItIsGone) {
  ScratchDir dir;
  fs::copy_file(test::bundled_cesium_man(), dir / "man.glb");
  auto enc = run_cli("encode " + q(dir / "man.glb") + " --bones 6 --refine 3 --effort fast -o " + q(dir / "man.oss") + " --quiet");
  ASSERT_EQ(enc.exit_code, 0) << enc.err;
  auto info = run_cli("info " + q(dir / "man.oss") + " --json");
  ASSERT_EQ(info.exit_code, 0) << info.err;
  EXPECT_NE(info.out.find("\"unchanged\":true,\"parts\":1,\"vertices\":3273"), std::string::npos) << info.out;
  auto has_uvs = [&](const std::string& glb) { return test::read_text(glb).find("TEXCOORD_0") != std::string::npos; };
  auto look = run_cli("export " + q(dir / "man.oss") + " --gltf " + q(dir / "look.glb") + " --json");
  ASSERT_EQ(look.exit_code, 0) << look.err;
  EXPECT_TRUE(has_uvs(dir / "look.glb"));
  EXPECT_EQ(look.err, "");
  auto bare = run_cli("export " + q(dir / "man.oss") + " --gltf " + q(dir / "bare.glb") + " --bare");
  ASSERT_EQ(bare.exit_code, 0) << bare.err;
  EXPECT_FALSE(has_uvs(dir / "bare.glb"));
  // Changed: a byte appended (still a loadable file, but not the one encoded).
  fs::rename(dir / "man.glb", dir / "moved.glb");
  auto moved = run_cli("export " + q(dir / "man.oss") + " --gltf " + q(dir / "moved_export.glb"));
  ASSERT_EQ(moved.exit_code, 0) << moved.err;
  EXPECT_NE(moved.err.find("man.glb: the rig's source is no longer there"), std::string::npos) << moved.err;
  EXPECT_FALSE(has_uvs(dir / "moved_export.glb"));
  auto pointed = run_cli("export " + q(dir / "man.oss") + " --gltf " + q(dir / "pointed.glb") + " --source " + q(dir / "moved.glb"));
  ASSERT_EQ(pointed.exit_code, 0) << pointed.err;
  EXPECT_TRUE(has_uvs(dir / "pointed.glb"));
  test::write_text(dir / "man.glb", test::read_text(dir / "moved.glb") + std::string(4, '\0'));
  auto changed = run_cli("export " + q(dir / "man.oss") + " --gltf " + q(dir / "changed.glb"));
  ASSERT_EQ(changed.exit_code, 0) << changed.err;
  EXPECT_NE(changed.err.find("has changed since it was encoded"), std::string::npos) << changed.err;
  EXPECT_FALSE(has_uvs(dir / "changed.glb"));
  // --source of another mesh: an error naming it, and nothing written.
  write_tiny_sequence(dir, "tiny");
  auto wrong = run_cli("export " + q(dir / "man.oss") + " --gltf " + q(dir / "wrong.glb") + " --source " + q(dir / "tiny/f1.obj"));
  EXPECT_EQ(wrong.exit_code, 1);
  EXPECT_NE(wrong.err.find("f1.obj"), std::string::npos) << wrong.err;
  EXPECT_FALSE(fs::exists(dir / "wrong.glb"));
}

// An animated FBX from assimp-testmodels, end to end: encode, evaluate against the file, export
// with the file's look.
TEST(CliSource, AnimatedFbxEncodesEvaluatesAndExports) {
  const std::string fbx = "/usr/share/assimp/models/FBX/animation_with_skeleton.fbx";
  if (!fs::exists(fbx)) {
    if (test::data_required()) FAIL() << fbx << " is missing (install assimp-testmodels)";
    GTEST_SKIP() << fbx << " is missing: install Debian's assimp-testmodels (scripts/setup.sh)";
  }
  ScratchDir dir;
  auto enc = run_cli("encode " + q(fbx) + " --bones 14 -o " + q(dir / "fbx.oss") + " --json --quiet");
  ASSERT_EQ(enc.exit_code, 0) << enc.err;
  EXPECT_LT(json_number(enc.out, "erms"), 0.05) << enc.out;
  auto eval = run_cli("eval " + q(dir / "fbx.oss") + " " + q(fbx) + " --cpu --json");
  ASSERT_EQ(eval.exit_code, 0) << eval.err;
  EXPECT_LT(json_number(eval.out, "erms"), 0.05) << eval.out;
  auto exp = run_cli("export " + q(dir / "fbx.oss") + " --gltf " + q(dir / "fbx.glb") + " --json");
  ASSERT_EQ(exp.exit_code, 0) << exp.err;
  EXPECT_EQ(exp.err, "");
  EXPECT_NE(exp.out.find("\"source\":\"" + fbx + "\""), std::string::npos) << exp.out;
  EXPECT_NE(test::read_text(dir / "fbx.glb").find("TEXCOORD_0"), std::string::npos);
  // The export reads back as the same animation.
  auto again = run_cli("eval " + q(dir / "fbx.oss") + " " + q(dir / "fbx.glb") + " --cpu --json");
  ASSERT_EQ(again.exit_code, 0) << again.err;
  EXPECT_LT(json_number(again.out, "erms"), 0.05) << again.out;
}
