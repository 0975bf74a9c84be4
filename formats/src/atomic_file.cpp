#include "ossify/formats/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>

namespace ossify {

namespace {
std::atomic<unsigned> g_temp_counter{0};

std::string errno_text() { return std::strerror(errno); }
}  // namespace

Status write_file_atomic(const std::string& path, std::span<const uint8_t> bytes) {
  // The temporary sits beside the target so that rename() stays on one file system and is atomic.
  const std::string temp = path + ".tmp-" + std::to_string(::getpid()) + "-" +
                           std::to_string(g_temp_counter.fetch_add(1));
  int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return Error{path + ": cannot create file: " + errno_text()};
  size_t done = 0;
  while (done < bytes.size()) {
    ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      std::string why = errno_text();
      ::close(fd);
      ::unlink(temp.c_str());
      return Error{path + ": write failed: " + why};
    }
    done += static_cast<size_t>(n);
  }
  // On disk before the rename: otherwise a power cut soon after can leave the new name on an empty
  // file (ext4 and XFS may commit the rename before the data). fsync fails with EINVAL on files
  // that cannot be synced (pipes, some special file systems); nothing more can be done there.
  if (::fsync(fd) != 0 && errno != EINVAL && errno != EROFS) {
    std::string why = errno_text();
    ::close(fd);
    ::unlink(temp.c_str());
    return Error{path + ": write failed: " + why};
  }
  if (::close(fd) != 0) {
    std::string why = errno_text();
    ::unlink(temp.c_str());
    return Error{path + ": write failed: " + why};
  }
  if (std::rename(temp.c_str(), path.c_str()) != 0) {
    std::string why = errno_text();
    ::unlink(temp.c_str());
    return Error{path + ": cannot replace file: " + why};
  }
  return {};
}

Status write_file_atomic(const std::string& path, std::string_view text) {
  return write_file_atomic(path, std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(text.data()), text.size()));
}

Result<std::string> read_file(const std::string& path) {
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return Error{path + ": cannot open: " + errno_text()};
  std::string data;
  off_t size = ::lseek(fd, 0, SEEK_END);
  if (size < 0) {
    ::close(fd);
    return Error{path + ": cannot read (not a regular file?)"};
  }
  ::lseek(fd, 0, SEEK_SET);
  data.resize(static_cast<size_t>(size));
  size_t done = 0;
  while (done < data.size()) {
    ssize_t n = ::read(fd, data.data() + done, data.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      ::close(fd);
      return Error{path + ": read failed" + (n < 0 ? ": " + errno_text() : std::string(" (file shrank)"))};
    }
    done += static_cast<size_t>(n);
  }
  ::close(fd);
  return data;
}

}  // namespace ossify
