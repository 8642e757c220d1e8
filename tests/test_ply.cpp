#include "hanimface/core/error.hpp"
#include "hanimface/io/ply.hpp"

#include <gtest/gtest.h>

#include <unistd.h>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>

using namespace hanimface;
namespace fs = std::filesystem;

namespace {

fs::path ply_dir() {
  static const fs::path dir = [] {
    fs::path d = fs::temp_directory_path() / ("hanimface_test_ply_" + std::to_string(::getpid()));
    fs::create_directories(d);
    return d;
  }();
  return dir;
}

fs::path write_text(const std::string& name, const std::string& content) {
  const fs::path p = ply_dir() / name;
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(content.data(), static_cast<std::streamsize>(content.size()));
  return p;
}

std::string read_all(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

/// Triangle, quad and pentagon over 8 vertices with coordinates that float32 cannot hold.
Mesh sample_mesh(bool colours) {
  Mesh m;
  m.V.resize(8, 3);
  m.V << 0.1, 0.2, 0.3,                                           //
      1.0 / 3.0, -2.0 / 7.0, 1e-300,                              //
      123456.78901234567, -0.0, 5e-324,                           //
      std::nextafter(1.0, 2.0), 2.5, -1e300,                      //
      0.7, 0.8, 0.9,                                              //
      -3.141592653589793, 2.718281828459045, 1.4142135623730951,  //
      10, 20, 30,                                                 //
      -1, -2, -3;
  const int tri[] = {0, 1, 2};
  const int quad[] = {0, 2, 3, 4};
  const int pent[] = {3, 4, 5, 6, 7};
  m.add_polygon(tri);
  m.add_polygon(quad);
  m.add_polygon(pent);
  if (colours) {
    m.C.resize(8, 4);
    for (int v = 0; v < 8; ++v)
      for (int c = 0; c < 4; ++c) m.C(v, c) = static_cast<std::uint8_t>((v * 37 + c * 71) % 256);
  }
  triangulate(m);
  return m;
}

void expect_same(const Mesh& a, const Mesh& b) {
  ASSERT_EQ(a.V.rows(), b.V.rows());
  for (Eigen::Index i = 0; i < a.V.rows(); ++i)
    for (int c = 0; c < 3; ++c) {
      EXPECT_EQ(a.V(i, c), b.V(i, c)) << "vertex " << i << " coord " << c;
      EXPECT_EQ(std::signbit(a.V(i, c)), std::signbit(b.V(i, c)));
    }
  EXPECT_EQ(a.poly_offsets, b.poly_offsets);
  EXPECT_EQ(a.poly_vertices, b.poly_vertices);
  EXPECT_EQ(a.F, b.F);
  EXPECT_EQ(a.F_polygon, b.F_polygon);
  EXPECT_EQ(a.C, b.C);
}

/// Runs `f`, expects a ParseError whose message contains every one of `parts`.
template <class F>
void expect_parse_error(F&& f, std::initializer_list<std::string> parts) {
  try {
    f();
    ADD_FAILURE() << "no ParseError thrown, expected one mentioning '" << *parts.begin() << "'";
  } catch (const ParseError& e) {
    for (const std::string& p : parts) EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
  }
}

}  // namespace

TEST(Ply, AsciiRoundTripIsExact) {
  const Mesh m = sample_mesh(true);
  const fs::path p = ply_dir() / "round.ascii.ply";
  write_ply(p, m, PlyFormat::Ascii);
  EXPECT_EQ(read_all(p).rfind("ply\nformat ascii 1.0\n", 0), 0u);
  const Mesh r = read_ply(p);
  expect_same(m, r);
  EXPECT_EQ(r.num_triangles(), 1 + 2 + 3);
}

TEST(Ply, BinaryRoundTripIsExact) {
  for (bool colours : {false, true}) {
    const Mesh m = sample_mesh(colours);
    const fs::path p = ply_dir() / "round.bin.ply";
    write_ply(p, m, PlyFormat::BinaryLittleEndian);
    EXPECT_NE(read_all(p).find("format binary_little_endian 1.0\n"), std::string::npos);
    const Mesh r = read_ply(p);
    expect_same(m, r);
    EXPECT_EQ(r.C.rows(), colours ? 8 : 0);
  }
}

TEST(Ply, RoundTripKeepsPerVertexUvAndNormals) {
  Mesh m = sample_mesh(false);
  m.UV = Eigen::MatrixXd::Random(8, 2);
  m.N = Eigen::MatrixXd::Random(8, 3);
  m.poly_uv = m.poly_vertices;
  m.poly_normal = m.poly_vertices;
  for (PlyFormat f : {PlyFormat::Ascii, PlyFormat::BinaryLittleEndian}) {
    const fs::path p = ply_dir() / "uvn.ply";
    write_ply(p, m, f);
    const Mesh r = read_ply(p);
    expect_same(m, r);
    EXPECT_EQ(r.UV, m.UV);
    EXPECT_EQ(r.N, m.N);
    EXPECT_EQ(r.poly_uv, m.poly_vertices);
    EXPECT_EQ(r.poly_normal, m.poly_vertices);
  }
}

TEST(Ply, WriteRejectsUnrepresentablePolygons) {
  Mesh m;
  m.V = Eigen::MatrixXd::Zero(300, 3);
  std::vector<int> big(256);
  for (int i = 0; i < 256; ++i) big[i] = i;
  m.add_polygon(big);
  const fs::path p = ply_dir() / "big.ply";
  EXPECT_THROW(write_ply(p, m, PlyFormat::Ascii), Error);
  EXPECT_FALSE(fs::exists(p));
  big.resize(255);
  Mesh ok;
  ok.V = m.V;
  ok.add_polygon(big);
  triangulate(ok);
  write_ply(p, ok, PlyFormat::BinaryLittleEndian);
  EXPECT_EQ(read_ply(p).polygon(0).size(), 255u);
}

TEST(Ply, ReadsHandWrittenAsciiWithCommentsAndExtraElements) {
  const std::string text =
      "ply\r\n"
      "format ascii 1.0\n"
      "comment made by hand\n"
      "obj_info nothing to see\n"
      "element material 2\n"
      "property uchar ambient_red\n"
      "property list uchar float coeffs\n"
      "element vertex 5\n"
      "property float x\n"
      "property float y\n"
      "property float z\n"
      "property float confidence\n"
      "property float red\n"
      "property float green\n"
      "property float blue\n"
      "property float s\n"
      "property float t\n"
      "element face 2\n"
      "property list uchar int vertex_indices\n"
      "property list uchar float texcoord\n"
      "element edge 1\n"
      "property int vertex1\n"
      "property int vertex2\n"
      "end_header\n"
      "10 3 0.1 0.2 0.3\n"
      "20 0\n"
      "0 0 0   0.5 1 0 0    0 0\n"
      "1 0 0   0.5 0 1 0    1 0\n"
      "\n"
      "1 1 0   0.5 0 0 1    1 1\n"
      "0 1 0   0.5 1 1 1    0 1\n"
      "0.5 2 -1e-2 0.5 0 0 0 0.5 2\n"
      "4 0 1 2 3 0\n"
      "3 3 2 4 6 0 0 0 0 0 0\n"
      "0 1\n";
  const fs::path p = write_text("hand.ply", text);
  const Mesh m = read_ply(p);
  ASSERT_EQ(m.num_vertices(), 5);
  EXPECT_EQ(m.V(4, 0), 0.5);
  EXPECT_EQ(m.V(4, 2), static_cast<double>(-1e-2f));
  EXPECT_EQ(m.num_polygons(), 2);
  EXPECT_EQ(m.poly_vertices, (std::vector<int>{0, 1, 2, 3, 3, 2, 4}));
  EXPECT_EQ(m.num_triangles(), 3);
  ASSERT_EQ(m.C.rows(), 5);
  EXPECT_EQ(m.C(0, 0), 255);
  EXPECT_EQ(m.C(0, 1), 0);
  EXPECT_EQ(m.C(3, 2), 255);
  EXPECT_EQ(m.C(3, 3), 255);  // no alpha: opaque
  ASSERT_EQ(m.UV.rows(), 5);
  EXPECT_EQ(m.UV(4, 1), 2.0);
  EXPECT_EQ(m.poly_uv, m.poly_vertices);
}

TEST(Ply, ReadsBinaryWithOtherTypesAndSkippedLists) {
  // Big-endian with uchar colours, int16 coordinates, an unknown list on vertices, uint counts.
  std::string h =
      "ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty int16 x\nproperty int16 y\n"
      "property list uint8 int32 junk\nproperty int16 z\nproperty uchar red\nproperty uchar green\n"
      "property uchar blue\nproperty uchar alpha\nelement face 1\nproperty uint8 flags\n"
      "property list uint32 uint16 vertex_index\nend_header\n";
  auto be16 = [&](int v) {
    h += static_cast<char>((v >> 8) & 0xff);
    h += static_cast<char>(v & 0xff);
  };
  auto be32 = [&](std::uint32_t v) {
    for (int s = 24; s >= 0; s -= 8) h += static_cast<char>((v >> s) & 0xff);
  };
  for (int v = 0; v < 3; ++v) {
    be16(v);
    be16(-v);
    h += static_cast<char>(2);  // junk list of two int32
    be32(7);
    be32(8);
    be16(100 * v);
    h += static_cast<char>(10);
    h += static_cast<char>(20);
    h += static_cast<char>(30);
    h += static_cast<char>(40 + v);
  }
  h += static_cast<char>(1);
  be32(3);
  be16(2);
  be16(1);
  be16(0);
  const Mesh m = read_ply(write_text("be.ply", h));
  ASSERT_EQ(m.num_vertices(), 3);
  EXPECT_EQ(m.V(2, 0), 2);
  EXPECT_EQ(m.V(2, 1), -2);
  EXPECT_EQ(m.V(2, 2), 200);
  EXPECT_EQ(m.C(1, 3), 41);
  EXPECT_EQ(m.poly_vertices, (std::vector<int>{2, 1, 0}));
}

TEST(Ply, MalformedInputsNameThePlace) {
  const std::string head =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  // Data starts at line 10.
  const std::string verts = "0 0 0\n1 0 0\n0 1 0\n";
  struct Case {
    const char* name;
    std::string text;
    std::vector<std::string> expect;
  };
  const std::vector<Case> cases = {
      {"empty", "", {"line 1", "empty"}},
      {"not_ply", "plx\nformat ascii 1.0\n", {"line 1", "'ply'"}},
      {"no_format",
       "ply\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
       {"line 6", "format"}},
      {"bad_format", "ply\nformat binary_middle_endian 1.0\n", {"line 2", "binary_middle_endian"}},
      {"bad_version", "ply\nformat ascii 2.0\n", {"line 2", "version"}},
      {"unknown_line", "ply\nformat ascii 1.0\nelemnt vertex 3\n", {"line 3", "unknown header line"}},
      {"unknown_type", "ply\nformat ascii 1.0\nelement vertex 3\nproperty real x\n", {"line 4", "real"}},
      {"property_first", "ply\nformat ascii 1.0\nproperty float x\n", {"line 3", "before any"}},
      {"bad_count", "ply\nformat ascii 1.0\nelement vertex -3\n", {"line 3", "count"}},
      {"no_end_header", "ply\nformat ascii 1.0\nelement vertex 0\n", {"line 4", "end_header"}},
      {"no_xyz", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nend_header\n", {"line 3", "x, y and z"}},
      {"no_vertex_indices",
       "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
       "property float z\nelement face 0\nproperty int flags\nend_header\n",
       {"line 7", "vertex_indices"}},
      {"float_indices",
       "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
       "property float z\nelement face 0\nproperty list uchar float vertex_indices\nend_header\n",
       {"line 7", "integer"}},
      {"truncated_vertices", head + "0 0 0\n1 0 0\n", {"line 12", "end of file", "vertex 2"}},
      {"truncated_faces", head + verts, {"line 13", "end of file", "face 0"}},
      {"too_few_values", head + "0 0 0\n1 0\n0 1 0\n3 0 1 2\n", {"line 11", "too few", "vertex 1"}},
      {"too_many_values", head + "0 0 0\n1 0 0 7\n0 1 0\n3 0 1 2\n", {"line 11", "extra value", "vertex 1"}},
      {"list_count_mismatch", head + verts + "4 0 1 2\n", {"line 13", "too few", "face 0"}},
      {"list_too_long", head + verts + "3 0 1 2 0\n", {"line 13", "extra value"}},
      {"index_out_of_range", head + verts + "3 0 1 3\n", {"line 13", "index 3", "out of range"}},
      {"negative_index", head + verts + "3 0 -1 2\n", {"line 13", "index -1"}},
      {"two_corners", head + verts + "2 0 1\n", {"line 13", "2 corners"}},
      {"nan", head + "0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n", {"line 11", "non-finite", "vertex 1"}},
      {"inf", head + "0 0 0\n1 0 0\n0 1 -inf\n3 0 1 2\n", {"line 12", "non-finite", "vertex 2"}},
      {"float_overflow", head + "0 0 0\n1e39 0 0\n0 1 0\n3 0 1 2\n", {"line 11", "out of range for float"}},
      {"not_a_number", head + "0 0 0\n1 zero 0\n0 1 0\n3 0 1 2\n", {"line 11", "zero"}},
      {"count_not_integer", head + verts + "3.5 0 1 2\n", {"line 13", "integer"}},
      {"uchar_overflow", head + verts + "300 0 1 2\n", {"line 13", "out of range"}},
      {"trailing_garbage", head + verts + "3 0 1 2\n\n9 9 9\n", {"line 15", "after the last element"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const fs::path p = write_text(std::string("bad_") + c.name + ".ply", c.text);
    try {
      read_ply(p);
      ADD_FAILURE() << "no ParseError";
    } catch (const ParseError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(p.string()), std::string::npos) << msg;
      for (const std::string& part : c.expect) EXPECT_NE(msg.find(part), std::string::npos) << msg;
    }
  }
}

TEST(Ply, MalformedBinaryNamesTheByte) {
  Mesh m = sample_mesh(false);
  const fs::path good = ply_dir() / "good.bin.ply";
  write_ply(good, m, PlyFormat::BinaryLittleEndian);
  const std::string bytes = read_all(good);
  const size_t data = bytes.find("end_header\n") + 11;
  const size_t faces = data + 8 * 24;  // 8 vertices of 3 doubles

  // Trailing garbage.
  expect_parse_error([&] { read_ply(write_text("trail.ply", bytes + "xyz")); },
                     {"byte " + std::to_string(bytes.size()), "3 unexpected bytes after the last element"});

  // Index out of range in the first face (the second index, after the count byte and one int).
  std::string bad = bytes;
  const std::int32_t big = 8;
  std::memcpy(bad.data() + faces + 1 + 4, &big, 4);
  expect_parse_error([&] { read_ply(write_text("oor.ply", bad)); }, {"byte " + std::to_string(faces + 5), "index 8", "face 0"});

  // Negative index.
  bad = bytes;
  const std::int32_t neg = -5;
  std::memcpy(bad.data() + faces + 1, &neg, 4);
  expect_parse_error([&] { read_ply(write_text("neg.ply", bad)); }, {"byte " + std::to_string(faces + 1), "index -5"});

  // Face with two corners.
  bad = bytes;
  bad[faces] = 2;
  expect_parse_error([&] { read_ply(write_text("two.ply", bad)); }, {"byte " + std::to_string(faces), "2 corners"});

  // NaN coordinate in vertex 1.
  bad = bytes;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::memcpy(bad.data() + data + 24 + 8, &nan, 8);
  expect_parse_error([&] { read_ply(write_text("nan.ply", bad)); },
                     {"byte " + std::to_string(data + 24), "non-finite", "vertex 1"});

  // A count that claims more faces than there are.
  bad = bytes;
  const size_t at = bad.find("element face 3");
  bad.replace(at, 14, "element face 4");
  expect_parse_error([&] { read_ply(write_text("count.ply", bad)); },
                     {"byte " + std::to_string(bytes.size()), "end of file", "face 3"});

  // Huge counts must neither allocate nor hang.
  bad = bytes;
  bad.replace(bad.find("element vertex 8"), 16, "element vertex 2000000000");
  EXPECT_THROW(read_ply(write_text("huge.ply", bad)), ParseError);
  bad = bytes;
  bad.replace(bad.find("element face 3"), 14, "element face 2147483647");
  EXPECT_THROW(read_ply(write_text("hugef.ply", bad)), ParseError);
}

TEST(Ply, EveryTruncatedPrefixIsRejected) {
  Mesh m = sample_mesh(true);
  const fs::path bin = ply_dir() / "full.bin.ply";
  write_ply(bin, m, PlyFormat::BinaryLittleEndian);
  const std::string b = read_all(bin);
  // One file cut shorter and shorter.
  const fs::path pb = write_text("prefix.bin.ply", b);
  for (size_t n = b.size(); n-- > 0;) {
    fs::resize_file(pb, n);
    EXPECT_THROW(read_ply(pb), ParseError) << "binary prefix of " << n << " bytes";
  }

  // ASCII: the last face ends in a one-digit index, so only dropping the final newline keeps a
  // valid file; every shorter prefix must be rejected.
  Mesh a = sample_mesh(true);
  const int last[] = {7, 6, 5};
  a.add_polygon(last);
  triangulate(a);
  const fs::path asc = ply_dir() / "full.ascii.ply";
  write_ply(asc, a, PlyFormat::Ascii);
  const std::string t = read_all(asc);
  ASSERT_EQ(t.substr(t.size() - 3), " 5\n");
  const fs::path pa = write_text("prefix.ascii.ply", t.substr(0, t.size() - 1));
  expect_same(a, read_ply(pa));
  for (size_t n = t.size() - 1; n-- > 0;) {
    fs::resize_file(pa, n);
    EXPECT_THROW(read_ply(pa), ParseError) << "ASCII prefix of " << n << " bytes";
  }
}

TEST(Ply, MutatedBytesNeverCrash) {
  Mesh m = sample_mesh(true);
  for (PlyFormat f : {PlyFormat::BinaryLittleEndian, PlyFormat::Ascii}) {
    const fs::path src = ply_dir() / "mut_src.ply";
    write_ply(src, m, f);
    const std::string b = read_all(src);
    const fs::path mp = write_text("mut.ply", b);
    std::mt19937 rng(42);
    for (int trial = 0; trial < 500; ++trial) {
      std::string x = b;
      const int flips = 1 + static_cast<int>(rng() % 4);
      for (int k = 0; k < flips; ++k) x[rng() % x.size()] = static_cast<char>(rng() & 0xff);
      try {
        {
          // Same size: overwrite in place (much faster than truncating and rewriting the file).
          std::fstream out(mp, std::ios::in | std::ios::out | std::ios::binary);
          out.write(x.data(), static_cast<std::streamsize>(x.size()));
        }
        const Mesh r = read_ply(mp);
        for (int v : r.poly_vertices) ASSERT_TRUE(v >= 0 && v < r.num_vertices());
      } catch (const ParseError&) {
      }
    }
  }
}

TEST(Ply, MissingFileIsIoError) { EXPECT_THROW(read_ply(ply_dir() / "does_not_exist.ply"), IoError); }
