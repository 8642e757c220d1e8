// Loads an exported H-Anim X3D face in X_ITE inside headless Debian chromium and compares the
// pictures at two times of its animation.
//
//   node check.mjs --file face.x3d --out DIR --fractions 0 0.5 [--box x0 y0 x1 y1] [--size 640 480]
//
// The animation is stopped (TimeSensor enabled = false) and every ScalarInterpolator is sent the
// same set_fraction, so the pictures do not depend on how fast the machine is; before that the
// script checks that the running clock changes a displacer weight within 20 s (the ROUTE chain
// works).
// Writes DIR/frame_a.png, DIR/frame_b.png and DIR/diff.png, and prints one line
// "REPORT {json}" with the console errors, the face pixels and the changed pixels inside and
// outside the box (where the face may move) and between two drawings of the same time.
import { chromium } from "playwright-core";
import http from "node:http";
import fs from "node:fs";
import path from "node:path";
import { fileURLToPath } from "node:url";

const here = path.dirname(fileURLToPath(import.meta.url));

function parseArgs(argv) {
  const a = { fractions: [0, 0.5], box: null, size: [640, 480] };
  for (let i = 2; i < argv.length; ++i) {
    const k = argv[i];
    if (k === "--file") a.file = path.resolve(argv[++i]);
    else if (k === "--out") a.out = path.resolve(argv[++i]);
    else if (k === "--fractions") a.fractions = [Number(argv[++i]), Number(argv[++i])];
    else if (k === "--box") a.box = [0, 0, 0, 0].map(() => Number(argv[++i]));
    else if (k === "--size") a.size = [Number(argv[++i]), Number(argv[++i])];
    else throw new Error(`unknown argument ${k}`);
  }
  if (!a.file || !a.out) throw new Error("usage: node check.mjs --file F.x3d --out DIR [--fractions a b] [--box x0 y0 x1 y1]");
  return a;
}

// X_ITE refuses its stylesheet and modules when the types are wrong (docs/method.md).
const TYPES = {
  ".html": "text/html", ".js": "text/javascript", ".mjs": "text/javascript", ".css": "text/css",
  ".x3d": "model/x3d+xml", ".json": "application/json", ".wasm": "application/wasm", ".png": "image/png",
  ".jpg": "image/jpeg", ".svg": "image/svg+xml", ".woff2": "font/woff2", ".woff": "font/woff", ".ttf": "font/ttf",
};

function serve(roots, page) {
  const server = http.createServer((req, res) => {
    const url = decodeURIComponent(new URL(req.url, "http://localhost").pathname);
    if (url === "/favicon.ico") {
      res.writeHead(204);
      res.end();
      return;
    }
    if (url === "/" || url === "/index.html") {
      res.writeHead(200, { "Content-Type": "text/html" });
      res.end(page);
      return;
    }
    for (const [prefix, dir] of Object.entries(roots)) {
      if (!url.startsWith(prefix)) continue;
      const file = path.join(dir, url.slice(prefix.length));
      if (!file.startsWith(dir) || !fs.existsSync(file) || !fs.statSync(file).isFile()) break;
      res.writeHead(200, { "Content-Type": TYPES[path.extname(file).toLowerCase()] ?? "application/octet-stream" });
      fs.createReadStream(file).pipe(res);
      return;
    }
    res.writeHead(404, { "Content-Type": "text/plain" });
    res.end("not found");
  });
  return new Promise((resolve) => server.listen(0, "127.0.0.1", () => resolve(server)));
}

async function main() {
  const a = parseArgs(process.argv);
  const [W, H] = a.size;
  fs.mkdirSync(a.out, { recursive: true });
  const text = fs.readFileSync(a.file, "utf8");
  const interpolators = [...text.matchAll(/<ScalarInterpolator DEF="([^"]+)"/g)].map((m) => m[1]);
  const clocks = [...text.matchAll(/<TimeSensor DEF="([^"]+)"/g)].map((m) => m[1]);
  // The displacers whose weights the animation drives (ROUTE targets).
  const displacers = [...new Set([...text.matchAll(/toNode="([^"]+)" toField="(?:set_)?weight"/g)].map((m) => m[1]))];
  const page_html = `<!DOCTYPE html><html><head><meta charset="utf-8">
<script src="/x_ite/x_ite.min.js"></script>
<style>html,body{margin:0;padding:0;overflow:hidden;background:#000}
x3d-canvas{display:block;width:${W}px;height:${H}px}</style></head>
<body><x3d-canvas id="c" splashScreen="false" contextMenu="false" notifications="false" timings="false"></x3d-canvas></body></html>`;
  const server = await serve({ "/x_ite/": path.join(here, "node_modules", "x_ite", "dist"), "/scene/": path.dirname(a.file) }, page_html);
  const port = server.address().port;
  const browser = await chromium.launch({
    executablePath: "/usr/bin/chromium",
    headless: true,
    args: ["--headless=new", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--no-first-run",
      "--disable-background-networking", "--disable-component-update", "--disable-sync"],
  });
  const errors = [];
  let report;
  try {
    const context = await browser.newContext({ viewport: { width: W, height: H }, deviceScaleFactor: 1 });
    const page = await context.newPage();
    page.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
    page.on("pageerror", (e) => errors.push(String(e)));
    page.on("requestfailed", (r) => errors.push(`request failed: ${r.url()}`));
    page.on("response", (r) => { if (r.status() >= 400) errors.push(`HTTP ${r.status()}: ${r.url()}`); });
    await page.goto(`http://127.0.0.1:${port}/index.html`);
    const sceneUrl = `http://127.0.0.1:${port}/scene/${encodeURIComponent(path.basename(a.file))}`;
    const clockMoves = await page.evaluate(async ({ sceneUrl, displacers }) => {
      const canvas = document.getElementById("c");
      const browser = X3D.getBrowser(canvas);
      await browser.loadURL(new X3D.MFString(sceneUrl));
      if (!displacers.length) return null;
      const nodes = displacers.map((d) => browser.currentScene.getNamedNode(d));
      const w0 = nodes.map((n) => n.weight);
      // Poll frame by frame: on a loaded machine the first clock ticks can come seconds late,
      // and a fixed wait made this check fail in CI while the ROUTE chain was fine.
      const deadline = performance.now() + 20000;
      while (performance.now() < deadline) {
        await new Promise((r) => requestAnimationFrame(r));
        if (nodes.some((n, i) => n.weight !== w0[i])) return true;
      }
      return false;
    }, { sceneUrl, displacers });
    const show = async (f) => {
      await page.evaluate(async ({ f, clocks, interpolators }) => {
        const browser = X3D.getBrowser(document.getElementById("c"));
        const scene = browser.currentScene;
        for (const c of clocks) scene.getNamedNode(c).enabled = false;
        for (const i of interpolators) scene.getNamedNode(i).set_fraction = f;
        for (let k = 0; k < 6; ++k) await new Promise((r) => requestAnimationFrame(r));
      }, { f, clocks, interpolators });
      return page.locator("#c").screenshot({ type: "png" });
    };
    const pngA = await show(a.fractions[0]);
    const pngB = await show(a.fractions[1]);
    const pngA2 = await show(a.fractions[0]);
    fs.writeFileSync(path.join(a.out, "frame_a.png"), pngA);
    fs.writeFileSync(path.join(a.out, "frame_b.png"), pngB);
    // Decode and compare in the page (the browser has the PNG decoder).
    const cmp = await page.evaluate(async ({ a64, b64, a264, box, W, H }) => {
      const load = (b64) => new Promise((resolve) => {
        const img = new Image();
        img.onload = () => {
          const c = document.createElement("canvas");
          c.width = W; c.height = H;
          const g = c.getContext("2d");
          g.drawImage(img, 0, 0);
          resolve(g.getImageData(0, 0, W, H).data);
        };
        img.src = "data:image/png;base64," + b64;
      });
      const [A, B, A2] = [await load(a64), await load(b64), await load(a264)];
      const bg = [A[0], A[1], A[2]];
      const out = document.createElement("canvas");
      out.width = W; out.height = H;
      const g = out.getContext("2d");
      const D = g.createImageData(W, H);
      let facePixels = 0, changedInside = 0, changedOutside = 0, changedRepeat = 0;
      for (let y = 0; y < H; ++y) for (let x = 0; x < W; ++x) {
        const i = 4 * (y * W + x);
        const diff = (P, Q) => Math.max(Math.abs(P[i] - Q[i]), Math.abs(P[i + 1] - Q[i + 1]), Math.abs(P[i + 2] - Q[i + 2]));
        if (Math.max(Math.abs(A[i] - bg[0]), Math.abs(A[i + 1] - bg[1]), Math.abs(A[i + 2] - bg[2])) > 8) ++facePixels;
        const d = diff(A, B);
        const inside = !box || (x >= box[0] && x <= box[2] && y >= box[1] && y <= box[3]);
        if (d > 8) { if (inside) ++changedInside; else ++changedOutside; }
        if (diff(A, A2) > 8) ++changedRepeat;
        // Grey picture of frame A, changed pixels in red (brighter = larger change).
        const grey = (A[i] + A[i + 1] + A[i + 2]) / 6;
        D.data[i] = d > 8 ? Math.min(255, 80 + 4 * d) : grey;
        D.data[i + 1] = d > 8 ? 0 : grey;
        D.data[i + 2] = d > 8 ? 0 : grey;
        D.data[i + 3] = 255;
      }
      g.putImageData(D, 0, 0);
      if (box) { g.strokeStyle = "#3c8cff"; g.strokeRect(box[0] + 0.5, box[1] + 0.5, box[2] - box[0], box[3] - box[1]); }
      return { facePixels, changedInside, changedOutside, changedRepeat, diffPng: out.toDataURL("image/png").split(",")[1] };
    }, { a64: pngA.toString("base64"), b64: pngB.toString("base64"), a264: pngA2.toString("base64"), box: a.box, W, H });
    fs.writeFileSync(path.join(a.out, "diff.png"), Buffer.from(cmp.diffPng, "base64"));
    delete cmp.diffPng;
    report = { file: a.file, errors, clockMoves, interpolators: interpolators.length, box: a.box, ...cmp };
  } finally {
    await browser.close();
    server.close();
  }
  process.stdout.write("\nREPORT " + JSON.stringify(report) + "\n");
}

main().catch((e) => {
  process.stderr.write(String(e?.stack ?? e) + "\n");
  process.exit(1);
});
