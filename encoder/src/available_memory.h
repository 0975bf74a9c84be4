// How much memory this process can still take: the system's MemAvailable, lowered to the headroom
// of the control groups it runs in (a container's or CI job's limit, which /proc/meminfo does not
// show). encode() refuses bone counts whose tables would not fit in it.
#pragma once

#include <cstddef>
#include <string>

namespace ossify::encoder::detail {

// Bytes the process can still allocate before the system or a control group kills it; 0 when
// nothing can be read (then the caller should not refuse anything).
size_t available_memory_bytes();

// The same from given sources, for tests: `meminfo` is /proc/meminfo's text, `self_cgroup`
// /proc/self/cgroup's, and `cgroup_root` the folder where the cgroup file systems are mounted
// (/sys/fs/cgroup). For v2 ("0::/path") each of the process's groups and their ancestors is read
// (memory.max, memory.current); for v1 ("N:memory:/path") memory.limit_in_bytes and
// memory.usage_in_bytes. The result is the least of MemAvailable and every limit's headroom.
size_t available_memory_bytes(const std::string& meminfo, const std::string& self_cgroup, const std::string& cgroup_root);

}  // namespace ossify::encoder::detail
