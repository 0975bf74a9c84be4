// Global <-> local (parent-relative) bone transforms about the joints, shared by the encoder (which
// derives the local tracks), the rig file (which stores them) and the runtime (which composes them).
//
// With G_j = (R_j, t_j) the global rest -> pose transform of bone j and q_j its rest joint, the
// joint frame of j maps x -> G_j(q_j + x). The local transform of j is its joint frame relative to
// its parent's: rotation R_pᵀ R_j and translation R_pᵀ (G_j(q_j) − G_p(q_p)). When the joint stays
// attached (G_j(q_j) = G_p(q_j)) the translation is the constant bone offset q_j − q_p. A root is
// relative to the world origin with q_p = 0 and G_p = identity.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>

namespace ossify {

// Quaternions are (x, y, z, w). T is float or double.
template <class T>
struct QuatT {
  T x, y, z, w;
};

template <class T>
inline QuatT<T> quat_mul(const QuatT<T>& a, const QuatT<T>& b) {
  return {a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y, a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
          a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w, a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z};
}
template <class T>
inline QuatT<T> quat_conj(const QuatT<T>& q) { return {-q.x, -q.y, -q.z, q.w}; }

template <class T>
inline void quat_rotate(const QuatT<T>& q, const T v[3], T out[3]) {
  // v + 2 w (u × v) + 2 u × (u × v), u = (x, y, z)
  const T tx = 2 * (q.y * v[2] - q.z * v[1]), ty = 2 * (q.z * v[0] - q.x * v[2]), tz = 2 * (q.x * v[1] - q.y * v[0]);
  out[0] = v[0] + q.w * tx + (q.y * tz - q.z * ty);
  out[1] = v[1] + q.w * ty + (q.z * tx - q.x * tz);
  out[2] = v[2] + q.w * tz + (q.x * ty - q.y * tx);
}

// Arrays are J-long (one frame): rotations J x 4 (x, y, z, w), translations and joints J x 3.
// parents[j] < j (topological order).

// The local transform of bone j from the global transforms of j and of its parent. Reads only
// g_rot/g_trans of j and parents[j], so a caller may fill the parent's entry with a decoded value.
template <class T>
void global_to_local_bone(size_t j, std::span<const int32_t> parents, std::span<const T> joints, std::span<const T> g_rot,
                          std::span<const T> g_trans, std::span<T> l_rot, std::span<T> l_trans) {
  const QuatT<T> gj{g_rot[4 * j], g_rot[4 * j + 1], g_rot[4 * j + 2], g_rot[4 * j + 3]};
  T pj[3];  // G_j(q_j)
  quat_rotate(gj, &joints[3 * j], pj);
  for (int c = 0; c < 3; ++c) pj[c] += g_trans[3 * j + size_t(c)];
  QuatT<T> lq = gj;
  T d[3] = {pj[0], pj[1], pj[2]};
  if (parents[j] >= 0) {
    const size_t p = size_t(parents[j]);
    const QuatT<T> gp{g_rot[4 * p], g_rot[4 * p + 1], g_rot[4 * p + 2], g_rot[4 * p + 3]};
    T pp[3];
    quat_rotate(gp, &joints[3 * p], pp);
    for (int c = 0; c < 3; ++c) d[c] = pj[c] - (pp[c] + g_trans[3 * p + size_t(c)]);
    const QuatT<T> inv = quat_conj(gp);
    lq = quat_mul(inv, gj);
    T r[3];
    quat_rotate(inv, d, r);
    for (int c = 0; c < 3; ++c) d[c] = r[c];
  }
  l_rot[4 * j] = lq.x, l_rot[4 * j + 1] = lq.y, l_rot[4 * j + 2] = lq.z, l_rot[4 * j + 3] = lq.w;
  for (int c = 0; c < 3; ++c) l_trans[3 * j + size_t(c)] = d[c];
}

// Writes the local transforms of every bone.
template <class T>
void global_to_local(std::span<const int32_t> parents, std::span<const T> joints, std::span<const T> g_rot,
                     std::span<const T> g_trans, std::span<T> l_rot, std::span<T> l_trans) {
  for (size_t j = 0; j < parents.size(); ++j) global_to_local_bone(j, parents, joints, g_rot, g_trans, l_rot, l_trans);
}

// The global transform of bone j from its local transform and its parent's global transform
// (already in g_rot/g_trans). The rig file's writer and loader both go through this one function,
// so the writer can predict the loader's result bit for bit.
template <class T>
void local_to_global_bone(size_t j, std::span<const int32_t> parents, std::span<const T> joints, std::span<const T> l_rot,
                          std::span<const T> l_trans, std::span<T> g_rot, std::span<T> g_trans) {
  const QuatT<T> lq{l_rot[4 * j], l_rot[4 * j + 1], l_rot[4 * j + 2], l_rot[4 * j + 3]};
  QuatT<T> gq = lq;
  T pj[3] = {l_trans[3 * j], l_trans[3 * j + 1], l_trans[3 * j + 2]};  // G_j(q_j)
  if (parents[j] >= 0) {
    const size_t p = size_t(parents[j]);
    const QuatT<T> gp{g_rot[4 * p], g_rot[4 * p + 1], g_rot[4 * p + 2], g_rot[4 * p + 3]};
    gq = quat_mul(gp, lq);
    T r[3], pp[3];
    quat_rotate(gp, &l_trans[3 * j], r);
    quat_rotate(gp, &joints[3 * p], pp);
    for (int c = 0; c < 3; ++c) pj[c] = r[c] + pp[c] + g_trans[3 * p + size_t(c)];
  }
  // t_j = G_j(q_j) − R_j q_j
  T rq[3];
  quat_rotate(gq, &joints[3 * j], rq);
  g_rot[4 * j] = gq.x, g_rot[4 * j + 1] = gq.y, g_rot[4 * j + 2] = gq.z, g_rot[4 * j + 3] = gq.w;
  for (int c = 0; c < 3; ++c) g_trans[3 * j + size_t(c)] = pj[c] - rq[c];
}

// The inverse of global_to_local: composes parent-relative transforms down the hierarchy.
template <class T>
void local_to_global(std::span<const int32_t> parents, std::span<const T> joints, std::span<const T> l_rot,
                     std::span<const T> l_trans, std::span<T> g_rot, std::span<T> g_trans) {
  for (size_t j = 0; j < parents.size(); ++j) local_to_global_bone(j, parents, joints, l_rot, l_trans, g_rot, g_trans);
}

}  // namespace ossify
