// Does a player reproduce our decode? Renders the same frame twice in one page and camera: (a) an
// animated file at one key of its animation, (c) our CPU decode of that key written as a static
// mesh, unlit with the same per-vertex colours, and compares the pictures; it also compares (a)
// with the rest pose to show how much the motion itself changes. three.js loads .glb files,
// X_ITE .x3d files (its lit renders keep rest-pose normals under displacers: docs/method.md).
//
//   node compare.mjs [--three A.glb,C.glb --time T] [--x3d A.x3d,C.x3d --fraction F] --out DIR [--size W,H]
//
// Prints "REPORT {json}" per player: facePixels, differing (channel difference > 8), meanDiff,
// maxDiff of (a) against (c), the same for (a) against the rest pose ("motion"), and console errors.
// Writes DIR/<player>_a.png, _c.png, _rest.png.
import path from "node:path";
import fs from "node:fs";
import { fileURLToPath } from "node:url";
import { run, open, pixels, compare, parseArgs, report, writePng } from "./browser.mjs";

const here = path.dirname(fileURLToPath(import.meta.url));
const a = parseArgs(process.argv, { three: [], time: 0, x3d: [], fraction: 0, out: "", size: ["640", "480"] });
const [W, H] = a.size.map(Number);
const threeDir = path.resolve(here, "../../viewer/node_modules/three");
const xiteDir = path.resolve(here, "../x3d_browser/node_modules/x_ite/dist");

const threePage = `<!DOCTYPE html><html><head><meta charset="utf-8">
<style>html,body{margin:0;background:#000}canvas{display:block}</style>
<script type="importmap">{"imports":{"three":"/three/build/three.module.js","three/addons/":"/three/examples/jsm/"}}</script>
<script type="module">
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { MeshoptDecoder } from "three/addons/libs/meshopt_decoder.module.js";
const renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
renderer.setPixelRatio(1);
renderer.setSize(${W}, ${H});
renderer.setClearColor(0x000000);
document.body.appendChild(renderer.domElement);
const loader = new GLTFLoader().setMeshoptDecoder(MeshoptDecoder);  // export-gltf --compress
let camera = null;
// Draws file at animation time t (null: as it is) and returns the canvas as a PNG data URL.
window.draw = async (file, t) => {
  const gltf = await loader.loadAsync(file);
  const scene = new THREE.Scene();
  scene.add(gltf.scene);
  gltf.scene.traverse((o) => {
    if (o.isMesh) o.material = new THREE.MeshBasicMaterial({ vertexColors: true, side: THREE.DoubleSide });
  });
  if (t !== null && gltf.animations.length) {
    const mixer = new THREE.AnimationMixer(gltf.scene);
    mixer.clipAction(gltf.animations[0]).play();
    mixer.setTime(t);
  }
  scene.updateMatrixWorld(true);
  if (!camera) {  // framed on the first file drawn (the rest pose), then kept
    const box = new THREE.Box3().setFromObject(gltf.scene, true), c = box.getCenter(new THREE.Vector3()), s = box.getSize(new THREE.Vector3());
    camera = new THREE.PerspectiveCamera(30, ${W} / ${H}, 0.01 * s.length(), 100 * s.length());
    camera.position.set(c.x, c.y, c.z + s.z / 2 + 0.6 * Math.max(s.y, s.x * ${H} / ${W}) / Math.tan(Math.PI / 12));
    camera.lookAt(c);
  }
  renderer.render(scene, camera);
  return renderer.domElement.toDataURL("image/png");
};
window.ready = true;
</script></head><body></body></html>`;

const xitePage = `<!DOCTYPE html><html><head><meta charset="utf-8"><script src="/x_ite/x_ite.min.js"></script>
<style>html,body{margin:0;padding:0;overflow:hidden;background:#000}x3d-canvas{display:block;width:${W}px;height:${H}px}</style></head>
<body><x3d-canvas id="c" splashScreen="false" contextMenu="false" notifications="false" timings="false"></x3d-canvas></body></html>`;

async function threeRun(browser, url) {
  const { page, errors } = await open(browser, W, H);
  await page.goto(`${url}/three.html`);
  await page.waitForFunction(() => window.ready === true);
  const shot = async (file, t) => Buffer.from((await page.evaluate(({ file, t }) => window.draw(file, t), { file, t })).split(",")[1], "base64");
  const rest = await shot(`/files/${path.basename(a.three[0])}`, 0);
  const anim = await shot(`/files/${path.basename(a.three[0])}`, a.time);
  const decoded = await shot(`/files/${path.basename(a.three[1])}`, null);
  return finish(page, errors, "three", rest, anim, decoded);
}

async function xiteRun(browser, url) {
  const { page, errors } = await open(browser, W, H);
  await page.goto(`${url}/xite.html`);
  const shot = async (file, f) => {
    await page.evaluate(async ({ file, f }) => {
      const browser = X3D.getBrowser(document.getElementById("c"));
      await browser.loadURL(new X3D.MFString(file));
      const scene = browser.currentScene;
      for (const n of scene.rootNodes) if (n && n.getNodeTypeName() === "TimeSensor") n.enabled = false;
      if (f !== null)
        for (const n of scene.rootNodes) if (n && n.getNodeTypeName() === "ScalarInterpolator") n.set_fraction = f;
      for (let k = 0; k < 6; ++k) await new Promise((r) => requestAnimationFrame(r));
    }, { file, f });
    return page.locator("#c").screenshot({ type: "png" });
  };
  const rest = await shot(`/files/${path.basename(a.x3d[0])}`, 0);
  const anim = await shot(`/files/${path.basename(a.x3d[0])}`, a.fraction);
  const decoded = await shot(`/files/${path.basename(a.x3d[1])}`, null);
  return finish(page, errors, "x_ite", rest, anim, decoded);
}

async function finish(page, errors, player, rest, anim, decoded) {
  writePng(path.join(a.out, `${player}_rest.png`), rest);
  writePng(path.join(a.out, `${player}_a.png`), anim);
  writePng(path.join(a.out, `${player}_c.png`), decoded);
  const [R, A, C] = [pixels(rest), pixels(anim), pixels(decoded)];
  return { player, errors, ...compare(A, C), motion: compare(R, A) };
}

fs.mkdirSync(a.out, { recursive: true });
const files = path.dirname(path.resolve(a.three[0] ?? a.x3d[0]));
run({ "/three/": threeDir, "/x_ite/": xiteDir, "/files/": files }, { "/three.html": threePage, "/xite.html": xitePage },
  async (browser, url) => {
    if (a.three.length === 2) report(await threeRun(browser, url));
    if (a.x3d.length === 2) report(await xiteRun(browser, url));
  });
