// Point caches: PC2 (little-endian, 3ds Max / Blender) and MDD (big-endian, LightWave / Blender).
// Both hold positions only, so reading one needs a rest OBJ for the triangles.
#pragma once

#include <string>

#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/result.h"

namespace ossify {

// PC2: a 32-byte header ("POINTCACHE2\0", int32 version = 1, int32 numPoints, float startFrame,
// float sampleRate, int32 numSamples) then numSamples x numPoints x 3 float32. The file size must
// be exactly 32 + 12 * numPoints * numSamples. `rest_obj` gives the rest mesh and triangles, and must
// have numPoints vertices. The animation's fps is `fps` (PC2 stores no time base in seconds).
Result<MeshAnimation> read_pc2(const std::string& path, const std::string& rest_obj, float fps = 30.0f);
Status write_pc2(const MeshAnimation& animation, const std::string& path);

// MDD: big-endian int32 frames, int32 points, float32 times[frames], then frames x points x 3
// float32. Blender's exporter may add one extra leading block with the rest pose; it is accepted and
// becomes the rest mesh. The fps comes from the time stamps when they are evenly spaced.
Result<MeshAnimation> read_mdd(const std::string& path, const std::string& rest_obj, float fps = 30.0f);
Status write_mdd(const MeshAnimation& animation, const std::string& path);

}  // namespace ossify
