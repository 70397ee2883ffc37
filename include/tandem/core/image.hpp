#pragma once
// An RGB camera image, independent of where it came from (simulator, robot camera, the wire).

#include <cstdint>
#include <vector>

namespace tandem {

/// An 8-bit RGB image, rows top to bottom.
struct Image {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> pixels;  ///< width * height * 3
};

}  // namespace tandem
