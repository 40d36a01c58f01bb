// Internal: the parsed file behind a GltfDocument (GltfDocument::source), which WriteGlb edits.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <vector>

#include "rigsolve/io/gltf.h"

namespace rigsolve {

struct GltfSource {
  nlohmann::json json;                            // the file's glTF JSON, as parsed
  std::vector<std::vector<uint8_t>> buffers;      // every buffer's bytes (the GLB chunk, .bin files, data URIs)
  std::vector<std::vector<uint8_t>> image_bytes;  // per image: its encoded bytes when given by a URI, else empty
  GltfDocument as_read;                           // the document as the reader returned it (source unset)
};

}  // namespace rigsolve
