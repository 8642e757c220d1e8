// Runs MediaPipe Face Mesh (npm @mediapipe/face_mesh, its models packed inside the package) over
// image files in headless Debian chromium and prints one JSON line per image on stdout:
//
//   node track.mjs [--reset-each] [--webgl] [--passes N] FILE...   (or --list LISTFILE, one path per line)
//
//   {"index":0,"file":"...","width":W,"height":H,"landmarks":[x0,y0,z0,x1,...]}   (478 points)
//   {"index":1,"file":"...","width":W,"height":H,"landmarks":null}                (no face)
//
// then {"done":N}. Coordinates are MediaPipe's: x, y normalised by the image width and height
// (origin top-left, y down), z in about the units of x, smaller = nearer the camera. `hanimface
// track` runs this and writes the CSV; an error ends with one line {"error":"..."} and exit 1.
//
// Traps measured on this machine (issue 16): setOptions with minDetectionConfidence aborts the
// pipeline, so it is left out; the solution tracks between calls (it has no still-image mode), so
// unrelated images need reset() (--reset-each); the CPU inference path is 5-10x faster than WebGL
// under SwiftShader. In tracking mode the face's crop comes from the previous frame's landmarks,
// and the landmarks lean toward that crop (a lag of a few frames on a turning head); --passes N
// sends every image N times and keeps the last answer, whose crop came from the same image.
import { chromium } from "playwright-core";
import http from "node:http";
import fs from "node:fs";
import path from "node:path";
import { fileURLToPath } from "node:url";

const here = path.dirname(fileURLToPath(import.meta.url));
const out = (obj) => process.stdout.write(JSON.stringify(obj) + "\n");

function parseArgs(argv) {
  const a = { files: [], resetEach: false, webgl: false, passes: 1 };
  for (let i = 2; i < argv.length; ++i) {
    const k = argv[i];
    if (k === "--reset-each") a.resetEach = true;
    else if (k === "--webgl") a.webgl = true;
    else if (k === "--passes") a.passes = Math.max(1, Number(argv[++i]) | 0);
    else if (k === "--list") {
      const text = fs.readFileSync(argv[++i], "utf8");
      a.files.push(...text.split("\n").filter((l) => l.length > 0));
    } else a.files.push(k);
  }
  return a;
}

const TYPES = {
  ".html": "text/html", ".js": "text/javascript", ".wasm": "application/wasm", ".data": "application/octet-stream",
  ".binarypb": "application/octet-stream", ".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
};

const PAGE = `<!DOCTYPE html><html><head><meta charset="utf-8"><script src="/mp/face_mesh.js"></script></head>
<body><canvas id="c"></canvas></body></html>`;

// Serves the page, the package's files under /mp/ and the images by index under /img/N.
function serve(files) {
  const mp = path.join(here, "node_modules", "@mediapipe", "face_mesh");
  const server = http.createServer((req, res) => {
    const url = decodeURIComponent(new URL(req.url, "http://localhost").pathname);
    let file = null;
    if (url === "/" || url === "/index.html") {
      res.writeHead(200, { "Content-Type": "text/html" });
      res.end(PAGE);
      return;
    }
    if (url.startsWith("/mp/")) {
      file = path.join(mp, url.slice(4));
      if (!file.startsWith(mp)) file = null;
    } else if (url.startsWith("/img/")) {
      const n = Number(url.slice(5));
      if (Number.isInteger(n) && n >= 0 && n < files.length) file = files[n];
    }
    if (!file || !fs.existsSync(file) || !fs.statSync(file).isFile()) {
      res.writeHead(404, { "Content-Type": "text/plain" });
      res.end("not found");
      return;
    }
    res.writeHead(200, { "Content-Type": TYPES[path.extname(file).toLowerCase()] ?? "application/octet-stream" });
    fs.createReadStream(file).pipe(res);
  });
  return new Promise((resolve) => server.listen(0, "127.0.0.1", () => resolve(server)));
}

async function main() {
  const a = parseArgs(process.argv);
  const files = a.files.map((f) => path.resolve(f));
  for (const f of files) if (!fs.existsSync(f)) throw new Error(`${f}: no such file`);
  const server = await serve(files);
  const port = server.address().port;
  const gl = a.webgl ? ["--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"] : ["--disable-gpu"];
  const browser = await chromium.launch({
    executablePath: process.env.HANIMFACE_CHROMIUM ?? "/usr/bin/chromium",
    headless: true,
    args: ["--headless=new", "--no-sandbox", "--no-first-run", "--disable-background-networking",
      "--disable-component-update", "--disable-sync", "--disable-quic", ...gl],
  });
  const errors = [];
  try {
    const page = await browser.newPage();
    page.on("pageerror", (e) => errors.push(String(e)));
    await page.goto(`http://127.0.0.1:${port}/index.html`);
    await page.evaluate(async ({ cpu }) => {
      const fm = new FaceMesh({ locateFile: (f) => `/mp/${f}` });
      fm.setOptions({ maxNumFaces: 1, refineLandmarks: true, useCpuInference: cpu });
      window.__result = null;
      fm.onResults((r) => {
        const faces = r.multiFaceLandmarks;
        window.__result = faces && faces.length > 0 ? faces[0] : [];
      });
      await fm.initialize();
      window.__fm = fm;
    }, { cpu: !a.webgl });
    for (let i = 0; i < files.length; ++i) {
      const r = await page.evaluate(async ({ url, reset, passes }) => {
        const img = new Image();
        img.src = url;
        await img.decode();
        if (reset) window.__fm.reset();
        for (let p = 0; p < passes; ++p) {
          window.__result = null;
          await window.__fm.send({ image: img });
        }
        const lm = window.__result ?? [];
        const flat = [];
        for (const p of lm) flat.push(p.x, p.y, p.z);
        return { width: img.naturalWidth, height: img.naturalHeight, flat };
      }, { url: `/img/${i}`, reset: a.resetEach || i === 0, passes: a.passes });
      if (errors.length) throw new Error(errors.join("; "));
      out({ index: i, file: files[i], width: r.width, height: r.height, landmarks: r.flat.length ? r.flat : null });
    }
    out({ done: files.length });
  } finally {
    await browser.close();
    server.close();
  }
}

main().catch((e) => {
  out({ error: String(e && e.message ? e.message : e).split("\n")[0] });
  process.exit(1);
});
