#include "hanimface/expression/model_io.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/io/file.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <sstream>

namespace hanimface {

static_assert(std::endian::native == std::endian::little, "the .hfm writer assumes a little-endian host");

namespace {

constexpr char kMagic[8] = {'H', 'A', 'N', 'I', 'M', 'F', 'M', '\x1a'};
// Version 2 adds the in-span correction after the blocks, version 3 the training's feature motion
// after it; older files still read (without them).
constexpr std::uint32_t kVersion = kModelFileVersion;

std::uint64_t fnv1a(std::string_view bytes) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : bytes) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

class Writer {
 public:
  template <class T>
  void put(T v) {
    char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    out_.append(b, sizeof(T));
  }
  void put_u32(size_t v) { put(static_cast<std::uint32_t>(v)); }
  void raw(const void* p, size_t n) {
    if (n > 0) out_.append(static_cast<const char*>(p), n);  // an empty field may have no storage
  }
  std::string& str() { return out_; }

 private:
  std::string out_;
};

class Reader {
 public:
  Reader(std::string_view bytes, const std::filesystem::path& name, size_t base) : b_(bytes), name_(name), base_(base) {}
  [[noreturn]] void fail(const std::string& what) const {
    throw ParseError(name_, at_byte(static_cast<std::int64_t>(base_ + pos_)), what);
  }
  void need(size_t n, const char* what) const {
    if (b_.size() - pos_ < n) fail(fmt::format("file ends inside {} ({} bytes needed, {} left)", what, n, b_.size() - pos_));
  }
  template <class T>
  T get(const char* what) {
    need(sizeof(T), what);
    T v;
    std::memcpy(&v, b_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  std::uint32_t u32(const char* what) { return get<std::uint32_t>(what); }
  /// A count whose elements of `elem` bytes must still fit in the remaining bytes.
  std::uint32_t count(const char* what, size_t elem) {
    const std::uint32_t n = u32(what);
    if (elem > 0 && static_cast<std::uint64_t>(n) * elem > b_.size() - pos_)
      fail(fmt::format("{} {} does not fit in the {} bytes left", what, n, b_.size() - pos_));
    return n;
  }
  void bytes(void* dst, size_t n, const char* what) {
    need(n, what);
    // An empty field (a correction mode over no vertex, an empty name) has no storage: memcpy
    // must not see its null pointer.
    if (n == 0) return;
    std::memcpy(dst, b_.data() + pos_, n);
    pos_ += n;
  }
  std::uint32_t index(const char* what, std::uint32_t limit) {
    const std::uint32_t i = u32(what);
    if (i >= limit) fail(fmt::format("{} {} out of range [0, {})", what, i, limit));
    return i;
  }
  bool at_end() const { return pos_ == b_.size(); }
  size_t pos() const { return pos_; }

 private:
  std::string_view b_;
  const std::filesystem::path& name_;
  size_t base_;
  size_t pos_ = 0;
};

}  // namespace

std::string model_bytes(const FaceModel& model) {
  Writer w;
  const Mesh& m = model.mesh;
  w.put_u32(static_cast<std::uint32_t>(model.loe));
  w.put_u32(model.variant == CodecVariant::Paper ? 0u : 1u);
  w.put_u32(m.V.rows());
  w.put_u32(m.num_polygons());
  w.put_u32(model.feature_vertices.size());
  w.put_u32(model.blocks.size());
  w.put_u32(model.rigid_vertices.size());
  w.put<std::uint64_t>(position_hash(m.V));
  for (Eigen::Index v = 0; v < m.V.rows(); ++v)
    for (int c = 0; c < 3; ++c) w.put<double>(m.V(v, c));
  for (int o : m.poly_offsets) w.put_u32(o);
  for (int i : m.poly_vertices) w.put_u32(i);
  for (const auto& name : model.region_names) {
    w.put_u32(name.size());
    w.raw(name.data(), name.size());
  }
  for (int f : model.feature_vertices) w.put_u32(f);
  for (int r : model.rigid_vertices) w.put_u32(r);
  for (const RegionBlock& b : model.blocks) {
    w.put_u32(b.region);
    w.put_u32(b.vertices.size());
    w.put_u32(b.drivers.size());
    w.put_u32(b.num_boundary);
    w.put_u32(b.isotropic ? 1u : 0u);
    for (int v : b.vertices) w.put_u32(v);
    for (int d : b.drivers) w.put_u32(d);
    const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> A = b.A;
    w.raw(A.data(), sizeof(float) * static_cast<size_t>(A.size()));
  }
  const SpanCorrection& corr = model.correction;
  w.put_u32(corr.num_modes());
  if (!corr.empty()) {
    const MatrixXfR G = corr.G;
    w.raw(G.data(), sizeof(float) * static_cast<size_t>(G.size()));
    for (const CorrectionMode& mode : corr.modes) {
      w.put_u32(mode.name.size());
      w.raw(mode.name.data(), mode.name.size());
      w.put_u32(mode.vertices.size());
      for (int v : mode.vertices) w.put_u32(v);
      w.raw(mode.displacements.data(), sizeof(float) * static_cast<size_t>(mode.displacements.size()));
    }
  }
  const bool motion = model.feature_motion.rows() > 0 && model.feature_motion.cols() == 3 * model.num_features();
  w.put_u32(motion ? model.feature_motion.rows() : 0);
  if (motion) {
    const MatrixXfR B = model.feature_motion;
    w.raw(B.data(), sizeof(float) * static_cast<size_t>(B.size()));
  }
  return model_file_bytes(w.str());
}

std::string model_file_bytes(std::string_view payload) {
  Writer file;
  file.raw(kMagic, sizeof kMagic);
  file.put<std::uint32_t>(kVersion);
  file.put<std::uint64_t>(payload.size());
  file.raw(payload.data(), payload.size());
  file.put<std::uint64_t>(fnv1a(payload));
  return std::move(file.str());
}

namespace {

constexpr size_t kHeaderBytes = sizeof kMagic + 4 + 8;

/// The checked envelope of a model file: its payload and format version.
struct Envelope {
  std::string_view payload;
  std::uint32_t version = 0;
};

Envelope open_envelope(std::string_view bytes, const std::filesystem::path& name) {
  constexpr size_t header = kHeaderBytes;
  if (bytes.size() < sizeof kMagic || std::memcmp(bytes.data(), kMagic, sizeof kMagic) != 0)
    throw ParseError(name, at_byte(0), "not a hanimface model (.hfm magic \"HANIMFM\\x1a\" missing)");
  Reader head(bytes.substr(0, std::min(bytes.size(), header)), name, 0);
  char magic[8];
  head.bytes(magic, 8, "the magic");
  const std::uint32_t version = head.u32("the version");
  if (version < 1 || version > kVersion)
    throw ParseError(name, at_byte(8),
                     fmt::format("model version {} is not supported (this build reads versions 1 to {})", version, kVersion));
  const std::uint64_t size = head.get<std::uint64_t>("the payload size");
  if (bytes.size() - header < size || bytes.size() - header - size < 8)
    throw ParseError(
        name, at_byte(static_cast<std::int64_t>(bytes.size())),
        fmt::format("file is truncated: header announces {} payload bytes plus an 8-byte checksum, {} bytes follow the header",
                    size, bytes.size() - header));
  if (bytes.size() - header - size > 8)
    throw ParseError(name, at_byte(static_cast<std::int64_t>(header + size + 8)),
                     fmt::format("{} unexpected bytes after the checksum", bytes.size() - header - size - 8));
  const std::string_view payload = bytes.substr(header, size);
  std::uint64_t stored;
  std::memcpy(&stored, bytes.data() + header + size, 8);
  if (stored != fnv1a(payload))
    throw ParseError(name, at_byte(static_cast<std::int64_t>(header + size)), "checksum mismatch: the file is corrupt");
  return {payload, version};
}

/// The counts at the head of the payload: vertices, polygons, features, blocks, rigid vertices.
struct Counts {
  std::uint32_t nv = 0, np = 0, nk = 0, nb = 0, nr = 0;
};

/// LOE, variant, the counts and the rest mesh (positions checked against the recorded hash).
Counts read_mesh(Reader& r, size_t payload_size, FaceModel& m) {
  m.loe = static_cast<int>(r.u32("the LOE"));
  if (m.loe < 0 || m.loe > 3) r.fail(fmt::format("LOE {} outside 0..3", m.loe));
  const std::uint32_t variant = r.u32("the variant");
  if (variant > 1) r.fail(fmt::format("unknown variant {}", variant));
  m.variant = variant == 0 ? CodecVariant::Paper : CodecVariant::Region;
  Counts c;
  c.nv = r.count("the vertex count", 24);
  c.np = r.count("the polygon count", 4);
  c.nk = r.count("the feature count", 8);
  c.nb = r.count("the block count", 16);
  c.nr = r.count("the rigid vertex count", 4);
  const std::uint32_t nv = c.nv, np = c.np;
  const std::uint64_t hash = r.get<std::uint64_t>("the mesh hash");
  m.mesh.V.resize(nv, 3);
  for (std::uint32_t v = 0; v < nv; ++v)
    for (int k = 0; k < 3; ++k) {
      const double x = r.get<double>("the rest positions");
      if (!std::isfinite(x)) r.fail(fmt::format("rest position of vertex {} is not finite", v));
      m.mesh.V(v, k) = x;
    }
  if (position_hash(m.mesh.V) != hash) r.fail("rest positions do not match the recorded mesh hash");
  m.mesh.poly_offsets.assign(np + 1, 0);
  for (std::uint32_t p = 0; p <= np; ++p) {
    // Bounded by the corners the payload can hold before the cast to int (an offset near 2^31
    // would overflow it, and offset + 3 below).
    const std::uint32_t o = r.u32("the polygon offsets");
    if (o > payload_size / 4)
      r.fail(fmt::format("polygon offset {} exceeds the {} corners the file can hold", o, payload_size / 4));
    m.mesh.poly_offsets[p] = static_cast<int>(o);
    if (p > 0 && m.mesh.poly_offsets[p] < m.mesh.poly_offsets[p - 1] + 3)
      r.fail(fmt::format("polygon {} has fewer than 3 corners", p - 1));
  }
  if (m.mesh.poly_offsets[0] != 0) r.fail("the first polygon offset is not 0");
  const std::uint64_t corners = static_cast<std::uint64_t>(m.mesh.poly_offsets[np]);
  if (corners * 4 > payload_size - r.pos()) r.fail(fmt::format("{} polygon corners do not fit", corners));
  m.mesh.poly_vertices.resize(corners);
  for (auto& i : m.mesh.poly_vertices) i = static_cast<int>(r.index("a polygon corner vertex", nv));
  triangulate(m.mesh);
  return c;
}

/// Block `b`; `covered` marks the vertices earlier blocks hold.
RegionBlock read_block(Reader& r, size_t payload_size, const Counts& c, std::uint32_t b, std::vector<char>& covered) {
  RegionBlock blk;
  blk.region = static_cast<int>(r.index("a block region", c.nk));
  const std::uint32_t n = r.count("a block vertex count", 4);
  if (n == 0) r.fail(fmt::format("block {} has no vertices", b));
  const std::uint32_t d = r.count("a block driver count", 4);
  blk.num_boundary = static_cast<int>(r.u32("a block boundary count"));
  if (static_cast<std::uint32_t>(blk.num_boundary) > n)
    r.fail(fmt::format("block {} boundary count exceeds its {} vertices", b, n));
  const std::uint32_t kind = r.u32("a block kind");
  if (kind > 1) r.fail(fmt::format("block {} has unknown kind {} (0 matrices, 1 isotropic)", b, kind));
  blk.isotropic = kind == 1;
  for (std::uint32_t i = 0; i < n; ++i) {
    const int v = static_cast<int>(r.index("a block vertex", c.nv));
    if (covered[static_cast<size_t>(v)]) r.fail(fmt::format("vertex {} appears in two blocks", v));
    covered[static_cast<size_t>(v)] = 1;
    blk.vertices.push_back(v);
  }
  for (std::uint32_t j = 0; j < d; ++j) blk.drivers.push_back(static_cast<int>(r.index("a block driver", c.nk)));
  // The decoder takes drivers[0] as the block's own feature point.
  if (d == 0 || blk.drivers[0] != blk.region)
    r.fail(fmt::format("block {} of region {} does not list its own feature point as its first driver", b, blk.region));
  const std::uint64_t entries = (blk.isotropic ? 1ull : 9ull) * n * d;
  if (entries * 4 > payload_size - r.pos()) r.fail(fmt::format("block {} operator ({} floats) does not fit", b, entries));
  const std::uint32_t rows = blk.isotropic ? n : 3 * n, cols = blk.isotropic ? d : 3 * d;
  Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> A(rows, cols);
  if (entries > 0) r.bytes(A.data(), entries * 4, "a block operator");
  if (!A.allFinite()) r.fail(fmt::format("block {} operator has a non-finite entry", b));
  blk.A = A;
  return blk;
}

/// The in-span correction (version 2 on): the weight matrix, then the modes.
void read_correction(Reader& r, size_t payload_size, const Counts& c, FaceModel& m) {
  const std::uint32_t nv = c.nv, nk = c.nk;
  const std::uint32_t modes = r.count("the correction mode count", 16);
  if (modes > 0) {
    if (static_cast<std::uint64_t>(modes) * 3 * nk * 4 > payload_size - r.pos())
      r.fail(fmt::format("the correction's weight matrix ({} by {}) does not fit", modes, 3 * nk));
    MatrixXfR G(modes, 3 * nk);
    r.bytes(G.data(), static_cast<size_t>(G.size()) * 4, "the correction's weight matrix");
    if (!G.allFinite()) r.fail("the correction's weight matrix has a non-finite entry");
    m.correction.G = G;
  }
  for (std::uint32_t j = 0; j < modes; ++j) {
    CorrectionMode mode;
    const std::uint32_t len = r.count("a correction mode name length", 1);
    mode.name.assign(len, '\0');
    r.bytes(mode.name.data(), len, "a correction mode name");
    const std::uint32_t n = r.count("a correction mode's vertex count", 16);
    int last = -1;
    for (std::uint32_t i = 0; i < n; ++i) {
      const int v = static_cast<int>(r.index("a correction mode vertex", nv));
      if (v <= last) r.fail(fmt::format("correction mode {} lists vertex {} after {} (expected ascending)", j, v, last));
      mode.vertices.push_back(last = v);
    }
    mode.displacements.resize(n, 3);
    r.bytes(mode.displacements.data(), static_cast<size_t>(n) * 12, "a correction mode's displacements");
    if (!mode.displacements.allFinite()) r.fail(fmt::format("correction mode {} has a non-finite displacement", j));
    m.correction.modes.push_back(std::move(mode));
  }
}

}  // namespace

FaceModel parse_model(std::string_view bytes, const std::filesystem::path& name) {
  const Envelope env = open_envelope(bytes, name);
  const size_t payload_size = env.payload.size();
  Reader r(env.payload, name, kHeaderBytes);
  FaceModel m;
  const Counts c = read_mesh(r, payload_size, m);
  for (std::uint32_t k = 0; k < c.nk; ++k) {
    const std::uint32_t len = r.count("a region name length", 1);
    std::string s(len, '\0');
    r.bytes(s.data(), len, "a region name");
    m.region_names.push_back(std::move(s));
  }
  for (std::uint32_t k = 0; k < c.nk; ++k) m.feature_vertices.push_back(static_cast<int>(r.index("a feature vertex", c.nv)));
  for (std::uint32_t k = 0; k < c.nr; ++k) m.rigid_vertices.push_back(static_cast<int>(r.index("a rigid vertex", c.nv)));
  std::vector<char> covered(c.nv, 0);
  for (std::uint32_t b = 0; b < c.nb; ++b) m.blocks.push_back(read_block(r, payload_size, c, b, covered));
  m.correction.G.resize(0, 3 * c.nk);
  if (env.version >= 2) read_correction(r, payload_size, c, m);
  m.feature_motion.resize(0, 3 * c.nk);
  if (env.version >= 3) {
    const std::uint32_t nk = c.nk;
    const std::uint32_t rows = r.count("the feature motion's direction count", static_cast<size_t>(12) * nk);
    if (rows > 3 * nk) r.fail(fmt::format("{} feature motion directions for {} feature coordinates", rows, 3 * nk));
    MatrixXfR B(rows, 3 * nk);
    r.bytes(B.data(), static_cast<size_t>(B.size()) * 4, "the feature motion");
    if (!B.allFinite()) r.fail("the feature motion has a non-finite entry");
    m.feature_motion = B;
  }
  if (!r.at_end()) r.fail("unexpected bytes at the end of the payload");
  index_blocks(m);
  return m;
}

void write_model(const std::filesystem::path& path, const FaceModel& model) {
  const std::string bytes = model_bytes(model);
  write_file_atomic(path, [&](std::ostream& os) { os.write(bytes.data(), static_cast<std::streamsize>(bytes.size())); });
}

FaceModel read_model(const std::filesystem::path& path) { return parse_model(read_file_bytes(path), path); }

std::string model_summary_json(const FaceModel& model, std::uintmax_t file_bytes) {
  nlohmann::ordered_json j;
  j["format"] = "hanimface model";
  j["version"] = kVersion;
  j["loe"] = model.loe;
  j["variant"] = variant_name(model.variant);
  j["vertices"] = model.num_vertices();
  j["polygons"] = model.mesh.num_polygons();
  j["mesh_hash"] = fmt::format("{:016x}", position_hash(model.mesh.V));
  j["feature_points"] = model.num_features();
  j["rigid_vertices"] = model.rigid_vertices.size();
  size_t entries = 0;
  for (const auto& b : model.blocks) entries += static_cast<size_t>(b.A.size());
  j["operator_floats"] = entries;
  size_t mode_entries = 0;
  for (const auto& mode : model.correction.modes) mode_entries += mode.vertices.size();
  j["correction_modes"] = model.correction.num_modes();
  j["correction_vertex_entries"] = mode_entries;
  j["feature_motion_directions"] = model.feature_motion.rows();
  if (file_bytes) j["file_bytes"] = file_bytes;
  auto& regions = j["regions"] = nlohmann::ordered_json::array();
  for (const auto& b : model.blocks) {
    regions.push_back({{"name", model.region_names[static_cast<size_t>(b.region)]},
                       {"feature_vertex", model.feature_vertices[static_cast<size_t>(b.region)]},
                       {"vertices", b.vertices.size()},
                       {"boundary_vertices", b.num_boundary},
                       {"drivers", b.drivers.size()}});
  }
  return j.dump(2) + "\n";
}

void write_tracks_csv(const std::filesystem::path& path, const Tracks& tracks) {
  const bool rigid = !tracks.poses.empty();
  // The points the tracks do not observe are left out, as read_tracks_csv reads them.
  auto given = [&](size_t j) { return tracks.observed.empty() || tracks.observed[j]; };
  write_file_atomic(path, [&](std::ostream& os) {
    os << "frame";
    for (size_t j = 0; j < tracks.names.size(); ++j)
      if (given(j)) os << ',' << tracks.names[j] << "_x," << tracks.names[j] << "_y," << tracks.names[j] << "_z";
    if (rigid) os << ",rigid_qw,rigid_qx,rigid_qy,rigid_qz,rigid_tx,rigid_ty,rigid_tz";
    os << '\n';
    std::string line;
    for (int k = 0; k < tracks.num_frames(); ++k) {
      line = fmt::format("{}", k < static_cast<int>(tracks.frames.size()) ? tracks.frames[static_cast<size_t>(k)] : k);
      for (Eigen::Index c = 0; c < tracks.positions.cols(); ++c)
        if (given(static_cast<size_t>(c / 3))) line += fmt::format(",{}", tracks.positions(k, c));
      if (rigid) {
        const RigidPose& p = tracks.poses[static_cast<size_t>(k)];
        line += fmt::format(",{},{},{},{},{},{},{}", p.rotation.w(), p.rotation.x(), p.rotation.y(), p.rotation.z(),
                            p.translation.x(), p.translation.y(), p.translation.z());
      }
      os << line << '\n';
    }
  });
}

Tracks read_tracks_csv(const std::filesystem::path& path, const std::vector<std::string>& expected) {
  const std::string text = read_file_bytes(path);
  reject_bare_cr(text, path);
  std::istringstream in(text);
  std::string line;
  int line_no = 0;
  auto split = [](const std::string& s) {
    std::vector<std::string> out;
    size_t start = 0;
    while (true) {
      const size_t c = s.find(',', start);
      out.push_back(s.substr(start, c == std::string::npos ? std::string::npos : c - start));
      if (c == std::string::npos) break;
      start = c + 1;
    }
    for (auto& f : out) {
      while (!f.empty() && (f.back() == '\r' || f.back() == ' ')) f.pop_back();
      while (!f.empty() && f.front() == ' ') f.erase(f.begin());
    }
    return out;
  };
  if (!std::getline(in, line)) throw ParseError(path, at_line(1), "empty file: expected a header 'frame,<region>_x,...'");
  ++line_no;
  const auto header = split(line);
  if (header.empty() || header[0] != "frame") throw ParseError(path, at_line(1), "the first column must be 'frame'");
  size_t cols = header.size() - 1;
  const char* rigid_names[7] = {"rigid_qw", "rigid_qx", "rigid_qy", "rigid_qz", "rigid_tx", "rigid_ty", "rigid_tz"};
  bool rigid = cols >= 7 && header[header.size() - 7] == rigid_names[0];
  if (rigid) {
    for (int i = 0; i < 7; ++i)
      if (header[header.size() - 7 + static_cast<size_t>(i)] != rigid_names[i])
        throw ParseError(path, at_line(1),
                         fmt::format("expected rigid column '{}', found '{}'", rigid_names[i],
                                     excerpt(header[header.size() - 7 + static_cast<size_t>(i)])));
    cols -= 7;
  }
  if (cols % 3 != 0 || cols == 0)
    throw ParseError(path, at_line(1), fmt::format("{} position columns: expected <region>_x,_y,_z triples", cols));
  Tracks t;
  for (size_t j = 0; j < cols / 3; ++j) {
    const std::string& x = header[1 + 3 * j];
    if (x.size() < 3 || x.substr(x.size() - 2) != "_x")
      throw ParseError(path, at_line(1), fmt::format("column {} '{}' should be <region>_x", 2 + 3 * j, excerpt(x)));
    const std::string name = x.substr(0, x.size() - 2);
    if (header[2 + 3 * j] != name + "_y" || header[3 + 3 * j] != name + "_z")
      throw ParseError(path, at_line(1),
                       fmt::format("columns {}-{} should be {}_y,{}_z", 3 + 3 * j, 4 + 3 * j, excerpt(name), excerpt(name)));
    // A region named twice is malformed whether or not a model is given (its columns would
    // disagree).
    if (std::find(t.names.begin(), t.names.end(), name) != t.names.end())
      throw ParseError(path, at_line(1),
                       fmt::format("column {} '{}_x': region '{}' has columns twice", 2 + 3 * j, excerpt(name), excerpt(name)));
    t.names.push_back(name);
  }
  // Against a model: the columns may name its regions in any order and leave some out (what a
  // tracker cannot see); every column must name one of them, once.
  std::vector<int> slot;  // the model's region of each triple
  if (!expected.empty()) {
    std::map<std::string, int> index;
    for (size_t k = 0; k < expected.size(); ++k) index.emplace(expected[k], static_cast<int>(k));
    for (size_t j = 0; j < t.names.size(); ++j) {
      const auto it = index.find(t.names[j]);
      if (it == index.end())
        throw ParseError(path, at_line(1),
                         fmt::format("column {} '{}_x' names no region of the model", 2 + 3 * j, excerpt(t.names[j])));
      slot.push_back(it->second);
    }
  }
  std::vector<std::vector<float>> rows;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty() || line == "\r") continue;
    const auto f = split(line);
    if (f.size() != header.size())
      throw ParseError(path, at_line(line_no), fmt::format("{} fields, the header has {}", f.size(), header.size()));
    std::vector<double> vals(f.size());
    for (size_t i = 0; i < f.size(); ++i) {
      const auto res = std::from_chars(f[i].data(), f[i].data() + f[i].size(), vals[i]);
      if (res.ec != std::errc() || res.ptr != f[i].data() + f[i].size() || !std::isfinite(vals[i]))
        throw ParseError(path, at_line(line_no),
                         fmt::format("column {} ('{}'): '{}' is not a finite number", i + 1, excerpt(header[i]), excerpt(f[i])));
      // Positions are stored as float (1e39 would silently become infinity); the pose is held to
      // the same range so that products with it stay finite.
      if (i >= 1 && std::abs(vals[i]) > std::numeric_limits<float>::max())
        throw ParseError(path, at_line(line_no),
                         fmt::format("column {} ('{}'): {} is outside the float range", i + 1, excerpt(header[i]), vals[i]));
    }
    t.frames.push_back(vals[0]);
    rows.emplace_back(vals.begin() + 1, vals.begin() + 1 + static_cast<std::ptrdiff_t>(cols));
    if (rigid) {
      RigidPose p;
      const size_t o = 1 + cols;
      Eigen::Quaterniond q(vals[o], vals[o + 1], vals[o + 2], vals[o + 3]);
      const double qn = q.coeffs().stableNorm();
      if (!(qn >= 1e-6)) throw ParseError(path, at_line(line_no), "rigid rotation quaternion has zero length");
      p.rotation = Eigen::Quaterniond(q.coeffs() / qn);
      p.translation = {vals[o + 4], vals[o + 5], vals[o + 6]};
      t.poses.push_back(p);
    }
  }
  if (rows.empty()) throw ParseError(path, at_line(line_no + 1), "no frames after the header");
  if (expected.empty()) {
    t.positions.resize(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(cols));
    for (size_t k = 0; k < rows.size(); ++k)
      for (size_t c = 0; c < cols; ++c) t.positions(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(c)) = rows[k][c];
    return t;
  }
  // In the model's order, the regions left out at zero and flagged.
  t.names = expected;
  t.positions.setZero(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(3 * expected.size()));
  std::vector<char> observed(expected.size(), 0);
  for (size_t j = 0; j < slot.size(); ++j) {
    observed[static_cast<size_t>(slot[j])] = 1;
    for (size_t k = 0; k < rows.size(); ++k)
      for (size_t c = 0; c < 3; ++c)
        t.positions(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(3 * slot[j] + static_cast<int>(c))) =
            rows[k][3 * j + c];
  }
  if (std::find(observed.begin(), observed.end(), 0) != observed.end()) t.observed = std::move(observed);
  return t;
}

}  // namespace hanimface
