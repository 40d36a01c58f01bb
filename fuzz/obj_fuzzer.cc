// libFuzzer target: the OBJ reader (io/obj.h) on arbitrary text. A mesh that reads is written back
// with ObjPrecision::kExact and read again, which must give the same positions bit for bit and the same
// triangles; every failure must carry a "NAME:LINE: " message. Any crash, leak, hang or sanitizer
// report is a bug.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "rigsolve/io/obj.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace rigsolve;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  ObjReadOptions options;
  options.max_vertices = 1 << 20;
  options.max_triangles = 1 << 20;
  Result<ObjMesh> mesh = ReadObjFromString(text, "fuzz", options);
  if (!mesh.ok()) {
    if (mesh.status().message().rfind("fuzz", 0) != 0) __builtin_trap();  // names the input
    return 0;
  }
  if (mesh->indices.size() % 3 != 0) __builtin_trap();
  for (uint32_t i : mesh->indices) {
    if (i >= mesh->positions.rows()) __builtin_trap();
  }
  ObjWriteOptions write;
  write.precision = ObjPrecision::kExact;
  Result<std::string> again = WriteObjToString({mesh->positions}, {mesh->indices}, write);
  if (!again.ok()) __builtin_trap();  // what the reader returns is always writable
  Result<ObjMesh> back = ReadObjFromString(*again, "fuzz-roundtrip", options);
  if (!back.ok() || back->positions != mesh->positions || back->indices != mesh->indices) __builtin_trap();
  return 0;
}
