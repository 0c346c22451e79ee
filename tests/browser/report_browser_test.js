// Opens strapcal HTML reports in headless Chromium (playwright-core, the system's Chromium)
// and checks: no console errors or page errors, no network requests, every chart has
// data (window.strapcalCharts lengths) and drew it (coloured pixels on its canvas).
// Usage: node report_browser_test.js --chromium PATH (--page FILE --screenshot PNG)...
"use strict";
const fs = require("fs");
const os = require("os");
const path = require("path");
const { chromium } = require("playwright-core");

const args = process.argv.slice(2);
let exe = "/usr/bin/chromium";
const pages = [];
for (let i = 0; i < args.length; i += 2) {
  if (args[i] === "--chromium") exe = args[i + 1];
  else if (args[i] === "--page") pages.push({ file: path.resolve(args[i + 1]) });
  else if (args[i] === "--screenshot") pages[pages.length - 1].png = path.resolve(args[i + 1]);
  else throw new Error("unknown argument " + args[i]);
}

async function check(context, p) {
  const page = await context.newPage();
  const url = "file://" + p.file;
  const problems = [];
  page.on("console", (m) => { if (m.type() === "error" || m.type() === "warning") problems.push("console " + m.type() + ": " + m.text()); });
  page.on("pageerror", (e) => problems.push("page error: " + e.message));
  page.on("request", (r) => { if (r.url() !== url && !r.url().startsWith("data:")) problems.push("network request: " + r.url()); });
  await page.goto(url, { waitUntil: "load" });
  await page.waitForFunction(() => window.strapcalReady === true, null, { timeout: 30000 });
  const charts = await page.evaluate(() => {
    const expected = JSON.parse(document.getElementById("strapcal-data").textContent).charts.length;
    return {
      expected,
      errors: window.strapcalErrors,
      list: window.strapcalCharts.map((c) => {
        const cv = c.plot.root.querySelector("canvas");
        const d = cv.getContext("2d").getImageData(0, 0, cv.width, cv.height).data;
        let coloured = 0;  // series are drawn in saturated colours; axes and grid are grey
        for (let i = 0; i < d.length; i += 4) {
          const mx = Math.max(d[i], d[i + 1], d[i + 2]), mn = Math.min(d[i], d[i + 1], d[i + 2]);
          if (d[i + 3] > 0 && mx - mn > 60) coloured++;
        }
        return { title: c.title, lengths: c.lengths, coloured, width: cv.width, height: cv.height };
      }),
    };
  });
  if (charts.errors.length) problems.push("chart errors: " + charts.errors.join("; "));
  if (charts.list.length !== charts.expected) problems.push(`${charts.list.length} of ${charts.expected} charts were made`);
  if (charts.expected === 0) problems.push("the page has no charts");
  for (const c of charts.list) {
    if (!(c.lengths.length > 0 && Math.max(...c.lengths) > 0)) problems.push(`chart "${c.title}": no data (${c.lengths})`);
    if (c.coloured < 20) problems.push(`chart "${c.title}": canvas ${c.width}x${c.height} shows no data (${c.coloured} coloured pixels)`);
  }
  if (p.png) await page.screenshot({ path: p.png, fullPage: true });
  await page.close();
  const px = charts.list.map((c) => c.coloured);
  console.log(`${p.file}: ${charts.list.length} charts drawn (coloured pixels min ${Math.min(...px)}), ` +
              `${problems.length} problems${p.png ? ", screenshot " + p.png : ""}`);
  return problems;
}

(async () => {
  const profile = fs.mkdtempSync(path.join(os.tmpdir(), "strapcal-chromium-"));
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: exe,
    headless: true,
    viewport: { width: 1280, height: 900 },
    args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
           "--disable-component-update", "--disable-sync"],
  });
  let problems = [];
  try {
    for (const p of pages) problems = problems.concat((await check(context, p)).map((s) => path.basename(p.file) + ": " + s));
  } finally {
    await context.close();
    fs.rmSync(profile, { recursive: true, force: true });
  }
  if (problems.length) {
    console.error("FAILED:\n  " + problems.join("\n  "));
    process.exit(1);
  }
  console.log("PASSED: no console errors, no network requests, every chart drew its data");
})().catch((e) => { console.error("FAILED: " + (e && e.stack || e)); process.exit(1); });
