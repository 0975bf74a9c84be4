// Shader compilation and GL error checks shared by the skinner and the renderer (private).
#pragma once

#include <initializer_list>
#include <utility>

#include "gl_api.h"
#include "ossify/formats/result.h"

namespace ossify::runtime::detail {

// Status of the GL error flag after `what`, cleared.
Status gl_status(const GlApi& gl, const char* what);

// Compiles one stage; the error names shaders/<name> and carries the driver's log.
Result<GLuint> compile(const GlApi& gl, GLenum stage, const char* source, const char* name);

// Links `stages` (stage, {source, name}) into a program; `capture` names a transform-feedback
// varying (or is null).
Result<GLuint> link(const GlApi& gl, std::initializer_list<std::pair<GLenum, std::pair<const char*, const char*>>> stages,
                    const char* capture);

}  // namespace ossify::runtime::detail
