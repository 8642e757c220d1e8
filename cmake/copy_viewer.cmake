# Copies what `hanimface view` writes into its folder beside the executable: our page and script
# from viewer/, and the three.js files they import from viewer/node_modules (installed by
# `npm ci` in viewer/, pinned by its package-lock.json; scripts/install-deps.sh runs it). Without
# node_modules only our files are copied, and `view` says what is missing.
# Usage: cmake -DSRC=viewer -DDST=build/viewer -P copy_viewer.cmake
set(ours index.html viewer.js)
# source under node_modules/three -> destination under lib/
set(three
  "build/three.module.js|three.module.js"
  "build/three.core.js|three.core.js"
  "examples/jsm/controls/OrbitControls.js|addons/controls/OrbitControls.js"
  "examples/jsm/loaders/GLTFLoader.js|addons/loaders/GLTFLoader.js"
  "examples/jsm/utils/BufferGeometryUtils.js|addons/utils/BufferGeometryUtils.js"
  "examples/jsm/utils/SkeletonUtils.js|addons/utils/SkeletonUtils.js"
  "examples/jsm/renderers/CSS2DRenderer.js|addons/renderers/CSS2DRenderer.js"
  "LICENSE|three-LICENSE.txt")
foreach(f ${ours})
  file(MAKE_DIRECTORY ${DST})
  file(COPY_FILE ${SRC}/${f} ${DST}/${f} ONLY_IF_DIFFERENT)
endforeach()
if(EXISTS ${SRC}/node_modules/three/package.json)
  foreach(pair ${three})
    string(REPLACE "|" ";" parts "${pair}")
    list(GET parts 0 from)
    list(GET parts 1 to)
    get_filename_component(dir ${DST}/lib/${to} DIRECTORY)
    file(MAKE_DIRECTORY ${dir})
    file(COPY_FILE ${SRC}/node_modules/three/${from} ${DST}/lib/${to} ONLY_IF_DIFFERENT)
  endforeach()
endif()
