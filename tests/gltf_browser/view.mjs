// Opens a folder written by `hanimface view` in headless chromium and works its controls as a
// person would: the LOE switch, the region legend under the pointer, play/pause, the error heatmap.
//
//   node view.mjs --dir VIEW_DIR --out DIR [--mouth REGION] [--until SECONDS] [--size W,H]
//
// Prints "REPORT {json}": console errors, facePixels (not background), loeChanged (pixels that
// change from the finest LOE to LOE 1), legend (the text under the pointer at the mouth point),
// playMouth / playElsewhere (pixels that change while playing, within 70 px of the mouth point of
// each face and elsewhere), errorChanged (pixels that change from skin to the error heatmap),
// faceBox (the bounding box [x0, y0, x1, y1] of the pixels that are not background in the first
// picture with the panel and labels hidden), labels (the model labels' rectangles) and labelsOverlap.
// Writes DIR/view_regions.png, view_loe1.png, view_skin.png, view_play.png, view_error.png,
// view_points.png (regions with the feature points and their names).
import path from "node:path";
import { run, open, pixels, compare, parseArgs, report, writePng } from "./browser.mjs";

const a = parseArgs(process.argv, { dir: "", out: "", mouth: "Center_lower_vermillion_lip", until: 1.0, size: ["1200", "700"] });
const [W, H] = a.size.map(Number);

const t0 = Date.now();
const log = (what) => process.stderr.write(`view.mjs ${((Date.now() - t0) / 1000).toFixed(1)} s: ${what}\n`);

// The box of the pixels that differ from the top-left pixel (the background).
function drawnBox(P, tol = 8) {
  let x0 = P.w, y0 = P.h, x1 = -1, y1 = -1;
  for (let y = 0; y < P.h; ++y) for (let x = 0; x < P.w; ++x) {
    const i = 4 * (y * P.w + x);
    if (Math.max(Math.abs(P.data[i] - P.data[0]), Math.abs(P.data[i + 1] - P.data[1]), Math.abs(P.data[i + 2] - P.data[2])) <= tol)
      continue;
    x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y);
  }
  return [x0, y0, x1, y1];
}

run({ "/": path.resolve(a.dir) }, {}, async (browser, url) => {
  const { page, errors } = await open(browser, W, H);
  await page.goto(`${url}/index.html`);
  await page.waitForFunction(() => window.hanimfaceView?.ready === true, null, { timeout: 180000 });
  const frames = (n) => page.evaluate((n) => new Promise((r) => {
    let k = 0;
    const tick = () => (++k >= n ? r() : requestAnimationFrame(tick));
    requestAnimationFrame(tick);
  }), n);
  const shot = async (name) => {
    await frames(3);
    const png = await page.screenshot({ type: "png" });
    writePng(path.join(a.out, name), png);
    return pixels(png);
  };
  log("ready");
  const regions = await shot("view_regions.png");
  log("regions");
  // The face alone: the panel, the status line and the labels hidden for one picture.
  const hide = (how) => page.evaluate((how) => {
    for (const e of document.querySelectorAll("#panel, #status, .label")) e.style.visibility = how;
  }, how);
  await hide("hidden");
  await frames(3);
  const faceBox = drawnBox(pixels(await page.screenshot({ type: "png" })));
  await hide("");
  const labels = await page.evaluate(() => [...document.querySelectorAll(".label.model")].map((e) => {
    const r = e.getBoundingClientRect();
    return [r.left, r.top, r.right, r.bottom];
  }));
  const labelsOverlap = labels.some((a, i) => labels.some((b, j) => j > i && a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]));
  const levels = await page.evaluate(() => window.hanimfaceView.levels);
  if (levels.length) await page.click(`#loe-${levels[0]}`);
  const loe1 = await shot("view_loe1.png");
  log("loe 1");
  const mouths = await page.evaluate((m) => [window.hanimfaceView.screenOf(m, 0), window.hanimfaceView.screenOf(m, 1)], a.mouth);
  let legend = "";
  if (mouths[0]) {
    await page.mouse.move(mouths[0][0], mouths[0][1] - 4);
    await frames(2);
    legend = (await page.textContent("#under")).trim();
  }
  await page.click("#mode-skin");
  const still = await shot("view_skin.png");
  log("skin");
  await page.click("#play");
  await page.waitForFunction((t) => parseFloat(document.getElementById("frame-text").textContent.split(", ")[1]) >= t,
    a.until, { timeout: 120000 });
  await page.click("#play");
  const played = await shot("view_play.png");
  log("played");
  const boxes = mouths.filter(Boolean).map(([x, y]) => [x - 70, y - 70, x + 70, y + 70]);
  let playMouth = 0;
  for (const box of boxes) playMouth += compare(still, played, { box }).differing;
  const playElsewhere = compare(still, played).differing - playMouth;
  let errorChanged = 0;
  if (!(await page.isDisabled("#mode-error"))) {
    await page.click("#mode-error");
    errorChanged = compare(played, await shot("view_error.png")).differing;
  }
  if (!(await page.isDisabled("#mode-regions"))) await page.click("#mode-regions");
  if (!(await page.isDisabled("#names"))) await page.click("#names");
  await shot("view_points.png");
  const face = compare(regions, regions).facePixels;
  report({ errors, facePixels: face, loeChanged: compare(regions, loe1).differing, legend, playMouth, playElsewhere,
    errorChanged, mouths, faceBox, canvas: [W, H], labels, labelsOverlap });
});
