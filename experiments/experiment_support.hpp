#pragma once
/// \file What the experiment programs share: ICT-FaceKit with the shipped LOE 3 points, and the
/// regions `hanimface eval` uses on a split.

#include "bench_support.hpp"
#include "hanimface/eval/splits.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/partition/partition.hpp"

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <vector>

namespace hanimface::bench {

/// ICT-FaceKit's blendshape folder, or a message and exit status 1 for the programs that only
/// measure on it.
inline std::filesystem::path ict_facekit_or_exit() {
  const std::filesystem::path folder = shared_data() / "ict-facekit/FaceXModel";
  if (!std::filesystem::exists(folder)) {
    std::fprintf(stderr, "ICT-FaceKit not found under %s\n", folder.string().c_str());
    std::exit(1);
  }
  return folder;
}

/// ICT-FaceKit's shapes, its triangulated neutral mesh and the shipped LOE 3 feature points, for
/// the programs that measure the mouth on them (exit status 1 without the data).
struct IctLoe3 {
  BlendshapeSet set;
  Mesh mesh;
  FeaturePoints points;
};

inline IctLoe3 ict_loe3_or_exit() {
  IctLoe3 d;
  d.set = read_blendshape_folder(ict_facekit_or_exit());
  d.mesh = d.set.neutral;
  if (d.mesh.F.rows() == 0) triangulate(d.mesh);
  d.points = read_points_json(std::filesystem::path(HANIMFACE_SOURCE_DIR) / "data/landmarks/ict-facekit-loe3.json");
  return d;
}

/// The regions `hanimface eval` uses on a split: expansion from the points over the training frames.
inline Eigen::VectorXi training_regions(const Mesh& mesh, const std::vector<int>& points, const Split& split) {
  Animation train;
  train.rest = mesh.V;
  train.frames = split.train;
  PartitionOptions po;
  po.progress = false;
  po.measure_recovery = false;
  return partition_mesh(mesh, points, &train, po).labels;
}

}  // namespace hanimface::bench
