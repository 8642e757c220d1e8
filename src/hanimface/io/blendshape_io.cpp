#include "hanimface/io/blendshape_io.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/warning.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/lipsync.hpp"
#include "hanimface/io/obj.hpp"

#include <fmt/format.h>
#include <tbb/parallel_for.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>
#include <ostream>
#include <set>

namespace hanimface {

namespace fs = std::filesystem;

namespace {

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

}  // namespace

fs::path find_neutral_mesh(const fs::path& folder) {
  std::vector<fs::path> found;
  for (const auto& e : fs::directory_iterator(folder))
    if (e.is_regular_file() && lower_extension(e.path()) == ".obj" &&
        lower(e.path().filename().string()).find("neutral") != std::string::npos)
      found.push_back(e.path());
  if (found.size() != 1)
    throw Error(
        fmt::format("{}: expected exactly one neutral mesh named *neutral*.obj, found {}", folder.string(), found.size()));
  return found[0];
}

namespace {

std::vector<std::string> default_shapes(const fs::path& folder, const fs::path& neutral) {
  const fs::path list = folder / "vertex_indices.json";
  if (fs::exists(list)) {
    try {
      const auto j = nlohmann::json::parse(read_file_bytes(list));
      if (j.contains("expressions")) return j.at("expressions").get<std::vector<std::string>>();
    } catch (const nlohmann::json::exception& e) {
      throw ParseError(list, "", fmt::format("cannot read the expression list: {}", json_error_message(e.what())));
    }
  }
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(folder))
    if (e.is_regular_file() && lower_extension(e.path()) == ".obj" && e.path() != neutral)
      names.push_back(e.path().stem().string());
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace

BlendshapeSet read_blendshape_folder(const fs::path& folder, const BlendshapeFolderOptions& options) {
  if (!fs::is_directory(folder)) throw IoError(fmt::format("{}: not a folder of blendshape OBJ files", folder.string()));
  const fs::path neutral = options.neutral.empty() ? find_neutral_mesh(folder) : options.neutral;
  BlendshapeSet set;
  set.names = options.shapes.empty() ? default_shapes(folder, neutral) : options.shapes;
  set.neutral = read_obj(neutral);
  const Eigen::Index nv = set.neutral.V.rows();
  if (nv == 0) throw ParseError(neutral, "", "the neutral mesh has no vertices");
  set.deltas.resize(static_cast<Eigen::Index>(set.names.size()), nv * 3);
  const auto load = [&](size_t s) {
    const fs::path file = folder / (set.names[s] + ".obj");
    if (!fs::exists(file))
      throw IoError(fmt::format("{}: shape '{}' is listed but its file is missing", file.string(), set.names[s]));
    const ObjPositions shape = parse_obj_positions(read_file_bytes(file), file);
    if (shape.V.rows() != nv)
      throw ParseError(
          file, "", fmt::format("{} vertices, but the neutral mesh {} has {}", shape.V.rows(), neutral.filename().string(), nv));
    if (shape.num_faces != set.neutral.num_polygons())
      throw ParseError(file, "",
                       fmt::format("{} faces, but the neutral mesh {} has {}", shape.num_faces, neutral.filename().string(),
                                   set.neutral.num_polygons()));
    auto row = set.deltas.row(static_cast<Eigen::Index>(s));
    for (Eigen::Index v = 0; v < nv; ++v)
      for (int c = 0; c < 3; ++c) row[v * 3 + c] = static_cast<float>(shape.V(v, c) - set.neutral.V(v, c));
  };
  if (options.parallel) tbb::parallel_for(size_t{0}, set.names.size(), load);
  else
    for (size_t s = 0; s < set.names.size(); ++s) load(s);
  return set;
}

void write_blendshape_folder(const fs::path& folder, const BlendshapeSet& set) {
  write_obj(folder / "neutral.obj", set.neutral);
  Mesh shape = set.neutral;
  for (int s = 0; s < set.num_shapes(); ++s) {
    for (Eigen::Index v = 0; v < shape.V.rows(); ++v)
      for (int c = 0; c < 3; ++c) shape.V(v, c) = set.neutral.V(v, c) + set.deltas(s, v * 3 + c);
    write_obj(folder / (set.names[static_cast<size_t>(s)] + ".obj"), shape);
  }
}

namespace {

struct CsvRow {
  std::vector<std::string_view> cells;
  std::int64_t line;
};

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r' || s.front() == '"')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r' || s.back() == '"')) s.remove_suffix(1);
  return s;
}

std::vector<CsvRow> split_csv(std::string_view text) {
  std::vector<CsvRow> rows;
  std::int64_t line = 0;
  size_t pos = 0;
  if (text.substr(0, 3) == "\xEF\xBB\xBF") pos = 3;  // UTF-8 byte order mark from spreadsheet exports
  while (pos < text.size()) {
    size_t eol = text.find('\n', pos);
    if (eol == std::string_view::npos) eol = text.size();
    ++line;
    std::string_view l = text.substr(pos, eol - pos);
    pos = eol + 1;
    if (trim(l).empty() || trim(l).front() == '#') continue;
    CsvRow row{{}, line};
    size_t start = 0;
    while (true) {
      const size_t comma = l.find(',', start);
      row.cells.push_back(trim(l.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start)));
      if (comma == std::string_view::npos) break;
      start = comma + 1;
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

double parse_cell(std::string_view cell, const fs::path& name, std::int64_t line, size_t column, const std::string& header) {
  double x = 0;
  const char* b = cell.data();
  const char* e = b + cell.size();
  if (b < e && *b == '+') ++b;
  auto [q, ec] = std::from_chars(b, e, x);
  if (cell.empty() || ec != std::errc() || q != e)
    throw ParseError(name, at_line(line),
                     fmt::format("column {} ('{}'): expected a number, found '{}'", column + 1, excerpt(header), excerpt(cell)));
  if (!std::isfinite(x))
    throw ParseError(name, at_line(line),
                     fmt::format("column {} ('{}'): '{}' is not finite", column + 1, excerpt(header), excerpt(cell)));
  return x;
}

// Live Link Face timecode HH:MM:SS:FF or HH:MM:SS:FF.fff -> (seconds, frame field).
std::pair<double, double> parse_timecode(std::string_view cell, const fs::path& name, std::int64_t line) {
  double parts[4] = {0, 0, 0, 0};
  int n = 0;
  size_t start = 0;
  while (n < 4) {
    const size_t colon = cell.find(':', start);
    const std::string_view piece = cell.substr(start, colon == std::string_view::npos ? std::string_view::npos : colon - start);
    double x = 0;
    auto [q, ec] = std::from_chars(piece.data(), piece.data() + piece.size(), x);
    if (piece.empty() || ec != std::errc() || q != piece.data() + piece.size() || !std::isfinite(x) || x < 0) break;
    parts[n++] = x;
    if (colon == std::string_view::npos) break;
    start = colon + 1;
  }
  if (n != 4)
    throw ParseError(name, at_line(line), fmt::format("column 1 (Timecode): expected HH:MM:SS:FF, found '{}'", excerpt(cell)));
  return {parts[0] * 3600.0 + parts[1] * 60.0 + parts[2], parts[3]};
}

// The ARKit face-tracking channels that are rotations, not blendshapes: their column in
// WeightCurves::head_rotation (0..2) or eye_rotation (3..8 -> 0..5), -1 for a blendshape.
int arkit_rotation(const std::string& name) {
  static const char* const rotations[] = {"headyaw",     "headpitch",   "headroll",      "lefteyeyaw",  "lefteyepitch",
                                          "lefteyeroll", "righteyeyaw", "righteyepitch", "righteyeroll"};
  const std::string n = lower(name);
  for (int i = 0; i < 9; ++i)
    if (n == rotations[i]) return i;
  return -1;
}

}  // namespace

WeightCurves parse_weights_csv(std::string_view text, const fs::path& name, double fps) {
  if (!std::isfinite(fps) || fps <= 0.0) throw Error(fmt::format("{}: frame rate {} must be positive", name.string(), fps));
  reject_bare_cr(text, name);
  const auto rows = split_csv(text);
  if (rows.empty()) throw ParseError(name, "", "empty weights CSV: expected a header 'frame|time,<shape>,...'");
  if (rows.size() == 1) throw ParseError(name, at_line(rows[0].line + 1), "no frames after the header");
  const auto& header = rows[0].cells;
  const std::string first = lower(std::string(header[0]));
  const bool arkit = first == "timecode";
  if (first != "frame" && first != "time" && !arkit)
    throw ParseError(name, at_line(rows[0].line),
                     fmt::format("first column must be 'frame', 'time' or 'Timecode', found '{}'", excerpt(header[0])));
  size_t first_shape = 1;
  if (arkit && header.size() > 1 && lower(std::string(header[1])) == "blendshapecount") first_shape = 2;
  WeightCurves curves;
  curves.fps = fps;
  std::vector<size_t> columns;
  int rotation_column[9];
  std::fill(std::begin(rotation_column), std::end(rotation_column), -1);
  for (size_t c = first_shape; c < header.size(); ++c) {
    const std::string n(header[c]);
    if (n.empty()) throw ParseError(name, at_line(rows[0].line), fmt::format("column {} has an empty name", c + 1));
    if (const int r = arkit_rotation(n); r >= 0) {
      if (rotation_column[r] >= 0)
        throw ParseError(name, at_line(rows[0].line), fmt::format("column {} repeats the rotation '{}'", c + 1, n));
      rotation_column[r] = static_cast<int>(c);
      continue;
    }
    if (std::find(curves.names.begin(), curves.names.end(), n) != curves.names.end())
      throw ParseError(name, at_line(rows[0].line), fmt::format("column {} repeats the shape name '{}'", c + 1, excerpt(n)));
    curves.names.push_back(n);
    columns.push_back(c);
  }
  const bool head = rotation_column[0] >= 0 || rotation_column[1] >= 0 || rotation_column[2] >= 0;
  const bool eyes = std::any_of(rotation_column + 3, rotation_column + 9, [](int c) { return c >= 0; });
  const Eigen::Index nf = static_cast<Eigen::Index>(rows.size() - 1);
  curves.W.resize(nf, static_cast<Eigen::Index>(columns.size()));
  curves.times.resize(static_cast<size_t>(nf));
  if (head) curves.head_rotation = Eigen::MatrixXd::Zero(nf, 3);
  if (eyes) curves.eye_rotation = Eigen::MatrixXd::Zero(nf, 6);
  std::vector<std::pair<double, double>> timecodes;
  for (Eigen::Index k = 0; k < nf; ++k) {
    const CsvRow& row = rows[static_cast<size_t>(k) + 1];
    if (row.cells.size() != header.size())
      throw ParseError(name, at_line(row.line),
                       fmt::format("{} cells, but the header has {} columns", row.cells.size(), header.size()));
    if (arkit) timecodes.push_back(parse_timecode(row.cells[0], name, row.line));
    else
      curves.times[static_cast<size_t>(k)] =
          parse_cell(row.cells[0], name, row.line, 0, std::string(header[0])) / (first == "frame" ? fps : 1.0);
    for (size_t c = 0; c < columns.size(); ++c) {
      const double w = parse_cell(row.cells[columns[c]], name, row.line, columns[c], std::string(header[columns[c]]));
      // Weights are stored as float: 1e39 would silently become infinity.
      if (std::abs(w) > std::numeric_limits<float>::max())
        throw ParseError(name, at_line(row.line),
                         fmt::format("column {} ('{}'): weight {} is outside the float range", columns[c] + 1,
                                     excerpt(header[columns[c]]), w));
      curves.W(k, static_cast<Eigen::Index>(c)) = static_cast<float>(w);
    }
    for (int r = 0; r < 9; ++r) {
      if (rotation_column[r] < 0) continue;
      const size_t c = static_cast<size_t>(rotation_column[r]);
      const double angle = parse_cell(row.cells[c], name, row.line, c, std::string(header[c]));
      if (r < 3) curves.head_rotation(k, r) = angle;
      else curves.eye_rotation(k, r - 3) = angle;
    }
  }
  if (arkit && !timecodes.empty()) {
    // The frame field counts at the capture rate; take the rate from the largest frame number seen.
    double max_ff = 0;
    for (auto& t : timecodes) max_ff = std::max(max_ff, std::floor(t.second));
    const double rates[] = {24, 25, 30, 50, 60, 120};
    double rate = 120;
    for (double r : rates)
      if (max_ff < r) {
        rate = r;
        break;
      }
    curves.fps = rate;
    for (size_t k = 0; k < timecodes.size(); ++k)
      curves.times[k] = timecodes[k].first + timecodes[k].second / rate - (timecodes[0].first + timecodes[0].second / rate);
  }
  for (size_t k = 0; k < curves.times.size(); ++k)
    if (!std::isfinite(curves.times[k]))
      throw ParseError(name, at_line(rows[k + 1].line), fmt::format("the row's time ({}) is not finite", curves.times[k]));
  for (size_t k = 1; k < curves.times.size(); ++k)
    if (!(curves.times[k] > curves.times[k - 1]))
      throw ParseError(name, at_line(rows[k + 1].line),
                       fmt::format("time {} does not increase (previous row: {})", curves.times[k], curves.times[k - 1]));
  if (first == "time" && curves.times.size() > 1) {
    curves.fps = static_cast<double>(curves.times.size() - 1) / (curves.times.back() - curves.times.front());
    if (!std::isnormal(curves.fps))
      throw ParseError(name, at_line(rows.back().line),
                       fmt::format("times {} to {} give no usable frame rate ({} frames per second)", curves.times.front(),
                                   curves.times.back(), curves.fps));
  }
  if (arkit && curves.times.size() > 1) {
    // The rows' own spacing is the animation's rate: a 60 fps capture with every other row kept
    // plays at 30 fps. The median step ignores a dropped frame.
    std::vector<double> steps;
    for (size_t k = 1; k < curves.times.size(); ++k) steps.push_back(curves.times[k] - curves.times[k - 1]);
    std::nth_element(steps.begin(), steps.begin() + static_cast<std::ptrdiff_t>(steps.size() / 2), steps.end());
    const double step = steps[steps.size() / 2];
    // Timecodes carry milliseconds at most: round the rate to 0.001 fps.
    curves.fps = std::round(1000.0 / step) / 1000.0;
    if (!std::isnormal(curves.fps))
      throw ParseError(name, at_line(rows.back().line), fmt::format("rows {} s apart give no usable frame rate", step));
  }
  return curves;
}

WeightCurves read_weights_csv(const fs::path& path, double fps) { return parse_weights_csv(read_file_bytes(path), path, fps); }

namespace {
// eyeBlink_L, EyeBlinkLeft, eyeblinkleft -> "eyeblinkl"
std::string canonical_shape_name(const std::string& name) {
  std::string s;
  for (char c : name)
    if (c != '_' && c != ' ' && c != '-') s += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  const auto ends = [&s](const std::string& suffix) {
    return s.size() > suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
  };
  if (ends("left")) s = s.substr(0, s.size() - 4) + "l";
  else if (ends("right")) s = s.substr(0, s.size() - 5) + "r";
  return s;
}
}  // namespace

std::vector<int> shapes_named(const std::vector<std::string>& names, const std::string& name) {
  std::vector<int> targets;
  if (auto it = std::find(names.begin(), names.end(), name); it != names.end()) return {static_cast<int>(it - names.begin())};
  const std::string key = canonical_shape_name(name);
  for (size_t s = 0; s < names.size(); ++s)
    if (canonical_shape_name(names[s]) == key) targets.push_back(static_cast<int>(s));
  if (targets.empty())
    for (size_t s = 0; s < names.size(); ++s) {
      const std::string c = canonical_shape_name(names[s]);
      if (c == key + "l" || c == key + "r") targets.push_back(static_cast<int>(s));
    }
  return targets;
}

std::vector<int> shapes_named(const BlendshapeSet& set, const std::string& name) { return shapes_named(set.names, name); }

WeightCurves match_weights_to_shapes(const WeightCurves& curves, const BlendshapeSet& set, const fs::path& csv_name,
                                     const WeightMatchOptions& options) {
  WeightCurves out;
  out.times = curves.times;
  out.fps = curves.fps;
  out.names = set.names;
  out.head_rotation = curves.head_rotation;
  out.eye_rotation = curves.eye_rotation;
  out.W = MatrixXfR::Zero(curves.W.rows(), set.num_shapes());
  std::vector<std::string> unknown;
  for (size_t c = 0; c < curves.names.size(); ++c) {
    const std::vector<int> targets = shapes_named(set, curves.names[c]);
    if (targets.empty()) unknown.push_back(curves.names[c]);
    for (int s : targets) out.W.col(s) += curves.W.col(static_cast<Eigen::Index>(c));
  }
  if (!unknown.empty()) {
    std::string list;
    for (const auto& u : unknown) list += (list.empty() ? "'" : ", '") + u + "'";
    const std::string what =
        fmt::format("{} {} no shape of the blendshape set ({} shapes, e.g. '{}')", list, unknown.size() == 1 ? "names" : "name",
                    set.num_shapes(), set.names.empty() ? "" : set.names[0]);
    if (options.strict) throw ParseError(csv_name, at_line(1), "column " + what);
    warn(fmt::format("{}:{}: {} skipped: {} (--strict makes this an error)", csv_name.string(), at_line(1),
                     unknown.size() == 1 ? "a column" : fmt::format("{} columns", unknown.size()), what));
  }
  return out;
}

WeightCurves read_weights_file(const fs::path& path, const BlendshapeSet& set, double fps, const WeightMatchOptions& options) {
  if (is_rhubarb_file(path)) {
    LipSyncOptions lipsync;
    lipsync.fps = fps;
    return match_weights_to_shapes(lipsync_weights(read_rhubarb(path), set.names, lipsync), set, path, options);
  }
  return match_weights_to_shapes(read_weights_csv(path, fps), set, path, options);
}

void write_weights_csv(const fs::path& path, const WeightCurves& curves) {
  fmt::memory_buffer out;
  auto it = std::back_inserter(out);
  fmt::format_to(it, "frame");
  for (const auto& n : curves.names) fmt::format_to(it, ",{}", n);
  fmt::format_to(it, "\n");
  for (Eigen::Index k = 0; k < curves.W.rows(); ++k) {
    const double t = static_cast<size_t>(k) < curves.times.size() ? curves.times[static_cast<size_t>(k)] : k / curves.fps;
    fmt::format_to(it, "{}", t * curves.fps);
    for (Eigen::Index s = 0; s < curves.W.cols(); ++s) fmt::format_to(it, ",{}", curves.W(k, s));
    fmt::format_to(it, "\n");
  }
  write_file_atomic(path, [&](std::ostream& o) { o.write(out.data(), static_cast<std::streamsize>(out.size())); });
}

}  // namespace hanimface
