// What the glTF browser checks share: a local HTTP server with the MIME types X_ITE and ES modules
// need (docs/method.md: text/css, text/javascript), headless Debian chromium through playwright-core
// (never a downloaded browser), and pixel statistics of two screenshots.
import { chromium } from "playwright-core";
import http from "node:http";
import fs from "node:fs";
import path from "node:path";
import zlib from "node:zlib";

const MIME = {
  ".html": "text/html", ".js": "text/javascript", ".mjs": "text/javascript", ".css": "text/css", ".json": "application/json",
  ".glb": "model/gltf-binary", ".gltf": "model/gltf+json", ".bin": "application/octet-stream", ".x3d": "model/x3d+xml",
  ".png": "image/png", ".wasm": "application/wasm", ".woff2": "font/woff2", ".woff": "font/woff", ".ttf": "font/ttf",
  ".svg": "image/svg+xml", ".txt": "text/plain",
};

// Serves `pages` ({"/index.html": text}) and files under `mounts` ({"/prefix/": folder}) on
// 127.0.0.1 at a free port. Resolves to {server, url}.
export function serve(mounts, pages = {}) {
  const server = http.createServer((req, res) => {
    const url = decodeURIComponent(new URL(req.url, "http://127.0.0.1").pathname);
    if (url === "/favicon.ico") {  // asked for by every page without an icon
      res.writeHead(204);
      res.end();
      return;
    }
    if (url in pages) {
      res.writeHead(200, { "Content-Type": MIME[path.extname(url)] ?? "text/html" });
      res.end(pages[url]);
      return;
    }
    for (const [prefix, dir] of Object.entries(mounts)) {
      if (!url.startsWith(prefix)) continue;
      const file = path.resolve(dir, "." + url.slice(prefix.length - 1));
      if (!file.startsWith(path.resolve(dir)) || !fs.existsSync(file) || !fs.statSync(file).isFile()) break;
      res.writeHead(200, { "Content-Type": MIME[path.extname(file).toLowerCase()] ?? "application/octet-stream" });
      fs.createReadStream(file).pipe(res);
      return;
    }
    res.writeHead(404, { "Content-Type": "text/plain" });
    res.end("not found");
  });
  // No keep-alive, so close() does not wait for the browser's idle connections.
  server.keepAliveTimeout = 1;
  return new Promise((resolve) => server.listen(0, "127.0.0.1", () => resolve({ server, url: `http://127.0.0.1:${server.address().port}` })));
}

export async function launch() {
  return chromium.launch({
    executablePath: "/usr/bin/chromium",
    headless: true,
    args: ["--headless=new", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--use-gl=angle",
      "--use-angle=swiftshader", "--no-first-run", "--disable-background-networking", "--disable-component-update",
      "--disable-sync"],
  });
}

// A page that records console errors, page errors, failed requests and HTTP errors.
export async function open(browser, W, H) {
  const context = await browser.newContext({ viewport: { width: W, height: H }, deviceScaleFactor: 1 });
  const page = await context.newPage();
  const errors = [];
  page.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
  page.on("pageerror", (e) => errors.push(String(e)));
  page.on("requestfailed", (r) => errors.push(`request failed: ${r.url()}`));
  page.on("response", (r) => { if (r.status() >= 400) errors.push(`HTTP ${r.status()}: ${r.url()}`); });
  return { page, errors };
}

// RGBA pixels of a PNG as chromium writes them (8-bit RGB or RGBA, not interlaced), decoded here
// rather than in a page that may be busy drawing.
export function pixels(png) {
  let at = 8, w = 0, h = 0, type = 0;
  const idat = [];
  while (at < png.length) {
    const len = png.readUInt32BE(at), kind = png.toString("latin1", at + 4, at + 8), body = png.subarray(at + 8, at + 8 + len);
    if (kind === "IHDR") {
      w = body.readUInt32BE(0);
      h = body.readUInt32BE(4);
      type = body[9];
      if (body[8] !== 8 || (type !== 2 && type !== 6) || body[12] !== 0) throw new Error("unsupported PNG layout");
    } else if (kind === "IDAT") idat.push(body);
    at += 12 + len;
  }
  const raw = zlib.inflateSync(Buffer.concat(idat)), bpp = type === 6 ? 4 : 3, stride = w * bpp;
  const out = new Uint8Array(4 * w * h), prev = new Uint8Array(stride), row = new Uint8Array(stride);
  for (let y = 0; y < h; ++y) {
    const f = raw[y * (stride + 1)], src = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    for (let i = 0; i < stride; ++i) {
      const left = i >= bpp ? row[i - bpp] : 0, up = prev[i], ul = i >= bpp ? prev[i - bpp] : 0;
      let pred = 0;
      if (f === 1) pred = left;
      else if (f === 2) pred = up;
      else if (f === 3) pred = (left + up) >> 1;
      else if (f === 4) {
        const p = left + up - ul, pa = Math.abs(p - left), pb = Math.abs(p - up), pc = Math.abs(p - ul);
        pred = pa <= pb && pa <= pc ? left : pb <= pc ? up : ul;
      }
      row[i] = (src[i] + pred) & 255;
    }
    for (let x = 0; x < w; ++x) {
      out.set(row.subarray(x * bpp, x * bpp + 3), 4 * (y * w + x));
      out[4 * (y * w + x) + 3] = bpp === 4 ? row[x * bpp + 3] : 255;
    }
    prev.set(row);
  }
  return { w, h, data: out };
}

// Pixel statistics of two pictures of one size: pixels that are not background in either, and over
// those the mean and max absolute channel difference and how many differ by more than `tol`.
// `box` [x0, y0, x1, y1] limits the count to a rectangle.
export function compare(A, B, { tol = 8, box = null } = {}) {
  const bg = [A.data[0], A.data[1], A.data[2]];
  let face = 0, differing = 0, sum = 0, max = 0;
  for (let y = 0; y < A.h; ++y) for (let x = 0; x < A.w; ++x) {
    if (box && (x < box[0] || x > box[2] || y < box[1] || y > box[3])) continue;
    const i = 4 * (y * A.w + x);
    const isFace = (P) => Math.max(Math.abs(P[i] - bg[0]), Math.abs(P[i + 1] - bg[1]), Math.abs(P[i + 2] - bg[2])) > tol;
    if (!isFace(A.data) && !isFace(B.data)) continue;
    ++face;
    const d = Math.max(Math.abs(A.data[i] - B.data[i]), Math.abs(A.data[i + 1] - B.data[i + 1]), Math.abs(A.data[i + 2] - B.data[i + 2]));
    sum += d;
    max = Math.max(max, d);
    if (d > tol) ++differing;
  }
  return { facePixels: face, differing, meanDiff: face ? sum / face : 0, maxDiff: max };
}

export function parseArgs(argv, spec) {
  const a = { ...spec };
  for (let i = 2; i < argv.length; ++i) {
    const k = argv[i].replace(/^--/, "");
    if (!(k in spec)) throw new Error(`unknown argument ${argv[i]}`);
    a[k] = Array.isArray(spec[k]) ? argv[++i].split(",") : typeof spec[k] === "number" ? Number(argv[++i]) : argv[++i];
  }
  return a;
}

export function report(obj) {
  process.stdout.write("\nREPORT " + JSON.stringify(obj) + "\n");
}

export function writePng(file, png) {
  fs.mkdirSync(path.dirname(file), { recursive: true });
  fs.writeFileSync(file, png);
}

// Runs a script's main with a browser and a server, closing both however it ends; an exception is
// printed and exits 1.
export function run(mounts, pages, main) {
  (async () => {
    const { server, url } = await serve(mounts, pages);
    const browser = await launch();
    try {
      await main(browser, url);
    } finally {
      await browser.close();
      server.close();
    }
  })().catch((e) => {
    process.stderr.write(String(e?.stack ?? e) + "\n");
    process.exit(1);
  });
}
