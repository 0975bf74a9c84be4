#include <cstdio>

#include <ossify/formats/obj_mesh.h>

int main() {
  auto mesh = ossify::parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "inline.obj");
  if (!mesh || mesh->triangles.size() != 3) {
    std::fprintf(stderr, "outside project: ossify::io did not parse\n");
    return 1;
  }
  std::printf("outside project linked ossify: ok\n");
  return 0;
}
