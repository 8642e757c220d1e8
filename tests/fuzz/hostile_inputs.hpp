#pragma once
// One small input for each class of defect that fuzzing the readers found (issue 15): crashes,
// out-of-memory from a tiny file, undefined behaviour, a buffer URI that reads other files, wrong
// values accepted, and raw bytes in messages. The seed generator writes them into the corpora (so
// every fuzz run replays them) and tests/test_hostile_input.cpp feeds each to its reader and to
// the CLI of a Release build.

#include "samples.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace hanimface::fuzz {

struct HostileInput {
  std::string target;  ///< fuzz target (and reader): obj, ply, pc2, weights_csv, tracks_csv, ...
  std::string name;    ///< file name in the corpus, its extension the format's
  std::string bytes;
  std::string expect;  ///< part of the error message, "" when the input is valid and must be read
};

namespace detail {

inline std::string u32(std::uint32_t v) { return std::string(reinterpret_cast<const char*>(&v), 4); }
inline std::string f32(float v) { return std::string(reinterpret_cast<const char*>(&v), 4); }

inline std::string x3d_scene(const std::string& scene) {
  return "<?xml version='1.0' encoding='UTF-8'?>\n<X3D profile='Immersive' version='4.0'>\n<Scene>\n" + scene +
         "</Scene>\n</X3D>\n";
}

inline std::string humanoid(const std::string& inside) {
  return "<HAnimHumanoid name='h' version='2.0'>\n" + inside + "</HAnimHumanoid>\n";
}

inline std::string segment(const std::string& name, const std::string& points) {
  return "<HAnimSegment name='" + name + "'><Shape><IndexedFaceSet coordIndex='0 1 2 -1 0 2 3 -1'><Coordinate point='" + points +
         "'/></IndexedFaceSet></Shape></HAnimSegment>\n";
}

inline std::string replace(std::string s, const std::string& from, const std::string& to) {
  const size_t at = s.find(from);
  if (at == std::string::npos) throw std::logic_error("hostile input: marker not found: " + from);
  return s.replace(at, from.size(), to);
}

inline std::string gltf_with(const std::string& key, nlohmann::json value) {
  std::string buffer;
  nlohmann::json doc = sample_gltf_json(buffer);
  doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64(buffer);
  doc[key] = std::move(value);
  return doc.dump();
}

/// The sample model's bytes after `edit` changed the model (model_bytes writes whatever it holds).
template <class F>
std::string model_with(F&& edit) {
  FaceModel m = sample_model();
  edit(m);
  return model_bytes(m);
}

}  // namespace detail

inline std::vector<HostileInput> hostile_inputs() {
  using namespace detail;
  std::vector<HostileInput> in;

  // ---- Crashes in a Release build: unbounded recursion, copies into empty matrices ------------
  in.push_back({"x3d", "use_of_own_ancestor.x3d",
                x3d_scene(humanoid("<HAnimJoint DEF='j' name='root'><Transform><HAnimJoint USE='j'/></Transform>"
                                   "<Group><Transform DEF='t'><Transform USE='t'/></Transform></Group></HAnimJoint>\n")),
                "a cycle"});
  in.push_back({"x3d", "scene_use_of_own_ancestor.x3d",
                x3d_scene("<Transform DEF='t'><Group><Transform USE='t'/></Group></Transform>\n" + humanoid("")), "a cycle"});
  {
    std::string deep;
    for (int i = 0; i < 9000; ++i) deep += "<Group>";
    for (int i = 0; i < 9000; ++i) deep += "</Group>";
    in.push_back({"x3d", "nested_9000_deep.x3d", x3d_scene(deep + humanoid("")), "nested deeper than"});
    in.push_back({"x3d", "nested_9000_deep_in_humanoid.x3d", x3d_scene(humanoid(deep)), "nested deeper than"});
  }
  {
    std::string uses = "<Group DEF='g0'><Shape/></Group>\n";
    for (int i = 1; i < 40; ++i)
      uses += "<Group DEF='g" + std::to_string(i) + "'><Group USE='g" + std::to_string(i - 1) + "'/><Group USE='g" +
              std::to_string(i - 1) + "'/></Group>\n";
    in.push_back({"x3d", "use_doubling_2_to_40.x3d", x3d_scene(humanoid(uses)), "node visits"});
  }
  {
    std::string extras(15000, '[');
    extras += std::string(15000, ']');
    in.push_back({"gltf", "extras_15000_deep.gltf", gltf_with("extras", nlohmann::json::parse("0")), "nested deeper"});
    in.back().bytes = replace(in.back().bytes, "\"extras\":0", "\"extras\":" + extras);
    std::string buffer;
    const std::string json = sample_gltf_json(buffer).dump();
    in.push_back({"glb", "extras_15000_deep.glb",
                  sample_glb(replace(json, "\"asset\":", "\"extras\":" + extras + ",\"asset\":"), buffer), "nested deeper"});
  }
  in.push_back({"hfm", "block_without_vertices.hfm", model_with([](FaceModel& m) {
                  m.blocks[0].vertices.clear();
                  m.blocks[0].num_boundary = 0;
                  m.blocks[0].A.resize(0, m.blocks[0].A.cols());
                }),
                "no vertices"});
  in.push_back({"hfm", "block_without_drivers.hfm", model_with([](FaceModel& m) {
                  m.blocks[0].drivers.clear();
                  m.blocks[0].A.resize(m.blocks[0].A.rows(), 0);
                }),
                "first driver"});

  // ---- Out of memory from a tiny file -------------------------------------------------------
  // 1824726041 points x 842443544 samples x 12 bytes is 2^64 + 32: it wrapped to 32 data bytes.
  in.push_back(
      {"pc2", "size_wraps_64_bits.pc2",
       std::string("POINTCACHE2\0", 12) + u32(1) + u32(1824726041u) + f32(0) + f32(1) + u32(842443544u) + std::string(32, '\0'),
       "truncated"});
  {
    const std::string x = sample_x3d_export();
    const std::string vc = "name='vertex_count' value='5'", pc = "name='polygon_count' value='2'";
    const std::string vc2 = "name=\"vertex_count\" value=\"5\"", pc2 = "name=\"polygon_count\" value=\"2\"";
    const bool single = x.find(vc) != std::string::npos;
    in.push_back({"x3d", "metadata_2e9_vertices.x3d",
                  replace(x, single ? vc : vc2,
                          single ? "name='vertex_count' value='2000000000'" : "name=\"vertex_count\" value=\"2000000000\""),
                  "but the geometry has"});
    in.push_back({"x3d", "metadata_2e9_polygons.x3d",
                  replace(x, single ? pc : pc2,
                          single ? "name='polygon_count' value='2000000000'" : "name=\"polygon_count\" value=\"2000000000\""),
                  "but the geometry has"});
  }
  {
    std::string buffer;
    nlohmann::json doc = sample_gltf_json(buffer);
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64(buffer);
    doc["accessors"][0].erase("bufferView");
    doc["accessors"][0]["count"] = 50000000;
    doc["accessors"][0].erase("min");
    doc["accessors"][0].erase("max");
    in.push_back({"gltf", "position_50M_without_buffer_view.gltf", doc.dump(), "no bufferView"});
  }

  // ---- Undefined behaviour ------------------------------------------------------------------
  // The weld's cells came from coordinates / tolerance: near 1e12 and 1e130 the float-to-integer
  // conversion overflowed. Coordinates past ±1e9 are now refused as every mesh reader refuses them;
  // a tiny face near that bound is valid and must be welded (coordinates / tolerance pass 2^32).
  in.push_back(
      {"x3d", "weld_far_from_origin_9e8.x3d",
       x3d_scene(humanoid(
           segment("Left_cheek", "9e8 9e8 9e8, 900000000.001 9e8 9e8, 900000000.001 900000000.001 9e8, 9e8 900000000.001 9e8") +
           segment("Right_cheek",
                   "900000000.001 9e8 9e8, 900000000.002 9e8 9e8, 900000000.002 900000000.001 9e8, 900000000.001 900000000.001 "
                   "9e8"))),
       ""});
  in.push_back({"x3d", "points_1e12_from_origin.x3d",
                x3d_scene(humanoid(segment(
                    "Left_cheek", "1e12 1e12 1e12, 1.000001e12 1e12 1e12, 1.000001e12 1.000001e12 1e12, 1e12 1.000001e12 1e12"))),
                "expected finite values within"});
  in.push_back({"x3d", "points_1e130.x3d",
                x3d_scene(humanoid(segment("Left_cheek", "0 0 0, 1 0 0, 1 1 0, 0 1 0") +
                                   segment("Right_cheek", "1 0 0, 1e130 0 0, 1e130 1 0, 1 1 0"))),
                "expected finite values within"});
  // A joint's scale of 1e61 turns a displacement of 0.5 into 5e60, past the float the deltas are
  // stored in (fuzz_x3d found it: infinities in an accepted expression).
  in.push_back({"x3d", "displacer_scaled_past_float.x3d",
                x3d_scene(humanoid(
                    "<HAnimJoint name='skullbase' scale='1 1 1e61'><HAnimSegment name='Nasal_tip'><Shape><IndexedFaceSet "
                    "coordIndex='0 1 2 -1 0 2 3 -1'><Coordinate DEF='C' point='0 0 0, 1 0 0, 1 1 0, 0 1 0'/></IndexedFaceSet>"
                    "</Shape><Coordinate USE='C' containerField='coord'/><HAnimDisplacer name='wrinkle' coordIndex='0' "
                    "displacements='0 0 0.5'/></HAnimSegment></HAnimJoint>")),
                "expected finite values within"});
  in.push_back({"hfm", "polygon_offset_int_max.hfm", model_with([](FaceModel& m) { m.mesh.poly_offsets.back() = 2147483647; }),
                "exceeds"});

  // ---- Security: buffer URIs confined to the glTF's folder ----------------------------------
  {
    std::string buffer;
    nlohmann::json doc = sample_gltf_json(buffer);
    for (const char* uri :
         {"../../../../../../../../etc/passwd", "/etc/passwd", "file:///etc/passwd", "%2e%2e/%2e%2e/etc/passwd"}) {
      doc["buffers"][0]["uri"] = uri;
      doc["buffers"][0]["byteLength"] = 48;
      std::string name = uri;
      for (char& c : name)
        if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
      in.push_back({"gltf", "buffer_uri_" + name + ".gltf", doc.dump(), "glTF's folder"});
    }
  }

  // ---- Wrong values accepted ----------------------------------------------------------------
  in.push_back({"weights_csv", "weight_1e39.csv", "frame,jawOpen\n0,0\n1,1e39\n", "float range"});
  in.push_back({"weights_csv", "timecode_nan.csv",
                "Timecode,BlendShapeCount,JawOpen\n00:00:00:00.000,1,0\n1e308:1e308:1e308:00.000,1,0\n", "not finite"});
  in.push_back({"weights_csv", "time_span_fps_0.csv", "time,jawOpen\n-1e308,0\n1e308,1\n", "frame rate"});
  in.push_back({"weights_csv", "header_only.csv", "frame,jawOpen\n", "no frames"});
  in.push_back({"tracks_csv", "track_1e39.csv", "frame,a_x,a_y,a_z\n0,0,0,1e39\n", "float range"});

  // ---- Messages: raw bytes, long excerpts, CR-only lines, library tags ----------------------
  in.push_back({"obj", "terminal_escape.obj", "v 0 0 0\nv 1 0 0\nv \x1b[2J\x1b[31mred\x07 0 0\nf 1 2 3\n", "\\x1b"});
  in.push_back({"obj", "nul_in_number.obj", std::string("v 1 2 3\nv 1 2 \0 0\n", 18), "\\x00"});
  in.push_back({"obj", "cr_only.obj", "v 0 0 0\rv 1 0 0\rv 0 1 0\rf 1 2 3\r", "CR-only"});
  in.push_back({"ply", "cr_only.ply",
                "ply\rformat ascii 1.0\relement vertex 3\rproperty float x\rproperty float y\rproperty float z\r"
                "element face 1\rproperty list uchar int vertex_indices\rend_header\r0 0 0\r1 0 0\r0 1 0\r3 0 1 2\r",
                "CR-only"});
  in.push_back({"tracks_csv", "cr_only.csv", "frame,a_x,a_y,a_z\r0,1,2,3\r1,1,2,3\r", "CR-only"});
  in.push_back({"weights_csv", "cr_only.csv", "frame,jawOpen,smile\r0,0,0\r1,1,0\r", "CR-only"});
  {
    std::string buffer;
    nlohmann::json doc = sample_gltf_json(buffer);
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + std::string(100000, '!');
    in.push_back({"gltf", "data_uri_100k_bad.gltf", doc.dump(), "bytes)"});
  }
  in.push_back({"glb", "json_error.glb", sample_glb("{\"asset\": {\"version\": \"2.0\"}, \x1b]0;title\x07 }"), "invalid JSON"});
  in.push_back({"labels_json", "syntax_error.json", "{\"labels\": [0, 1,\n \x1b[31m]}", "invalid JSON"});
  return in;
}

}  // namespace hanimface::fuzz
