// Feature-track CSV: accepted tracks are finite, poses are unit quaternions, and they write back to
// the same positions.
#include "fuzz_support.hpp"

#include "hanimface/expression/model_io.hpp"

using namespace hanimface;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  fuzz::with_input_file(data, size, "in.csv", [](const std::filesystem::path& path) {
    const Tracks t = read_tracks_csv(path);
    FUZZ_CHECK(t.num_frames() > 0);
    FUZZ_CHECK(t.positions.cols() == 3 * static_cast<Eigen::Index>(t.names.size()));
    FUZZ_CHECK(fuzz::all_finite(t.positions));
    FUZZ_CHECK(t.frames.size() == static_cast<size_t>(t.num_frames()));
    FUZZ_CHECK(t.poses.empty() || t.poses.size() == static_cast<size_t>(t.num_frames()));
    for (const RigidPose& p : t.poses) {
      FUZZ_CHECK(std::abs(p.rotation.norm() - 1.0) < 1e-9);
      FUZZ_CHECK(p.translation.allFinite());
    }
    fuzz::must([&] {
      const auto out = fuzz::private_folder() / "back.csv";
      write_tracks_csv(out, t);
      const Tracks back = read_tracks_csv(out, t.names);
      FUZZ_CHECK(back.positions == t.positions);
      FUZZ_CHECK(back.frames == t.frames);
    });
  });
  return 0;
}
