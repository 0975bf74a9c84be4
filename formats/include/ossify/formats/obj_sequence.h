// A folder of OBJ files, one per frame, as mesh-animation input and output.
#pragma once

#include <string>

#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/progress.h"
#include "ossify/formats/result.h"

namespace ossify {

// Reads every *.obj in `dir`, ordered by the last number in each file name, compared numerically
// (1.obj < 2.obj < 10.obj; horse-gallop-01.obj ...). A *-reference.obj (or reference.obj) is taken as
// the rest mesh; without one the rest pose is frame 0. Files are parsed on all cores.
// Errors name the file: an empty folder, a parse error, a vertex count or face list that differs
// from the first frame (with the first differing face).
Result<MeshAnimation> read_obj_sequence(const std::string& dir, const ProgressFn& progress = {});

// Writes frame k to `dir`/<prefix>-<k+1, 4 digits>.obj, and the rest mesh to <prefix>-reference.obj
// when `animation.rest_is_separate`. The folder is created if needed. Files are written to a
// temporary folder first and moved in only when all of them were written.
Status write_obj_sequence(const MeshAnimation& animation, const std::string& dir,
                          const std::string& prefix = "frame");

}  // namespace ossify
