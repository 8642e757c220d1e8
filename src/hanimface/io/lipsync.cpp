#include "hanimface/io/lipsync.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/warning.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <charconv>
#include <cmath>

namespace hanimface {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr char kShapes[] = "ABCDEFGHX";
constexpr int kNumShapes = 9;
constexpr int kRest = 8;  // X

int shape_index(char c) {
  if (c >= 'a' && c <= 'z') c = static_cast<char>(c - 'a' + 'A');
  for (int i = 0; i < kNumShapes; ++i)
    if (kShapes[i] == c) return i;
  return -1;
}

char parse_shape(std::string_view s, const fs::path& name, const std::string& place) {
  if (s.size() != 1 || shape_index(s[0]) < 0)
    throw ParseError(name, place,
                     fmt::format("mouth shape '{}': expected one letter of A B C D E F G H X (Rhubarb's shapes)", excerpt(s)));
  return kShapes[shape_index(s[0])];
}

void check_time(double t, const fs::path& name, const std::string& place, const char* what) {
  if (!std::isfinite(t)) throw ParseError(name, place, fmt::format("{} time {} is not finite", what, t));
  if (t < 0) throw ParseError(name, place, fmt::format("{} time {} is negative: expected seconds from 0", what, t));
  if (t > kMaxMouthCueSeconds)
    throw ParseError(name, place,
                     fmt::format("{} time {} s is over a day ({} s): not a sound track", what, t, kMaxMouthCueSeconds));
}

double json_time(const json& cue, const char* key, const fs::path& name, const std::string& place) {
  const auto it = cue.find(key);
  if (it == cue.end()) throw ParseError(name, place, fmt::format("no '{}': expected a time in seconds", key));
  if (!it->is_number())
    throw ParseError(name, place, fmt::format("'{}' is {}, expected a number of seconds", key, it->type_name()));
  const double t = it->get<double>();
  check_time(t, name, place, key);
  return t;
}

// Cues must follow one another: a cue that starts before the previous one ends has no meaning in
// Rhubarb's output (its timeline joins cues end to start) and would make the keys go back in time.
void check_order(const std::vector<MouthCue>& cues, const fs::path& name) {
  for (size_t i = 1; i < cues.size(); ++i) {
    const MouthCue& a = cues[i - 1];
    const MouthCue& b = cues[i];
    if (b.start < a.end)
      throw ParseError(name, b.place, fmt::format("starts at {}, before the previous cue ends ({})", b.start, a.end));
    if (!(b.start > a.start))
      throw ParseError(name, b.place, fmt::format("starts at {}, not after the previous cue's start ({})", b.start, a.start));
  }
}

// nlohmann::json reports a number out of double's range ("number overflow parsing '1e400'")
// without its position: find the token it quotes.
std::string quoted_place(std::string_view bytes, std::string_view what) {
  constexpr std::string_view kParsing = "parsing '";
  const size_t b = what.find(kParsing);
  if (b == std::string_view::npos) return "";
  const size_t e = what.find('\'', b + kParsing.size());
  const std::string_view token = what.substr(b + kParsing.size(), e == std::string_view::npos ? 0 : e - b - kParsing.size());
  const size_t at = token.empty() ? std::string_view::npos : bytes.find(token);
  return at == std::string_view::npos ? "" : at_byte(static_cast<std::int64_t>(at));
}

MouthCues parse_json_cues(std::string_view bytes, const fs::path& name) {
  json j;
  try {
    j = json::parse(bytes);
  } catch (const json::parse_error& e) {
    throw ParseError(name, at_byte(static_cast<std::int64_t>(e.byte)), "invalid JSON: " + json_error_message(e.what()));
  } catch (const json::exception& e) {
    throw ParseError(name, quoted_place(bytes, e.what()), "invalid JSON: " + json_error_message(e.what()));
  }
  MouthCues out;
  out.file = name;
  if (!j.is_object())
    throw ParseError(name, "top level",
                     fmt::format("{}: expected an object with a 'mouthCues' array (Rhubarb JSON)", j.type_name()));
  if (const auto m = j.find("metadata"); m != j.end() && m->is_object())
    if (const auto d = m->find("duration"); d != m->end()) {
      if (!d->is_number())
        throw ParseError(name, "metadata.duration", fmt::format("{}, expected a number of seconds", d->type_name()));
      out.duration = d->get<double>();
      check_time(out.duration, name, "metadata.duration", "duration");
    }
  const auto cues = j.find("mouthCues");
  if (cues == j.end() || !cues->is_array())
    throw ParseError(name, "top level",
                     cues == j.end() ? std::string("no 'mouthCues': expected Rhubarb Lip Sync JSON")
                                     : fmt::format("'mouthCues' is {}, expected an array of cues", cues->type_name()));
  if (cues->empty()) throw ParseError(name, "mouthCues", "no cues: expected at least one");
  if (cues->size() > kMaxMouthCues)
    throw ParseError(name, "mouthCues", fmt::format("{} cues: at most {} are read", cues->size(), kMaxMouthCues));
  out.cues.reserve(cues->size());
  for (size_t i = 0; i < cues->size(); ++i) {
    const json& c = (*cues)[i];
    MouthCue cue;
    cue.place = fmt::format("mouthCues[{}]", i);
    if (!c.is_object())
      throw ParseError(name, cue.place,
                       fmt::format("{}, expected {{\"start\": s, \"end\": e, \"value\": \"A\"}}", c.type_name()));
    cue.start = json_time(c, "start", name, cue.place);
    cue.end = json_time(c, "end", name, cue.place);
    if (cue.end < cue.start)
      throw ParseError(name, cue.place, fmt::format("ends at {}, before it starts ({})", cue.end, cue.start));
    const auto v = c.find("value");
    if (v == c.end() || !v->is_string())
      throw ParseError(name, cue.place,
                       v == c.end() ? std::string("no 'value': expected a mouth shape A-H or X")
                                    : fmt::format("'value' is {}, expected a mouth shape A-H or X", v->type_name()));
    cue.shape = parse_shape(v->get_ref<const std::string&>(), name, cue.place);
    out.cues.push_back(std::move(cue));
  }
  check_order(out.cues, name);
  return out;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\r')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

// TSV: each line holds a cue's start and shape; the last line's time ends the cue before it.
MouthCues parse_tsv_cues(std::string_view text, const fs::path& name) {
  struct Line {
    double time;
    char shape;
    std::int64_t line;
  };
  std::vector<Line> lines;
  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);  // byte order mark of Windows editors
  reject_bare_cr(text, name);
  std::int64_t number = 0;
  for (size_t pos = 0; pos < text.size();) {
    size_t eol = text.find('\n', pos);
    if (eol == std::string_view::npos) eol = text.size();
    const std::string_view l = trim(text.substr(pos, eol - pos));
    pos = eol + 1;
    ++number;
    if (l.empty()) continue;
    const std::string place = at_line(number);
    if (lines.size() > kMaxMouthCues)
      throw ParseError(name, place, fmt::format("over {} cues: at most that many are read", kMaxMouthCues));
    const size_t tab = l.find('\t');
    if (tab == std::string_view::npos)
      throw ParseError(name, place, fmt::format("'{}': expected '<seconds><tab><shape>' (Rhubarb TSV)", excerpt(l)));
    const std::string_view cell = trim(l.substr(0, tab));
    double t = 0;
    const auto [end, ec] = std::from_chars(cell.data(), cell.data() + cell.size(), t);
    if (cell.empty() || ec != std::errc() || end != cell.data() + cell.size())
      throw ParseError(name, place, fmt::format("time '{}': expected a number of seconds", excerpt(cell)));
    check_time(t, name, place, "the");
    if (!lines.empty() && !(t > lines.back().time))
      throw ParseError(name, place, fmt::format("time {} does not increase (previous line: {})", t, lines.back().time));
    lines.push_back({t, parse_shape(trim(l.substr(tab + 1)), name, place), number});
  }
  if (lines.size() < 2)
    throw ParseError(name, at_line(std::max<std::int64_t>(number, 1)),
                     lines.empty() ? "no cues: expected '<seconds><tab><shape>' lines and a last line with the end time"
                                   : "no cues: only the end line (a cue needs its start line and the next line's time)");
  MouthCues out;
  out.file = name;
  out.cues.reserve(lines.size() - 1);
  for (size_t i = 0; i + 1 < lines.size(); ++i)
    out.cues.push_back({lines[i].time, lines[i + 1].time, lines[i].shape, at_line(lines[i].line)});
  return out;
}

}  // namespace

bool is_rhubarb_file(const fs::path& path) {
  const std::string ext = lower_extension(path);
  return ext == ".json" || ext == ".tsv";
}

MouthCues parse_rhubarb(std::string_view bytes, const fs::path& name, bool is_json) {
  return is_json ? parse_json_cues(bytes, name) : parse_tsv_cues(bytes, name);
}

MouthCues read_rhubarb(const fs::path& path) {
  const std::string ext = lower_extension(path);
  if (ext != ".json" && ext != ".tsv")
    throw Error(fmt::format("{}: not Rhubarb Lip Sync output: expected a .json or .tsv file", path.string()));
  return parse_rhubarb(read_file_bytes(path), path, ext == ".json");
}

namespace {

// Rhubarb's shapes as Oculus visemes: the table talking-avatar projects use (wass08's
// r3f-lipsync-tutorial), except that X (rest) is viseme_sil rather than viseme_PP, because a
// silent face should be at rest, not pressing its lips.
constexpr const char* kVisemes[kNumShapes] = {"viseme_PP", "viseme_kk", "viseme_I",  "viseme_aa", "viseme_O",
                                              "viseme_U",  "viseme_FF", "viseme_TH", "viseme_sil"};

struct Blend {
  const char* shape;
  float weight;
};

// The ARKit blend for each shape (docs/lipsync.md states it as a table). Unsided names drive both
// sides (shapes_named). Every row's weights stay at or under 1 per shape, and the curves mix at
// most two rows with weights summing to 1, so no shape goes past 1.
const std::vector<Blend> kArkit[kNumShapes] = {
    {{"mouthPress", 0.5f}, {"mouthRollLower", 0.2f}, {"mouthRollUpper", 0.2f}},                       // A: M B P
    {{"jawOpen", 0.1f}, {"mouthStretch", 0.25f}, {"mouthUpperUp", 0.2f}, {"mouthLowerDown", 0.25f}},  // B: K S T
    {{"jawOpen", 0.35f}, {"mouthStretch", 0.2f}, {"mouthSmile", 0.2f}, {"mouthLowerDown", 0.3f}},     // C: EH AE
    {{"jawOpen", 0.7f}, {"mouthLowerDown", 0.3f}},                                                    // D: AA
    {{"jawOpen", 0.3f}, {"mouthFunnel", 0.5f}},                                                       // E: AO ER
    {{"jawOpen", 0.1f}, {"mouthPucker", 0.8f}, {"mouthFunnel", 0.4f}},                                // F: UW OW W
    {{"jawOpen", 0.05f}, {"mouthRollLower", 0.6f}, {"mouthUpperUp", 0.3f}},                           // G: F V
    {{"jawOpen", 0.25f}, {"mouthLowerDown", 0.1f}},                                                   // H: L
    {},                                                                                               // X: rest
};

// Rows: Rhubarb's 9 shapes; columns: the shapes of the set they drive.
struct ShapeTable {
  std::vector<int> columns;  // indices into the set's names
  Eigen::MatrixXf weights;   // kNumShapes x columns
};

std::string join(const std::vector<std::string>& names) {
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

int column_of(ShapeTable& t, int shape) {
  const auto it = std::find(t.columns.begin(), t.columns.end(), shape);
  if (it != t.columns.end()) return static_cast<int>(it - t.columns.begin());
  t.columns.push_back(shape);
  return static_cast<int>(t.columns.size()) - 1;
}

ShapeTable shape_table(const std::vector<std::string>& names, const fs::path& file) {
  ShapeTable t;
  std::vector<std::string> missing;
  std::vector<std::vector<std::pair<int, float>>> rows(kNumShapes);
  for (int l = 0; l < kRest; ++l)
    if (shapes_named(names, kVisemes[l]).empty()) missing.push_back(kVisemes[l]);
  if (missing.empty()) {
    for (int l = 0; l < kNumShapes; ++l)
      for (int s : shapes_named(names, kVisemes[l])) rows[l].push_back({s, 1.0f});
  } else if (!shapes_named(names, "jawOpen").empty()) {
    std::vector<std::string> lacking;
    for (int l = 0; l < kNumShapes; ++l)
      for (const Blend& b : kArkit[l]) {
        const std::vector<int> found = shapes_named(names, b.shape);
        if (found.empty() && std::find(lacking.begin(), lacking.end(), b.shape) == lacking.end()) lacking.push_back(b.shape);
        for (int s : found) rows[l].push_back({s, b.weight});
      }
    if (!lacking.empty())
      warn(fmt::format("{}: the blendshape set has no {}: the mouth cues drive its other ARKit mouth shapes", file.string(),
                       join(lacking)));
  } else {
    throw ParseError(
        file, "",
        fmt::format("nothing for the mouth cues to drive: the {} shapes{} have neither the Oculus visemes "
                    "(missing {}) nor ARKit's jawOpen",
                    names.size(), names.empty() ? "" : fmt::format(" (e.g. '{}')", excerpt(names[0])), join(missing)));
  }
  for (int l = 0; l < kNumShapes; ++l)
    for (auto [s, w] : rows[l]) column_of(t, s);
  t.weights = Eigen::MatrixXf::Zero(kNumShapes, static_cast<Eigen::Index>(t.columns.size()));
  for (int l = 0; l < kNumShapes; ++l)
    for (auto [s, w] : rows[l]) t.weights(l, column_of(t, s)) += w;
  return t;
}

struct Key {
  double time;
  int shape;
};

// Keys of a piecewise-linear path through the shapes: each cue fully on from its start until the
// cross-fade into the next cue, which ends at that cue's start. Rest fills time before the first
// cue and gaps between cues, so the face closes its mouth when Rhubarb leaves a hole.
std::vector<Key> cue_keys(const std::vector<MouthCue>& cues, double crossfade) {
  std::vector<MouthCue> segments;
  segments.reserve(cues.size() + 1);
  double at = 0.0;
  for (const MouthCue& c : cues) {
    if (c.start > at) segments.push_back({at, c.start, 'X', {}});
    segments.push_back({c.start, c.end, c.shape, {}});
    at = c.end;
  }
  std::vector<Key> keys;
  keys.reserve(2 * segments.size());
  for (size_t j = 0; j < segments.size(); ++j) {
    const int s = shape_index(segments[j].shape);
    keys.push_back({segments[j].start, s});
    const double hold_until =
        j + 1 < segments.size() ? std::max(segments[j + 1].start - crossfade, segments[j].start) : segments[j].end;
    if (hold_until > segments[j].start) keys.push_back({hold_until, s});
  }
  return keys;
}

}  // namespace

WeightCurves lipsync_weights(const MouthCues& cues, const std::vector<std::string>& shape_names, const LipSyncOptions& options) {
  if (!std::isfinite(options.fps) || options.fps <= 0.0)
    throw Error(fmt::format("{}: lip sync frame rate {} must be positive", cues.file.string(), options.fps));
  if (!std::isfinite(options.crossfade) || options.crossfade < 0.0)
    throw Error(fmt::format("{}: lip sync cross-fade {} s must be 0 or more", cues.file.string(), options.crossfade));
  if (cues.cues.empty()) throw ParseError(cues.file, "", "no mouth cues");
  const ShapeTable table = shape_table(shape_names, cues.file);
  const double end = cues.cues.back().end;
  const double frames = std::floor(end * options.fps + 1e-9) + 1.0;
  if (!(frames <= static_cast<double>(kMaxLipSyncFrames)))
    throw ParseError(
        cues.file, cues.cues.back().place,
        fmt::format("{} s at {} fps is {} frames: at most {} are made", end, options.fps, frames, kMaxLipSyncFrames));
  const std::vector<Key> keys = cue_keys(cues.cues, options.crossfade);
  WeightCurves out;
  out.fps = options.fps;
  for (int s : table.columns) out.names.push_back(shape_names[static_cast<size_t>(s)]);
  const auto n = static_cast<Eigen::Index>(frames);
  out.W.resize(n, static_cast<Eigen::Index>(table.columns.size()));
  out.times.resize(static_cast<size_t>(n));
  size_t k = 0;
  for (Eigen::Index f = 0; f < n; ++f) {
    const double t = static_cast<double>(f) / options.fps;
    out.times[static_cast<size_t>(f)] = t;
    while (k + 1 < keys.size() && keys[k + 1].time <= t) ++k;
    if (k + 1 == keys.size()) {
      out.W.row(f) = table.weights.row(keys[k].shape);
      continue;
    }
    const float u = static_cast<float>(std::clamp((t - keys[k].time) / (keys[k + 1].time - keys[k].time), 0.0, 1.0));
    out.W.row(f) = (1.0f - u) * table.weights.row(keys[k].shape) + u * table.weights.row(keys[k + 1].shape);
  }
  return out;
}

}  // namespace hanimface
