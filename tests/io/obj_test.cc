// OBJ reader and writer, frame patterns, mesh sequences and GatherSkinnedMeshes: one case per failure
// that io/obj.h and io/mesh_sequence.h list (table-driven, code and message fragment), round trips at
// the documented precision, and the shared CesiumMan sample where present.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <random>

#include "rigsolve/io/gltf.h"
#include "rigsolve/io/mesh_sequence.h"
#include "rigsolve/io/obj.h"
#include "rigsolve/io/sample_character.h"

namespace rigsolve {
namespace {

namespace fs = std::filesystem;

// A fresh, empty folder for one test (tests run as separate processes, in parallel).
fs::path TestFolder() {
  const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const fs::path dir = fs::temp_directory_path() / ("rigsolve_obj_test_" + std::string(info->test_suite_name()) + "_" +
                                                    info->name() + "_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

void WriteText(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

std::string ReadText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// Files under `dir` whose name holds ".tmp" (the atomic writer's temporaries).
std::vector<std::string> Leftovers(const fs::path& dir) {
  std::vector<std::string> found;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.path().filename().string().find(".tmp") != std::string::npos) found.push_back(e.path().string());
  }
  return found;
}

Points3d Rows(std::initializer_list<std::array<double, 3>> rows) {
  Points3d p(static_cast<Eigen::Index>(rows.size()), 3);
  Eigen::Index i = 0;
  for (const auto& r : rows) p.row(i++) << r[0], r[1], r[2];
  return p;
}

ObjWriteOptions Exact() {
  ObjWriteOptions options;
  options.precision = ObjPrecision::kExact;
  return options;
}

#define EXPECT_STATUS(status, expected_code, fragment)                                         \
  do {                                                                                         \
    const ::rigsolve::Status s_ = (status);  /* a copy: `status` may live in a temporary */     \
    EXPECT_EQ(s_.code(), expected_code) << s_.ToString();                                      \
    EXPECT_NE(s_.message().find(fragment), std::string::npos) << "message: " << s_.message();  \
  } while (0)

// ---------------------------------------------------------------------------------------------------
// Reading.

TEST(ObjReaderResult, EveryAcceptedForm) {
  const std::string text =
      "\xEF\xBB\xBF# exported by a test\r\n"
      "mtllib scene.mtl\r\n"
      "o body\n"
      "g group\ts 1\n"
      "\n"
      "   \t\n"
      "v 0 0 0\n"
      "v 1.5 -2e-3 +3 1.0\n"            // x y z w
      "v\t.5 1E2 -0 0.1 0.2 0.3\r\n"  // x y z r g b
      "v 1 1 1   # trailing comment\n"
      "vt 0.5 0.5\nvn 0 0 1\nvp 0.1\n"
      "usemtl skin\n"
      "f 1 2 3\n"
      "f 1/1 2/1 3/1\n"
      "f 1//1 2//1 3//1\n"
      "f 1/1/1 2/1/1 3/1/1\n"
      "f -4 -3 -2\n"         // relative: vertices 1 2 3
      "f 1 2 3 4\n"          // quad: fan (1 2 3) (1 3 4)
      "f 6 1 2\n"            // forward reference to a vertex defined below
      "l 1 2\np 1\ns off\n"
      "cstype bspline\ndeg 3\ncurv 0 1 1 2\nparm u 0 1\nend\n"
      "v 2 2 2\n"
      "v 3 3 3";  // no final newline
  Result<ObjMesh> mesh = ReadObjFromString(text, "forms.obj");
  ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
  const Points3d expected = Rows({{0, 0, 0}, {1.5, -2e-3, 3}, {0.5, 100, -0.0}, {1, 1, 1}, {2, 2, 2}, {3, 3, 3}});
  EXPECT_EQ(mesh->positions, expected);
  EXPECT_TRUE(std::signbit(mesh->positions(2, 2)));
  const std::vector<uint32_t> indices = {0, 1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2, 0, 2, 3, 5, 0, 1};
  EXPECT_EQ(mesh->indices, indices);
}

TEST(ObjReaderResult, PolygonFanAndPointSet) {
  Result<ObjMesh> hexagon = ReadObjFromString("v 0 0 0\nv 1 0 0\nv 2 1 0\nv 1 2 0\nv 0 2 0\nv -1 1 0\nf 1 2 3 4 5 6\n");
  ASSERT_TRUE(hexagon.ok()) << hexagon.status().ToString();
  EXPECT_EQ(hexagon->indices, (std::vector<uint32_t>{0, 1, 2, 0, 2, 3, 0, 3, 4, 0, 4, 5}));
  Result<ObjMesh> points = ReadObjFromString("v 0 0 0\nv 1 0 0\n");
  ASSERT_TRUE(points.ok()) << points.status().ToString();
  EXPECT_EQ(points->positions.rows(), 2);
  EXPECT_TRUE(points->indices.empty());
}

struct BadObj {
  const char* name;
  std::string text;
  StatusCode code;
  std::string message_part;
};

std::vector<BadObj> BadObjs() {
  const std::string tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
  return {
      {"v_two_numbers", "v 1 2\n", StatusCode::kDataLoss, "t.obj:1: vertex 1: 'v' with 2 numbers"},
      {"v_five_numbers", tri + "v 1 2 3 4 5\n", StatusCode::kDataLoss, "t.obj:4: vertex 4: 'v' with 5 numbers"},
      {"v_seven_numbers", "v 1 2 3 4 5 6 7\n", StatusCode::kDataLoss, "'v' with 7 numbers"},
      {"v_no_numbers", "v\n", StatusCode::kDataLoss, "'v' with 0 numbers"},
      {"v_word", "v 1 2 x\n", StatusCode::kDataLoss, "t.obj:1: vertex 1: 'x' is not a number"},
      {"v_two_points", "v 1.2.3 0 0\n", StatusCode::kDataLoss, "'1.2.3' is not a number"},
      {"v_bare_exponent", "v 1e 0 0\n", StatusCode::kDataLoss, "'1e' is not a number"},
      {"v_hex", "v 0x10 0 0\n", StatusCode::kDataLoss, "'0x10' is not a number"},
      {"v_two_signs", "v +-1 0 0\n", StatusCode::kDataLoss, "'+-1' is not a number"},
      {"v_comma_decimal", "v 1,5 0 0\n", StatusCode::kDataLoss, "'1,5' is not a number"},
      {"v_bad_colour", "v 0 0 0 1 red 0\n", StatusCode::kDataLoss, "'red' is not a number"},
      {"v_nan", "v nan 0 0\n", StatusCode::kInvalidArgument, "t.obj:1: vertex 1: coordinate 'nan' is NaN or Inf"},
      {"v_inf", tri + "v 0 -inf 0\n", StatusCode::kInvalidArgument, "t.obj:4: vertex 4: coordinate '-inf' is NaN or Inf"},
      {"v_overflow", "v 0 0 1e999\n", StatusCode::kInvalidArgument, "'1e999' is outside the range of a double"},
      {"f_index_zero", tri + "f 1 2 0\n", StatusCode::kInvalidArgument, "t.obj:4: face corner 3 '0': index 0 (OBJ indices start at 1)"},
      {"f_past_end", tri + "f 1 2 4\n", StatusCode::kOutOfRange, "t.obj:4: face corner 3 '4': index 4 is past the 3 vertices"},
      {"f_huge", tri + "f 1 2 99999999999999999999\n", StatusCode::kOutOfRange, "vertex index is out of range"},
      {"f_relative_before_first", tri + "f -1 -2 -4\n", StatusCode::kOutOfRange, "relative index -4 reaches before the first vertex (3"},
      {"f_relative_before_defined", "v 0 0 0\nf -1 -2 -3\nv 1 0 0\nv 0 1 0\n", StatusCode::kOutOfRange,
       "t.obj:2: face corner 2 '-2': relative index -2 reaches before the first vertex (1 defined above"},
      {"f_two_corners", tri + "f 1 2\n", StatusCode::kInvalidArgument, "t.obj:4: face with 2 corners (a face needs at least 3)"},
      {"f_no_corners", tri + "f\n", StatusCode::kInvalidArgument, "face with 0 corners"},
      {"f_four_parts", tri + "f 1/1/1/1 2 3\n", StatusCode::kDataLoss, "face corner 1 '1/1/1/1' is not i, i/t, i//n or i/t/n"},
      {"f_trailing_slash", tri + "f 1/ 2 3\n", StatusCode::kDataLoss, "'1/' is not i, i/t, i//n or i/t/n"},
      {"f_empty_normal", tri + "f 1/1/ 2 3\n", StatusCode::kDataLoss, "'1/1/' is not i, i/t"},
      {"f_no_vertex", tri + "f /1 2 3\n", StatusCode::kDataLoss, "'/1' is not i, i/t"},
      {"f_word", tri + "f a 2 3\n", StatusCode::kDataLoss, "face corner 1 'a': vertex index is not an integer"},
      {"f_float", tri + "f 1.0 2 3\n", StatusCode::kDataLoss, "'1.0': vertex index is not an integer"},
      {"f_bad_texture", tri + "f 1/x 2 3\n", StatusCode::kDataLoss, "texture index is not an integer"},
      {"f_bad_normal", tri + "f 1//y 2 3\n", StatusCode::kDataLoss, "normal index is not an integer"},
      {"unknown_statement", tri + "vx 1 2 3\n", StatusCode::kDataLoss, "t.obj:4: unknown statement 'vx' (not OBJ)"},
      {"upper_case_v", "V 1 2 3\n", StatusCode::kDataLoss, "unknown statement 'V'"},
      {"binary", std::string("glTF\x02\x00\x00\x00\xff\x01", 10), StatusCode::kDataLoss, "t.obj:1: unknown statement 'glTF\\x02\\x00"},
      {"long_token_cut", "abcdefghijklmnopqrstuvwxyz0123456789 1\n", StatusCode::kDataLoss, "'abcdefghijklmnopqrstuvwx...'"},
      {"empty", "", StatusCode::kInvalidArgument, "t.obj: no vertices"},
      {"only_comments", "# nothing\n\n   # here\r\n", StatusCode::kInvalidArgument, "t.obj: no vertices"},
      {"faces_without_vertices", "f 1 2 3\n", StatusCode::kOutOfRange, "t.obj:1: face corner 1 '1': index 1 is past the 0 vertices"},
      {"crlf_line_numbers", "v 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nf 1 2 9\r\n", StatusCode::kOutOfRange, "t.obj:4: face corner 3 '9'"},
      {"lone_cr_is_not_a_line_end", "v 0 0 0\rv 1 0 0\n", StatusCode::kDataLoss, "t.obj:1: vertex 1: 'v' is not a number"},
  };
}

TEST(ObjReaderValidity, EveryListedFailure) {
  for (const BadObj& c : BadObjs()) {
    SCOPED_TRACE(c.name);
    Result<ObjMesh> mesh = ReadObjFromString(c.text, "t.obj");
    ASSERT_FALSE(mesh.ok());
    EXPECT_STATUS(mesh.status(), c.code, c.message_part);
    if (std::getenv("RIGSOLVE_PRINT_MESSAGES")) std::cerr << c.name << ": " << mesh.status().ToString() << "\n";
  }
}

TEST(ObjReaderValidity, LimitsBeforeAllocation) {
  ObjReadOptions options;
  options.max_vertices = 2;
  EXPECT_STATUS(ReadObjFromString("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "t.obj", options).status(), StatusCode::kInvalidArgument,
                "t.obj:3: more than 2 vertices, the reader's limit");
  options = {};
  options.max_triangles = 3;
  EXPECT_STATUS(ReadObjFromString("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 3 1 2\n", "t.obj", options).status(),
                StatusCode::kInvalidArgument, "t.obj:5: more than 3 triangles");
  // The limit is checked in the first pass, so it wins over a syntax error further up.
  options = {};
  options.max_vertices = 1;
  EXPECT_STATUS(ReadObjFromString("v x\nv 0 0 0\n", "t.obj", options).status(), StatusCode::kInvalidArgument,
                "t.obj:2: more than 1 vertices");
  options = {};
  options.max_vertices = -1;
  EXPECT_STATUS(ReadObjFromString("v 0 0 0\n", "t.obj", options).status(), StatusCode::kInvalidArgument, "limits");
  options = {};
  options.max_triangles = int64_t{1} << 40;
  EXPECT_STATUS(ReadObjFromString("v 0 0 0\n", "t.obj", options).status(), StatusCode::kInvalidArgument, "limits");
  // A million-corner polygon within the limit reads (fan of 999998 triangles).
  std::string big = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf";
  for (int i = 0; i < 1000000; ++i) big += i % 2 ? " 2" : " 3";
  Result<ObjMesh> fan = ReadObjFromString(big);
  ASSERT_TRUE(fan.ok()) << fan.status().ToString();
  EXPECT_EQ(fan->indices.size(), size_t{999998} * 3);
}

// Random bytes and random mutations of a valid file: a Status every time (the fuzzer's job, in small).
TEST(ObjReaderValidity, GarbageNeverCrashes) {
  std::mt19937 rng(20240611);
  const std::string valid = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1\nf -1 -2 -3\n";
  int ok = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    std::string text = valid;
    if (trial % 3 == 0) {
      text.resize(rng() % 200);
      for (char& c : text) c = static_cast<char>(rng() % 256);
    } else {
      for (int k = 0; k < 1 + trial % 5; ++k) text[rng() % text.size()] = "0123456789 -+/.\nvfe#\r\t\x00"[rng() % 23];
    }
    Result<ObjMesh> mesh = ReadObjFromString(text, "g.obj");
    if (mesh.ok()) {
      ++ok;
      for (uint32_t i : mesh->indices) ASSERT_LT(i, mesh->positions.rows());
      ASSERT_EQ(mesh->indices.size() % 3, 0u);
      ASSERT_TRUE(mesh->positions.allFinite());
    } else {
      ASSERT_EQ(mesh.status().message().rfind("g.obj", 0), 0u) << mesh.status().message();
    }
  }
  EXPECT_GT(ok, 0);
}

TEST(ObjReaderValidity, FileErrors) {
  const fs::path dir = TestFolder();
  EXPECT_STATUS(ReadObj((dir / "missing.obj").string()).status(), StatusCode::kIoError, (dir / "missing.obj").string() + ": no such file");
  EXPECT_STATUS(ReadObj(dir.string()).status(), StatusCode::kIoError, dir.string() + ": not a regular file");
  EXPECT_STATUS(ReadObj("/dev/zero").status(), StatusCode::kIoError, "/dev/zero: not a regular file");
  const fs::path locked = dir / "locked.obj";
  WriteText(locked, "v 0 0 0\n");
  fs::permissions(locked, fs::perms::none);
  if (std::ifstream(locked).good()) {
    std::cerr << "skipping the unreadable-file case: permissions do not bind this user (root?)\n";
  } else {
    EXPECT_STATUS(ReadObj(locked.string()).status(), StatusCode::kIoError, locked.string() + ": cannot open for reading");
  }
  const fs::path bad = dir / "bad.obj";
  WriteText(bad, "v 0 0 0\nv 0 0\n");
  EXPECT_STATUS(ReadObj(bad.string()).status(), StatusCode::kDataLoss, bad.string() + ":2: vertex 2");
  fs::remove_all(dir);
}

// ---------------------------------------------------------------------------------------------------
// Writing.

TEST(ObjWriterResult, TextFormat) {
  ObjWriteOptions options;
  options.comment = "rigsolve pose\nsecond line";
  Result<std::string> text = WriteObjToString({Rows({{0.1, -2.5, 1e-7}, {1, 2, 3}, {0, 0, 0}}), Rows({{4, 5, 6}, {7, 8, 9}, {1, 1, 1}})},
                                              {{0, 1, 2}, {2, 1, 0}}, options);
  ASSERT_TRUE(text.ok()) << text.status().ToString();
  EXPECT_EQ(*text,
            "# rigsolve pose\n# second line\n"
            "v 0.1 -2.5 1e-07\nv 1 2 3\nv 0 0 0\nv 4 5 6\nv 7 8 9\nv 1 1 1\n"
            "f 1 2 3\nf 6 5 4\n");
  // Empty indices: no faces. %.9g exactly as printf writes it.
  const double x = 0.1 + 0.2;
  Result<std::string> points = WriteObjToString({Rows({{x, -x, 1.0 / 3}})}, {{}});
  ASSERT_TRUE(points.ok());
  char expected[128];
  std::snprintf(expected, sizeof(expected), "v %.9g %.9g %.9g\n", x, -x, 1.0 / 3);
  EXPECT_EQ(*points, expected);
  options = {};
  options.precision = ObjPrecision::kExact;
  Result<std::string> exact = WriteObjToString({Rows({{x, 0.1, 1e21}})}, {{}}, options);
  ASSERT_TRUE(exact.ok());
  EXPECT_EQ(*exact, "v 0.30000000000000004 0.1 1e+21\n");
}

TEST(ObjWriterResult, RoundTripAtDocumentedPrecision) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> unit(-1, 1), exponent(-40, 40);
  Points3d doubles(2000, 3), floats(2000, 3);
  for (Eigen::Index v = 0; v < doubles.rows(); ++v) {
    for (int k = 0; k < 3; ++k) {
      doubles(v, k) = unit(rng) * std::pow(10.0, exponent(rng));
      floats(v, k) = static_cast<float>(unit(rng) * std::pow(10.0, exponent(rng) * 0.9));  // within float range
    }
  }
  // Edge values: signed zero, the smallest denormal, the largest double, float extremes.
  doubles.row(0) << -0.0, std::numeric_limits<double>::denorm_min(), std::numeric_limits<double>::max();
  doubles.row(1) << std::numeric_limits<double>::min(), -std::numeric_limits<double>::max(), 1.0 / 3;
  floats.row(0) << std::numeric_limits<float>::max(), std::numeric_limits<float>::denorm_min(), -0.0f;
  std::vector<uint32_t> indices;
  for (uint32_t i = 0; i + 2 < 2000; i += 3) indices.insert(indices.end(), {i, i + 2, i + 1});
  const fs::path dir = TestFolder();
  const std::string path = (dir / "rt.obj").string();

  // kExact: every double bit for bit.
  ASSERT_TRUE(WriteObj(path, doubles, indices, Exact()).ok());
  Result<ObjMesh> back = ReadObj(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->indices, indices);
  for (Eigen::Index v = 0; v < doubles.rows(); ++v) {
    for (int k = 0; k < 3; ++k) {
      ASSERT_EQ(std::memcmp(&back->positions(v, k), &doubles(v, k), sizeof(double)), 0) << v << " " << k;
    }
  }
  // kFloat (default): float values exactly once rounded to float, any double to a relative 5e-9.
  ASSERT_TRUE(WriteObj(path, floats, indices).ok());
  back = ReadObj(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->positions.cast<float>(), floats.cast<float>());
  ASSERT_TRUE(WriteObj(path, doubles, indices).ok());
  back = ReadObj(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  for (Eigen::Index v = 0; v < doubles.rows(); ++v) {
    for (int k = 0; k < 3; ++k) {
      const double x = doubles(v, k);
      if (std::abs(x) < std::numeric_limits<double>::min()) continue;  // denormals carry fewer digits
      ASSERT_LE(std::abs(back->positions(v, k) - x), 5e-9 * std::abs(x)) << v << " " << k;
    }
  }
  EXPECT_TRUE(Leftovers(dir).empty());
  fs::remove_all(dir);
}

TEST(ObjWriterResult, PartsConcatenateWithOffsets) {
  const std::vector<Points3d> parts = {Rows({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}), Rows({{5, 5, 5}}),
                                       Rows({{2, 0, 0}, {3, 0, 0}, {2, 1, 0}, {3, 1, 0}})};
  const std::vector<std::vector<uint32_t>> indices = {{0, 1, 2}, {}, {0, 1, 2, 1, 3, 2}};
  const fs::path dir = TestFolder();
  const std::string path = (dir / "parts.obj").string();
  ASSERT_TRUE(WriteObj(path, parts, indices).ok());
  Result<ObjMesh> back = ReadObj(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ASSERT_EQ(back->positions.rows(), 8);
  EXPECT_EQ(back->positions.row(3), Eigen::RowVector3d(5, 5, 5));
  EXPECT_EQ(back->indices, (std::vector<uint32_t>{0, 1, 2, 4, 5, 6, 5, 7, 6}));
  // Replacing an existing file.
  ASSERT_TRUE(WriteObj(path, parts[1], std::span<const uint32_t>()).ok());
  EXPECT_EQ(ReadText(path), "v 5 5 5\n");
  EXPECT_TRUE(Leftovers(dir).empty());
  fs::remove_all(dir);
}

TEST(ObjWriterValidity, EveryListedFailure) {
  const fs::path dir = TestFolder();
  const std::string path = (dir / "never.obj").string();
  const Points3d tri = Rows({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}});
  Points3d nan = tri;
  nan(1, 2) = std::numeric_limits<double>::quiet_NaN();
  Points3d inf = tri;
  inf(2, 0) = -std::numeric_limits<double>::infinity();
  struct Case {
    const char* name;
    std::vector<Points3d> parts;
    std::vector<std::vector<uint32_t>> indices;
    StatusCode code;
    std::string message_part;
  };
  const std::vector<Case> cases = {
      {"nan", {nan}, {{0, 1, 2}}, StatusCode::kInvalidArgument, path + ": mesh vertex 1: position is NaN or Inf"},
      {"inf_second_part", {tri, inf}, {{}, {}}, StatusCode::kInvalidArgument, "part 1 vertex 2: position is NaN or Inf"},
      {"index_past_end", {tri}, {{0, 1, 3}}, StatusCode::kOutOfRange, "mesh: index 3 (corner 2) is past the 3 vertices"},
      {"not_multiple_of_3", {tri, tri}, {{0, 1, 2}, {0, 1}}, StatusCode::kInvalidArgument, "part 1: 2 indices is not a multiple of 3"},
      {"count_mismatch", {tri, tri}, {{0, 1, 2}}, StatusCode::kInvalidArgument, path + ": 2 position arrays but 1 index lists"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    EXPECT_STATUS(WriteObj(path, c.parts, c.indices), c.code, c.message_part);
    EXPECT_FALSE(fs::exists(path));
  }
  EXPECT_STATUS(WriteObj((dir / "no_such_folder" / "x.obj").string(), tri, std::vector<uint32_t>{0, 1, 2}), StatusCode::kIoError,
                (dir / "no_such_folder" / "x.obj").string());
  EXPECT_FALSE(fs::exists(dir / "no_such_folder"));
  // The final rename fails onto a folder: the temporary must go.
  fs::create_directories(dir / "folder.obj");
  EXPECT_STATUS(WriteObj((dir / "folder.obj").string(), tri, std::vector<uint32_t>{0, 1, 2}), StatusCode::kIoError,
                "cannot replace '" + (dir / "folder.obj").string() + "'");
  EXPECT_STATUS(WriteObj("", tri, std::vector<uint32_t>{}), StatusCode::kInvalidArgument, "does not name a file");
  EXPECT_TRUE(Leftovers(dir).empty()) << Leftovers(dir).front();
  fs::remove_all(dir);
}

// ---------------------------------------------------------------------------------------------------
// Frame patterns and sequences.

TEST(MeshSequenceResult, NaturalOrder) {
  std::vector<std::string> names = {"frame10.obj", "frame2.obj", "frame1.obj", "frame02.obj", "frame.obj", "a9b10", "a9b9",
                                    "a10b1", "Frame3.obj", "frame1a.obj", "frame0.obj", "frame00.obj", "x99999999999999999999999",
                                    "x100000000000000000000000", "", "9", "10", "009.obj", "9.obj", "a01b2", "a1b02", "a01c"};
  std::sort(names.begin(), names.end(), [](const std::string& a, const std::string& b) { return NaturalLess(a, b); });
  const std::vector<std::string> expected = {"", "9", "9.obj", "009.obj", "10", "Frame3.obj", "a1b02", "a01b2", "a01c", "a9b9", "a9b10", "a10b1",
                                             "frame.obj", "frame0.obj", "frame00.obj", "frame1.obj", "frame1a.obj",
                                             "frame2.obj", "frame02.obj", "frame10.obj", "x99999999999999999999999",
                                             "x100000000000000000000000"};
  EXPECT_EQ(names, expected);
  // A strict weak order (here total): irreflexive, asymmetric, transitive, and exactly one of <, >, == holds.
  for (const std::string& a : names) {
    EXPECT_FALSE(NaturalLess(a, a)) << a;
    for (const std::string& b : names) {
      if (a != b) {
        EXPECT_NE(NaturalLess(a, b), NaturalLess(b, a)) << a << " " << b;
      }
      for (const std::string& c : names) {
        if (NaturalLess(a, b) && NaturalLess(b, c)) {
          EXPECT_TRUE(NaturalLess(a, c)) << a << " " << b << " " << c;
        }
      }
    }
  }
}

TEST(MeshSequenceResult, ExpandFramePattern) {
  const fs::path dir = TestFolder();
  for (const char* name : {"frame1.obj", "frame2.obj", "frame10.obj", "frame_a.txt", ".frame3.obj", "other.obj"}) {
    WriteText(dir / name, "v 0 0 0\n");
  }
  fs::create_directories(dir / "frame4.obj");  // a folder: never a frame
  const std::string d = dir.string() + "/";
  auto expand = [](const std::string& p) {
    Result<std::vector<std::string>> r = ExpandFramePattern(p);
    EXPECT_TRUE(r.ok()) << r.status().ToString();
    return r.ok() ? *r : std::vector<std::string>{};
  };
  EXPECT_EQ(expand(d + "frame*.obj"), (std::vector<std::string>{d + "frame1.obj", d + "frame2.obj", d + "frame10.obj"}));
  EXPECT_EQ(expand(d + "frame?.obj"), (std::vector<std::string>{d + "frame1.obj", d + "frame2.obj"}));
  EXPECT_EQ(expand(d + "frame[13]*"), (std::vector<std::string>{d + "frame1.obj", d + "frame10.obj"}));
  EXPECT_EQ(expand(d + ".frame*"), (std::vector<std::string>{d + ".frame3.obj"}));
  EXPECT_EQ(expand(d + "other.obj"), (std::vector<std::string>{d + "other.obj"}));
  // A folder with brackets is taken literally.
  fs::create_directories(dir / "take [2]");
  WriteText(dir / "take [2]" / "f_01.obj", "v 0 0 0\n");
  EXPECT_EQ(expand(d + "take [2]/f_*.obj"), (std::vector<std::string>{d + "take [2]/f_01.obj"}));
  // Relative to the working folder.
  const fs::path cwd = fs::current_path();
  fs::current_path(dir);
  EXPECT_EQ(expand("frame?.obj"), (std::vector<std::string>{"frame1.obj", "frame2.obj"}));
  fs::current_path(cwd);

  EXPECT_STATUS(ExpandFramePattern(d + "nothing*.obj").status(), StatusCode::kNotFound, "no file matches '" + d + "nothing*.obj'");
  EXPECT_STATUS(ExpandFramePattern(d + "frame4.obj").status(), StatusCode::kNotFound, "not a file");
  EXPECT_STATUS(ExpandFramePattern(d + "missing.obj").status(), StatusCode::kNotFound, "no file matches '" + d + "missing.obj'");
  EXPECT_STATUS(ExpandFramePattern(d + "no_folder/*.obj").status(), StatusCode::kNotFound, "no folder '" + d + "no_folder/'");
  EXPECT_STATUS(ExpandFramePattern(d + "*/frame1.obj").status(), StatusCode::kNotFound, "wildcards are matched in the file name only");
  EXPECT_STATUS(ExpandFramePattern("").status(), StatusCode::kInvalidArgument, "empty");
  EXPECT_STATUS(ExpandFramePattern(d).status(), StatusCode::kInvalidArgument, "names a folder");
  fs::remove_all(dir);
}

TEST(MeshSequenceResult, ReadsFramesInNaturalOrder) {
  const fs::path dir = TestFolder();
  const Points3d base = Rows({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}});
  const std::vector<uint32_t> quad = {0, 1, 2, 1, 3, 2};
  for (int f : {0, 1, 2, 10}) {
    Points3d p = base;
    p.col(2).setConstant(f);
    ASSERT_TRUE(WriteObj((dir / ("f" + std::to_string(f) + ".obj")).string(), p, f == 0 ? std::span<const uint32_t>(quad)
                                                                                          : std::span<const uint32_t>()).ok());
  }
  Result<MeshSequence> seq = ReadMeshSequence(dir.string() + "/f*.obj", 4);
  ASSERT_TRUE(seq.ok()) << seq.status().ToString();
  ASSERT_EQ(seq->frames.size(), 4u);
  EXPECT_EQ(seq->files.back(), dir.string() + "/f10.obj");
  EXPECT_EQ(seq->frames[3](0, 2), 10);
  EXPECT_EQ(seq->frames[2](3, 2), 2);
  EXPECT_EQ(seq->indices, quad);  // the first frame's
  fs::remove_all(dir);
}

TEST(MeshSequenceValidity, EveryListedFailure) {
  const fs::path dir = TestFolder();
  const std::string d = dir.string() + "/";
  ASSERT_TRUE(WriteObj(d + "a1.obj", Rows({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}), std::vector<uint32_t>{0, 1, 2}).ok());
  ASSERT_TRUE(WriteObj(d + "a2.obj", Rows({{0, 0, 0}, {1, 0, 0}}), std::vector<uint32_t>{}).ok());
  EXPECT_STATUS(ReadMeshSequence(d + "a*.obj").status(), StatusCode::kInvalidArgument,
                d + "a2.obj: 2 vertices, but the first frame " + d + "a1.obj has 3");
  EXPECT_STATUS(ReadMeshSequence(d + "a*.obj", 5).status(), StatusCode::kInvalidArgument, d + "a1.obj: 3 vertices, but the model has 5");
  EXPECT_STATUS(ReadMeshSequence(d + "b*.obj").status(), StatusCode::kNotFound, "no file matches '" + d + "b*.obj'");
  WriteText(d + "c1.obj", "v 0 0 0\n");
  WriteText(d + "c2.obj", "v 0 0 0\nf 1 1 2\n");
  EXPECT_STATUS(ReadMeshSequence(d + "c*.obj").status(), StatusCode::kOutOfRange, d + "c2.obj:2: face corner 3");
  fs::remove_all(dir);
}

// ---------------------------------------------------------------------------------------------------
// GatherSkinnedMeshes.

// The sample character plus: a second mesh on skin 0 with two influences and non-indexed triangles, a
// mesh on a second skin in between, and a third skin with no mesh.
GltfDocument MultiMeshDocument() {
  Result<GltfDocument> made = MakeSampleCharacter({.num_bones = 3, .rings_per_bone = 2, .segments = 6});
  EXPECT_TRUE(made.ok()) << made.status().ToString();
  GltfDocument doc = std::move(made).value();
  doc.skins.push_back(doc.skins[0]);
  doc.skins.back().name = "second";
  doc.skins.push_back(doc.skins[0]);
  doc.skins.back().name = "unused";
  Mesh other = doc.meshes[0];
  other.name = "other_skin";
  other.skin = 1;
  doc.meshes.push_back(other);
  Mesh strip;
  strip.name = "non_indexed";
  strip.skin = 0;
  MeshPrimitive prim;
  prim.positions = Rows({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 1}, {0, 1, 1}});
  prim.weights = SkinWeights::Zeros(6, 2);
  for (int v = 0; v < 6; ++v) {
    prim.weights.joint(v, 0) = 1;
    prim.weights.joint(v, 1) = 2;
    prim.weights.weight(v, 0) = 0.25f;
    prim.weights.weight(v, 1) = 0.75f;
  }
  strip.primitives.push_back(prim);
  strip.primitives.push_back(doc.meshes[0].primitives[0]);  // a second primitive, indexed, 4 influences
  doc.meshes.push_back(strip);
  return doc;
}

TEST(GatherSkinnedMeshesResult, ConcatenatesInDocumentOrder) {
  const GltfDocument doc = MultiMeshDocument();
  const MeshPrimitive& body = doc.meshes[0].primitives[0];
  const int nb = static_cast<int>(body.positions.rows());
  Result<SkinnedMeshSet> set = GatherSkinnedMeshes(doc, 0);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  ASSERT_EQ(set->parts.size(), 3u);
  const int total = nb + 6 + nb;
  ASSERT_EQ(set->rest.rows(), total);
  EXPECT_EQ(set->document_vertices, nb + nb + 6 + nb);
  // Parts: mesh 0 / 0, mesh 2 / 0 (after mesh 1 of skin 1 in the document), mesh 2 / 1.
  const int expect[3][5] = {{0, 0, 0, nb, 0}, {2, 0, nb, 6, 2 * nb}, {2, 1, nb + 6, nb, 2 * nb + 6}};
  for (int p = 0; p < 3; ++p) {
    const SkinnedMeshSet::Part& part = set->parts[p];
    EXPECT_EQ(part.mesh, expect[p][0]);
    EXPECT_EQ(part.primitive, expect[p][1]);
    EXPECT_EQ(part.first_vertex, expect[p][2]);
    EXPECT_EQ(part.num_vertices, expect[p][3]);
    EXPECT_EQ(part.document_first_vertex, expect[p][4]);
    const MeshPrimitive& prim = doc.meshes[part.mesh].primitives[part.primitive];
    EXPECT_EQ(set->rest.middleRows(part.first_vertex, part.num_vertices), prim.positions);
  }
  // Weights: k = 4 (the largest); the 2-influence part padded with joint 0 / weight 0.
  ASSERT_EQ(set->weights.influences, 4);
  ASSERT_EQ(set->weights.num_vertices(), total);
  EXPECT_TRUE(set->weights.Validate(doc.skins[0].skeleton.num_joints()).ok());
  for (int v = 0; v < 6; ++v) {
    EXPECT_EQ(set->weights.joint(nb + v, 1), 2);
    EXPECT_EQ(set->weights.weight(nb + v, 1), 0.75f);
    EXPECT_EQ(set->weights.joint(nb + v, 2), 0);
    EXPECT_EQ(set->weights.weight(nb + v, 3), 0.0f);
  }
  for (int i = 0; i < 4; ++i) EXPECT_EQ(set->weights.weight(nb + 6 + 5, i), body.weights.weight(5, i));
  // Indices: body, then 0..5 offset by nb, then the body's offset by nb + 6.
  std::vector<uint32_t> indices = body.indices;
  for (uint32_t v = 0; v < 6; ++v) indices.push_back(nb + v);
  for (uint32_t i : body.indices) indices.push_back(nb + 6 + i);
  EXPECT_EQ(set->indices, indices);

  Result<SkinnedMeshSet> second = GatherSkinnedMeshes(doc, 1);
  ASSERT_TRUE(second.ok()) << second.status().ToString();
  ASSERT_EQ(second->parts.size(), 1u);
  EXPECT_EQ(second->parts[0].mesh, 1);
  EXPECT_EQ(second->parts[0].document_first_vertex, nb);
}

// A single-skin document: the gathered set is every primitive in order, which is what `rigsolve pose
// -o OUT.obj` writes (all meshes' primitives, document order); written and read back it is the same.
TEST(GatherSkinnedMeshesResult, SingleSkinMatchesWholeDocumentOrder) {
  GltfDocument doc = MultiMeshDocument();
  doc.meshes.erase(doc.meshes.begin() + 1);  // the skin-1 mesh
  doc.skins.resize(1);
  Result<SkinnedMeshSet> set = GatherSkinnedMeshes(doc, 0);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  std::vector<Points3d> positions;
  std::vector<std::vector<uint32_t>> corners;
  for (const Mesh& m : doc.meshes) {
    for (const MeshPrimitive& p : m.primitives) {
      positions.push_back(p.positions);
      corners.push_back(TriangleCorners(p));
    }
  }
  EXPECT_EQ(set->document_vertices, set->rest.rows());
  const fs::path dir = TestFolder();
  ASSERT_TRUE(WriteObj((dir / "rest.obj").string(), positions, corners, Exact()).ok());
  Result<ObjMesh> back = ReadObj((dir / "rest.obj").string());
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->positions, set->rest);
  EXPECT_EQ(back->indices, set->indices);
  fs::remove_all(dir);
}

TEST(GatherSkinnedMeshesValidity, EveryListedFailure) {
  const GltfDocument good = MultiMeshDocument();
  EXPECT_STATUS(GatherSkinnedMeshes(good, 3).status(), StatusCode::kOutOfRange, "skin 3 is out of range (the document has 3 skins)");
  EXPECT_STATUS(GatherSkinnedMeshes(good, -1).status(), StatusCode::kOutOfRange, "skin -1 is out of range");
  EXPECT_STATUS(GatherSkinnedMeshes(good, 2).status(), StatusCode::kNotFound, "no mesh is bound to skin 2 ('unused')");
  struct Case {
    const char* name;
    std::function<void(MeshPrimitive&)> edit;
    StatusCode code;
    std::string message_part;
  };
  const std::vector<Case> cases = {
      {"no_vertices", [](MeshPrimitive& p) { p.positions.resize(0, 3); p.weights = SkinWeights::Zeros(0, 2); p.indices.clear(); },
       StatusCode::kInvalidArgument, "mesh 2 ('non_indexed') primitive 0: has no vertices"},
      {"no_weights", [](MeshPrimitive& p) { p.weights = SkinWeights(); }, StatusCode::kInvalidArgument, "is bound to skin 0 but has no weights"},
      {"weights_count", [](MeshPrimitive& p) { p.weights = SkinWeights::Zeros(5, 2); }, StatusCode::kInvalidArgument,
       "weights for 5 vertices, but 6 positions"},
      {"non_indexed_not_triples", [](MeshPrimitive& p) { p.positions.conservativeResize(5, 3); p.weights = SkinWeights::Zeros(5, 2); },
       StatusCode::kInvalidArgument, "non-indexed triangles need a multiple of 3 vertices, not 5"},
      {"indices_not_triples", [](MeshPrimitive& p) { p.indices = {0, 1}; }, StatusCode::kInvalidArgument, "2 indices is not a multiple of 3"},
      {"index_past_end", [](MeshPrimitive& p) { p.indices = {0, 1, 6}; }, StatusCode::kOutOfRange, "index 6 is past the 6 vertices"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    GltfDocument doc = good;
    c.edit(doc.meshes[2].primitives[0]);
    EXPECT_STATUS(GatherSkinnedMeshes(doc, 0).status(), c.code, c.message_part);
  }
}

TEST(GatherSkinnedMeshesResult, CesiumMan) {
  const fs::path file = fs::path(RIGSOLVE_GLTF_SAMPLES) / "CesiumMan" / "glTF-Binary" / "CesiumMan.glb";
  if (!fs::exists(file)) GTEST_SKIP() << "glTF sample CesiumMan not found at " << file << " (shared data absent)";
  Result<GltfDocument> doc = ReadGltf(file.string());
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  Result<SkinnedMeshSet> set = GatherSkinnedMeshes(*doc, 0);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  EXPECT_EQ(set->rest.rows(), 3273);  // as the sample's README and the reader test state
  EXPECT_EQ(set->document_vertices, 3273);
  EXPECT_EQ(set->weights.num_vertices(), 3273);
  EXPECT_TRUE(set->weights.Validate(doc->skins[0].skeleton.num_joints()).ok());
  EXPECT_EQ(set->indices.size() % 3, 0u);
  for (uint32_t i : set->indices) ASSERT_LT(i, 3273u);
  // Frames written in the gathered order read back as a sequence of the model's vertex count.
  const fs::path dir = TestFolder();
  for (int f = 0; f < 3; ++f) {
    Points3d frame = set->rest;
    frame.col(1).array() += 0.01 * f;
    ASSERT_TRUE(WriteObj((dir / ("cesium_" + std::to_string(f) + ".obj")).string(), frame, set->indices,
                         Exact()).ok());
  }
  Result<MeshSequence> seq = ReadMeshSequence((dir / "cesium_*.obj").string(), static_cast<int>(set->rest.rows()));
  ASSERT_TRUE(seq.ok()) << seq.status().ToString();
  ASSERT_EQ(seq->frames.size(), 3u);
  EXPECT_EQ(seq->frames[0], set->rest);
  EXPECT_EQ(seq->indices, set->indices);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace rigsolve
