#include "hanimface/expression/model_export.hpp"

namespace hanimface {

RegionLabels model_region_labels(const FaceModel& model) {
  RegionLabels L;
  L.loe = model.loe;
  L.method = "model";
  L.labels = Eigen::VectorXi::Constant(model.num_vertices(), -1);
  for (const RegionBlock& b : model.blocks)
    for (int v : b.vertices) L.labels[v] = b.region;
  L.region_names = model.region_names;
  L.feature_vertices = model.feature_vertices;
  return L;
}

FeaturePoints model_feature_points(const FaceModel& model) {
  FeaturePoints P;
  P.loe = model.loe;
  P.mesh_vertices = model.num_vertices();
  P.mesh_hash = position_hash_hex(model.mesh.V);
  P.names = model.region_names;
  P.vertices = model.feature_vertices;
  P.positions.resize(model.num_features(), 3);
  for (int k = 0; k < model.num_features(); ++k)
    P.positions.row(k) = model.mesh.V.row(model.feature_vertices[static_cast<size_t>(k)]);
  return P;
}

ExportFace export_face_of_model(const FaceModel& model, const Tracks& tracks, double fps) {
  ExportFace f;
  f.mesh = model.mesh;
  f.labels = model_region_labels(model);
  f.points = model_feature_points(model);
  f.expressions = decoder_columns(model);
  // The weights in the head frame; the pose goes to the node.
  Tracks head = tracks;
  head.poses.clear();
  bool moving = false;
  for (size_t k = 0; k < tracks.poses.size(); ++k) {
    const RigidPose& p = tracks.poses[k];
    moving |= !p.is_identity();
    for (int j = 0; j < static_cast<int>(tracks.positions.cols() / 3); ++j) {
      const Eigen::Vector3d world = tracks.positions.block(static_cast<Eigen::Index>(k), 3 * j, 1, 3).transpose().cast<double>();
      head.positions.block(static_cast<Eigen::Index>(k), 3 * j, 1, 3) = p.unapply(world).transpose().cast<float>();
    }
  }
  f.curves = tracks_as_weights(model, head, fps);
  if (moving) f.poses = tracks.poses;
  return f;
}

}  // namespace hanimface
