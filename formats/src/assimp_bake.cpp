#include "ossify/formats/assimp_bake.h"

#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/material.h>
#include <assimp/scene.h>

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <thread>

#include "gltf_math.h"
#include "ossify/formats/atomic_file.h"
#include "path_kind.h"

// Set by the sanitizers when a build has them (weak: absent otherwise).
extern "C" void __sanitizer_set_death_callback(void (*callback)(void)) __attribute__((weak));

namespace ossify {

using detail::lower_extension;

using detail::Mat4;

namespace {

constexpr unsigned kImportFlags = aiProcess_Triangulate | aiProcess_JoinIdenticalVertices | aiProcess_ValidateDataStructure;

Mat4 to_mat4(const aiMatrix4x4& a) {
  Mat4 m{};
  for (unsigned r = 0; r < 4; ++r)
    for (unsigned c = 0; c < 4; ++c) m[c * 4 + r] = double(a[r][c]);
  return m;
}

// One triangle mesh of one node, appended to the baked mesh at `first_vertex`.
struct Part {
  int node = -1;
  unsigned mesh = 0;
  size_t first_vertex = 0, vertex_count = 0;
  // Per vertex: its influences (bone index into Baker::bones, weight), normalised; empty: none.
  std::vector<std::vector<std::pair<uint32_t, double>>> influences;
};

struct Bone {
  int node = -1;
  Mat4 offset{};
};

struct Baker {
  const aiScene* scene = nullptr;
  std::string path;
  std::vector<const aiNode*> nodes;  // depth first: parents before children
  std::vector<int> parent;
  std::map<std::string, int> by_name;  // first node of each name
  std::vector<Part> parts;
  std::vector<Bone> bones;
  std::map<std::pair<int, std::string>, uint32_t> bone_of;  // (node, offset bytes) → bone
  size_t vertex_count = 0;

  Status gather() {
    std::vector<std::pair<const aiNode*, int>> stack = {{scene->mRootNode, -1}};
    while (!stack.empty()) {
      auto [n, p] = stack.back();
      stack.pop_back();
      if (!n) continue;
      if (nodes.size() > 1000000) return Error{path + ": too many nodes"};
      const int index = int(nodes.size());
      nodes.push_back(n);
      parent.push_back(p);
      by_name.emplace(n->mName.C_Str(), index);
      for (unsigned c = n->mNumChildren; c-- > 0;) stack.push_back({n->mChildren[c], index});
    }
    for (size_t n = 0; n < nodes.size(); ++n)
      for (unsigned k = 0; k < nodes[n]->mNumMeshes; ++k) {
        const unsigned mi = nodes[n]->mMeshes[k];
        if (mi >= scene->mNumMeshes) return Error{path + ": node " + std::to_string(n) + " names a missing mesh"};
        const aiMesh* mesh = scene->mMeshes[mi];
        if (!(mesh->mPrimitiveTypes & aiPrimitiveType_TRIANGLE)) continue;
        Part part;
        part.node = int(n);
        part.mesh = mi;
        part.first_vertex = vertex_count;
        part.vertex_count = mesh->mNumVertices;
        if (mesh->mNumBones > 0) {
          part.influences.resize(mesh->mNumVertices);
          for (unsigned b = 0; b < mesh->mNumBones; ++b) {
            const aiBone* bone = mesh->mBones[b];
            auto it = by_name.find(bone->mName.C_Str());
            if (it == by_name.end())
              return Error{path + ": mesh '" + mesh->mName.C_Str() + "' has bone '" + bone->mName.C_Str() + "' with no node"};
            const std::string key(reinterpret_cast<const char*>(&bone->mOffsetMatrix), sizeof bone->mOffsetMatrix);
            auto [at, fresh] = bone_of.emplace(std::pair{it->second, key}, uint32_t(bones.size()));
            if (fresh) bones.push_back({it->second, to_mat4(bone->mOffsetMatrix)});
            for (unsigned w = 0; w < bone->mNumWeights; ++w) {
              const aiVertexWeight& vw = bone->mWeights[w];
              if (vw.mVertexId >= mesh->mNumVertices) return Error{path + ": a bone weight names a missing vertex"};
              if (!(vw.mWeight > 0) || !std::isfinite(vw.mWeight)) continue;
              part.influences[vw.mVertexId].push_back({at->second, double(vw.mWeight)});
            }
          }
          for (auto& inf : part.influences) {
            double sum = 0;
            for (auto& [b, w] : inf) sum += w;
            for (auto& [b, w] : inf) w /= sum;
          }
        }
        vertex_count += mesh->mNumVertices;
        parts.push_back(std::move(part));
      }
    return {};
  }

  // Global transforms of every node, given each node's local one.
  std::vector<Mat4> globals(const std::vector<Mat4>& local) const {
    std::vector<Mat4> g(nodes.size());
    for (size_t n = 0; n < nodes.size(); ++n) g[n] = parent[n] < 0 ? local[n] : detail::mul(g[size_t(parent[n])], local[n]);
    return g;
  }

  // Every vertex, under `global` node transforms and per-mesh morph weights, into out (V x 3).
  // Returns the first vertex that is not finite, or SIZE_MAX.
  size_t evaluate(const std::vector<Mat4>& global, const std::map<unsigned, std::vector<double>>& morph, float* out) const {
    std::vector<Mat4> skin(bones.size());
    for (size_t b = 0; b < bones.size(); ++b) skin[b] = detail::mul(global[size_t(bones[b].node)], bones[b].offset);
    for (const Part& part : parts) {
      const aiMesh* mesh = scene->mMeshes[part.mesh];
      auto weights = morph.find(part.mesh);
      for (size_t v = 0; v < part.vertex_count; ++v) {
        double p[3] = {mesh->mVertices[v].x, mesh->mVertices[v].y, mesh->mVertices[v].z};
        if (weights != morph.end())
          for (size_t t = 0; t < weights->second.size() && t < mesh->mNumAnimMeshes; ++t) {
            const aiAnimMesh* target = mesh->mAnimMeshes[t];
            if (weights->second[t] == 0 || !target->mVertices || target->mNumVertices != mesh->mNumVertices) continue;
            const aiVector3D& q = target->mVertices[v];
            p[0] += weights->second[t] * (q.x - mesh->mVertices[v].x);
            p[1] += weights->second[t] * (q.y - mesh->mVertices[v].y);
            p[2] += weights->second[t] * (q.z - mesh->mVertices[v].z);
          }
        double r[3] = {0, 0, 0};
        if (!part.influences.empty() && !part.influences[v].empty()) {
          for (auto [b, w] : part.influences[v]) {
            const detail::Vec3 q = detail::transform_point(skin[b], p);
            for (int c = 0; c < 3; ++c) r[c] += w * q[size_t(c)];
          }
        } else {
          const detail::Vec3 q = detail::transform_point(global[size_t(part.node)], p);
          for (int c = 0; c < 3; ++c) r[c] = q[size_t(c)];
        }
        float* o = out + 3 * (part.first_vertex + v);
        for (int c = 0; c < 3; ++c) {
          o[c] = float(r[c]);
          if (!std::isfinite(o[c])) return part.first_vertex + v;
        }
      }
    }
    return SIZE_MAX;
  }
};

template <class Key>
size_t key_before(const Key* keys, unsigned n, double ticks) {
  size_t lo = 0;
  while (lo + 1 < n && keys[lo + 1].mTime <= ticks) ++lo;
  return lo;
}

// The key value of a position or scaling track at `ticks`: linear between keys, clamped.
aiVector3D sample_vector(const aiVectorKey* keys, unsigned n, double ticks) {
  if (n == 1 || ticks <= keys[0].mTime) return keys[0].mValue;
  if (ticks >= keys[n - 1].mTime) return keys[n - 1].mValue;
  const size_t a = key_before(keys, n, ticks);
  const double span = keys[a + 1].mTime - keys[a].mTime;
  const float u = span > 0 ? float((ticks - keys[a].mTime) / span) : 0.0f;
  return keys[a].mValue + (keys[a + 1].mValue - keys[a].mValue) * u;
}

detail::Quat sample_rotation(const aiQuatKey* keys, unsigned n, double ticks) {
  auto q = [&](size_t k) { return detail::Quat{keys[k].mValue.x, keys[k].mValue.y, keys[k].mValue.z, keys[k].mValue.w}; };
  if (n == 1 || ticks <= keys[0].mTime) return q(0);
  if (ticks >= keys[n - 1].mTime) return q(n - 1);
  const size_t a = key_before(keys, n, ticks);
  const double span = keys[a + 1].mTime - keys[a].mTime;
  return detail::slerp(q(a), q(a + 1), span > 0 ? (ticks - keys[a].mTime) / span : 0.0);
}

Result<int> pick_clip(const aiScene* s, const std::string& clip, const std::string& path) {
  if (s->mNumAnimations == 0) return Error{path + ": has no animation to bake"};
  if (clip.empty()) return 0;
  for (unsigned a = 0; a < s->mNumAnimations; ++a)
    if (clip == s->mAnimations[a]->mName.C_Str()) return int(a);
  int index = -1;
  auto [p, ec] = std::from_chars(clip.data(), clip.data() + clip.size(), index);
  if (ec == std::errc() && p == clip.data() + clip.size() && index >= 0 && unsigned(index) < s->mNumAnimations) return index;
  std::string names;
  for (unsigned a = 0; a < s->mNumAnimations; ++a)
    names += (a ? ", " : "") + std::to_string(a) + "=" + s->mAnimations[a]->mName.C_Str();
  return Error{path + ": no animation '" + clip + "' (clips: " + names + ")"};
}

Result<MeshAnimation> bake_scene(const aiScene* scene, const std::string& path, const GltfBakeOptions& options) {
  if (!(options.fps > 0 && options.fps <= 10000)) return Error{path + ": --fps must be in (0, 10000]"};
  if (!scene || !scene->mRootNode) return Error{path + ": the file has no scene"};
  auto clip_index = pick_clip(scene, options.clip, path);
  if (!clip_index) return clip_index.error();
  Baker b;
  b.scene = scene;
  b.path = path;
  if (Status st = b.gather(); !st) return Error{st.message()};
  if (b.parts.empty()) return Error{path + ": the scene has no triangle mesh"};
  MeshAnimation anim;
  for (const Part& part : b.parts) {
    const aiMesh* mesh = scene->mMeshes[part.mesh];
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
      const aiFace& face = mesh->mFaces[f];
      if (face.mNumIndices != 3) continue;  // points and lines of a mixed mesh
      for (unsigned c = 0; c < 3; ++c) anim.triangles.push_back(uint32_t(part.first_vertex + face.mIndices[c]));
    }
  }
  if (anim.triangles.empty()) return Error{path + ": the scene has no triangles"};

  const aiAnimation* clip = scene->mAnimations[*clip_index];
  const double tps = clip->mTicksPerSecond > 0 ? clip->mTicksPerSecond : 25.0;
  // As the glTF bake does: the clip spans its keys, [first key, last key], in seconds.
  double t_begin = std::numeric_limits<double>::infinity(), t_end = -t_begin;
  auto cover = [&](double first, double last) { t_begin = std::min(t_begin, first), t_end = std::max(t_end, last); };
  for (unsigned c = 0; c < clip->mNumChannels; ++c) {
    const aiNodeAnim* ch = clip->mChannels[c];
    if (ch->mNumPositionKeys) cover(ch->mPositionKeys[0].mTime, ch->mPositionKeys[ch->mNumPositionKeys - 1].mTime);
    if (ch->mNumRotationKeys) cover(ch->mRotationKeys[0].mTime, ch->mRotationKeys[ch->mNumRotationKeys - 1].mTime);
    if (ch->mNumScalingKeys) cover(ch->mScalingKeys[0].mTime, ch->mScalingKeys[ch->mNumScalingKeys - 1].mTime);
  }
  for (unsigned c = 0; c < clip->mNumMorphMeshChannels; ++c) {
    const aiMeshMorphAnim* mc = clip->mMorphMeshChannels[c];
    if (mc->mNumKeys) cover(mc->mKeys[0].mTime, mc->mKeys[mc->mNumKeys - 1].mTime);
  }
  if (!(t_begin <= t_end)) t_begin = 0, t_end = clip->mDuration;
  t_begin /= tps, t_end /= tps;
  const double duration = t_end - t_begin;
  if (!std::isfinite(duration) || duration < 0) return Error{path + ": the animation's key times are not numbers"};
  const double frames = std::floor(duration * options.fps + 1e-3) + 1;
  if (!(frames <= 1000000)) return Error{path + ": clip is too long to bake at this fps"};
  const size_t frame_count = size_t(frames);
  // 2^28 vertex-frames (3 GiB of positions): far past any character, short of exhausting memory.
  if (b.vertex_count > (size_t(1) << 28) || frame_count * b.vertex_count > (size_t(1) << 28))
    return Error{path + ": " + std::to_string(b.vertex_count) + " vertices x " + std::to_string(frame_count) +
                 " frames is more than this reader bakes"};

  std::vector<Mat4> rest_local(b.nodes.size());
  for (size_t n = 0; n < b.nodes.size(); ++n) rest_local[n] = to_mat4(b.nodes[n]->mTransformation);
  // Node channels and morph channels of the clip, by node.
  std::vector<const aiNodeAnim*> channel(b.nodes.size(), nullptr);
  for (unsigned c = 0; c < clip->mNumChannels; ++c) {
    auto it = b.by_name.find(clip->mChannels[c]->mNodeName.C_Str());
    if (it != b.by_name.end()) channel[size_t(it->second)] = clip->mChannels[c];
  }
  std::map<unsigned, const aiMeshMorphAnim*> morph_channel;  // mesh → channel
  for (unsigned c = 0; c < clip->mNumMorphMeshChannels; ++c) {
    const aiMeshMorphAnim* mc = clip->mMorphMeshChannels[c];
    const std::string name = mc->mName.C_Str();
    for (const Part& part : b.parts)
      if (name == b.nodes[size_t(part.node)]->mName.C_Str() || name == scene->mMeshes[part.mesh]->mName.C_Str())
        morph_channel.emplace(part.mesh, mc);
  }

  anim.rest.resize(3 * b.vertex_count);
  anim.frames.resize(frame_count * 3 * b.vertex_count);
  auto not_finite = [&](size_t v, const std::string& pose) {
    return Error{path + ": vertex " + std::to_string(v) + " is NaN or Inf in " + pose + " (its transforms overflow a float)"};
  };
  // The rest pose: every mesh under its node's rest transform (unskinned), no morph weights.
  {
    Baker rest = b;
    for (Part& p : rest.parts) p.influences.clear();
    if (size_t bad = rest.evaluate(b.globals(rest_local), {}, anim.rest.data()); bad != SIZE_MAX) return not_finite(bad, "the rest pose");
  }
  std::vector<Mat4> local = rest_local;
  for (size_t k = 0; k < frame_count; ++k) {
    const double ticks = std::min(t_end, t_begin + double(k) / options.fps) * tps;
    for (size_t n = 0; n < b.nodes.size(); ++n) {
      const aiNodeAnim* ch = channel[n];
      if (!ch) continue;
      // A track without keys keeps the node's own part of its rest transform.
      aiVector3D scaling, position;
      aiQuaternion rotation;
      b.nodes[n]->mTransformation.Decompose(scaling, rotation, position);
      detail::Vec3 t{position.x, position.y, position.z}, s{scaling.x, scaling.y, scaling.z};
      detail::Quat r{rotation.x, rotation.y, rotation.z, rotation.w};
      if (ch->mNumPositionKeys) {
        const aiVector3D v = sample_vector(ch->mPositionKeys, ch->mNumPositionKeys, ticks);
        t = {v.x, v.y, v.z};
      }
      if (ch->mNumRotationKeys) r = sample_rotation(ch->mRotationKeys, ch->mNumRotationKeys, ticks);
      if (ch->mNumScalingKeys) {
        const aiVector3D v = sample_vector(ch->mScalingKeys, ch->mNumScalingKeys, ticks);
        s = {v.x, v.y, v.z};
      }
      local[n] = detail::compose_trs(t, r, s);
    }
    std::map<unsigned, std::vector<double>> morph;
    for (auto [mesh, mc] : morph_channel) {
      if (mc->mNumKeys == 0) continue;
      std::vector<double>& w = morph[mesh];
      w.assign(scene->mMeshes[mesh]->mNumAnimMeshes, 0.0);
      auto add = [&](const aiMeshMorphKey& key, double scale) {
        for (unsigned v = 0; v < key.mNumValuesAndWeights; ++v)
          if (key.mValues[v] < w.size()) w[key.mValues[v]] += scale * key.mWeights[v];
      };
      const aiMeshMorphKey* keys = mc->mKeys;
      const unsigned n = mc->mNumKeys;
      if (n == 1 || ticks <= keys[0].mTime) {
        add(keys[0], 1);
      } else if (ticks >= keys[n - 1].mTime) {
        add(keys[n - 1], 1);
      } else {
        const size_t a = key_before(keys, n, ticks);
        const double span = keys[a + 1].mTime - keys[a].mTime, u = span > 0 ? (ticks - keys[a].mTime) / span : 0.0;
        add(keys[a], 1 - u);
        add(keys[a + 1], u);
      }
    }
    if (size_t bad = b.evaluate(b.globals(local), morph, &anim.frames[k * 3 * b.vertex_count]); bad != SIZE_MAX) {
      char when[64];
      std::snprintf(when, sizeof when, "frame %zu (t = %g s)", k, ticks / tps);
      return not_finite(bad, when);
    }
  }
  anim.fps = options.fps;
  anim.rest_is_separate = true;
  anim.name = std::filesystem::path(path).stem().string();
  if (clip->mName.length) anim.name += std::string(":") + clip->mName.C_Str();
  anim.source.path = path;
  for (const Part& p : b.parts) anim.source.parts.push_back({uint32_t(p.node), p.mesh, 0, uint32_t(p.vertex_count)});

  // The authored skeleton: every bone node, parents the nearest bone ancestor, positions at bind.
  if (!b.bones.empty()) {
    ReferenceSkeleton& ref = anim.reference;
    const std::vector<Mat4> rest_global = b.globals(rest_local);
    std::map<int, int> joint_of_node;
    std::vector<size_t> order(b.bones.size());
    for (size_t n = 0; n < order.size(); ++n) order[n] = n;
    std::sort(order.begin(), order.end(), [&](size_t x, size_t y) { return b.bones[x].node < b.bones[y].node; });
    std::vector<int> joint_of_bone(b.bones.size(), -1);
    for (size_t o : order) {
      const Bone& bone = b.bones[o];
      auto [it, fresh] = joint_of_node.emplace(bone.node, int(ref.joint_names.size()));
      joint_of_bone[o] = it->second;
      if (!fresh) continue;
      ref.joint_names.push_back(b.nodes[size_t(bone.node)]->mName.C_Str());
      int pj = -1;
      for (int a = b.parent[size_t(bone.node)]; a >= 0 && pj < 0; a = b.parent[size_t(a)]) {
        auto p = joint_of_node.find(a);
        if (p != joint_of_node.end()) pj = p->second;
      }
      ref.parents.push_back(pj);
      // At bind, global(bone) · offset = the mesh's global transform, so the joint sits at
      // mesh_global · offset⁻¹ · origin; the mesh is the first whose skin uses this bone.
      Mat4 inv;
      if (!detail::invert_affine(bone.offset, inv)) inv = detail::identity4();
      Mat4 bind = inv;
      for (const Part& part : b.parts) {
        bool uses = false;
        for (const auto& inf : part.influences)
          for (auto [bb, w] : inf) uses = uses || bb == o;
        if (uses) {
          bind = detail::mul(rest_global[size_t(part.node)], inv);
          break;
        }
      }
      for (int c = 0; c < 3; ++c) ref.joint_positions.push_back(float(bind[size_t(12 + c)]));
    }
    ref.vertex_joints.assign(4 * b.vertex_count, 0);
    ref.vertex_weights.assign(4 * b.vertex_count, 0.0f);
    for (const Part& part : b.parts)
      for (size_t v = 0; v < part.influences.size(); ++v) {
        auto inf = part.influences[v];
        std::sort(inf.begin(), inf.end(), [](auto& x, auto& y) { return x.second > y.second; });
        inf.resize(std::min<size_t>(4, inf.size()));
        double sum = 0;
        for (auto [bb, w] : inf) sum += w;
        for (size_t s = 0; s < inf.size(); ++s) {
          ref.vertex_joints[4 * (part.first_vertex + v) + s] = uint16_t(joint_of_bone[inf[s].first]);
          ref.vertex_weights[4 * (part.first_vertex + v) + s] = float(inf[s].second / sum);
        }
      }
  }
  return anim;
}

// assimp 5.2 (Debian's libassimp5) has memory-safety bugs on some malformed files: fuzzing found
// a double free inside its readers. So each file is read once in a child process first, and a
// file that brings the child down is refused with a reason instead of taking the caller with it.
// `bytes` empty: read `path`; else the bytes, with format hint `extension`.
Status survives_assimp(const std::string& path, std::span<const uint8_t> bytes, const std::string& extension) {
  std::fflush(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) return {};  // no child to spare: read it here, as before
  if (pid == 0) {
    // The child only answers with its exit status: its crash must neither print nor be handled
    // as the parent's (a sanitizer's death callback, a fuzzer's crash handler writing artifacts).
    if (&__sanitizer_set_death_callback) __sanitizer_set_death_callback(nullptr);
    for (int sig : {SIGSEGV, SIGBUS, SIGABRT, SIGILL, SIGFPE}) std::signal(sig, SIG_DFL);
    if (const int null = ::open("/dev/null", O_WRONLY); null >= 0) ::dup2(null, 1), ::dup2(null, 2);
    Assimp::Importer importer;
    const aiScene* scene = bytes.empty() ? importer.ReadFile(path, kImportFlags)
                                         : importer.ReadFileFromMemory(bytes.data(), bytes.size(), kImportFlags, extension.c_str());
    ::_exit(scene ? 0 : 3);
  }
  // A malformed file can also keep assimp busy far longer than any real one of its size (a fuzzed
  // 14 KB Collada file: 22 s): the child gets 4 s plus 1 s per MiB of the file, then the file is
  // refused.
  std::error_code ec;
  const uintmax_t file_bytes = bytes.empty() ? std::filesystem::file_size(path, ec) : bytes.size();
  const double allowed_s = 4.0 + double(ec ? 0 : file_bytes) / double(1u << 20);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(allowed_s);
  int status = 0;
  for (;;) {
    const pid_t done = ::waitpid(pid, &status, WNOHANG);
    if (done == pid) break;
    if (done < 0 && errno != EINTR) return {};
    if (std::chrono::steady_clock::now() > deadline) {
      ::kill(pid, SIGKILL);
      while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
      }
      char limit[32];
      std::snprintf(limit, sizeof limit, "%.0f", allowed_s);
      return Error{path + ": invalid " + extension + " file: assimp did not finish reading it within " + limit + " s"};
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  if (WIFEXITED(status) && (WEXITSTATUS(status) == 0 || WEXITSTATUS(status) == 3)) return {};
  return Error{path + ": invalid " + extension + " file: assimp failed on it (" +
               (WIFSIGNALED(status) ? "signal " + std::to_string(WTERMSIG(status)) : "exit " + std::to_string(WEXITSTATUS(status))) +
               " while reading)"};
}

std::string reason(const Assimp::Importer& importer) {
  std::string why = importer.GetErrorString();
  std::replace(why.begin(), why.end(), '\n', ' ');
  return why.empty() ? "unreadable" : why;
}

}  // namespace

bool is_assimp_input(const std::string& path) {
  const std::string ext = lower_extension(path);
  return ext == ".fbx" || ext == ".dae";
}

Result<MeshAnimation> bake_assimp(const std::string& path, const GltfBakeOptions& options) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return Error{path + ": no such file"};
  if (Status st = survives_assimp(path, {}, lower_extension(path).substr(1)); !st) return Error{st.message()};
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFile(path, kImportFlags);
  if (!scene) return Error{path + ": invalid " + lower_extension(path).substr(1) + " file: " + reason(importer)};
  return bake_scene(scene, path, options);
}

Result<MeshAnimation> bake_assimp_memory(std::span<const uint8_t> bytes, const std::string& extension,
                                         const std::string& name, const GltfBakeOptions& options) {
  if (bytes.empty()) return Error{name + ": empty file"};
  if (Status st = survives_assimp(name, bytes, extension); !st) return Error{st.message()};
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFileFromMemory(bytes.data(), bytes.size(), kImportFlags, extension.c_str());
  if (!scene) return Error{name + ": invalid " + extension + " file: " + reason(importer)};
  return bake_scene(scene, name, options);
}

Status read_assimp_look(const std::string& path, SourceLook& look) {
  if (Status st = survives_assimp(path, {}, lower_extension(path).substr(1)); !st) return st;
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFile(path, kImportFlags);
  if (!scene || !scene->mRootNode) return Error{path + ": invalid " + lower_extension(path).substr(1) + " file: " + reason(importer)};
  Baker b;
  b.scene = scene;
  b.path = path;
  if (Status st = b.gather(); !st) return st;
  if (b.parts.size() != look.link.parts.size())
    return Error{path + ": has " + std::to_string(b.parts.size()) + " meshes, where the rig's link has " +
                 std::to_string(look.link.parts.size())};
  std::vector<Mat4> rest_local(b.nodes.size());
  for (size_t n = 0; n < b.nodes.size(); ++n) rest_local[n] = to_mat4(b.nodes[n]->mTransformation);
  const std::vector<Mat4> global = b.globals(rest_local);
  bool normals = true, uvs = false;
  for (const Part& part : b.parts) {
    normals = normals && scene->mMeshes[part.mesh]->HasNormals();
    uvs = uvs || scene->mMeshes[part.mesh]->HasTextureCoords(0);
  }
  for (size_t p = 0; p < b.parts.size(); ++p) {
    const Part& part = b.parts[p];
    const SourcePart& linked = look.link.parts[p];
    if (linked.node != uint32_t(part.node) || linked.mesh != part.mesh || linked.vertex_count != part.vertex_count)
      return Error{path + ": mesh " + std::to_string(p) + " is not the one the rig was encoded from"};
    const aiMesh* mesh = scene->mMeshes[part.mesh];
    const Mat4& w = global[size_t(part.node)];
    Mat4 inverse{}, normal = detail::identity4();
    if (detail::invert_affine(w, inverse))
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) normal[size_t(c * 4 + r)] = inverse[size_t(r * 4 + c)];
    for (size_t v = 0; v < part.vertex_count; ++v) {
      const double q[3] = {mesh->mVertices[v].x, mesh->mVertices[v].y, mesh->mVertices[v].z};
      const detail::Vec3 x = detail::transform_point(w, q);
      for (int c = 0; c < 3; ++c) look.positions.push_back(float(x[size_t(c)]));
      if (normals) {
        const double n[3] = {mesh->mNormals[v].x, mesh->mNormals[v].y, mesh->mNormals[v].z};
        double o[3];
        for (int c = 0; c < 3; ++c) o[c] = normal[size_t(c)] * n[0] + normal[size_t(4 + c)] * n[1] + normal[size_t(8 + c)] * n[2];
        const double len = std::sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
        for (int c = 0; c < 3; ++c) look.normals.push_back(len > 1e-30 ? float(o[c] / len) : c == 1 ? 1.0f : 0.0f);
      }
      if (uvs) {
        const bool has = mesh->HasTextureCoords(0);
        look.uvs.push_back(has ? mesh->mTextureCoords[0][v].x : 0.0f);
        look.uvs.push_back(has ? 1.0f - mesh->mTextureCoords[0][v].y : 0.0f);
      }
    }
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
      if (mesh->mFaces[f].mNumIndices != 3) continue;
      for (unsigned c = 0; c < 3; ++c) look.triangles.push_back(uint32_t(part.first_vertex + mesh->mFaces[f].mIndices[c]));
      look.triangle_materials.push_back(mesh->mMaterialIndex < scene->mNumMaterials ? mesh->mMaterialIndex : kNoMaterial);
    }
  }
  std::map<std::string, int> images;
  for (unsigned m = 0; m < scene->mNumMaterials; ++m) {
    const aiMaterial* src = scene->mMaterials[m];
    LookMaterial mat;
    aiString name;
    if (src->Get(AI_MATKEY_NAME, name) == AI_SUCCESS) mat.name = name.C_Str();
    aiColor4D color(1, 1, 1, 1);
    if (src->Get(AI_MATKEY_BASE_COLOR, color) == AI_SUCCESS || src->Get(AI_MATKEY_COLOR_DIFFUSE, color) == AI_SUCCESS)
      mat.base_color[0] = color.r, mat.base_color[1] = color.g, mat.base_color[2] = color.b;
    float opacity = 1;
    if (src->Get(AI_MATKEY_OPACITY, opacity) == AI_SUCCESS && opacity >= 0 && opacity <= 1) mat.base_color[3] = opacity;
    aiString file;
    if (src->GetTexture(aiTextureType_BASE_COLOR, 0, &file) == AI_SUCCESS || src->GetTexture(aiTextureType_DIFFUSE, 0, &file) == AI_SUCCESS) {
      const std::string key = file.C_Str();
      auto it = images.find(key);
      if (it == images.end()) {
        LookImage image;
        image.name = std::filesystem::path(key).filename().string();
        if (const aiTexture* t = scene->GetEmbeddedTexture(file.C_Str()); t && t->mHeight == 0) {
          const auto* bytes = reinterpret_cast<const uint8_t*>(t->pcData);
          image.bytes.assign(bytes, bytes + t->mWidth);
        } else if (!key.empty() && key[0] != '*') {
          std::string rel = key;
          std::replace(rel.begin(), rel.end(), '\\', '/');
          for (const std::filesystem::path& candidate :
               {std::filesystem::path(path).parent_path() / rel, std::filesystem::path(path).parent_path() / std::filesystem::path(rel).filename()})
            if (auto read = read_file(candidate.string()); read && image.bytes.empty()) image.bytes.assign(read->begin(), read->end());
        }
        if (image.bytes.size() >= 8 && image.bytes[0] == 0x89 && image.bytes[1] == 'P') image.mime_type = "image/png";
        if (image.bytes.size() >= 3 && image.bytes[0] == 0xff && image.bytes[1] == 0xd8) image.mime_type = "image/jpeg";
        int index = -1;
        if (!image.mime_type.empty()) {
          look.images.push_back(std::move(image));
          index = int(look.images.size() - 1);
        }
        it = images.emplace(key, index).first;
      }
      mat.base_color_image = it->second;
    }
    look.materials.push_back(std::move(mat));
  }
  return {};
}

Result<std::vector<std::string>> list_assimp_clips(const std::string& path) {
  Assimp::Importer importer;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return Error{path + ": no such file"};
  if (Status st = survives_assimp(path, {}, lower_extension(path).substr(1)); !st) return Error{st.message()};
  const aiScene* scene = importer.ReadFile(path, kImportFlags);
  if (!scene) return Error{path + ": invalid " + lower_extension(path).substr(1) + " file: " + reason(importer)};
  std::vector<std::string> names;
  for (unsigned a = 0; a < scene->mNumAnimations; ++a) names.push_back(scene->mAnimations[a]->mName.C_Str());
  return names;
}

}  // namespace ossify
