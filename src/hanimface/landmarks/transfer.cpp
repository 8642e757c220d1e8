#include "hanimface/landmarks/transfer.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/landmarks/catalog.hpp"
#include "hanimface/mesh/topology.hpp"
#include "hanimface/partition/partition.hpp"

#include <Eigen/Dense>
#include <fmt/format.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <limits>
#include <set>

namespace hanimface {

Similarity fit_similarity(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, bool with_scale) {
  if (A.rows() != B.rows() || A.rows() < 3) throw Error("fit_similarity: needs at least 3 matching points");
  const Eigen::RowVector3d ma = A.colwise().mean(), mb = B.colwise().mean();
  const Eigen::MatrixXd a = A.rowwise() - ma, b = B.rowwise() - mb;
  const Eigen::Matrix3d cov = b.transpose() * a / static_cast<double>(A.rows());
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) S(2, 2) = -1;  // no reflections
  Similarity T;
  T.R = svd.matrixU() * S * svd.matrixV().transpose();
  const double var_a = a.squaredNorm() / static_cast<double>(A.rows());
  T.s = with_scale && var_a > 0 ? (svd.singularValues().asDiagonal() * S).trace() / var_a : 1.0;
  T.t = mb.transpose() - T.s * T.R * ma.transpose();
  return T;
}

namespace {

// Ericson, Real-Time Collision Detection §5.1.5: closest point of triangle abc to p.
Eigen::Vector3d closest_on_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                    const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + ab * (d1 / (d1 - d3));
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + ac * (d2 / (d2 - d6));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
  const double denom = 1.0 / (va + vb + vc);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

const std::set<std::string>& face_areas() {
  static const std::set<std::string> areas = {"eye", "eyebrow", "nose", "mouth", "forehead", "cheek", "chin", "temple"};
  return areas;
}

}  // namespace

Eigen::Vector3d closest_point_on_mesh(const Mesh& mesh, const Eigen::Vector3d& p, int* triangle) {
  double best = std::numeric_limits<double>::infinity();
  Eigen::Vector3d out = p;
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
    const Eigen::Vector3d q = closest_on_triangle(p, mesh.V.row(mesh.F(f, 0)).transpose(), mesh.V.row(mesh.F(f, 1)).transpose(),
                                                  mesh.V.row(mesh.F(f, 2)).transpose());
    const double d = (q - p).squaredNorm();
    if (d < best) {
      best = d;
      out = q;
      if (triangle) *triangle = static_cast<int>(f);
    }
  }
  return out;
}

TransferResult transfer_points(const Mesh& source, const FeaturePoints& points, const Mesh& target,
                               const std::optional<FeaturePoints>& target_anchors, const TransferOptions& o) {
  if (points.size() == 0) throw Error("transfer: no feature points to transfer");
  if (target.F.rows() == 0) throw Error("transfer: the target mesh has no triangles");
  const int loe = points.loe;
  if (loe < 1 || loe > 3) throw Error(fmt::format("transfer: the points' level of expression is {}, expected 1, 2 or 3", loe));
  TransferResult result;
  result.target_diagonal = bounding_box(target.V).diagonal();

  // Which source vertices are face surface: expansion from the points, keeping face-area regions
  // on the component of the nose.
  std::vector<char> face_point(static_cast<size_t>(points.size()), 0);
  for (int i = 0; i < points.size(); ++i) {
    const Region* r = find_region(loe, points.names[static_cast<size_t>(i)]);
    if (!r) throw Error(fmt::format("transfer: '{}' is not a region of LOE {}", points.names[static_cast<size_t>(i)], loe));
    face_point[static_cast<size_t>(i)] = face_areas().count(r->area) > 0;
  }
  PartitionOptions po;
  po.progress = false;
  po.orphans = OrphanRule::Static;
  const Partition part = partition_mesh(source, points.vertices, nullptr, po);
  const Components comps = connected_components(vertex_adjacency(source));
  std::vector<int> face_vertices;
  {
    // The face's component: the one holding most face-area feature points.
    std::vector<int> votes(static_cast<size_t>(comps.count()), 0);
    for (int i = 0; i < points.size(); ++i)
      if (face_point[static_cast<size_t>(i)]) ++votes[static_cast<size_t>(comps.label[points.vertices[static_cast<size_t>(i)]])];
    const int face_comp = static_cast<int>(std::max_element(votes.begin(), votes.end()) - votes.begin());
    for (int v = 0; v < source.num_vertices(); ++v)
      if (comps.label[v] == face_comp && part.labels[v] >= 0 && face_point[static_cast<size_t>(part.labels[v])])
        face_vertices.push_back(v);
  }
  if (face_vertices.size() < 10) throw Error("transfer: the source points cover no face area (eye, nose, mouth, forehead, cheek)");
  std::vector<int> samples;
  const size_t step = std::max<size_t>(1, face_vertices.size() / static_cast<size_t>(o.samples));
  for (size_t i = 0; i < face_vertices.size(); i += step) samples.push_back(face_vertices[i]);
  Eigen::MatrixXd S(static_cast<Eigen::Index>(samples.size()), 3);
  for (size_t i = 0; i < samples.size(); ++i) S.row(static_cast<Eigen::Index>(i)) = source.V.row(samples[i]);
  Eigen::MatrixXd P = points.positions;

  // 1. Initial similarity.
  Similarity T;
  if (target_anchors && target_anchors->size() > 0) {
    std::vector<std::pair<int, int>> pairs;
    for (int j = 0; j < target_anchors->size(); ++j)
      for (int i = 0; i < points.size(); ++i)
        if (find_region(loe, points.names[static_cast<size_t>(i)]) ==
            find_region(loe, target_anchors->names[static_cast<size_t>(j)]))
          pairs.emplace_back(i, j);
    if (pairs.size() < 3)
      throw Error(fmt::format("transfer: {} anchor regions match the source points; at least 3 are needed", pairs.size()));
    Eigen::MatrixXd A(static_cast<Eigen::Index>(pairs.size()), 3), B(static_cast<Eigen::Index>(pairs.size()), 3);
    for (size_t k = 0; k < pairs.size(); ++k) {
      A.row(static_cast<Eigen::Index>(k)) = P.row(pairs[k].first);
      B.row(static_cast<Eigen::Index>(k)) = target_anchors->positions.row(pairs[k].second);
    }
    T = fit_similarity(A, B);
    result.used_anchors = true;
  } else {
    // Same convention on both sides: match the nose tips (the frontmost vertices) and the heights
    // of the face area and of the target (a face mask) or the whole heads.
    Eigen::Index src_tip, dst_tip;
    S.col(2).maxCoeff(&src_tip);
    target.V.col(2).maxCoeff(&dst_tip);
    const double src_h = S.col(1).maxCoeff() - S.col(1).minCoeff();
    const BoundingBox sb = bounding_box(source.V), tb = bounding_box(target.V);
    const double tgt_h = tb.max.y() - tb.min.y();
    const bool target_is_mask = tgt_h < 0.8 * (sb.max.y() - sb.min.y()) * (tb.diagonal() / sb.diagonal()) ||
                                bounding_box(target.V).diagonal() < 0.75 * sb.diagonal();
    T.s = target_is_mask ? tgt_h / src_h : tb.diagonal() / sb.diagonal();
    T.t = target.V.row(dst_tip).transpose() - T.s * S.row(src_tip).transpose();
  }
  const auto apply = [](const Similarity& X, Eigen::MatrixXd& M) {
    M = ((X.s * X.R * M.transpose()).colwise() + X.t).transpose();
  };
  apply(T, S);
  apply(T, P);
  Similarity total = T;

  // Nearest target vertex per row, brute force in parallel (meshes here have tens of thousands).
  const auto nearest_vertices = [&](const Eigen::MatrixXd& Q) {
    Eigen::MatrixXd C(Q.rows(), 3);
    Eigen::VectorXd d(Q.rows());
    tbb::parallel_for(Eigen::Index{0}, Q.rows(), [&](Eigen::Index i) {
      Eigen::Index best;
      d[i] = std::sqrt((target.V.rowwise() - Q.row(i)).rowwise().squaredNorm().minCoeff(&best));
      C.row(i) = target.V.row(best);
    });
    return std::pair{C, d};
  };

  // 2. Trimmed similarity ICP on the face samples.
  for (int it = 0; it < o.icp_iterations; ++it) {
    auto [C, d] = nearest_vertices(S);
    std::vector<double> sorted(d.data(), d.data() + d.size());
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2), sorted.end());
    const double cut = 2.5 * std::max(sorted[sorted.size() / 2], 1e-12);
    std::vector<Eigen::Index> keep;
    for (Eigen::Index i = 0; i < d.size(); ++i)
      if (d[i] <= cut) keep.push_back(i);
    if (keep.size() < 3) break;
    Eigen::MatrixXd A(static_cast<Eigen::Index>(keep.size()), 3), B(static_cast<Eigen::Index>(keep.size()), 3);
    for (size_t k = 0; k < keep.size(); ++k) {
      A.row(static_cast<Eigen::Index>(k)) = S.row(keep[k]);
      B.row(static_cast<Eigen::Index>(k)) = C.row(keep[k]);
    }
    const Similarity step_t = fit_similarity(A, B);
    apply(step_t, S);
    apply(step_t, P);
    total.s *= step_t.s;
    total.R = step_t.R * total.R;
    total.t = step_t.s * step_t.R * total.t + step_t.t;
  }
  result.scale = total.s;

  // 3. Non-rigid: a Gaussian-smoothed field of the samples' offsets to the target surface, in
  // rounds with a shrinking radius, moves the samples and the points together.
  for (int it = 0; it < o.nonrigid_iterations; ++it) {
    const double radius = o.smoothing * result.target_diagonal * std::pow(0.7, it);
    Eigen::MatrixXd R(S.rows(), 3);
    tbb::parallel_for(Eigen::Index{0}, S.rows(), [&](Eigen::Index i) {
      R.row(i) = (closest_point_on_mesh(target, S.row(i).transpose()) - S.row(i).transpose()).transpose();
    });
    const auto field = [&](const Eigen::RowVector3d& x) {
      const Eigen::VectorXd w = (-(S.rowwise() - x).rowwise().squaredNorm() / (2 * radius * radius)).array().exp();
      const double sum = w.sum();
      return sum > 1e-12 ? Eigen::RowVector3d((w.transpose() * R) / sum) : Eigen::RowVector3d::Zero();
    };
    Eigen::MatrixXd dS(S.rows(), 3), dP(P.rows(), 3);
    tbb::parallel_for(Eigen::Index{0}, S.rows(), [&](Eigen::Index i) { dS.row(i) = field(S.row(i)); });
    for (Eigen::Index i = 0; i < P.rows(); ++i) dP.row(i) = field(P.row(i));
    S += dS;
    P += dP;
  }

  // 4. Project the points, each to its own target vertex.
  result.points.loe = loe;
  result.points.mesh_vertices = target.num_vertices();
  result.points.mesh_hash = position_hash_hex(target.V);
  result.points.positions.resize(points.size(), 3);
  std::vector<char> used(static_cast<size_t>(target.num_vertices()), 0);
  std::vector<double> face_res;
  for (int i = 0; i < points.size(); ++i) {
    const Eigen::Vector3d p = P.row(i).transpose();
    const Eigen::Vector3d q = closest_point_on_mesh(target, p);
    const Eigen::VectorXd d = (target.V.rowwise() - q.transpose()).rowwise().squaredNorm();
    int best = -1;
    for (Eigen::Index v = 0; v < d.size(); ++v)
      if (!used[static_cast<size_t>(v)] && (best < 0 || d[v] < d[best])) best = static_cast<int>(v);
    if (best < 0) throw Error("transfer: the target has fewer vertices than there are points");
    used[static_cast<size_t>(best)] = 1;
    TransferredPoint tp;
    tp.region = points.names[static_cast<size_t>(i)];
    tp.vertex = best;
    tp.residual = (p - q).norm();
    tp.face_area = face_point[static_cast<size_t>(i)] != 0;
    if (tp.face_area) face_res.push_back(tp.residual);
    result.report.push_back(tp);
    result.points.names.push_back(tp.region);
    result.points.vertices.push_back(best);
    result.points.positions.row(i) = target.V.row(best);
  }
  if (!face_res.empty()) {
    std::vector<double> sorted = face_res;
    std::sort(sorted.begin(), sorted.end());
    result.median_face_residual = sorted[sorted.size() / 2];
    result.max_face_residual = sorted.back();
  }
  if (result.median_face_residual > o.max_median_residual * result.target_diagonal)
    throw Error(fmt::format("transfer: poor fit: the median face-area residual is {:.3g} ({:.2f}% of the target diagonal, "
                            "limit {:.2f}%); give anchor points on the target (--anchors)",
                            result.median_face_residual, 100 * result.median_face_residual / result.target_diagonal,
                            100 * o.max_median_residual));
  return result;
}

}  // namespace hanimface
