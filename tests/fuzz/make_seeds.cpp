// Writes the seed corpus of every fuzz target: small valid files made by the library's writers
// (tests/fuzz/samples.hpp) and the inputs of every defect class found so far
// (tests/fuzz/hostile_inputs.hpp). Usage: hanimface_fuzz_seeds OUT_FOLDER (writes OUT/<target>/).
#include "hostile_inputs.hpp"
#include "samples.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/io/pc2.hpp"
#include "hanimface/io/ply.hpp"

#include <fmt/format.h>

#include <filesystem>
#include <fstream>
#include <iostream>

using namespace hanimface;
namespace fs = std::filesystem;

namespace {

void put(const fs::path& out, const std::string& target, const std::string& name, const std::string& bytes) {
  fs::create_directories(out / target);
  std::ofstream(out / target / name, std::ios::binary) << bytes;
}

void copy(const fs::path& out, const std::string& target, const std::string& name, const fs::path& file) {
  put(out, target, name, read_file_bytes(file));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: hanimface_fuzz_seeds OUT_FOLDER\n";
    return 2;
  }
  const fs::path out = argv[1];
  try {
    const fs::path tmp = out / ".written";
    fs::create_directories(tmp);
    const Mesh mesh = fuzz::sample_mesh();
    put(out, "obj", "sample.obj", obj_text(mesh, mesh.V));
    put(out, "obj", "negative_indices.obj",
        "# relative indices, w, vt without v, vn, s/l statements\nmtllib a.mtl\no a\ng b\nusemtl m\n"
        "v 0 0 0 1\nv 1 0 0\nv 1 1 0\nv +0 1 -0.0e0\nvt 0 0\nvt 1\nvn 0 0 1\ns 1\nf -4/-2/-1 -3/-1/-1 -2//-1 -1\nl 1 2\n");
    write_ply(tmp / "b.ply", mesh, PlyFormat::BinaryLittleEndian);
    write_ply(tmp / "a.ply", mesh, PlyFormat::Ascii);
    copy(out, "ply", "sample_binary.ply", tmp / "b.ply");
    copy(out, "ply", "sample_ascii.ply", tmp / "a.ply");
    put(out, "ply", "big_endian_list_and_extra_element.ply",
        std::string("ply\nformat binary_big_endian 1.0\ncomment c\nelement vertex 3\nproperty short x\nproperty uchar y\n"
                    "property double z\nproperty list uchar float extra\nelement face 1\nproperty list uint int vertex_indices\n"
                    "element edge 0\nproperty int a\nend_header\n") +
            std::string("\x00\x01\x02\x00\x00\x00\x00\x00\x00\x00\x00\x00", 12) +
            std::string("\x00\x02\x03\x3f\xf0\x00\x00\x00\x00\x00\x00\x00", 12) +
            std::string("\xff\xfe\x04\x00\x00\x00\x00\x00\x00\x00\x00\x01\x00\x00\x00\x00", 16) +
            std::string("\x00\x00\x00\x03\x00\x00\x00\x00\x00\x00\x00\x01\x00\x00\x00\x02", 16));
    write_pc2(tmp / "a.pc2", fuzz::sample_animation());
    copy(out, "pc2", "sample.pc2", tmp / "a.pc2");
    put(out, "shape_matches", "matches.csv",
        "target,source\n# a comment\n\njawOpen,jawOpen\nmouthSmile, mouthSmileLeft + mouthSmileRight\r\n");
    write_weights_csv(tmp / "w.csv", fuzz::sample_curves());
    copy(out, "weights_csv", "frame.csv", tmp / "w.csv");
    put(out, "weights_csv", "time.csv", "\xEF\xBB\xBFtime, \"jawOpen\" ,smile\r\n# comment\r\n0,0,1\r\n0.5,+1,0.25e0\r\n");
    put(out, "weights_csv", "arkit.csv",
        "Timecode,BlendShapeCount,EyeBlinkLeft,JawOpen,HeadYaw\n12:01:02:03.125,3,0.5,0.1,0.2\n12:01:02:04.250,3,0.6,0,0\n");
    // Rhubarb Lip Sync's two layouts as it writes them; fuzz_rhubarb reads every input as both.
    put(out, "rhubarb", "cues.json",
        "{\n  \"metadata\": {\n    \"soundFile\": \"/tmp/a.wav\",\n    \"duration\": 0.62\n  },\n  \"mouthCues\": [\n"
        "    { \"start\": 0.00, \"end\": 0.05, \"value\": \"X\" },\n    { \"start\": 0.05, \"end\": 0.27, \"value\": \"D\" },\n"
        "    { \"start\": 0.27, \"end\": 0.41, \"value\": \"B\" },\n    { \"start\": 0.41, \"end\": 0.62, \"value\": \"G\" }\n"
        "  ]\n}\n");
    put(out, "rhubarb", "cues.tsv", "0.00\tX\n0.05\tD\n0.27\tB\n0.41\tG\n0.49\tH\n0.55\tA\n0.58\tE\n0.60\tF\n0.62\tX\n");
    put(out, "rhubarb", "gap_crlf.tsv",
        "\xEF\xBB\xBF"
        "0.30\tC\r\n\r\n0.35\tX\r\n");
    const FaceModel model = fuzz::sample_model();
    write_tracks_csv(tmp / "t.csv", fuzz::sample_tracks(model));
    copy(out, "tracks_csv", "sample.csv", tmp / "t.csv");
    put(out, "tracks_csv", "no_pose.csv", "frame,a_x,a_y,a_z,b_x,b_y,b_z\n0,1,2,3,4,5,6\n1, 1.5 ,2,3,4,5,6\r\n");
    put(out, "landmarks_csv", "two.csv",
        "frame,width,height,face,lm0_x,lm0_y,lm0_z,lm1_x,lm1_y,lm1_z\n0,64,48,1,0.25,0.5,-0.01,0.75,0.5,0.02\n2,64,48,0,,,,,,"
        "\r\n");
    put(out, "landmark_map", "two.json",
        R"({"format":"hanimface-landmark-map","version":1,"mesh_hash":"0","num_vertices":3,"diagonal":1.5,"image":[64,64],)"
        R"("camera":{"right":[1,0,0],"up":[0,1,0],"toward":[0,0,1],"scale":20,"u_centre":0,"v_centre":0,"x_centre":32,"y_centre":32},)"
        R"("depth":{"offset":0,"scale":1},"landmarks":[{"triangle":0,"barycentric":[1,0,0],"surface":[0,0,0],"rest":[0,0,0.1],)"
        R"("residual":0.1,"hit":true},{"triangle":0,"barycentric":[0,1,0],"surface":[1,0,0],"rest":[1,0,0],"residual":0,"hit":false}],)"
        R"("rigid":[0,1],"features":[{"name":"a","vertex":2,"landmarks":[0,1],"weights":[0.5,0.5],"distance":0.2}]})");
    // Two feature points, the first observed: a 3x3 observed map and a 3x3 map of the missing one.
    put(out, "calibration", "two.json",
        R"({"format":"hanimface-tracker-calibration","version":1,"mesh_hash":"00ff","num_vertices":4,"frames":2,)"
        R"("rigid":[0,2],"features":[{"name":"a","vertex":1},{"name":"b","vertex":3}],"observed":["a"],"reach":[0.5,0.25],)"
        R"("trained":true,"observed_map":[[2,0,0],[0,2,0],[0,0,2]],"missing_map":[[1,0,0],[0,1,0.5],[0,0,1]]})");
    write_points_json(tmp / "p.json", fuzz::sample_points());
    copy(out, "points_json", "sample.json", tmp / "p.json");
    put(out, "labels_json", "sample.json", fuzz::sample_labels_json());
    put(out, "values_text", "sample.txt", fuzz::sample_values_text());
    put(out, "gltf", "sample.gltf", fuzz::sample_gltf());
    put(out, "glb", "sample.glb", fuzz::sample_glb());
    {
      std::string buffer;
      const std::string json_text = fuzz::sample_avatar_gltf_json(buffer).dump();
      put(out, "glb", "avatar.glb", fuzz::sample_glb(json_text, buffer));
    }
    put(out, "x3d", "export.x3d", fuzz::sample_x3d_export());
    put(out, "x3d", "segments.x3d", fuzz::sample_x3d_segments());
    for (bool isotropic : {true, false}) {
      const std::string bytes = model_bytes(fuzz::sample_model(isotropic));
      const std::string name = isotropic ? "isotropic" : "matrices";
      put(out, "hfm", name + ".hfm", bytes);
      // The payload lies between the 20-byte header and the 8-byte checksum.
      put(out, "hfm_payload", name + ".payload", bytes.substr(20, bytes.size() - 28));
    }
    for (const fuzz::HostileInput& h : fuzz::hostile_inputs()) {
      put(out, h.target, "hostile_" + h.name, h.bytes);
      if (h.target == "hfm" && h.bytes.size() >= 28)
        put(out, "hfm_payload", "hostile_" + h.name, h.bytes.substr(20, h.bytes.size() - 28));
    }
    fs::remove_all(tmp);
  } catch (const std::exception& e) {
    std::cerr << "hanimface_fuzz_seeds: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
