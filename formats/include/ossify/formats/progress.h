// Progress reporting for long operations.
#pragma once

#include <functional>
#include <string_view>

namespace ossify {

// Called with the stage name and the fraction done in [0, 1]. Return false to ask the operation to
// stop early; it then returns an Error saying it was cancelled. May be empty.
using ProgressFn = std::function<bool(std::string_view stage, double fraction)>;

}  // namespace ossify
