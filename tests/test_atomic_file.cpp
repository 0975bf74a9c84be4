// write_file_atomic's promise under real failures of the file system's steps: a rename that the
// system refuses, a write that runs out of room partway (RLIMIT_FSIZE makes write() fail with
// EFBIG past a size, as a full disk would), and a folder of frames failing partway through.
#include <signal.h>
#include <sys/resource.h>

#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "ossify/formats/atomic_file.h"
#include "ossify/formats/obj_sequence.h"
#include "test_support.h"

using namespace ossify;
namespace fs = std::filesystem;

namespace {

// Files larger than `bytes` cannot be written while it lives (the process's soft limit).
class FileSizeLimit {
 public:
  explicit FileSizeLimit(rlim_t bytes) {
    ::signal(SIGXFSZ, SIG_IGN);  // write() then fails with EFBIG instead of killing the process
    ::getrlimit(RLIMIT_FSIZE, &saved_);
    rlimit limit = saved_;
    limit.rlim_cur = bytes;
    ok_ = ::setrlimit(RLIMIT_FSIZE, &limit) == 0;
  }
  ~FileSizeLimit() { ::setrlimit(RLIMIT_FSIZE, &saved_); }
  bool ok() const { return ok_; }

 private:
  rlimit saved_{};
  bool ok_ = false;
};

size_t entries(const fs::path& dir) {
  size_t n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++n;
  return n;
}

}  // namespace

TEST(AtomicFile, ARefusedRenameLeavesTheTargetAndNoTemporary) {
  test::ScratchDir dir;
  // The target is a folder that is not empty: rename() over it fails (EISDIR).
  fs::create_directory(dir / "out.oss");
  test::write_text((fs::path(dir / "out.oss") / "inside").string(), "kept");
  const Status st = write_file_atomic(dir / "out.oss", std::string_view("new bytes"));
  ASSERT_FALSE(st);
  EXPECT_NE(st.message().find("out.oss: cannot replace file"), std::string::npos) << st.message();
  EXPECT_TRUE(fs::is_directory(dir / "out.oss"));
  EXPECT_EQ(test::read_text((fs::path(dir / "out.oss") / "inside").string()), "kept");
  EXPECT_EQ(entries(dir.path), 1u) << "no temporary file may be left behind";
}

TEST(AtomicFile, AWriteThatRunsOutOfRoomKeepsTheOldFile) {
  test::ScratchDir dir;
  const std::string old = "the file as it was";
  ASSERT_TRUE(write_file_atomic(dir / "keep.oss", std::string_view(old)));
  const std::string big(4096, 'x');
  {
    FileSizeLimit limit(1024);
    ASSERT_TRUE(limit.ok());
    const Status st = write_file_atomic(dir / "keep.oss", std::string_view(big));
    ASSERT_FALSE(st);
    EXPECT_NE(st.message().find("keep.oss: write failed"), std::string::npos) << st.message();
  }
  EXPECT_EQ(test::read_text(dir / "keep.oss"), old);
  EXPECT_EQ(entries(dir.path), 1u) << "no temporary file may be left behind";
  // Without the limit the same write goes through.
  ASSERT_TRUE(write_file_atomic(dir / "keep.oss", std::string_view(big)));
  EXPECT_EQ(test::read_text(dir / "keep.oss"), big);
}

TEST(AtomicFile, AFolderOfFramesFailingPartwayLeavesTheFolderAsItWas) {
  test::ScratchDir dir;
  // Frame 1 is all zeros (short lines); the later frames' coordinates print longer, past the limit.
  MeshAnimation a;
  a.rest = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  a.triangles = {0, 1, 2};
  a.frames = std::vector<float>(9, 0.0f);
  for (int k = 1; k < 5; ++k)
    for (int n = 0; n < 9; ++n) a.frames.push_back(0.123456789f * float(k * 9 + n + 1));
  fs::create_directory(dir / "seq");
  test::write_text((fs::path(dir / "seq") / "frame-0001.obj").string(), "old frame\n");
  {
    FileSizeLimit limit(80);
    ASSERT_TRUE(limit.ok());
    const Status st = write_obj_sequence(a, dir / "seq");
    ASSERT_FALSE(st);
    EXPECT_NE(st.message().find("frame-0002.obj"), std::string::npos) << st.message();
  }
  EXPECT_EQ(entries(dir / "seq"), 1u);
  EXPECT_EQ(test::read_text((fs::path(dir / "seq") / "frame-0001.obj").string()), "old frame\n");
  EXPECT_EQ(entries(dir.path), 1u) << "no staging folder may be left behind";
  ASSERT_TRUE(write_obj_sequence(a, dir / "seq"));
  EXPECT_EQ(entries(dir / "seq"), 5u);
}
