// Every class of hostile input that fuzzing found (tests/fuzz/hostile_inputs.hpp): each reader
// refuses it with one printable line naming the file, and the CLI exits 1 with that line, under a
// 3 GB address-space limit and a time limit, instead of crashing, hanging or running out of memory.
#include "fuzz/hostile_inputs.hpp"
#include "test_support.hpp"

#include "hanimface/expression/model_io.hpp"
#include "hanimface/gltf/gltf_read.hpp"
#include "hanimface/hanim/x3d_import.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/io/pc2.hpp"
#include "hanimface/io/ply.hpp"

#include <algorithm>

using namespace hanimface;
using hanimface::test::TempDir;
using hanimface::test::write_text;

namespace {

void read_as(const std::string& target, const std::filesystem::path& file) {
  if (target == "obj") read_obj(file);
  else if (target == "ply") read_ply(file);
  else if (target == "pc2") read_pc2(file);
  else if (target == "weights_csv") read_weights_csv(file);
  else if (target == "tracks_csv") read_tracks_csv(file);
  else if (target == "labels_json") read_labels_json(file);
  else if (target == "points_json") read_points_json(file);
  else if (target == "values_text") read_values_text(file);
  else if (target == "gltf" || target == "glb") read_gltf(file);
  else if (target == "x3d") import_x3d(file);
  else if (target == "hfm") read_model(file);
  else FAIL() << "no reader for target " << target;
}

bool printable_line(const std::string& s) {
  return std::all_of(s.begin(), s.end(), [](char c) { return static_cast<unsigned char>(c) >= 0x20 && c != 0x7F; });
}

}  // namespace

TEST(HostileInput, EachIsRefusedByItsReaderWithOnePrintableLine) {
  TempDir dir;
  for (const fuzz::HostileInput& h : fuzz::hostile_inputs()) {
    SCOPED_TRACE(h.name);
    const auto file = dir / h.name;
    write_text(file, h.bytes);
    if (h.expect.empty()) {
      EXPECT_NO_THROW(read_as(h.target, file));
      continue;
    }
    try {
      read_as(h.target, file);
      ADD_FAILURE() << "accepted";
    } catch (const Error& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find(h.expect), std::string::npos) << m;
      EXPECT_NE(m.find(file.string()), std::string::npos) << m;
      EXPECT_TRUE(printable_line(m)) << m;
      EXPECT_LT(m.size(), 600u) << m;
    }
  }
}

TEST(HostileInput, WeldedFarFromTheOrigin) {
  TempDir dir;
  for (const fuzz::HostileInput& h : fuzz::hostile_inputs()) {
    if (h.target != "x3d" || !h.expect.empty()) continue;
    SCOPED_TRACE(h.name);
    write_text(dir / h.name, h.bytes);
    const X3dImport x = import_x3d(dir / h.name);
    // The two squares share an edge: 8 points weld into 6, never into nothing and never with a
    // non-finite position.
    EXPECT_TRUE(x.mesh.V.allFinite());
    if (h.name.find("weld_far") != std::string::npos) {
      EXPECT_EQ(x.mesh.num_vertices(), 6);
    }
  }
}

TEST(HostileInput, CliExitsWithOneErrorLineWithinLimits) {
  HANIMFACE_SKIP_WHEN_SANITIZED(
      "an address-space limit is meaningless under AddressSanitizer (its shadow memory); "
      "the Release build runs this test");
  TempDir dir;
  const Mesh mesh = fuzz::sample_mesh();
  write_obj(dir / "mesh.obj", mesh);
  write_obj(dir / "shapes" / "neutral.obj", mesh);
  write_obj(dir / "shapes" / "jawOpen.obj", mesh);
  write_obj(dir / "shapes" / "smile.obj", mesh);
  write_model(dir / "model.hfm", fuzz::sample_model());
  for (const fuzz::HostileInput& h : fuzz::hostile_inputs()) {
    SCOPED_TRACE(h.name);
    const std::string file = (dir / h.name).string();
    write_text(file, h.bytes);
    std::string args = "info " + file;
    if (h.target == "x3d") args = "import-x3d " + file + " -o " + (dir / ("out_" + h.name)).string();
    if (h.target == "weights_csv") args = "info " + (dir / "shapes").string() + " --weights " + file;
    if (h.target == "tracks_csv")
      args = "decode " + (dir / "model.hfm").string() + " --tracks " + file + " -o " + (dir / "d.pc2").string();
    if (h.target == "labels_json")
      args = "render " + (dir / "mesh.obj").string() + " --labels " + file + " -o " + (dir / "r.png").string();
    // 3 GB of address space; a hang would end at the time limit with code 124.
    const auto r = test::run_command("ulimit -v 3145728; timeout 60 " + std::string(HANIMFACE_CLI) + " " + args);
    if (h.expect.empty()) {
      EXPECT_EQ(r.code, 0) << r.out;
      continue;
    }
    EXPECT_EQ(r.code, 1) << r.out;
    std::string out = r.out;
    ASSERT_FALSE(out.empty());
    ASSERT_EQ(out.back(), '\n') << out;
    out.pop_back();
    EXPECT_EQ(out.find('\n'), std::string::npos) << "more than one line: " << out;
    EXPECT_EQ(out.rfind("hanimface: error: ", 0), 0u) << out;
    EXPECT_NE(out.find(file), std::string::npos) << out;
    EXPECT_TRUE(printable_line(out)) << out;
  }
}
