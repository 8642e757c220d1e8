#include "hanimface/tracking/face_tracker.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/progress.hpp"
#include "hanimface/io/file.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <sys/wait.h>
#include <unistd.h>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <sstream>

namespace hanimface {

namespace fs = std::filesystem;

int LandmarkFrames::num_found() const { return static_cast<int>(std::count(found.begin(), found.end(), true)); }

Eigen::MatrixXd LandmarkFrames::frame(int f) const {
  Eigen::MatrixXd out(num_landmarks, 3);
  for (int l = 0; l < num_landmarks; ++l)
    for (int c = 0; c < 3; ++c) out(l, c) = coords(f, 3 * l + c);
  return out;
}

void write_landmarks_csv(const fs::path& path, const LandmarkFrames& lm) {
  const int F = lm.num_frames();
  if (static_cast<int>(lm.widths.size()) != F || static_cast<int>(lm.heights.size()) != F ||
      static_cast<int>(lm.found.size()) != F || lm.coords.rows() != F || lm.coords.cols() != 3 * lm.num_landmarks)
    throw Error(fmt::format("{}: inconsistent landmark frames ({} frames, coords {} by {})", path.string(), F, lm.coords.rows(),
                            lm.coords.cols()));
  write_file_atomic(path, [&](std::ostream& os) {
    os << "frame,width,height,face";
    for (int l = 0; l < lm.num_landmarks; ++l) os << fmt::format(",lm{0}_x,lm{0}_y,lm{0}_z", l);
    os << '\n';
    for (int f = 0; f < F; ++f) {
      os << fmt::format("{},{},{},{}", lm.frames[f], lm.widths[f], lm.heights[f], lm.found[f] ? 1 : 0);
      for (int c = 0; c < 3 * lm.num_landmarks; ++c) {
        if (lm.found[f]) os << ',' << fmt::format("{:.7g}", lm.coords(f, c));
        else os << ',';
      }
      os << '\n';
    }
  });
}

namespace {

std::vector<std::string_view> split_commas(std::string_view s) {
  std::vector<std::string_view> out;
  size_t start = 0;
  while (true) {
    const size_t c = s.find(',', start);
    out.push_back(s.substr(start, c == std::string_view::npos ? std::string_view::npos : c - start));
    if (c == std::string_view::npos) break;
    start = c + 1;
  }
  return out;
}

template <class T>
bool parse_number(std::string_view s, T& v) {
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

}  // namespace

LandmarkFrames read_landmarks_csv(const fs::path& path) {
  const std::string text = read_file_bytes(path);
  reject_bare_cr(text, path);
  std::vector<std::string_view> lines;
  {
    size_t start = 0;
    while (start <= text.size()) {
      size_t e = text.find('\n', start);
      if (e == std::string::npos) e = text.size();
      std::string_view l(text.data() + start, e - start);
      if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
      lines.push_back(l);
      start = e + 1;
    }
  }
  if (lines.empty() || lines[0].empty())
    throw ParseError(path, at_line(1), "empty file: expected a header 'frame,width,height,face,lm0_x,lm0_y,lm0_z,...'");
  const auto header = split_commas(lines[0]);
  const char* fixed[4] = {"frame", "width", "height", "face"};
  for (int i = 0; i < 4; ++i)
    if (static_cast<int>(header.size()) <= i || header[static_cast<size_t>(i)] != fixed[i])
      throw ParseError(path, at_line(1),
                       fmt::format("column {} should be '{}' (header 'frame,width,height,face,lm0_x,...'), found '{}'", i + 1,
                                   fixed[i], static_cast<int>(header.size()) > i ? excerpt(header[static_cast<size_t>(i)]) : ""));
  const size_t cols = header.size() - 4;
  if (cols == 0 || cols % 3 != 0)
    throw ParseError(path, at_line(1), fmt::format("{} landmark columns: expected lmN_x,lmN_y,lmN_z triples", cols));
  LandmarkFrames lm;
  lm.num_landmarks = static_cast<int>(cols / 3);
  for (int l = 0; l < lm.num_landmarks; ++l)
    for (int c = 0; c < 3; ++c) {
      const std::string want = fmt::format("lm{}_{}", l, "xyz"[c]);
      const auto& got = header[4 + 3 * static_cast<size_t>(l) + static_cast<size_t>(c)];
      if (got != want)
        throw ParseError(path, at_line(1),
                         fmt::format("column {} should be '{}', found '{}'", 5 + 3 * l + c, want, excerpt(got)));
    }
  std::vector<std::vector<double>> rows;
  for (size_t i = 1; i < lines.size(); ++i) {
    const std::string_view line = lines[i];
    const int line_no = static_cast<int>(i) + 1;
    if (line.empty()) continue;
    const auto f = split_commas(line);
    if (f.size() != header.size())
      throw ParseError(path, at_line(line_no), fmt::format("{} fields, the header has {}", f.size(), header.size()));
    int frame = 0, w = 0, h = 0, face = 0;
    if (!parse_number(f[0], frame) || frame < 0)
      throw ParseError(path, at_line(line_no),
                       fmt::format("column 1 (frame): expected a frame index >= 0, found '{}'", excerpt(f[0])));
    if (!lm.frames.empty() && frame <= lm.frames.back())
      throw ParseError(path, at_line(line_no),
                       fmt::format("frame {} after frame {}: frames must increase", frame, lm.frames.back()));
    if (!parse_number(f[1], w) || !parse_number(f[2], h) || w <= 0 || h <= 0 || w > 65536 || h > 65536)
      throw ParseError(path, at_line(line_no),
                       fmt::format("columns 2-3 (width, height): expected an image size of 1..65536 pixels, found '{}', '{}'",
                                   excerpt(f[1]), excerpt(f[2])));
    if (!parse_number(f[3], face) || (face != 0 && face != 1))
      throw ParseError(path, at_line(line_no),
                       fmt::format("column 4 (face): expected 1 (found) or 0 (no face), found '{}'", excerpt(f[3])));
    std::vector<double> vals(cols, std::numeric_limits<double>::quiet_NaN());
    for (size_t c = 0; c < cols; ++c) {
      const std::string_view cell = f[4 + c];
      if (face == 0) {
        if (!cell.empty())
          throw ParseError(path, at_line(line_no),
                           fmt::format("column {} ('{}'): a frame without a face (face 0) has empty landmark fields, found '{}'",
                                       5 + c, excerpt(header[4 + c]), excerpt(cell)));
        continue;
      }
      double v = 0;
      if (!parse_number(cell, v) || !std::isfinite(v) || std::abs(v) > 1e6)
        throw ParseError(path, at_line(line_no),
                         fmt::format("column {} ('{}'): expected a finite coordinate, found '{}'", 5 + c, excerpt(header[4 + c]),
                                     excerpt(cell)));
      vals[c] = v;
    }
    lm.frames.push_back(frame);
    lm.widths.push_back(w);
    lm.heights.push_back(h);
    lm.found.push_back(face == 1);
    rows.push_back(std::move(vals));
  }
  if (rows.empty()) throw ParseError(path, at_line(2), "no frames after the header");
  lm.coords.resize(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(cols));
  for (size_t r = 0; r < rows.size(); ++r)
    for (size_t c = 0; c < cols; ++c) lm.coords(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = rows[r][c];
  return lm;
}

std::vector<fs::path> input_images(const fs::path& input, const fs::path& video_folder) {
  std::error_code ec;
  if (fs::is_directory(input, ec)) return frame_files(input);
  if (!fs::exists(input, ec)) throw Error(fmt::format("{}: no such folder, image or video", input.string()));
  const std::string ext = lower_extension(input);
  if (ext == ".png" || ext == ".jpg" || ext == ".jpeg") return {input};
  return extract_video_frames(input, video_folder);
}

std::vector<fs::path> frame_files(const fs::path& folder) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) throw Error(fmt::format("{}: not a folder of frames", folder.string()));
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(folder, ec)) {
    if (!e.is_regular_file()) continue;
    const std::string ext = lower_extension(e.path());
    if (ext == ".png" || ext == ".jpg" || ext == ".jpeg") out.push_back(e.path());
  }
  if (ec) throw IoError(fmt::format("{}: cannot list the folder: {}", folder.string(), ec.message()));
  if (out.empty()) throw Error(fmt::format("{}: no .png, .jpg or .jpeg frames in the folder", folder.string()));
  std::sort(out.begin(), out.end());
  return out;
}

namespace {

std::string shell_quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

bool has_tracker_files(const fs::path& d) {
  std::error_code ec;
  return fs::exists(d / "track.mjs", ec) && fs::exists(d / "node_modules" / "@mediapipe" / "face_mesh" / "face_mesh.js", ec) &&
         fs::exists(d / "node_modules" / "playwright-core" / "package.json", ec);
}

int run_status(const std::string& cmd) {
  const int s = std::system(cmd.c_str());
  return s != -1 && WIFEXITED(s) ? WEXITSTATUS(s) : -1;
}

}  // namespace

fs::path tracker_dir() {
  if (const char* env = std::getenv("HANIMFACE_TRACKER_DIR"); env && *env) return env;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec && has_tracker_files(exe.parent_path() / "tracker")) return exe.parent_path() / "tracker";
  return fs::path(HANIMFACE_SOURCE_DIR) / "tracker";
}

std::string tracker_unavailable(const fs::path& dir_in) {
  const fs::path dir = dir_in.empty() ? tracker_dir() : dir_in;
  if (!fs::exists(dir / "track.mjs")) return fmt::format("{} has no track.mjs (set HANIMFACE_TRACKER_DIR)", dir.string());
  if (!has_tracker_files(dir))
    return fmt::format(
        "{}/node_modules lacks @mediapipe/face_mesh or playwright-core: run `npm ci` there "
        "(scripts/install-deps.sh does)",
        dir.string());
  if (run_status("node --version >/dev/null 2>&1") != 0) return "node is not installed (Debian package nodejs)";
  const char* chromium = std::getenv("HANIMFACE_CHROMIUM");
  const std::string browser = chromium && *chromium ? chromium : "/usr/bin/chromium";
  if (!fs::exists(browser)) return fmt::format("{} is missing (Debian package chromium)", browser);
  return {};
}

LandmarkFrames track_images(const std::vector<fs::path>& images, const TrackerOptions& options) {
  if (images.empty()) throw Error("track: no images to track");
  const fs::path dir = options.tracker_dir.empty() ? tracker_dir() : options.tracker_dir;
  if (const std::string why = tracker_unavailable(dir); !why.empty()) throw Error("track: the tracker cannot run: " + why);
  // The file list goes through a file: thousands of frames overflow no command line that way.
  const fs::path list =
      fs::temp_directory_path() / fmt::format("hanimface_track_{}_{}.txt", ::getpid(), reinterpret_cast<std::uintptr_t>(&images));
  write_file_atomic(list, [&](std::ostream& os) {
    for (const auto& p : images) os << fs::absolute(p).string() << '\n';
  });
  struct Cleanup {
    fs::path p;
    ~Cleanup() {
      std::error_code ec;
      fs::remove(p, ec);
    }
  } cleanup{list};
  std::string cmd = fmt::format("node {} --list {}", shell_quote((dir / "track.mjs").string()), shell_quote(list.string()));
  if (options.reset_each) cmd += " --reset-each";
  if (options.webgl) cmd += " --webgl";
  if (options.passes > 1) cmd += fmt::format(" --passes {}", options.passes);
  cmd += " 2>/dev/null";
  FILE* pipe = ::popen(cmd.c_str(), "r");
  if (!pipe) throw Error("track: cannot start node");
  LandmarkFrames lm;
  std::string error;
  bool done = false;
  std::vector<std::vector<double>> rows;
  std::string line;
  char buf[65536];
  while (std::fgets(buf, sizeof buf, pipe)) {
    line += buf;
    if (line.empty() || line.back() != '\n') continue;
    const nlohmann::json j = nlohmann::json::parse(line, nullptr, false);
    line.clear();
    if (!j.is_object()) continue;
    if (j.contains("error")) {
      error = j["error"].get<std::string>();
      continue;
    }
    if (j.contains("done")) {
      done = true;
      continue;
    }
    const int index = j.value("index", -1);
    if (index != static_cast<int>(rows.size())) {
      error = fmt::format("the tracker answered for image {} where {} was next", index, rows.size());
      break;
    }
    lm.frames.push_back(index);
    lm.widths.push_back(j.value("width", 0));
    lm.heights.push_back(j.value("height", 0));
    const auto& L = j["landmarks"];
    if (L.is_array() && !L.empty()) {
      const int n = static_cast<int>(L.size()) / 3;
      if (lm.num_landmarks == 0) lm.num_landmarks = n;
      if (n != lm.num_landmarks || static_cast<int>(L.size()) != 3 * n) {
        error = fmt::format("image {} has {} landmark numbers, earlier images {} landmarks", index, L.size(), lm.num_landmarks);
        break;
      }
      rows.push_back(L.get<std::vector<double>>());
      lm.found.push_back(true);
    } else {
      rows.emplace_back();
      lm.found.push_back(false);
    }
    if (options.progress) options.progress->tick();
  }
  const int status = ::pclose(pipe);
  if (!error.empty()) throw Error("track: " + error);
  if (!done || !(WIFEXITED(status) && WEXITSTATUS(status) == 0))
    throw Error(fmt::format("track: the tracker (node {}) stopped after {} of {} images", (dir / "track.mjs").string(),
                            rows.size(), images.size()));
  if (lm.num_landmarks == 0) lm.num_landmarks = 478;  // no face anywhere: MediaPipe's refined count
  lm.coords = Eigen::MatrixXd::Constant(static_cast<Eigen::Index>(rows.size()), 3 * lm.num_landmarks,
                                        std::numeric_limits<double>::quiet_NaN());
  for (size_t r = 0; r < rows.size(); ++r)
    for (size_t c = 0; c < rows[r].size(); ++c)
      lm.coords(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = rows[r][c];
  return lm;
}

LandmarkFrames track_still(const fs::path& image, int repeats, const TrackerOptions& options) {
  TrackerOptions o = options;
  o.reset_each = false;
  o.progress = nullptr;
  LandmarkFrames all = track_images(std::vector<fs::path>(static_cast<size_t>(std::max(1, repeats)), image), o);
  const int last = all.num_frames() - 1;
  LandmarkFrames one;
  one.num_landmarks = all.num_landmarks;
  one.frames = {0};
  one.widths = {all.widths[static_cast<size_t>(last)]};
  one.heights = {all.heights[static_cast<size_t>(last)]};
  one.found = {all.found[static_cast<size_t>(last)]};
  one.coords = all.coords.row(last);
  return one;
}

std::vector<fs::path> extract_video_frames(const fs::path& video, const fs::path& folder) {
  if (run_status("ffmpeg -version >/dev/null 2>&1") != 0)
    throw Error(fmt::format("{}: reading a video needs ffmpeg (Debian package ffmpeg); or give a folder of PNG/JPEG frames",
                            video.string()));
  fs::create_directories(folder);
  const std::string cmd = fmt::format("ffmpeg -nostdin -loglevel error -i {} {} >/dev/null 2>&1", shell_quote(video.string()),
                                      shell_quote((folder / "frame_%06d.png").string()));
  if (run_status(cmd) != 0) throw Error(fmt::format("{}: ffmpeg could not extract its frames", video.string()));
  return frame_files(folder);
}

}  // namespace hanimface
