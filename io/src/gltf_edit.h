// Internal to io/: writing a document read from a file by editing that file (GltfDocument::source),
// so that everything rigsolve does not hold passes through (the contract is WriteGlb's, in gltf.h).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "rigsolve/io/gltf.h"

namespace rigsolve::io_internal {

// Why `document` cannot be written by editing its source: a skin, mesh or primitive that is not the
// file's any more (other joints, another vertex count, built in memory, removed). Empty when it can.
std::string WhyNotEditable(const GltfDocument& document);

// The edited file as .glb bytes; `document.source` must be set and WhyNotEditable(document) empty.
// Fails like the new-file writer on data it cannot encode, naming the item.
Result<std::vector<uint8_t>> EditGlb(const GltfDocument& document, const GltfWriteOptions& options,
                                     GltfWriteSummary* summary);

// A .glb container around `json` and `bin` (each chunk padded to 4 bytes, spaces and zeros).
std::vector<uint8_t> GlbBytes(const std::string& json, const std::vector<uint8_t>& bin);

}  // namespace rigsolve::io_internal
