// The mouth interior's bones (expression/jaw.hpp) and the codec's fallback to the mandible's motion.

#include "test_support.hpp"

#include "hanimface/expression/codec.hpp"
#include "hanimface/expression/jaw.hpp"
#include "hanimface/mesh/space_interpolation.hpp"
#include "hanimface/mesh/topology.hpp"

#include <Eigen/Geometry>

using namespace hanimface;

namespace {

/// A toy mouth: 7 upper and 7 lower teeth (closed boxes) along an arch, a curved tongue sheet
/// below the lower teeth, a gum strip above the upper teeth labelled with a tongue region (as a
/// partition labels the gums of a gums-and-tongue mesh), a hump of the tongue up under the palate,
/// and one lower tooth labelled with an upper-teeth region (as the orphan rule does with teeth in
/// occlusion); and a lip: a sheet from just in front of the lower incisors forward, its feature
/// point at the front.
struct Mouth {
  Mesh mesh;
  std::vector<int> features;
  std::vector<std::string> names;
  Eigen::VectorXi labels;
  std::vector<int> upper, lower, stray, tongue, gum, lip;  ///< vertices by part
};

Mouth make_mouth() {
  Mouth m;
  std::vector<Eigen::Vector3d> V;
  std::vector<Eigen::Vector3i> T;
  std::vector<int> label;
  auto add_name = [&](const std::string& n) {
    m.names.push_back(n);
    return static_cast<int>(m.names.size()) - 1;
  };
  // A closed box of half size h around c labelled `region`; returns its first vertex (corner i has
  // x, y, z = -h or +h by bits 0, 1, 2 of i, so corner 0 is at the bottom and corner 2 at the top).
  auto box = [&](const Eigen::Vector3d& c, double h, int region, std::vector<int>& part) {
    const int base = static_cast<int>(V.size());
    for (int i = 0; i < 8; ++i)
      V.push_back(c + h * Eigen::Vector3d((i & 1) ? 1 : -1, ((i >> 1) & 1) ? 1 : -1, ((i >> 2) & 1) ? 1 : -1));
    const int f[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                          {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
    for (auto& t : f) T.emplace_back(base + t[0], base + t[1], base + t[2]);
    for (int i = 0; i < 8; ++i) {
      label.push_back(region);
      part.push_back(base + i);
    }
    return base;
  };
  // One box per tooth kind, each its own region; the catalog's LOE 3 names them by arch and side
  // only, so several boxes share a name.
  const char* kinds[7] = {"Lower_anterior_teeth",       "Lower_anterior_teeth",        "Lower_anterior_teeth",
                          "Left_lower_posterior_teeth", "Right_lower_posterior_teeth", "Left_lower_posterior_teeth",
                          "Right_lower_posterior_teeth"};
  const char* upper_kinds[7] = {"Upper_anterior_teeth",       "Upper_anterior_teeth",        "Upper_anterior_teeth",
                                "Left_upper_posterior_teeth", "Right_upper_posterior_teeth", "Left_upper_posterior_teeth",
                                "Right_upper_posterior_teeth"};
  const double arch[7][2] = {{0, 3}, {1, 2.6}, {-1, 2.6}, {1.5, 1.8}, {-1.5, 1.8}, {2, 0.8}, {-2, 0.8}};
  for (int i = 0; i < 7; ++i) {
    const int r = add_name(upper_kinds[i]);
    const int b = box({arch[i][0], 0.35, arch[i][1]}, 0.3, r, m.upper);
    m.features.push_back(b);  // bottom corner: on the occlusal side
  }
  for (int i = 0; i < 7; ++i) {
    const int r = add_name(kinds[i]);
    const int b = box({arch[i][0], -0.35, arch[i][1]}, 0.3, r, m.lower);
    m.features.push_back(b + 2);  // top corner
  }
  // A lower tooth behind the left molars, labelled Left_upper_posterior_teeth (region 5).
  box({2.3, -0.35, 0.1}, 0.25, 5, m.stray);
  // Tongue: a curved sheet under the arch, 4 tongue regions by quadrant.
  const int tongue_regions[4] = {add_name("Tongue_tip"), add_name("Tongue_dorsum"), add_name("Left_tongue_border"),
                                 add_name("Right_tongue_border")};
  const int n = 9, base = static_cast<int>(V.size());
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      const double x = -1.2 + 2.4 * i / (n - 1), z = 0.4 + 2.2 * j / (n - 1);
      V.emplace_back(x, -0.9 - 0.25 * x * x + 0.1 * z, z);
      const int r =
          j > n / 2 ? tongue_regions[0] : (i == n / 2 ? tongue_regions[1] : (x > 0 ? tongue_regions[2] : tongue_regions[3]));
      label.push_back(r);
      m.tongue.push_back(base + i * n + j);
    }
  for (int i = 0; i + 1 < n; ++i)
    for (int j = 0; j + 1 < n; ++j) {
      const int a = base + i * n + j;
      T.emplace_back(a, a + 1, a + n);
      T.emplace_back(a + 1, a + n + 1, a + n);
    }
  for (int r = 0; r < 4; ++r)
    for (int v : m.tongue)
      if (label[static_cast<size_t>(v)] == tongue_regions[r]) {
        m.features.push_back(v);
        break;
      }
  // The gum strip above the upper incisors, labelled Tongue_dorsum.
  box({0, 1.1, 2.9}, 0.2, tongue_regions[1], m.gum);
  // A hump of the tongue's back up under the palate, Tongue_dorsum too: nearer to an upper molar
  // than to any lower tooth, nearer still to its region's point, and on the mandible.
  box({0, 0.2, 0.6}, 0.1, tongue_regions[1], m.tongue);
  // The lip: 5 by 9 vertices, z from 3.45 (0.15 before the lower incisors' front) to 5.05.
  const int lip_region = add_name("Center_lower_vermillion_lip"), lb = static_cast<int>(V.size());
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 9; ++j) {
      V.emplace_back(-0.4 + 0.2 * i, -0.35, 3.45 + 0.2 * j);
      label.push_back(lip_region);
      m.lip.push_back(lb + i * 9 + j);
    }
  for (int i = 0; i + 1 < 5; ++i)
    for (int j = 0; j + 1 < 9; ++j) {
      const int a = lb + i * 9 + j;
      T.emplace_back(a, a + 1, a + 9);
      T.emplace_back(a + 1, a + 10, a + 9);
    }
  m.features.push_back(lb + 2 * 9 + 8);  // front middle

  Eigen::MatrixXd VV(static_cast<int>(V.size()), 3);
  for (size_t i = 0; i < V.size(); ++i) VV.row(static_cast<int>(i)) = V[i].transpose();
  Eigen::MatrixXi FF(static_cast<int>(T.size()), 3);
  for (size_t i = 0; i < T.size(); ++i) FF.row(static_cast<int>(i)) = T[i].transpose();
  m.mesh = mesh_from_triangles(VV, FF);
  m.labels = Eigen::Map<Eigen::VectorXi>(label.data(), static_cast<int>(label.size()));
  return m;
}

/// The mandible (lower teeth, the stray lower tooth, the tongue) turned about a hinge and shifted.
MatrixXfR open_jaw(const Mouth& m, double degrees) {
  const Eigen::Matrix3d R = Eigen::AngleAxisd(degrees * M_PI / 180.0, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Vector3d hinge(0, 0.5, -3), shift(0.05, -0.1, 0.2);
  MatrixXfR f(1, 3 * m.mesh.num_vertices());
  for (int v = 0; v < m.mesh.num_vertices(); ++v) f.block(0, 3 * v, 1, 3) = m.mesh.V.row(v).cast<float>();
  auto move = [&](const std::vector<int>& part) {
    for (int v : part) {
      const Eigen::Vector3d x = m.mesh.V.row(v).transpose();
      f.block(0, 3 * v, 1, 3) = (R * (x - hinge) + hinge + shift).transpose().cast<float>();
    }
  };
  move(m.lower);
  move(m.stray);
  move(m.tongue);
  return f;
}

double part_error(const MatrixXfR& a, const MatrixXfR& b, const std::vector<int>& part) {
  double e = 0.0;
  for (int v : part) e = std::max(e, static_cast<double>((a.block(0, 3 * v, 1, 3) - b.block(0, 3 * v, 1, 3)).norm()));
  return e;
}

}  // namespace

TEST(Jaw, BindsTeethByTheirSideOfTheOcclusalPlaneAndTheRestByTheNearestTooth) {
  const Mouth m = make_mouth();
  const JawBinding b = bind_jaw(m.mesh, vertex_adjacency(m.mesh), m.labels, m.features, m.names, 3);
  ASSERT_TRUE(b.active());
  EXPECT_EQ(b.jaw_features.size(), 11u);  // 7 lower teeth and 4 tongue regions
  for (int v : m.upper) EXPECT_EQ(b.bone[static_cast<size_t>(v)], Bone::Skull) << v;
  for (int v : m.lower) EXPECT_EQ(b.bone[static_cast<size_t>(v)], Bone::Jaw) << v;
  for (int v : m.stray) EXPECT_EQ(b.bone[static_cast<size_t>(v)], Bone::Jaw) << "lower tooth in an upper region, " << v;
  for (int v : m.tongue) EXPECT_EQ(b.bone[static_cast<size_t>(v)], Bone::Jaw) << v;
  for (int v : m.gum) EXPECT_EQ(b.bone[static_cast<size_t>(v)], Bone::Skull) << "gum in a tongue region, " << v;
  // The lip is on no bone; its vertices nearer to a tooth than lining_factor times their distance
  // to the lip's point line the mouth.
  const double factor = JawBindingOptions{}.lining_factor;
  ASSERT_GT(factor, 0.0);
  const Eigen::RowVector3d rep = m.mesh.V.row(m.features.back());
  int lining = 0;
  for (int v : m.lip) {
    EXPECT_EQ(b.bone[static_cast<size_t>(v)], Bone::None);
    double to_tooth = 1e9;
    for (const auto* part : {&m.upper, &m.lower, &m.stray, &m.tongue, &m.gum})
      for (int u : *part) to_tooth = std::min(to_tooth, (m.mesh.V.row(u) - m.mesh.V.row(v)).norm());
    EXPECT_EQ(b.lining[static_cast<size_t>(v)] != 0, to_tooth < factor * (m.mesh.V.row(v) - rep).norm()) << v;
    lining += b.lining[static_cast<size_t>(v)];
  }
  EXPECT_GT(lining, 5);
  EXPECT_LT(lining, static_cast<int>(m.lip.size()) - 5);
  for (int v : m.upper) EXPECT_EQ(b.lining[static_cast<size_t>(v)], 0);
}

TEST(Jaw, AffineWeightsReproduceAFiniteRigidMotionAnywhere) {
  const Mouth m = make_mouth();
  const JawBinding b = bind_jaw(m.mesh, vertex_adjacency(m.mesh), m.labels, m.features, m.names, 3);
  ASSERT_TRUE(b.active());
  const MatrixXfR f = open_jaw(m, 25.0);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(25.0 * M_PI / 180.0, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Vector3d hinge(0, 0.5, -3), shift(0.05, -0.1, 0.2);
  for (const Eigen::Vector3d& x : {Eigen::Vector3d(0, -2, 1), Eigen::Vector3d(3, 1, -1), Eigen::Vector3d(0.3, -0.5, 2)}) {
    const Eigen::VectorXd w = b.weights_at(x);
    Eigen::Vector3d d = Eigen::Vector3d::Zero();
    for (size_t j = 0; j < b.jaw_features.size(); ++j) {
      const int v = m.features[static_cast<size_t>(b.jaw_features[j])];
      d += w[static_cast<Eigen::Index>(j)] * (f.block(0, 3 * v, 1, 3).cast<double>().transpose() - m.mesh.V.row(v).transpose());
    }
    const Eigen::Vector3d truth = R * (x - hinge) + hinge + shift - x;
    EXPECT_LT((d - truth).norm(), 1e-5 * truth.norm()) << x.transpose();
  }
}

TEST(Jaw, InactiveWithoutFourJawPointsSpanningSpaceOrWithoutCatalogNames) {
  Mouth m = make_mouth();
  const Adjacency adj = vertex_adjacency(m.mesh);
  // LOE 1 knows none of these names (its mouth interior is Lower_teeth, Upper_teeth, Tongue).
  EXPECT_FALSE(bind_jaw(m.mesh, adj, m.labels, m.features, m.names, 1).active());
  std::vector<std::string> unnamed(m.names.size(), "x");
  EXPECT_FALSE(bind_jaw(m.mesh, adj, m.labels, m.features, unnamed, 3).active());
  // Every jaw feature point moved onto one plane.
  for (size_t k = 7; k < m.features.size(); ++k) m.mesh.V(m.features[k], 1) = -0.05;
  EXPECT_FALSE(bind_jaw(m.mesh, adj, m.labels, m.features, m.names, 3).active());
}

TEST(Jaw, CodecFollowsAJawTheTrainingNeverMoved) {
  const Mouth m = make_mouth();
  // Training: only the rest pose and a small lift of the gum strip; the mandible never moves.
  MatrixXfR train(2, 3 * m.mesh.num_vertices());
  for (int v = 0; v < m.mesh.num_vertices(); ++v) {
    train.block(0, 3 * v, 1, 3) = m.mesh.V.row(v).cast<float>();
    train.block(1, 3 * v, 1, 3) = m.mesh.V.row(v).cast<float>();
  }
  for (int v : m.gum) train(1, 3 * v + 1) += 0.05f;
  const MatrixXfR test = open_jaw(m, 20.0);
  const double diag = bounding_box(m.mesh.V).diagonal();
  auto decode_with = [&](bool jaw_prior) {
    CodecOptions o;
    o.remove_rigid = false;
    o.jaw_prior = jaw_prior;
    const FaceModel model = fit_face_model(m.mesh, train, m.features, m.labels, m.names, 3, o);
    Tracks t;
    t.names = m.names;
    t.positions.resize(1, 3 * static_cast<Eigen::Index>(m.features.size()));
    for (size_t k = 0; k < m.features.size(); ++k)
      t.positions.block(0, 3 * static_cast<Eigen::Index>(k), 1, 3) = test.block(0, 3 * m.features[k], 1, 3);
    t.frames = {0.0};
    return decode(model, t);
  };
  const MatrixXfR with = decode_with(true), without = decode_with(false);
  for (const auto* part : {&m.lower, &m.stray, &m.tongue}) EXPECT_LT(part_error(with, test, *part), 1e-4 * diag);
  EXPECT_LT(part_error(with, test, m.upper), 1e-6 * diag);
  EXPECT_LT(part_error(with, test, m.gum), 1e-6 * diag);
  // Where the training shows nothing, a lining vertex moves by the share of the RBF interpolant
  // its drivers carry: the lip's point, the jaw's and its neighbours'.
  {
    CodecOptions o;
    o.remove_rigid = false;
    const FaceModel model = fit_face_model(m.mesh, train, m.features, m.labels, m.names, 3, o);
    const JawBinding b = bind_jaw(m.mesh, vertex_adjacency(m.mesh), m.labels, m.features, m.names, 3);
    RbfInterpolator rbf;
    rbf.fit(m.mesh.V, m.features);
    const RegionBlock& blk = *std::find_if(model.blocks.begin(), model.blocks.end(), [&](const RegionBlock& x) {
      return x.region == static_cast<int>(m.names.size()) - 1;
    });
    int checked = 0;
    for (int v : m.lip) {
      if (!b.lining[static_cast<size_t>(v)]) continue;
      Eigen::Vector3d expect = m.mesh.V.row(v).transpose();
      for (int k : blk.drivers) {
        const int f = m.features[static_cast<size_t>(k)];
        expect +=
            rbf.operator_matrix()(v, k) * (test.block(0, 3 * f, 1, 3).cast<double>().transpose() - m.mesh.V.row(f).transpose());
      }
      EXPECT_LT((with.block(0, 3 * v, 1, 3).cast<double>().transpose() - expect).norm(), 1e-5 * diag) << v;
      ++checked;
    }
    EXPECT_GT(checked, 5);
  }
  // Without the bones a tooth only follows its own point: its far side misses the rotation, and
  // the stray lower tooth follows the upper molar's point, which stays.
  EXPECT_GT(part_error(without, test, m.lower), 50 * part_error(with, test, m.lower));
  EXPECT_GT(part_error(without, test, m.stray), 0.1 * diag);
}
