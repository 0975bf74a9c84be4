#include <cstdio>
#include <vector>

#include <ossify/encoder/rigid_record.h>
#include <ossify/formats/obj_mesh.h>
#include <ossify/runtime/skinning_job.h>

int main() {
  auto mesh = ossify::parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "inline.obj");
  if (!mesh || mesh->triangles.size() != 3) {
    std::fprintf(stderr, "outside project: ossify::io did not parse\n");
    return 1;
  }
  // The encoder: a lone triangle is its own best rigid fit.
  const double a[3][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  if (ossify::encoder::rigid_error(ossify::encoder::triangle_record(a, a)) > 1e-12) return 1;
  // The runtime: skin one vertex with the identity palette.
  std::vector<ossify::runtime::Matrix3x4> palette(1, {{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0}});
  std::vector<float> rest = {1, 2, 3}, w = {1, 0, 0, 0}, out(3);
  std::vector<uint16_t> b(4, 0);
  ossify::runtime::SkinningJob job{palette, rest, b, w, out};
  if (!job.Run() || out != rest) return 1;
  std::printf("outside project linked ossify::io, ossify::encoder and ossify::runtime: ok\n");
  return 0;
}
