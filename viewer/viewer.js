// The page `hanimface view` writes: the glTF exports of view.json in three.js, with regions, an LOE
// switch, feature points, the animation and, for an encoded model, the decode beside the original
// with its per-vertex error as a heatmap (docs/viewer.md). Everything it loads is in its folder.
import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { CSS2DRenderer, CSS2DObject } from "three/addons/renderers/CSS2DRenderer.js";

const $ = (id) => document.getElementById(id);
const status = (text) => { $("status").textContent = text; };

const config = await (await fetch("view.json")).json();
document.title = config.title;
$("title").textContent = config.title;

// ---- renderer, camera, lights -----------------------------------------------------------------
const container = $("view");
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
renderer.setSize(container.clientWidth, container.clientHeight);
renderer.setClearColor(0x22262e);
container.appendChild(renderer.domElement);
const labels = new CSS2DRenderer();
labels.setSize(container.clientWidth, container.clientHeight);
Object.assign(labels.domElement.style, { position: "absolute", inset: "0", pointerEvents: "none" });
container.appendChild(labels.domElement);
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(30, container.clientWidth / container.clientHeight, 0.01, 1e6);
scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 1.4));
const key = new THREE.DirectionalLight(0xffffff, 1.6);
camera.add(key);
key.position.set(0.3, 0.6, 1);
scene.add(camera);
const controls = new OrbitControls(camera, renderer.domElement);
// Drawn only when something changed: a still page costs nothing (and answers scripts at once).
let dirty = true;
const redraw = () => { dirty = true; };
controls.addEventListener("change", redraw);

// ---- the models ------------------------------------------------------------------------------
const srgb = (rgb) => new THREE.Color().setRGB(rgb[0] / 255, rgb[1] / 255, rgb[2] / 255, THREE.SRGBColorSpace);
const loader = new GLTFLoader();
// The rest pose is the base plus the default weights' sum: an export whose weights were mapped into
// [0, 1] holds offsets in its base (docs/gltf.md). Read before the mixer first sets the weights.
function restPositions(mesh) {
  const base = mesh.geometry.attributes.position;
  const weights = mesh.morphTargetInfluences ?? [];
  if (!weights.some((w) => w !== 0)) return base;
  const p = new Float32Array(3 * base.count);
  for (let i = 0; i < base.count; ++i) p.set([base.getX(i), base.getY(i), base.getZ(i)], 3 * i);
  weights.forEach((w, k) => {
    const d = mesh.geometry.morphAttributes.position[k];
    if (w === 0 || !d) return;
    for (let i = 0; i < d.count; ++i) {
      p[3 * i] += w * d.getX(i);
      p[3 * i + 1] += w * d.getY(i);
      p[3 * i + 2] += w * d.getZ(i);
    }
  });
  return new THREE.BufferAttribute(p, 3);
}
const models = [];
for (const m of config.models) {
  const gltf = await loader.loadAsync(m.file);
  const root = gltf.scene;
  const meshes = [];
  root.traverse((o) => { if (o.isMesh) meshes.push(o); });
  const info = meshes[0].userData.hanimface ?? null;
  // One primitive: the node is the mesh; several: a group of them (the points are its children).
  const faceNode = meshes.length > 1 ? meshes[0].parent : meshes[0];
  const points = [];
  faceNode.traverse((o) => { if (o.userData.feature_point) points.push(o); });
  for (const mesh of meshes) {
    const g = mesh.geometry;
    // Our own materials: skin, vertex colours (regions, heatmap), both lit.
    mesh.userData.skin = new THREE.MeshStandardMaterial({ color: 0xcc9e85, roughness: 0.7, metalness: 0, side: THREE.DoubleSide });
    mesh.userData.painted = new THREE.MeshStandardMaterial({ vertexColors: true, roughness: 0.8, metalness: 0, side: THREE.DoubleSide });
    mesh.material = mesh.userData.skin;
    g.setAttribute("color", new THREE.BufferAttribute(new Float32Array(3 * g.attributes.position.count), 3));
    // Picking on the rest pose: raycasting a morphed mesh sums every target per tested vertex.
    const pick = new THREE.Mesh(new THREE.BufferGeometry(), new THREE.MeshBasicMaterial({ side: THREE.DoubleSide }));
    pick.geometry.setAttribute("position", restPositions(mesh));
    pick.geometry.setIndex(g.index);
    pick.visible = false;
    pick.userData.target = mesh;
    mesh.add(pick);
    mesh.userData.pick = pick;
  }
  const mixer = new THREE.AnimationMixer(root);
  const clip = gltf.animations[0] ?? null;
  if (clip) mixer.clipAction(clip).play();
  scene.add(root);
  models.push({ ...m, root, meshes, info, faceNode, points, mixer, clip });
}

// The box of what a model shows over its animation: its vertices with the morph weights and node
// pose of sampled times. three.js's own box of a morphed geometry adds every target at full
// weight, which for a decoder's columns (small weights, large deltas) is many times the face.
function shownBox(m) {
  const box = new THREE.Box3(), v = new THREE.Vector3(), base = new THREE.Vector3();
  const times = m.clip ? Array.from({ length: 13 }, (_, i) => (m.clip.duration * i) / 12) : [0];
  for (const t of times) {
    if (m.clip) m.mixer.setTime(t);
    m.root.updateMatrixWorld(true);
    for (const mesh of m.meshes) {
      const g = mesh.geometry, pos = g.attributes.position, morphs = g.morphAttributes.position ?? [];
      const active = (mesh.morphTargetInfluences ?? []).map((w, k) => [w, morphs[k]]).filter(([w, a]) => w !== 0 && a);
      const relative = g.morphTargetsRelative;
      for (let i = 0; i < pos.count; ++i) {
        v.fromBufferAttribute(pos, i);
        base.copy(v);
        for (const [w, a] of active) {
          v.x += w * (a.getX(i) - (relative ? 0 : base.x));
          v.y += w * (a.getY(i) - (relative ? 0 : base.y));
          v.z += w * (a.getZ(i) - (relative ? 0 : base.z));
        }
        box.expandByPoint(v.applyMatrix4(mesh.matrixWorld));
      }
    }
  }
  if (m.clip) m.mixer.setTime(0);
  m.root.updateMatrixWorld(true);
  return box;
}

// Side by side, original on the left, framed from the front (+Z) on what the faces show; the
// models' labels sit above their own face, and the faces are spaced so that the labels cannot meet.
const boxes = models.map(shownBox);
const box = boxes[0];
const size = box.getSize(new THREE.Vector3());
models.forEach((m, i) => {
  m.root.position.x = (i - (models.length - 1) / 2) * size.x * 1.3;
  if (m.label) {
    const div = document.createElement("div");
    div.className = "label model";
    div.textContent = m.label;
    const tag = new CSS2DObject(div);
    const b = boxes[i], c = b.getCenter(new THREE.Vector3());
    tag.position.set(c.x, b.max.y + 0.04 * size.y, c.z);
    m.root.add(tag);
  }
});
const all = new THREE.Box3();
models.forEach((m, i) => all.union(boxes[i].clone().translate(m.root.position)));
const centre = all.getCenter(new THREE.Vector3()), extent = all.getSize(new THREE.Vector3());
const fit = Math.max(extent.y, extent.x / camera.aspect) * 0.62 / Math.tan(THREE.MathUtils.degToRad(camera.fov / 2));
camera.position.set(centre.x, centre.y, centre.z + extent.z / 2 + fit);
controls.target.copy(centre);
controls.update();

// ---- regions and levels ----------------------------------------------------------------------
const info = models[0].info;
const levels = info?.levels ?? [];
let level = levels.length - 1;
let mode = "skin";
const regionOf = (mesh, vertex) => mesh.geometry.attributes._region?.getX(vertex) ?? 65535;

function paintRegions() {
  const L = levels[level];
  const colors = L.colors.map(srgb), none = new THREE.Color(0.45, 0.45, 0.45);
  for (const m of models)
    for (const mesh of m.meshes) {
      const c = mesh.geometry.attributes.color;
      for (let v = 0; v < c.count; ++v) {
        const r = regionOf(mesh, v);
        const col = r === info.no_region ? none : colors[L.of_region[r]];
        c.setXYZ(v, col.r, col.g, col.b);
      }
      c.needsUpdate = true;
    }
}

// ---- the error heatmap -----------------------------------------------------------------------
let error = null;
if (config.error) {
  error = new Float32Array(await (await fetch(config.error.file)).arrayBuffer());
  const cb = $("cb").getContext("2d"), img = cb.createImageData(1, 256);
  for (let i = 0; i < 256; ++i) {
    const c = config.colormap[255 - i];
    img.data.set([c[0], c[1], c[2], 255], 4 * i);
  }
  cb.putImageData(img, 0, 0);
  const u = config.error.units ? " " + config.error.units : "";
  $("cb-max").textContent = config.error.max.toPrecision(3) + u;
  $("cb-min").textContent = "0" + u;
}
function paintError(key) {
  const m = models[config.error.model], mesh = m.meshes[0], c = mesh.geometry.attributes.color;
  const n = config.error.vertices, max = config.error.max > 0 ? config.error.max : 1;
  const cmap = config.colormap.map(srgb);
  for (let v = 0; v < n; ++v) {
    const col = cmap[Math.min(255, Math.round(255 * error[key * n + v] / max))];
    c.setXYZ(v, col.r, col.g, col.b);
  }
  c.needsUpdate = true;
  for (const mm of models) if (mm !== m) for (const other of mm.meshes) other.material = other.userData.skin;
}

function setMode(next) {
  if (next === "regions" && !levels.length) return;
  if (next === "error" && !error) return;
  mode = next;
  redraw();
  for (const b of document.querySelectorAll("#modes button")) b.classList.toggle("on", b.dataset.mode === mode);
  for (const m of models) for (const mesh of m.meshes) mesh.material = mode === "skin" ? mesh.userData.skin : mesh.userData.painted;
  $("colorbar").style.display = mode === "error" ? "block" : "none";
  if (mode === "regions") paintRegions();
  if (mode === "error") paintError(currentKey());
}

function setLevel(k) {
  level = k;
  for (const [i, b] of [...document.querySelectorAll("#loes button")].entries()) b.classList.toggle("on", i === level);
  setMode("regions");
}

$("mode-regions").disabled = !levels.length;
$("mode-error").disabled = !error;
for (const b of document.querySelectorAll("#modes button")) b.onclick = () => setMode(b.dataset.mode);
levels.forEach((L, i) => {
  const b = document.createElement("button");
  b.id = `loe-${L.loe || i + 1}`;
  b.textContent = L.loe ? `LOE ${L.loe} (${L.regions.length})` : `${L.regions.length} regions`;
  b.onclick = () => setLevel(i);
  $("loes").appendChild(b);
});
if (!levels.length) $("loes").style.display = "none";

// ---- feature points -------------------------------------------------------------------------
let showPoints = false, showNames = false;
const markers = [];
const dotSize = Math.max(size.x, size.y) * 0.006;
for (const m of models) {
  const single = m.meshes.length === 1;
  for (const p of m.points) {
    p.visible = false;
    const dot = new THREE.Mesh(new THREE.SphereGeometry(dotSize, 10, 6), new THREE.MeshBasicMaterial({ color: 0xffe14d }));
    const div = document.createElement("div");
    div.className = "label";
    div.textContent = p.name;
    const tag = new CSS2DObject(div);
    tag.center.set(-0.08, 0.5);
    dot.add(tag);
    dot.position.copy(p.position);
    dot.visible = false;
    m.faceNode.add(dot);
    markers.push({ dot, tag, mesh: single ? m.meshes[0] : null, vertex: p.userData.vertex, name: p.name, model: m });
  }
}
const _v = new THREE.Vector3();
function updatePoints() {
  redraw();
  for (const k of markers) {
    k.dot.visible = showPoints;
    k.tag.visible = showPoints && showNames;
    // Follow the vertex through the morph targets (one mesh: the points' vertices are its own).
    if (k.mesh && showPoints) k.dot.position.copy(k.mesh.getVertexPosition(k.vertex, _v));
  }
}
// Names of points on the far side would be drawn through the head: show those facing the camera
// (by the rest-pose normal of their vertex).
const _n = new THREE.Vector3(), _w = new THREE.Vector3(), _m = new THREE.Matrix3();
function hideBackFacingNames() {
  for (const k of markers) {
    const normals = k.mesh?.geometry.attributes.normal;
    if (!normals || !k.tag.visible) continue;
    _n.fromBufferAttribute(normals, k.vertex).applyMatrix3(_m.getNormalMatrix(k.mesh.matrixWorld));
    k.dot.getWorldPosition(_w);
    k.tag.visible = _n.dot(camera.position.clone().sub(_w)) > 0;
  }
}
$("points").onclick = () => { showPoints = !showPoints; $("points").classList.toggle("on", showPoints); updatePoints(); };
$("names").onclick = () => {
  showNames = !showNames;
  if (showNames) showPoints = true;
  $("names").classList.toggle("on", showNames);
  $("points").classList.toggle("on", showPoints);
  updatePoints();
};
if (!markers.length) for (const id of ["points", "names"]) $(id).disabled = true;

// ---- animation -------------------------------------------------------------------------------
const times = models[0].clip ? models[0].clip.tracks[0].times : new Float32Array([0]);
let playing = false, time = 0;
$("frame").max = String(times.length - 1);
function currentKey() {
  let k = 0;
  while (k + 1 < times.length && times[k + 1] <= time + 1e-6) ++k;
  return k;
}
function setTime(t) {
  time = t;
  redraw();
  for (const m of models) m.mixer.setTime(t);
  const k = currentKey();
  $("frame").value = String(k);
  $("frame-text").textContent = `frame ${k} / ${times.length - 1}, ${t.toFixed(2)} s`;
  if (mode === "error") paintError(k);
  updatePoints();
}
$("frame").oninput = () => { playing = false; $("play").textContent = "play"; setTime(times[Number($("frame").value)]); };
$("play").onclick = () => {
  playing = !playing;
  $("play").textContent = playing ? "pause" : "play";
  timer.reset();
};
if (!models[0].clip) $("anim").style.display = "none";

// ---- the region under the pointer ------------------------------------------------------------
const raycaster = new THREE.Raycaster(), pointer = new THREE.Vector2();
renderer.domElement.addEventListener("pointermove", (e) => {
  const r = renderer.domElement.getBoundingClientRect();
  pointer.set(((e.clientX - r.left) / r.width) * 2 - 1, -((e.clientY - r.top) / r.height) * 2 + 1);
  raycaster.setFromCamera(pointer, camera);
  const picks = models.flatMap((m) => m.meshes.map((mesh) => mesh.userData.pick));
  picks.forEach((p) => { p.visible = true; });
  const hit = raycaster.intersectObjects(picks, false)[0];
  picks.forEach((p) => { p.visible = false; });
  if (!hit || !levels.length) { $("under").textContent = hit ? "no regions in this file" : "move the pointer over the face"; return; }
  const mesh = hit.object.userData.target;
  const corners = [hit.face.a, hit.face.b, hit.face.c];
  // The corner nearest to the hit point names the region.
  let best = corners[0], bestD = Infinity;
  for (const v of corners) {
    const d = hit.object.localToWorld(_v.fromBufferAttribute(hit.object.geometry.attributes.position, v)).distanceTo(hit.point);
    if (d < bestD) { bestD = d; best = v; }
  }
  const r0 = regionOf(mesh, best);
  if (r0 === info.no_region) { $("under").textContent = "no region"; return; }
  const L = levels[level], name = L.regions[L.of_region[r0]];
  const c = L.colors[L.of_region[r0]];
  $("under").innerHTML = `<span class="swatch" style="background: rgb(${c.join(",")})"></span><b></b><br>` +
    (L.loe ? `LOE ${L.loe}` : "") + (levels.length > 1 && level !== levels.length - 1 ? `, in ${info.regions[r0]}` : "");
  $("under").querySelector("b").textContent = name;
});

// ---- the loop --------------------------------------------------------------------------------
window.addEventListener("resize", () => {
  camera.aspect = container.clientWidth / container.clientHeight;
  camera.updateProjectionMatrix();
  renderer.setSize(container.clientWidth, container.clientHeight);
  labels.setSize(container.clientWidth, container.clientHeight);
  redraw();
});
const timer = new THREE.Timer();
renderer.setAnimationLoop(() => {
  timer.update();
  // A slow machine plays slower rather than jumping: at most a tenth of a second per drawn frame.
  const dt = Math.min(timer.getDelta(), 0.1);
  if (playing && models[0].clip) {
    const d = models[0].clip.duration;
    setTime(d > 0 ? (time + dt) % d : 0);
  }
  if (!dirty) return;
  dirty = false;
  if (showNames) hideBackFacingNames();
  renderer.render(scene, camera);
  labels.render(scene, camera);
});
setTime(0);
if (levels.length) setLevel(levels.length - 1);

// For scripts and tests: the state, and where a feature point is on the screen.
window.hanimfaceView = {
  ready: true,
  levels: levels.map((L) => L.loe),
  keys: times.length,
  setTime,
  setMode,
  screenOf(name, model = 0) {
    const k = markers.find((m) => m.name === name && m.model === models[model]);
    if (!k) return null;
    const p = (k.mesh ? k.mesh.getVertexPosition(k.vertex, new THREE.Vector3()) : k.dot.position.clone());
    k.model.faceNode.localToWorld(p);
    p.project(camera);
    const r = renderer.domElement.getBoundingClientRect();
    return [r.left + (p.x + 1) / 2 * r.width, r.top + (1 - p.y) / 2 * r.height];
  },
};
status(`${models.length === 2 ? "original and decoded" : "face"}: ` +
  `${models[0].meshes.reduce((n, m) => n + m.geometry.attributes.position.count, 0)} vertices, ` +
  `${models[0].meshes[0].geometry.morphAttributes.position?.length ?? 0} morph targets, ${times.length} keys`);
