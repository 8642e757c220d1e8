#include "hanimface/gltf/gltf_read.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/warning.hpp"
#include "hanimface/io/file.hpp"

// The implementation lives in Debian's libtinygltf (built with its default options: stb_image,
// stb_image_write and the default file-system callbacks), so no implementation macro here.
#include <tiny_gltf.h>

#include <fmt/format.h>
#include <meshoptimizer.h>
#include <nlohmann/json.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <bit>
#include <cctype>
#include <climits>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <utility>

namespace hanimface {

namespace {

namespace fs = std::filesystem;

/// Textures are not needed: skip decoding them (and do not fail on images stb cannot read).
bool skip_image(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int, void*) {
  return true;
}

/// tinygltf's error or warning text as part of one message: lines joined by ';', data URIs (their
/// payload can be megabytes) cut to their head, nlohmann's tags gone, and at most 500 bytes.
std::string trim(std::string s) {
  // A data URI runs to white space or a quote (it holds ';' and ',' itself).
  for (size_t at = s.find("data:"); at != std::string::npos; at = s.find("data:", at + 1)) {
    size_t end = at;
    while (end < s.size() && !std::isspace(static_cast<unsigned char>(s[end])) && s[end] != '"' && s[end] != '\'') ++end;
    if (end - at > 48) s = s.substr(0, at + 40) + fmt::format("...({} bytes)", end - at) + s.substr(end);
  }
  while (!s.empty() && (s.back() == '\n' || s.back() == '\r' || s.back() == ' ')) s.pop_back();
  for (char& c : s)
    if (c == '\n') c = ';';
  return excerpt(json_error_message(s), 500);
}

// ---- Checks before tinygltf sees the file ----------------------------------------------------

/// glTF nests a handful of levels (root, meshes, primitives, attributes); `extras` may nest more.
/// tinygltf converts JSON to its values recursively, so 15,000 levels overflow the stack.
constexpr int kMaxJsonDepth = 128;
/// External buffers are read whole; a larger file is refused before reading.
constexpr std::uintmax_t kMaxExternalBytes = std::uintmax_t{1} << 32;

/// The JSON text of a .gltf, or of a .glb's first chunk, and its offset in the file.
struct JsonText {
  std::string_view text;
  size_t offset = 0;
};

JsonText json_text(const std::string& bytes, bool glb, const fs::path& path) {
  if (!glb) return {bytes, 0};
  const auto u32 = [&](size_t at) {
    std::uint32_t v;
    std::memcpy(&v, bytes.data() + at, 4);
    return v;
  };
  if (bytes.size() < 20 || bytes.compare(0, 4, "glTF") != 0)
    throw ParseError(path, at_byte(0), "not a GLB file: expected the magic 'glTF' and a 20-byte header");
  if (u32(4) != 2) throw ParseError(path, at_byte(4), fmt::format("GLB version {} is not supported (expected 2)", u32(4)));
  if (u32(16) != 0x4E4F534Au) throw ParseError(path, at_byte(16), "the first GLB chunk is not of type JSON");
  if (u32(12) > bytes.size() - 20)
    throw ParseError(path, at_byte(12),
                     fmt::format("the JSON chunk announces {} bytes, {} follow its header", u32(12), bytes.size() - 20));
  return {std::string_view(bytes).substr(20, u32(12)), 20};
}

/// ParseError at the byte where the JSON nests deeper than kMaxJsonDepth.
void check_json_depth(const JsonText& json, const fs::path& path) {
  int depth = 0;
  bool in_string = false;
  const std::string_view t = json.text;
  for (size_t i = 0; i < t.size(); ++i) {
    const char c = t[i];
    if (in_string) {
      if (c == '\\') ++i;
      else if (c == '"') in_string = false;
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > kMaxJsonDepth)
        throw ParseError(path, at_byte(static_cast<std::int64_t>(json.offset + i)),
                         fmt::format("JSON nested deeper than {} levels", kMaxJsonDepth));
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    }
  }
}

std::string percent_decoded(std::string_view uri) {
  std::string out;
  for (size_t i = 0; i < uri.size(); ++i) {
    const auto hex = [](char c) { return std::isxdigit(static_cast<unsigned char>(c)) != 0; };
    if (uri[i] == '%' && i + 2 < uri.size() && hex(uri[i + 1]) && hex(uri[i + 2])) {
      out += static_cast<char>(std::stoi(std::string(uri.substr(i + 1, 2)), nullptr, 16));
      i += 2;
    } else {
      out += uri[i];
    }
  }
  return out;
}

/// Whether `file` (absolute) lies inside `folder` (canonical), symbolic links resolved.
bool inside(const fs::path& file, const fs::path& folder) {
  std::error_code ec;
  const fs::path real = fs::weakly_canonical(file, ec);
  if (ec) return false;
  const auto [f, r] = std::mismatch(folder.begin(), folder.end(), real.begin(), real.end());
  return f == folder.end() && r != real.end();
}

/// A buffer URI names a file in the glTF's folder or below: a relative path without a scheme.
/// Anything else (an absolute path, '..' out of the folder, file:, http:) could make the reader
/// return another file's bytes as vertex positions, so it is refused.
void check_buffer_uris(const JsonText& json, const fs::path& path, const fs::path& folder) {
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(json.text);
  } catch (const nlohmann::json::parse_error& e) {
    throw ParseError(path, at_byte(static_cast<std::int64_t>(json.offset + e.byte)),
                     "invalid JSON: " + json_error_message(e.what(), json.offset > 0));
  }
  if (!doc.is_object() || !doc.contains("buffers") || !doc["buffers"].is_array()) return;
  const nlohmann::json& buffers = doc["buffers"];
  for (size_t i = 0; i < buffers.size(); ++i) {
    if (!buffers[i].is_object() || !buffers[i].contains("uri") || !buffers[i]["uri"].is_string()) continue;
    const std::string uri = buffers[i]["uri"].get<std::string>();
    if (uri.rfind("data:", 0) == 0) continue;
    const std::string name = percent_decoded(uri);
    const size_t colon = name.find(':'), slash = name.find_first_of("/\\");
    const bool scheme = colon != std::string::npos && (slash == std::string::npos || colon < slash);
    if (scheme || name.empty() || name[0] == '/' || name[0] == '\\')
      throw ParseError(path, fmt::format("buffers[{}].uri", i),
                       fmt::format("'{}' is not a relative path: only files inside the glTF's folder are read", excerpt(uri)));
    if (!inside(folder / name, folder))
      throw ParseError(path, fmt::format("buffers[{}].uri", i),
                       fmt::format("'{}' leads outside the glTF's folder: only files inside it are read", excerpt(uri)));
  }
}

/// tinygltf's file callbacks confined to one folder: the check above, once more where the files
/// are opened (tinygltf also tries each URI relative to the working folder).
struct Confinement {
  fs::path folder;
};

bool confined_exists(const std::string& file, void* user) {
  const auto* c = static_cast<const Confinement*>(user);
  std::error_code ec;
  return inside(fs::path(file), c->folder) && fs::is_regular_file(file, ec);
}

std::string confined_expand(const std::string& file, void*) { return file; }

bool confined_read(std::vector<unsigned char>* out, std::string* err, const std::string& file, void* user) {
  const auto* c = static_cast<const Confinement*>(user);
  std::error_code ec;
  if (!inside(fs::path(file), c->folder)) {
    if (err) *err += "outside the glTF's folder";
    return false;
  }
  const std::uintmax_t size = fs::file_size(file, ec);
  if (ec || size > kMaxExternalBytes) {
    if (err) *err += ec ? "cannot determine its size" : "larger than 4 GiB";
    return false;
  }
  std::ifstream in(file, std::ios::binary);
  out->resize(static_cast<size_t>(size));
  if (!in || (size > 0 && !in.read(reinterpret_cast<char*>(out->data()), static_cast<std::streamsize>(size)))) {
    if (err) *err += "cannot read it";
    return false;
  }
  return true;
}

bool no_write(std::string* err, const std::string&, const std::vector<unsigned char>&, void*) {
  if (err) *err += "writing is disabled";
  return false;
}

const char* type_name(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR:
      return "SCALAR";
    case TINYGLTF_TYPE_VEC2:
      return "VEC2";
    case TINYGLTF_TYPE_VEC3:
      return "VEC3";
    case TINYGLTF_TYPE_VEC4:
      return "VEC4";
    case TINYGLTF_TYPE_MAT2:
      return "MAT2";
    case TINYGLTF_TYPE_MAT3:
      return "MAT3";
    case TINYGLTF_TYPE_MAT4:
      return "MAT4";
    default:
      return "unknown type";
  }
}

int component_size(int ct) {
  switch (ct) {
    case TINYGLTF_COMPONENT_TYPE_BYTE:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
      return 1;
    case TINYGLTF_COMPONENT_TYPE_SHORT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT:
      return 2;
    case TINYGLTF_COMPONENT_TYPE_INT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
    case TINYGLTF_COMPONENT_TYPE_FLOAT:
      return 4;
    case TINYGLTF_COMPONENT_TYPE_DOUBLE:
      return 8;
    default:
      return 0;
  }
}

int type_components(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR:
      return 1;
    case TINYGLTF_TYPE_VEC2:
      return 2;
    case TINYGLTF_TYPE_VEC3:
      return 3;
    case TINYGLTF_TYPE_VEC4:
      return 4;
    case TINYGLTF_TYPE_MAT4:  // inverse bind matrices (float, so no column padding)
      return 16;
    default:
      return 0;
  }
}

/// One little-endian component as double; integers normalized as the glTF spec says when asked.
double component(const unsigned char* p, int ct, bool normalized) {
  auto le = [p](auto x) {
    unsigned char b[sizeof(x)];
    std::memcpy(b, p, sizeof(x));
    if constexpr (std::endian::native == std::endian::big) std::reverse(b, b + sizeof(x));
    std::memcpy(&x, b, sizeof(x));
    return x;
  };
  switch (ct) {
    case TINYGLTF_COMPONENT_TYPE_BYTE: {
      const double c = le(std::int8_t{});
      return normalized ? std::max(c / 127.0, -1.0) : c;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: {
      const double c = le(std::uint8_t{});
      return normalized ? c / 255.0 : c;
    }
    case TINYGLTF_COMPONENT_TYPE_SHORT: {
      const double c = le(std::int16_t{});
      return normalized ? std::max(c / 32767.0, -1.0) : c;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
      const double c = le(std::uint16_t{});
      return normalized ? c / 65535.0 : c;
    }
    case TINYGLTF_COMPONENT_TYPE_INT: {
      const double c = le(std::int32_t{});
      return normalized ? std::max(c / 2147483647.0, -1.0) : c;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
      const double c = le(std::uint32_t{});
      return normalized ? c / 4294967295.0 : c;
    }
    case TINYGLTF_COMPONENT_TYPE_FLOAT:
      return le(float{});
    case TINYGLTF_COMPONENT_TYPE_DOUBLE:
      return le(double{});
    default:
      return 0.0;
  }
}

class Reader {
 public:
  Reader(const fs::path& path, const tinygltf::Model& model, std::string warn, size_t data_bytes)
      : path_(path),
        m_(model),
        warn_(trim(std::move(warn))),
        budget_(4 * data_bytes + (size_t{1} << 20)),
        no_view_limit_(std::max<size_t>(data_bytes, 4096)) {}

  [[noreturn]] void fail(const std::string& where, const std::string& what) const {
    throw ParseError(path_, where, warn_.empty() ? what : fmt::format("{} (tinygltf warnings: {})", what, warn_));
  }

  /// Accessor `index` as count * components doubles. `what` names the use for messages;
  /// `types` lists the accepted types; integer components are accepted only when `integers`.
  std::vector<double> read(int index, const std::string& what, std::initializer_list<int> types, bool integers,
                           int* components = nullptr) const {
    const std::string where = fmt::format("accessor {}", index);
    if (index < 0 || static_cast<size_t>(index) >= m_.accessors.size())
      fail("", fmt::format("{} refers to accessor {}, but there are {} accessors", what, index, m_.accessors.size()));
    const tinygltf::Accessor& a = m_.accessors[static_cast<size_t>(index)];
    if (std::find(types.begin(), types.end(), a.type) == types.end()) {
      std::string expected;
      for (int t : types) expected += (expected.empty() ? "" : " or ") + std::string(type_name(t));
      fail(where, fmt::format("{} must be {}, not {}", what, expected, type_name(a.type)));
    }
    const int nc = type_components(a.type);
    const int cs = component_size(a.componentType);
    if (cs == 0) fail(where, fmt::format("{} has an invalid componentType {}", what, a.componentType));
    const bool is_float = a.componentType == TINYGLTF_COMPONENT_TYPE_FLOAT || a.componentType == TINYGLTF_COMPONENT_TYPE_DOUBLE;
    if (!is_float && !integers)
      fail(where, fmt::format("{} must have float components, not componentType {}", what, a.componentType));
    if (components) *components = nc;
    const size_t elem = static_cast<size_t>(nc) * static_cast<size_t>(cs);

    // All zeros (then usually sparse) without a bufferView: no data backs the count, so it is held
    // to the file's size (a sparse morph target has as many elements as POSITION, whose data is in
    // the file).
    if (a.bufferView < 0 && a.count > no_view_limit_)
      fail(where,
           fmt::format("{} has count {} but no bufferView (at most {} for a file of this size)", what, a.count, no_view_limit_));
    // Elements read over all accessors (several primitives may read one large accessor) stay
    // within a multiple of the file's bytes, so a small file cannot ask for gigabytes; a
    // compressed view is decoded first, as its decoded bytes count.
    if (a.bufferView >= 0 && static_cast<size_t>(a.bufferView) < m_.bufferViews.size() &&
        m_.bufferViews[static_cast<size_t>(a.bufferView)].extensions.count("EXT_meshopt_compression"))
      meshopt_view(a.bufferView);
    if (a.count > budget_ / static_cast<size_t>(nc) - spent_ / static_cast<size_t>(nc))
      fail(where, fmt::format("{} ({} elements) would take the values read from this file beyond {}, 4 per byte of "
                              "its data",
                              what, a.count, budget_));
    spent_ += a.count * static_cast<size_t>(nc);
    std::vector<double> out;
    if (a.bufferView < 0) {
      out.assign(a.count * static_cast<size_t>(nc), 0.0);
    } else {
      const auto [data, avail, stride] = view(a.bufferView, what, where, elem);
      if (a.byteOffset > avail)
        fail(where, fmt::format("{} byteOffset {} is past the end of its bufferView", what, a.byteOffset));
      const size_t room = avail - a.byteOffset;
      if (a.count > 0 && (room < elem || (a.count - 1) > (room - elem) / stride))
        fail(where, fmt::format("{} ({} elements of {} bytes, stride {}, at offset {}) runs past the end of its "
                                "bufferView ({} bytes)",
                                what, a.count, elem, stride, a.byteOffset, avail));
      out.resize(a.count * static_cast<size_t>(nc));
      const unsigned char* base = data + a.byteOffset;
      for (size_t i = 0; i < a.count; ++i)
        for (int c = 0; c < nc; ++c)
          out[i * nc + c] = component(base + i * stride + static_cast<size_t>(c) * cs, a.componentType, a.normalized);
    }

    if (a.sparse.isSparse) {
      const auto& sp = a.sparse;
      if (sp.count < 1 || static_cast<size_t>(sp.count) > a.count)
        fail(where, fmt::format("{} has sparse count {} for {} elements", what, sp.count, a.count));
      const size_t n = static_cast<size_t>(sp.count);
      const int ict = sp.indices.componentType;
      if (ict != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && ict != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
          ict != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
        fail(where, fmt::format("{} has sparse indices of invalid componentType {}", what, ict));
      const size_t ics = static_cast<size_t>(component_size(ict));
      if (sp.indices.byteOffset < 0 || sp.values.byteOffset < 0)
        fail(where, fmt::format("{} has a negative sparse byteOffset", what));
      const auto [idata, iavail, istride] = view(sp.indices.bufferView, what + " sparse indices", where, ics);
      const auto [vdata, vavail, vstride] = view(sp.values.bufferView, what + " sparse values", where, elem);
      (void)istride;
      (void)vstride;
      const size_t ioff = static_cast<size_t>(sp.indices.byteOffset), voff = static_cast<size_t>(sp.values.byteOffset);
      if (ioff > iavail || (iavail - ioff) / ics < n)
        fail(where, fmt::format("{} sparse indices run past the end of their bufferView", what));
      if (voff > vavail || (vavail - voff) / elem < n)
        fail(where, fmt::format("{} sparse values run past the end of their bufferView", what));
      for (size_t j = 0; j < n; ++j) {
        const double id = component(idata + ioff + j * ics, ict, false);
        if (id >= static_cast<double>(a.count))
          fail(where, fmt::format("{} sparse index {} is out of range for {} elements", what, id, a.count));
        const size_t i = static_cast<size_t>(id);
        for (int c = 0; c < nc; ++c)
          out[i * nc + c] = component(vdata + voff + j * elem + static_cast<size_t>(c) * cs, a.componentType, a.normalized);
      }
    }
    return out;
  }

  /// Accessor element count (after checking the index).
  size_t count(int index, const std::string& what) const {
    if (index < 0 || static_cast<size_t>(index) >= m_.accessors.size())
      fail("", fmt::format("{} refers to accessor {}, but there are {} accessors", what, index, m_.accessors.size()));
    return m_.accessors[static_cast<size_t>(index)].count;
  }

  const tinygltf::Model& model() const { return m_; }
  const fs::path& path() const { return path_; }

 private:
  struct View {
    const unsigned char* data;
    size_t size;
    size_t stride;
  };

  View view(int index, const std::string& what, const std::string& where, size_t elem) const {
    if (index < 0 || static_cast<size_t>(index) >= m_.bufferViews.size())
      fail(where, fmt::format("{} refers to bufferView {}, but there are {}", what, index, m_.bufferViews.size()));
    const tinygltf::BufferView& bv = m_.bufferViews[static_cast<size_t>(index)];
    if (bv.extensions.count("EXT_meshopt_compression")) {
      const std::vector<unsigned char>& data = meshopt_view(index);
      size_t stride = elem;
      if (bv.byteStride != 0) stride = bv.byteStride;
      return {data.data(), data.size(), stride};
    }
    if (bv.buffer < 0 || static_cast<size_t>(bv.buffer) >= m_.buffers.size())
      fail(fmt::format("bufferView {}", index),
           fmt::format("refers to buffer {}, but there are {}", bv.buffer, m_.buffers.size()));
    const std::vector<unsigned char>& buf = m_.buffers[static_cast<size_t>(bv.buffer)].data;
    if (bv.byteOffset > buf.size() || bv.byteLength > buf.size() - bv.byteOffset)
      fail(fmt::format("bufferView {}", index), fmt::format("bytes {}..{} are out of range of buffer {} ({} bytes)",
                                                            bv.byteOffset, bv.byteOffset + bv.byteLength, bv.buffer, buf.size()));
    size_t stride = elem;
    if (bv.byteStride != 0) {
      if (bv.byteStride < elem || bv.byteStride > 252)
        fail(fmt::format("bufferView {}", index),
             fmt::format("byteStride {} is invalid for {} elements of {} bytes", bv.byteStride, what, elem));
      stride = bv.byteStride;
    }
    return {buf.data() + bv.byteOffset, bv.byteLength, stride};
  }

  /// The bytes of a bufferView compressed with EXT_meshopt_compression, decoded once.
  const std::vector<unsigned char>& meshopt_view(int index) const {
    auto cached = decoded_.find(index);
    if (cached != decoded_.end()) return cached->second;
    const std::string where = fmt::format("bufferView {} EXT_meshopt_compression", index);
    const tinygltf::Value& ext = m_.bufferViews[static_cast<size_t>(index)].extensions.at("EXT_meshopt_compression");
    auto number = [&](const char* name, bool required, double fallback) {
      if (!ext.Has(name)) {
        if (required) fail(where, fmt::format("has no \"{}\"", name));
        return fallback;
      }
      const tinygltf::Value& v = ext.Get(name);
      if (!v.IsNumber() || v.GetNumberAsDouble() < 0 || v.GetNumberAsDouble() > 1e15 ||
          v.GetNumberAsDouble() != std::floor(v.GetNumberAsDouble()))
        fail(where, fmt::format("\"{}\" must be a non-negative integer", name));
      return v.GetNumberAsDouble();
    };
    auto text = [&](const char* name, const char* fallback) {
      if (!ext.Has(name)) return std::string(fallback);
      if (!ext.Get(name).IsString()) fail(where, fmt::format("\"{}\" must be a string", name));
      return ext.Get(name).Get<std::string>();
    };
    const size_t buffer = static_cast<size_t>(number("buffer", true, 0));
    const size_t offset = static_cast<size_t>(number("byteOffset", false, 0));
    const size_t length = static_cast<size_t>(number("byteLength", true, 0));
    const size_t stride = static_cast<size_t>(number("byteStride", true, 0));
    const size_t count = static_cast<size_t>(number("count", true, 0));
    const std::string mode = text("mode", ""), filter = text("filter", "NONE");
    if (buffer >= m_.buffers.size()) fail(where, fmt::format("refers to buffer {}, but there are {}", buffer, m_.buffers.size()));
    const std::vector<unsigned char>& src = m_.buffers[buffer].data;
    if (offset > src.size() || length > src.size() - offset)
      fail(where,
           fmt::format("bytes {}..{} are out of range of buffer {} ({} bytes)", offset, offset + length, buffer, src.size()));
    // The decoders' own preconditions (they assert rather than fail).
    if (mode == "ATTRIBUTES") {
      if (stride == 0 || stride > 256 || stride % 4 != 0)
        fail(where, fmt::format("byteStride {} must be a multiple of 4 up to 256 for ATTRIBUTES", stride));
    } else if (mode == "TRIANGLES" || mode == "INDICES") {
      if (stride != 2 && stride != 4) fail(where, fmt::format("byteStride {} must be 2 or 4 for {}", stride, mode));
      if (mode == "TRIANGLES" && count % 3 != 0) fail(where, fmt::format("count {} is not a multiple of 3 for TRIANGLES", count));
    } else {
      fail(where, fmt::format("unknown mode '{}' (expected ATTRIBUTES, TRIANGLES or INDICES)", mode));
    }
    if (filter != "NONE" && mode != "ATTRIBUTES") fail(where, fmt::format("filter {} needs mode ATTRIBUTES", filter));
    if ((filter == "OCTAHEDRAL" && stride != 4 && stride != 8) || (filter == "QUATERNION" && stride != 8))
      fail(where, fmt::format("byteStride {} does not fit filter {}", stride, filter));
    if (filter != "NONE" && filter != "OCTAHEDRAL" && filter != "QUATERNION" && filter != "EXPONENTIAL")
      fail(where, fmt::format("unknown filter '{}'", filter));
    // Each element takes at least a bit of the encoded stream plus a fixed overhead, so a count
    // far beyond the encoded size is a lie: refuse it before allocating.
    if (count > (size_t{1} << 28) || count * stride > (size_t{1} << 31) || (count > 0 && length == 0))
      fail(where, fmt::format("count {} x byteStride {} is too large for {} encoded bytes", count, stride, length));
    const size_t bv_length = m_.bufferViews[static_cast<size_t>(index)].byteLength;
    if (count * stride != bv_length)
      fail(where, fmt::format("decodes to {} bytes ({} x {}), but the bufferView's byteLength is {}", count * stride, count,
                              stride, bv_length));
    std::vector<unsigned char> out(count * stride);
    const unsigned char* in = src.data() + offset;
    int rc = 0;
    if (mode == "ATTRIBUTES") rc = meshopt_decodeVertexBuffer(out.data(), count, stride, in, length);
    else if (mode == "TRIANGLES") rc = meshopt_decodeIndexBuffer(out.data(), count, stride, in, length);
    else rc = meshopt_decodeIndexSequence(out.data(), count, stride, in, length);
    if (rc != 0) fail(where, fmt::format("the {} data does not decode (meshoptimizer error {})", mode, rc));
    if (filter == "OCTAHEDRAL") meshopt_decodeFilterOct(out.data(), count, stride);
    else if (filter == "QUATERNION") meshopt_decodeFilterQuat(out.data(), count, stride);
    else if (filter == "EXPONENTIAL") meshopt_decodeFilterExp(out.data(), count, stride);
    // Decoded data backs values as the file's own bytes do: meshopt packs runs of zeros (a dense
    // morph target's) far below 4 values per byte, and the decode itself was bounded above.
    budget_ += 4 * out.size();
    return decoded_.emplace(index, std::move(out)).first->second;
  }

  const fs::path& path_;
  const tinygltf::Model& m_;
  std::string warn_;
  mutable size_t budget_;
  size_t no_view_limit_;
  mutable size_t spent_ = 0;
  mutable std::map<int, std::vector<unsigned char>> decoded_;
};

/// EXT_meshopt_compression files keep their compressed bytes in one buffer and declare the
/// uncompressed layout in a "fallback" buffer with no data and no uri, which tinygltf 2.7 cannot
/// load (it reads a uri-less buffer of a GLB from the BIN chunk and fails when the fallback is
/// larger, and requires a uri in a .gltf). Such buffers get a 1-byte data URI before tinygltf
/// parses the JSON; no accessor may read them (the bufferViews over them are decoded from their
/// extension). Returns the bytes unchanged when there is nothing to patch.
std::string patch_meshopt_fallback(const std::string& bytes, bool glb) {
  if (bytes.find("EXT_meshopt_compression") == std::string::npos) return bytes;
  std::string json_text;
  size_t json_at = 0, json_len = 0;
  if (glb) {
    // 12-byte header, then the JSON chunk: u32 length, u32 type, data.
    if (bytes.size() < 20) return bytes;  // tinygltf reports the broken header
    auto u32 = [&](size_t at) {
      std::uint32_t v;
      std::memcpy(&v, bytes.data() + at, 4);
      return static_cast<size_t>(v);
    };
    json_len = u32(12);
    json_at = 20;
    if (u32(16) != 0x4E4F534Au || json_len > bytes.size() - json_at) return bytes;
    json_text = bytes.substr(json_at, json_len);
  } else {
    json_text = bytes;
  }
  nlohmann::json doc = nlohmann::json::parse(json_text, nullptr, false);
  if (doc.is_discarded() || !doc.is_object() || !doc.contains("buffers") || !doc["buffers"].is_array()) return bytes;
  bool patched = false;
  for (auto& b : doc["buffers"]) {
    if (!b.is_object() || b.contains("uri")) continue;
    const auto ext = b.find("extensions");
    if (ext == b.end() || !ext->is_object() || !ext->contains("EXT_meshopt_compression")) continue;
    const auto& m = (*ext)["EXT_meshopt_compression"];
    if (!m.is_object() || !m.contains("fallback") || m["fallback"] != true) continue;
    b["uri"] = "data:application/octet-stream;base64,AA==";
    b["byteLength"] = 1;
    patched = true;
  }
  if (!patched) return bytes;
  std::string text = doc.dump();
  if (!glb) return text;
  while (text.size() % 4) text += ' ';
  std::string out = bytes.substr(0, 12);
  const std::uint32_t len = static_cast<std::uint32_t>(text.size()), type = 0x4E4F534Au;
  out.append(reinterpret_cast<const char*>(&len), 4);
  out.append(reinterpret_cast<const char*>(&type), 4);
  out += text;
  out += bytes.substr(json_at + json_len);
  // The header's total keeps its difference from the real size, so a truncated file stays one.
  std::uint32_t total;
  std::memcpy(&total, bytes.data() + 8, 4);
  total = static_cast<std::uint32_t>(total + text.size() - json_len);
  std::memcpy(out.data() + 8, &total, 4);
  return out;
}

/// The local transform of node `n` (matrix, or translation * rotation * scale).
Eigen::Matrix4d local_transform(const Reader& r, int n) {
  const tinygltf::Node& node = r.model().nodes[static_cast<size_t>(n)];
  const std::string where = fmt::format("node {}", n);
  Eigen::Matrix4d local = Eigen::Matrix4d::Identity();
  if (!node.matrix.empty()) {
    if (node.matrix.size() != 16) r.fail(where, fmt::format("matrix has {} numbers, expected 16", node.matrix.size()));
    for (int i = 0; i < 16; ++i) local(i % 4, i / 4) = node.matrix[static_cast<size_t>(i)];  // column-major
  } else {
    if (!node.translation.empty() && node.translation.size() != 3) r.fail(where, "translation must have 3 numbers");
    if (!node.rotation.empty() && node.rotation.size() != 4) r.fail(where, "rotation must have 4 numbers");
    if (!node.scale.empty() && node.scale.size() != 3) r.fail(where, "scale must have 3 numbers");
    Eigen::Affine3d t = Eigen::Affine3d::Identity();
    if (!node.translation.empty()) t.translate(Eigen::Vector3d(node.translation[0], node.translation[1], node.translation[2]));
    if (!node.rotation.empty()) {
      Eigen::Quaterniond q(node.rotation[3], node.rotation[0], node.rotation[1], node.rotation[2]);
      if (!(q.norm() > 1e-6)) r.fail(where, "rotation is not a unit quaternion");
      t.rotate(q.normalized());
    }
    if (!node.scale.empty()) t.scale(Eigen::Vector3d(node.scale[0], node.scale[1], node.scale[2]));
    local = t.matrix();
  }
  if (!local.allFinite()) r.fail(where, "transform is not finite");
  return local;
}

/// World transforms of the file's nodes, each made once from its parent's (a skin's joints and
/// the mesh nodes ask for many; a deep or wide hierarchy stays linear in the node count).
class NodeWorlds {
 public:
  explicit NodeWorlds(const Reader& r) : r_(r) {
    const auto& nodes = r.model().nodes;
    parent_.assign(nodes.size(), -1);
    for (size_t n = 0; n < nodes.size(); ++n)
      for (int c : nodes[n].children)
        if (c >= 0 && static_cast<size_t>(c) < nodes.size()) {
          if (parent_[static_cast<size_t>(c)] >= 0 && parent_[static_cast<size_t>(c)] != static_cast<int>(n))
            r.fail(fmt::format("node {}", c), "has two parents");
          parent_[static_cast<size_t>(c)] = static_cast<int>(n);
        }
    world_.resize(nodes.size());
    done_.assign(nodes.size(), 0);
  }

  /// The product of node `index`'s and its ancestors' local transforms.
  const Eigen::Matrix4d& operator()(int index) {
    std::vector<int> chain;  // from `index` up to the first ancestor already known
    for (int n = index; n >= 0 && !done_[static_cast<size_t>(n)]; n = parent_[static_cast<size_t>(n)]) {
      if (chain.size() > parent_.size()) r_.fail(fmt::format("node {}", index), "its ancestors form a cycle");
      chain.push_back(n);
    }
    for (auto it = chain.rbegin(); it != chain.rend(); ++it) {
      const int p = parent_[static_cast<size_t>(*it)];
      world_[static_cast<size_t>(*it)] =
          p >= 0 ? Eigen::Matrix4d(world_[static_cast<size_t>(p)] * local_transform(r_, *it)) : local_transform(r_, *it);
      done_[static_cast<size_t>(*it)] = 1;
    }
    return world_[static_cast<size_t>(index)];
  }

 private:
  const Reader& r_;
  std::vector<int> parent_;
  std::vector<Eigen::Matrix4d> world_;
  std::vector<char> done_;
};

/// Target names from extras.targetNames; empty, missing and duplicate names become target_<i>.
std::vector<std::string> target_names(const tinygltf::Mesh& mesh, size_t n) {
  std::vector<std::string> names(n);
  auto take = [&](const tinygltf::Value& extras) {
    if (!extras.IsObject() || !extras.Has("targetNames")) return false;
    const tinygltf::Value& arr = extras.Get("targetNames");
    if (!arr.IsArray()) return false;
    for (size_t i = 0; i < n && i < arr.ArrayLen(); ++i)
      if (arr.Get(static_cast<int>(i)).IsString()) names[i] = arr.Get(static_cast<int>(i)).Get<std::string>();
    return true;
  };
  if (!take(mesh.extras))
    for (const auto& prim : mesh.primitives)
      if (take(prim.extras)) break;
  std::set<std::string> used;
  for (size_t i = 0; i < n; ++i) {
    if (names[i].empty() || used.count(names[i])) {
      std::string base = fmt::format("target_{}", i), name = base;
      for (int k = 2; used.count(name); ++k) name = fmt::format("{}_{}", base, k);
      names[i] = name;
    }
    used.insert(names[i]);
  }
  return names;
}

/// The parsed file: its model, tinygltf's warnings, and the bytes of the file and its buffers.
struct Loaded {
  tinygltf::Model model;
  std::string warn;
  size_t data_bytes = 0;
};

Loaded load(const fs::path& path) {
  const std::string ext = lower_extension(path);
  if (ext != ".gltf" && ext != ".glb")
    throw ParseError(path, "", fmt::format("unknown glTF extension '{}', expected .gltf or .glb", excerpt(ext)));
  const std::string bytes = read_file_bytes(path);
  if (bytes.size() > UINT_MAX) throw ParseError(path, "", "file is larger than 4 GiB");

  const bool glb = ext == ".glb";
  const JsonText json = json_text(bytes, glb, path);
  check_json_depth(json, path);
  std::error_code ec;
  Confinement confinement{fs::weakly_canonical(fs::absolute(path, ec).parent_path(), ec)};
  if (ec) throw IoError(fmt::format("{}: cannot resolve its folder ({})", path.string(), ec.message()));
  check_buffer_uris(json, path, confinement.folder);

  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(&skip_image, nullptr);
  loader.SetFsCallbacks({&confined_exists, &confined_expand, &confined_read, &no_write, &confinement});
  Loaded loaded;
  tinygltf::Model& model = loaded.model;
  std::string err;
  std::string& warn = loaded.warn;
  const std::string base_dir = confinement.folder.string();
  bool ok = false;
  if (glb) {
    const std::string input = patch_meshopt_fallback(bytes, true);
    ok = loader.LoadBinaryFromMemory(&model, &err, &warn, reinterpret_cast<const unsigned char*>(input.data()),
                                     static_cast<unsigned int>(input.size()), base_dir);
  } else {
    const std::string input = patch_meshopt_fallback(bytes, false);
    ok = loader.LoadASCIIFromString(&model, &err, &warn, input.data(), static_cast<unsigned int>(input.size()), base_dir);
  }
  if (!ok) {
    std::string msg = "tinygltf cannot load the file: " + (trim(err).empty() ? std::string("unknown error") : trim(err));
    if (!trim(warn).empty()) msg += " (warnings: " + trim(warn) + ")";
    throw ParseError(path, "", msg);
  }
  loaded.data_bytes = bytes.size();
  for (const auto& b : model.buffers) loaded.data_bytes += b.data.size();
  return loaded;
}

/// The mesh nodes of the file, in node order (one entry for mesh 0 without a node when no node
/// has a mesh).
std::vector<GltfMeshNode> mesh_nodes(const Reader& r) {
  const tinygltf::Model& model = r.model();
  if (model.meshes.empty()) r.fail("", "the file has no mesh");
  auto describe = [&](int node, int mi) {
    GltfMeshNode n;
    n.node = node;
    n.mesh = mi;
    const tinygltf::Mesh& gm = model.meshes[static_cast<size_t>(mi)];
    n.mesh_name = gm.name;
    n.name = node >= 0 && !model.nodes[static_cast<size_t>(node)].name.empty() ? model.nodes[static_cast<size_t>(node)].name
             : !gm.name.empty()                                                ? gm.name
                                                                               : fmt::format("node {}", node);
    n.skinned = node >= 0 && model.nodes[static_cast<size_t>(node)].skin >= 0;
    size_t targets = 0;
    for (const auto& prim : gm.primitives) {
      const int mode = prim.mode < 0 ? TINYGLTF_MODE_TRIANGLES : prim.mode;
      if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP && mode != TINYGLTF_MODE_TRIANGLE_FAN) continue;
      auto pit = prim.attributes.find("POSITION");
      if (pit != prim.attributes.end()) n.vertices += r.count(pit->second, fmt::format("mesh {} POSITION", mi));
      targets = std::max(targets, prim.targets.size());
    }
    n.target_names = target_names(gm, targets);
    return n;
  };
  std::vector<GltfMeshNode> nodes;
  for (size_t n = 0; n < model.nodes.size(); ++n) {
    const int mi = model.nodes[n].mesh;
    if (mi < 0) continue;
    if (static_cast<size_t>(mi) >= model.meshes.size())
      r.fail(fmt::format("node {}", n), fmt::format("refers to mesh {}, but there are {}", mi, model.meshes.size()));
    nodes.push_back(describe(static_cast<int>(n), mi));
  }
  if (nodes.empty()) nodes.push_back(describe(-1, 0));
  return nodes;
}

/// Names for a message: the first few, then how many more.
std::string abridged(const std::vector<std::string>& names, size_t shown = 6) {
  std::string out;
  for (size_t i = 0; i < names.size() && i < shown; ++i) out += (i ? ", " : "") + excerpt(names[i]);
  if (names.size() > shown) out += fmt::format(" and {} more", names.size() - shown);
  return out;
}

/// Whether two meshes carry the same rig: at least half of the smaller one's target names are
/// the other's (an avatar's teeth and eyes repeat the head's targets; a body or outfit has none or
/// its own).
bool share_targets(const GltfMeshNode& a, const GltfMeshNode& b) {
  const std::set<std::string> names(a.target_names.begin(), a.target_names.end());
  size_t shared = 0;
  for (const std::string& n : b.target_names) shared += names.count(n);
  const size_t smaller = std::min(a.target_names.size(), b.target_names.size());
  return shared > 0 && 2 * shared >= smaller;
}

/// Marks the nodes to read (`read`) and the face's head (`head`, the first read), and returns the
/// line that states a choice the user did not make (empty when there was none).
std::string choose_face(const Reader& r, std::vector<GltfMeshNode>& nodes, const GltfReadOptions& options) {
  std::vector<std::string> all;
  for (const auto& n : nodes) all.push_back(n.name);
  if (!options.mesh_names.empty()) {
    for (const std::string& want : options.mesh_names) {
      bool found = false;
      for (auto& n : nodes)
        if (n.name == want || (!n.mesh_name.empty() && n.mesh_name == want)) n.read = found = true;
      if (!found) r.fail("", fmt::format("no mesh node is named '{}' (the mesh nodes: {})", excerpt(want), abridged(all, 20)));
    }
    for (auto& n : nodes)
      if (n.read) {
        n.head = true;
        break;
      }
    return {};
  }
  auto largest = [&](bool with_targets) {
    int best = -1;
    for (size_t i = 0; i < nodes.size(); ++i)
      if ((!with_targets || !nodes[i].target_names.empty()) &&
          (best < 0 || nodes[i].vertices > nodes[static_cast<size_t>(best)].vertices))
        best = static_cast<int>(i);
    return best;
  };
  int head = largest(true);
  const bool targets = head >= 0;
  if (!targets) head = largest(false);
  GltfMeshNode& h = nodes[static_cast<size_t>(head)];
  h.read = h.head = true;
  std::vector<std::string> face{h.name}, others;
  for (auto& n : nodes) {
    if (&n == &h) continue;
    if (targets && !n.target_names.empty() && share_targets(h, n)) {
      n.read = true;
      face.push_back(n.name);
    } else {
      others.push_back(n.name);
    }
  }
  if (nodes.size() < 2) return {};
  const std::string rest = others.empty() ? std::string() : fmt::format("; not read: {}", abridged(others));
  if (face.size() > 1)
    return fmt::format(
        "the face is the {} meshes that share the morph targets of '{}', the largest mesh with targets: "
        "{}{} (--mesh-name chooses)",
        face.size(), excerpt(h.name), abridged(face, 12), rest);
  return fmt::format("reading mesh '{}', the largest of the {} meshes{}{} (--mesh-name chooses)", excerpt(h.name), nodes.size(),
                     targets ? " with morph targets" : "", rest);
}

/// The primitives' vertex data as it is merged, before it becomes the mesh's matrices. Deltas are
/// indexed by the face's targets (the union of the read meshes' target names); `slot` maps the
/// current mesh's targets to them.
struct Merged {
  std::vector<double> pos, uv;
  std::vector<std::vector<float>> deltas;
  std::vector<int> slot;
  int num_targets = -1;  ///< of the current mesh (its first triangle primitive)
  bool any_uv = false;
  bool skinned = false;  ///< the current mesh is skinned: its joints and weights are read
  /// Per vertex of the current skinned mesh, up to kInfluences (joint, weight) pairs.
  std::vector<double> joints, weights;
  std::vector<int> tri;
};

inline constexpr int kInfluences = 8;  // JOINTS_0/WEIGHTS_0 and JOINTS_1/WEIGHTS_1

// Texture coordinates.
void read_texcoords(const Reader& r, const tinygltf::Primitive& prim, const std::string& where, size_t nvp, Merged& merged) {
  auto uit = prim.attributes.find("TEXCOORD_0");
  if (uit != prim.attributes.end()) {
    const std::vector<double> t = r.read(uit->second, where + " TEXCOORD_0", {TINYGLTF_TYPE_VEC2}, true);
    if (t.size() / 2 != nvp) r.fail(where, fmt::format("TEXCOORD_0 has {} elements for {} vertices", t.size() / 2, nvp));
    for (size_t i = 0; i < nvp; ++i) {
      if (!std::isfinite(t[2 * i]) || !std::isfinite(t[2 * i + 1]))
        r.fail(where, fmt::format("TEXCOORD_0 of vertex {} is not finite", i));
      merged.uv.push_back(t[2 * i]);
      merged.uv.push_back(1.0 - t[2 * i + 1]);
    }
    merged.any_uv = true;
  } else {
    merged.uv.insert(merged.uv.end(), 2 * nvp, 0.0);
  }
}

// Morph targets, into the face's target slots; every slot gets this primitive's vertices.
void read_targets(const Reader& r, const tinygltf::Primitive& prim, const std::string& where, size_t nvp, Merged& merged) {
  int& num_targets = merged.num_targets;
  if (num_targets < 0) {
    num_targets = static_cast<int>(prim.targets.size());
    if (merged.slot.size() < prim.targets.size())
      r.fail(where, fmt::format("has {} morph targets, more than its mesh's names", prim.targets.size()));
  } else if (static_cast<size_t>(num_targets) != prim.targets.size()) {
    r.fail(where, fmt::format("has {} morph targets, but the first triangle primitive has {}", prim.targets.size(), num_targets));
  }
  for (size_t t = 0; t < prim.targets.size(); ++t) {
    std::vector<float>& d = merged.deltas[static_cast<size_t>(merged.slot[t])];
    auto tit = prim.targets[t].find("POSITION");
    if (tit == prim.targets[t].end()) continue;
    const std::vector<double> dp =
        r.read(tit->second, fmt::format("{} target {} POSITION", where, t), {TINYGLTF_TYPE_VEC3}, true);
    if (dp.size() / 3 != nvp)
      r.fail(where, fmt::format("morph target {} has {} POSITION elements for {} vertices", t, dp.size() / 3, nvp));
    d.resize(merged.pos.size() - 3 * nvp, 0.0f);
    for (size_t i = 0; i < dp.size(); ++i) {
      const bool fits = std::isfinite(dp[i]) && std::abs(dp[i]) <= std::numeric_limits<float>::max();
      const float f = fits ? static_cast<float>(dp[i]) : 0.0f;
      if (!fits) r.fail(where, fmt::format("morph target {} POSITION delta of vertex {} is not finite ({})", t, i / 3, dp[i]));
      d.push_back(f);
    }
  }
  for (auto& d : merged.deltas) d.resize(merged.pos.size(), 0.0f);
}

// Skin influences: JOINTS_n with WEIGHTS_n, n = 0 and 1; a vertex without them keeps its position.
void read_influences(const Reader& r, const tinygltf::Primitive& prim, const std::string& where, size_t nvp, Merged& merged) {
  const size_t first = merged.joints.size();
  merged.joints.resize(first + kInfluences * nvp, 0.0);
  merged.weights.resize(first + kInfluences * nvp, 0.0);
  for (int set = 0; set < kInfluences / 4; ++set) {
    auto jit = prim.attributes.find(fmt::format("JOINTS_{}", set));
    auto wit = prim.attributes.find(fmt::format("WEIGHTS_{}", set));
    if (jit == prim.attributes.end() || wit == prim.attributes.end()) continue;
    const std::vector<double> j = r.read(jit->second, fmt::format("{} JOINTS_{}", where, set), {TINYGLTF_TYPE_VEC4}, true);
    const std::vector<double> w = r.read(wit->second, fmt::format("{} WEIGHTS_{}", where, set), {TINYGLTF_TYPE_VEC4}, true);
    if (j.size() != 4 * nvp || w.size() != 4 * nvp)
      r.fail(where, fmt::format("JOINTS_{0} or WEIGHTS_{0} has {1} and {2} elements for {3} vertices", set, j.size() / 4,
                                w.size() / 4, nvp));
    for (size_t v = 0; v < nvp; ++v)
      for (int k = 0; k < 4; ++k) {
        const size_t at = first + v * kInfluences + static_cast<size_t>(4 * set + k);
        if (!std::isfinite(w[4 * v + k]) || w[4 * v + k] < 0)
          r.fail(where, fmt::format("WEIGHTS_{} of vertex {} is negative or not finite", set, v));
        merged.joints[at] = j[4 * v + k];
        merged.weights[at] = w[4 * v + k];
      }
  }
}

// Triangles: the corners of the primitive's triangles, its indices or 0 1 2 ...
std::vector<std::uint32_t> read_indices(const Reader& r, const tinygltf::Primitive& prim, const std::string& where, size_t nvp,
                                        int mode) {
  const tinygltf::Model& model = r.model();
  std::vector<std::uint32_t> idx;
  if (prim.indices >= 0) {
    const std::vector<double> id = r.read(prim.indices, where + " indices", {TINYGLTF_TYPE_SCALAR}, true);
    const int ct = model.accessors[static_cast<size_t>(prim.indices)].componentType;
    if (ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
        ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
      r.fail(where, fmt::format("indices must be unsigned byte, short or int, not componentType {}", ct));
    if (model.accessors[static_cast<size_t>(prim.indices)].normalized) r.fail(where, "indices must not be normalized");
    idx.reserve(id.size());
    for (size_t i = 0; i < id.size(); ++i) {
      if (id[i] >= static_cast<double>(nvp))
        r.fail(where, fmt::format("index {} (element {}) is out of range for {} vertices", id[i], i, nvp));
      idx.push_back(static_cast<std::uint32_t>(id[i]));
    }
  } else {
    idx.resize(nvp);
    for (size_t i = 0; i < nvp; ++i) idx[i] = static_cast<std::uint32_t>(i);
  }
  if (mode == TINYGLTF_MODE_TRIANGLES && idx.size() % 3 != 0)
    r.fail(where, fmt::format("{} indices do not make whole triangles", idx.size()));
  return idx;
}

void read_primitive(const Reader& r, const tinygltf::Mesh& gm, int mesh_index, size_t pi, const std::string& node_name,
                    Merged& merged, Mesh& mesh) {
  const tinygltf::Primitive& prim = gm.primitives[pi];
  const std::string where = fmt::format("mesh {} primitive {}", mesh_index, pi);
  const int mode = prim.mode < 0 ? TINYGLTF_MODE_TRIANGLES : prim.mode;
  if (mode == TINYGLTF_MODE_POINTS || mode == TINYGLTF_MODE_LINE || mode == TINYGLTF_MODE_LINE_LOOP ||
      mode == TINYGLTF_MODE_LINE_STRIP)
    return;
  if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP && mode != TINYGLTF_MODE_TRIANGLE_FAN)
    r.fail(where, fmt::format("unknown primitive mode {}", mode));

  auto pit = prim.attributes.find("POSITION");
  if (pit == prim.attributes.end()) r.fail(where, "has no POSITION attribute");
  const std::vector<double> p = r.read(pit->second, where + " POSITION", {TINYGLTF_TYPE_VEC3}, true);
  const size_t nvp = p.size() / 3;
  const size_t offset = merged.pos.size() / 3;
  if (offset + nvp > static_cast<size_t>(INT_MAX)) r.fail(where, "too many vertices");
  for (size_t i = 0; i < p.size(); ++i)
    if (!std::isfinite(p[i])) r.fail(where, fmt::format("POSITION of vertex {} is not finite ({})", i / 3, p[i]));
  merged.pos.insert(merged.pos.end(), p.begin(), p.end());

  read_texcoords(r, prim, where, nvp, merged);
  read_targets(r, prim, where, nvp, merged);
  if (merged.skinned) read_influences(r, prim, where, nvp, merged);
  const std::vector<std::uint32_t> idx = read_indices(r, prim, where, nvp, mode);

  // Part of these polygons.
  const tinygltf::Model& model = r.model();
  PolygonPart part{node_name, gm.name, std::string()};
  if (prim.material >= 0) {
    if (static_cast<size_t>(prim.material) >= model.materials.size())
      r.fail(where, fmt::format("refers to material {}, but there are {}", prim.material, model.materials.size()));
    part.material = model.materials[static_cast<size_t>(prim.material)].name;
  }
  auto found = std::find(mesh.parts.begin(), mesh.parts.end(), part);
  const int part_index = static_cast<int>(found - mesh.parts.begin());
  if (found == mesh.parts.end()) mesh.parts.push_back(part);

  auto add = [&](std::uint32_t a, std::uint32_t b, std::uint32_t c) {
    if (mesh.poly_vertices.size() + 3 > static_cast<size_t>(INT_MAX)) r.fail(where, "too many triangles");
    merged.tri = {static_cast<int>(offset + a), static_cast<int>(offset + b), static_cast<int>(offset + c)};
    mesh.add_polygon(merged.tri);
    mesh.poly_part.push_back(part_index);
  };
  if (mode == TINYGLTF_MODE_TRIANGLES) {
    for (size_t i = 0; i + 2 < idx.size(); i += 3) add(idx[i], idx[i + 1], idx[i + 2]);
  } else if (mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
    for (size_t i = 0; i + 2 < idx.size(); ++i)
      if (i % 2 == 0) add(idx[i], idx[i + 1], idx[i + 2]);
      else add(idx[i + 1], idx[i], idx[i + 2]);
  } else {
    for (size_t i = 1; i + 1 < idx.size(); ++i) add(idx[0], idx[i], idx[i + 1]);
  }
}

/// The merged vertex data as the scene's mesh positions, UVs, target names and deltas.
void fill_scene(const Merged& merged, const std::vector<std::string>& names, GltfScene& scene) {
  Mesh& mesh = scene.shapes.neutral;
  const Eigen::Index nv = static_cast<Eigen::Index>(merged.pos.size() / 3);
  mesh.V.resize(nv, 3);
  for (Eigen::Index v = 0; v < nv; ++v)
    for (int c = 0; c < 3; ++c) mesh.V(v, c) = merged.pos[static_cast<size_t>(v) * 3 + c];
  if (merged.any_uv) {
    mesh.UV.resize(nv, 2);
    for (Eigen::Index v = 0; v < nv; ++v)
      for (int c = 0; c < 2; ++c) mesh.UV(v, c) = merged.uv[static_cast<size_t>(v) * 2 + c];
  }
  scene.shapes.names = names;
  const Eigen::Index nt = static_cast<Eigen::Index>(names.size());
  scene.shapes.deltas.resize(nt, 3 * nv);
  for (Eigen::Index t = 0; t < nt; ++t)
    for (Eigen::Index i = 0; i < 3 * nv; ++i)
      scene.shapes.deltas(t, i) = merged.deltas[static_cast<size_t>(t)][static_cast<size_t>(i)];
}

/// Vertices [begin, end) of the merged data: positions by the affine map `M`, deltas by its
/// linear part.
void transform_vertex(Merged& merged, size_t v, const Eigen::Matrix4d& M) {
  Eigen::Vector3d p(merged.pos[3 * v], merged.pos[3 * v + 1], merged.pos[3 * v + 2]);
  p = M.topLeftCorner<3, 3>() * p + M.topRightCorner<3, 1>();
  for (int c = 0; c < 3; ++c) merged.pos[3 * v + static_cast<size_t>(c)] = p(c);
  for (auto& d : merged.deltas) {
    Eigen::Vector3d x(d[3 * v], d[3 * v + 1], d[3 * v + 2]);
    x = M.topLeftCorner<3, 3>() * x;
    for (int c = 0; c < 3; ++c) d[3 * v + static_cast<size_t>(c)] = static_cast<float>(x(c));
  }
}

// The node's world transform, so the mesh comes in as its author placed it (quantized files
// keep their dequantization there). A mirroring transform turns the node's triangles inside out:
// their corner order is reversed to keep them facing outward.
void apply_node_transform(const Reader& r, NodeWorlds& worlds, int node_index, Merged& merged, size_t begin, size_t end,
                          Mesh& mesh, int first_polygon) {
  const Eigen::Matrix4d world = worlds(node_index);
  if (world == Eigen::Matrix4d::Identity()) return;
  const double det = world.topLeftCorner<3, 3>().determinant();
  if (!(std::abs(det) > 0)) r.fail(fmt::format("node {}", node_index), "transform is singular");
  for (size_t v = begin; v < end; ++v) transform_vertex(merged, v, world);
  if (det < 0)
    for (int p = first_polygon; p < mesh.num_polygons(); ++p)
      std::reverse(mesh.poly_vertices.begin() + mesh.poly_offsets[static_cast<size_t>(p)] + 1,
                   mesh.poly_vertices.begin() + mesh.poly_offsets[static_cast<size_t>(p) + 1]);
}

// A skinned mesh as a viewer shows it at rest: each vertex moved by the weighted sum of its
// joints' world transforms times their inverse bind matrices (glTF 2.0 §3.7.3), deltas by its
// linear part (players morph before they skin). The node's own transform is ignored, as glTF says.
void apply_skin(const Reader& r, NodeWorlds& worlds, int node_index, Merged& merged, size_t begin, size_t end) {
  const tinygltf::Model& model = r.model();
  const int si = model.nodes[static_cast<size_t>(node_index)].skin;
  const std::string where = fmt::format("skin {}", si);
  if (static_cast<size_t>(si) >= model.skins.size())
    r.fail(fmt::format("node {}", node_index), fmt::format("refers to skin {}, but there are {}", si, model.skins.size()));
  const tinygltf::Skin& skin = model.skins[static_cast<size_t>(si)];
  const size_t nj = skin.joints.size();
  std::vector<double> ibm;
  if (skin.inverseBindMatrices >= 0) {
    ibm = r.read(skin.inverseBindMatrices, where + " inverseBindMatrices", {TINYGLTF_TYPE_MAT4}, false);
    if (ibm.size() != 16 * nj) r.fail(where, fmt::format("has {} inverse bind matrices for {} joints", ibm.size() / 16, nj));
  }
  std::vector<Eigen::Matrix4d> joint(nj);
  for (size_t j = 0; j < nj; ++j) {
    const int n = skin.joints[j];
    if (n < 0 || static_cast<size_t>(n) >= model.nodes.size())
      r.fail(where, fmt::format("joint {} is node {}, but there are {} nodes", j, n, model.nodes.size()));
    Eigen::Matrix4d inverse_bind = Eigen::Matrix4d::Identity();
    if (!ibm.empty())
      for (int i = 0; i < 16; ++i) inverse_bind(i % 4, i / 4) = ibm[16 * j + static_cast<size_t>(i)];  // column-major
    joint[j] = worlds(n) * inverse_bind;
    if (!joint[j].allFinite()) r.fail(where, fmt::format("joint {}'s matrix is not finite", j));
  }
  for (size_t v = begin; v < end; ++v) {
    Eigen::Matrix4d M = Eigen::Matrix4d::Zero();
    double total = 0;
    for (int k = 0; k < kInfluences; ++k) {
      const double w = merged.weights[(v - begin) * kInfluences + static_cast<size_t>(k)];
      if (w == 0) continue;
      const double j = merged.joints[(v - begin) * kInfluences + static_cast<size_t>(k)];
      if (!(j >= 0 && j < static_cast<double>(nj)))
        r.fail(where, fmt::format("vertex {} of node {} names joint {}, but the skin has {}", v - begin, node_index, j, nj));
      M += w * joint[static_cast<size_t>(j)];
      total += w;
    }
    if (total > 0) transform_vertex(merged, v, M / total);
  }
}

/// The weights of channel `ch` of `anim` as curves over the targets (`names`).
WeightCurves channel_curves(const Reader& r, const tinygltf::Animation& anim, const tinygltf::AnimationChannel& ch,
                            const std::string& where, int num_targets, const std::vector<std::string>& names) {
  if (ch.sampler < 0 || static_cast<size_t>(ch.sampler) >= anim.samplers.size())
    r.fail(where, fmt::format("refers to sampler {}, but the animation has {}", ch.sampler, anim.samplers.size()));
  const tinygltf::AnimationSampler& s = anim.samplers[static_cast<size_t>(ch.sampler)];
  const std::string& interp = s.interpolation.empty() ? std::string("LINEAR") : s.interpolation;
  if (interp != "LINEAR" && interp != "STEP" && interp != "CUBICSPLINE")
    r.fail(where, fmt::format("unknown interpolation '{}'", excerpt(interp)));
  const std::vector<double> times = r.read(s.input, where + " input", {TINYGLTF_TYPE_SCALAR}, false);
  const std::vector<double> out = r.read(s.output, where + " output", {TINYGLTF_TYPE_SCALAR}, true);
  const size_t keys = times.size();
  const size_t T = static_cast<size_t>(num_targets);
  const size_t per_key = interp == "CUBICSPLINE" ? 3 * T : T;
  if (out.size() != keys * per_key)
    r.fail(where, fmt::format("weights output has {} values, expected {} keys x {} targets{} = {}", out.size(), keys, T,
                              interp == "CUBICSPLINE" ? " x 3 (CUBICSPLINE)" : "", keys * per_key));
  for (size_t k = 0; k < keys; ++k) {
    if (!std::isfinite(times[k])) r.fail(where, fmt::format("key time {} is not finite", k));
    if (k > 0 && times[k] < times[k - 1])
      r.fail(where, fmt::format("key times decrease at key {} ({} after {})", k, times[k], times[k - 1]));
  }
  WeightCurves curves;
  curves.names = names;
  curves.times = times;
  curves.W.resize(static_cast<Eigen::Index>(keys), num_targets);
  const size_t first = interp == "CUBICSPLINE" ? T : 0;
  for (size_t k = 0; k < keys; ++k)
    for (size_t t = 0; t < T; ++t) {
      const double w = out[k * per_key + first + t];
      if (!std::isfinite(w) || std::abs(w) > std::numeric_limits<float>::max())
        r.fail(where, fmt::format("weight of target {} at key {} is not finite", t, k));
      curves.W(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(t)) = static_cast<float>(w);
    }
  curves.fps = 30.0;
  if (keys >= 2 && times.back() > times.front()) {
    const double fps = static_cast<double>(keys - 1) / (times.back() - times.front());
    curves.fps = std::abs(fps - std::round(fps)) < 1e-3 ? std::round(fps) : fps;
    if (curves.fps <= 0) curves.fps = fps;
  }
  return curves;
}

/// The first weights channel of node `node_index`, in file order.
std::optional<WeightCurves> weight_curves(const Reader& r, int node_index, const std::vector<std::string>& names) {
  const tinygltf::Model& model = r.model();
  for (size_t ai = 0; ai < model.animations.size(); ++ai) {
    const tinygltf::Animation& anim = model.animations[ai];
    for (size_t ci = 0; ci < anim.channels.size(); ++ci) {
      const tinygltf::AnimationChannel& ch = anim.channels[ci];
      if (ch.target_path != "weights" || ch.target_node != node_index) continue;
      return channel_curves(r, anim, ch, fmt::format("animation {} channel {}", ai, ci), static_cast<int>(names.size()), names);
    }
  }
  return std::nullopt;
}

// The default weights (the node's, else the mesh's) of a read mesh: its neutral is the pose a
// player shows without animation, and its curves are taken relative to them, so the frames stay
// those of the file. An export whose weights were mapped into [0, 1] keeps offsets in its base
// POSITION and its rest pose in these weights (docs/gltf.md).
const std::vector<double>& default_weights(const Reader& r, const GltfMeshNode& n) {
  const tinygltf::Model& model = r.model();
  const tinygltf::Mesh& gm = model.meshes[static_cast<size_t>(n.mesh)];
  if (n.node >= 0 && !model.nodes[static_cast<size_t>(n.node)].weights.empty())
    return model.nodes[static_cast<size_t>(n.node)].weights;
  return gm.weights;
}

// Vertices [begin, end) of the merged data moved to their default-weighted pose.
void apply_default_weights(const std::vector<double>& w0, Merged& merged, size_t begin, size_t end) {
  if (w0.size() != merged.slot.size()) return;
  for (size_t t = 0; t < w0.size(); ++t) {
    const double w = w0[t];
    if (w == 0.0 || !std::isfinite(w)) continue;
    const std::vector<float>& d = merged.deltas[static_cast<size_t>(merged.slot[t])];
    for (size_t i = 3 * begin; i < 3 * end; ++i) merged.pos[i] += w * d[i];
  }
}

/// The face's targets: the head's names first, then the other read meshes' new names.
std::vector<std::string> face_target_names(const std::vector<GltfMeshNode>& nodes) {
  std::vector<std::string> names;
  std::set<std::string> seen;
  for (int pass = 0; pass < 2; ++pass)
    for (const auto& n : nodes)
      if (n.read && n.head == (pass == 0))
        for (const std::string& t : n.target_names)
          if (seen.insert(t).second) names.push_back(t);
  return names;
}

/// Reads the chosen meshes, each placed in the scene's frame (node transform or skin), into one.
void read_face_meshes(const Reader& r, const std::vector<GltfMeshNode>& nodes, const std::vector<std::string>& names,
                      GltfScene& scene) {
  const tinygltf::Model& model = r.model();
  std::map<std::string, int> slot_of;
  for (size_t i = 0; i < names.size(); ++i) slot_of[names[i]] = static_cast<int>(i);
  Mesh& mesh = scene.shapes.neutral;
  Merged merged;
  merged.deltas.resize(names.size());
  NodeWorlds worlds(r);
  const GltfMeshNode* head = nullptr;
  bool any = false;
  for (const GltfMeshNode& n : nodes) {
    if (!n.read) continue;
    if (n.head) head = &n;
    merged.slot.clear();
    for (const std::string& t : n.target_names) merged.slot.push_back(slot_of.at(t));
    merged.num_targets = -1;
    merged.skinned = n.skinned;
    merged.joints.clear();
    merged.weights.clear();
    const size_t begin = merged.pos.size() / 3;
    const int first_polygon = mesh.num_polygons();
    const tinygltf::Mesh& gm = model.meshes[static_cast<size_t>(n.mesh)];
    const std::string object = n.node >= 0 ? model.nodes[static_cast<size_t>(n.node)].name : std::string();
    for (size_t pi = 0; pi < gm.primitives.size(); ++pi) read_primitive(r, gm, n.mesh, pi, object, merged, mesh);
    any = any || merged.num_targets >= 0;
    const size_t end = merged.pos.size() / 3;
    apply_default_weights(default_weights(r, n), merged, begin, end);
    if (n.skinned) apply_skin(r, worlds, n.node, merged, begin, end);
    else if (n.node >= 0) apply_node_transform(r, worlds, n.node, merged, begin, end, mesh, first_polygon);
  }
  if (!any) {
    const tinygltf::Mesh& gm = model.meshes[static_cast<size_t>(head->mesh)];
    r.fail(fmt::format("mesh {}", head->mesh), fmt::format("mesh '{}' has no triangle primitive", excerpt(gm.name)));
  }
  fill_scene(merged, names, scene);
  if (!mesh.V.allFinite() || !scene.shapes.deltas.allFinite())
    r.fail(fmt::format("node {}", head->node), "its transform or skin makes positions or deltas overflow");
  if (merged.any_uv) mesh.poly_uv = mesh.poly_vertices;
  triangulate(mesh);
}

/// The first weights animation of a read mesh (the head's first), over the face's targets.
std::optional<WeightCurves> face_curves(const Reader& r, const std::vector<GltfMeshNode>& nodes,
                                        const std::vector<std::string>& names) {
  for (int pass = 0; pass < 2; ++pass)
    for (const auto& n : nodes) {
      if (!n.read || n.head != (pass == 0) || n.node < 0 || n.target_names.empty()) continue;
      std::optional<WeightCurves> c = weight_curves(r, n.node, n.target_names);
      if (!c) continue;
      WeightCurves out = *c;
      out.names = names;
      out.W = MatrixXfR::Zero(c->W.rows(), static_cast<Eigen::Index>(names.size()));
      const std::vector<double>& w0 = default_weights(r, n);
      for (size_t t = 0; t < n.target_names.size(); ++t) {
        const auto at = std::find(names.begin(), names.end(), n.target_names[t]) - names.begin();
        out.W.col(at) = c->W.col(static_cast<Eigen::Index>(t));
        if (w0.size() == n.target_names.size() && std::isfinite(w0[t])) out.W.col(at).array() -= static_cast<float>(w0[t]);
      }
      return out;
    }
  return std::nullopt;
}

/// Drops the targets that move no vertex (and their curves), returning their names.
std::vector<std::string> drop_empty_targets(GltfScene& scene) {
  std::vector<std::string> empty;
  std::vector<Eigen::Index> keep;
  for (Eigen::Index t = 0; t < scene.shapes.deltas.rows(); ++t)
    if ((scene.shapes.deltas.row(t).array() != 0.0f).any()) keep.push_back(t);
    else empty.push_back(scene.shapes.names[static_cast<size_t>(t)]);
  if (empty.empty()) return empty;
  std::vector<std::string> names;
  for (Eigen::Index t : keep) names.push_back(scene.shapes.names[static_cast<size_t>(t)]);
  scene.shapes.deltas = MatrixXfR(scene.shapes.deltas(keep, Eigen::all));
  scene.shapes.names = names;
  if (scene.curves) {
    scene.curves->W = MatrixXfR(scene.curves->W(Eigen::all, keep));
    scene.curves->names = names;
  }
  return empty;
}

}  // namespace

GltfScene read_gltf(const fs::path& path, const GltfReadOptions& options) {
  const Loaded loaded = load(path);
  const tinygltf::Model& model = loaded.model;
  const Reader r(path, model, loaded.warn, loaded.data_bytes);
  for (const std::string& e : model.extensionsRequired)
    if (e == "KHR_draco_mesh_compression")
      r.fail("extensionsRequired",
             "the file needs KHR_draco_mesh_compression, which hanimface does not decode "
             "(EXT_meshopt_compression and KHR_mesh_quantization are read)");
  GltfScene scene;
  scene.mesh_nodes = mesh_nodes(r);
  scene.choice = choose_face(r, scene.mesh_nodes, options);
  const std::vector<std::string> names = face_target_names(scene.mesh_nodes);
  read_face_meshes(r, scene.mesh_nodes, names, scene);
  if (!names.empty()) scene.curves = face_curves(r, scene.mesh_nodes, names);
  scene.empty_targets = drop_empty_targets(scene);
  if (options.report) {
    if (!scene.choice.empty()) warn(fmt::format("{}: {}", path.string(), scene.choice));
    if (!scene.empty_targets.empty())
      warn(fmt::format("{}: {} morph target{} moving no vertex skipped: {}", path.string(), scene.empty_targets.size(),
                       scene.empty_targets.size() == 1 ? "" : "s", abridged(scene.empty_targets, 12)));
  }
  return scene;
}

Animation gltf_animation(const GltfScene& scene) {
  if (scene.curves) return evaluate_blendshapes(scene.shapes, *scene.curves);
  return shapes_as_frames(scene.shapes);
}

}  // namespace hanimface
