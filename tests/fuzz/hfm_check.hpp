#pragma once
// What both .hfm targets check on an accepted model: it writes back to the same bytes (a file of an
// earlier version: to a current file that reads back to itself), and the decoder (its chunked
// layout included) runs on it: zero feature motion moves no vertex.
#include "fuzz_support.hpp"

#include "hanimface/expression/model_io.hpp"

#include <cstring>

namespace hanimface::fuzz {

inline void check_hfm(std::string_view file_bytes) {
  run(
      [&] {
        const FaceModel m = parse_model(file_bytes, "in.hfm");
        check_mesh(m.mesh);
        const std::string again = model_bytes(m);
        std::uint32_t version = 0;
        std::memcpy(&version, file_bytes.data() + 8, 4);  // parse_model accepted: the header is there
        if (version == kModelFileVersion) FUZZ_CHECK(again == file_bytes);
        else FUZZ_CHECK(model_bytes(parse_model(again, "again.hfm")) == again);
        FUZZ_CHECK(m.region_names.size() == m.feature_vertices.size());
        const MatrixXfR dr = MatrixXfR::Zero(2, 3 * static_cast<Eigen::Index>(m.num_features()));
        MatrixXfR out;
        DecodeOptions serial;
        serial.parallel = false;
        decode_displacements(m, dr, out, serial);
        FUZZ_CHECK(out.rows() == 2 && out.cols() == 3 * static_cast<Eigen::Index>(m.num_vertices()));
        FUZZ_CHECK(out.isZero(0.0f));
        const auto D = decoder_operator(m);
        FUZZ_CHECK(D.rows() == 3 * m.num_vertices() && D.cols() == 3 * m.num_features());
      },
      "in.hfm");
}

}  // namespace hanimface::fuzz
