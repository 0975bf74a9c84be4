// What the glTF bake and the glTF export share: loading a model and reading an accessor. Private
// to ossify_io.
#pragma once

#include <tiny_gltf.h>

#include <cstdint>
#include <string>
#include <vector>

#include "gltf_math.h"
#include "ossify/formats/result.h"

namespace ossify::detail {

// Loads a .gltf or .glb. With `images`, each image's encoded bytes (PNG, JPEG, ...) are kept by
// image index, undecoded, wherever they came from (a buffer view, a data URI or a file beside the
// model); an image whose file is missing keeps an empty entry. Without, images are skipped.
// Errors name `path`.
Result<tinygltf::Model> load_gltf_model(const std::string& path, std::vector<std::vector<uint8_t>>* images);

// Every component of accessor `index` as doubles (count × components, normalised integers
// mapped to [0, 1] or [−1, 1]), sparse substitutions applied, every read bounds-checked. Errors
// name `what`; NaN and Inf are refused. `comps_out`, when given, receives the component count.
Result<std::vector<double>> read_accessor(const tinygltf::Model& m, int index, const std::string& what,
                                          int* comps_out = nullptr);

// Each node's rest transform in world space (its local transform composed down from its root).
// Errors name `path` when the hierarchy is not a tree.
Result<std::vector<Mat4>> gltf_rest_world(const tinygltf::Model& m, const std::string& path);

}  // namespace ossify::detail
