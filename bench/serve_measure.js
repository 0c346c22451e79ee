// Measures strapcal serve while it streams 200 Hz x 6 channels from the live simulator at real
// time (docs/field_session.md#measurements): the server's CPU with no page open (the baseline,
// same run) and with the page open in headless Chromium, and the latency from a sample's
// arrival on the pseudo-terminal to its point drawn on the page's plot.
// Usage: NODE_PATH=build/npm/node_modules node bench/serve_measure.js --cli build/strapcal
//        --chromium /usr/bin/chromium --work /tmp/serve_measure [--seconds 30]
"use strict";
const fs = require("fs");
const os = require("os");
const path = require("path");
const { spawn } = require("child_process");
const { chromium } = require("playwright-core");
const args = process.argv.slice(2), opt = { seconds: "30" };
for (let i = 0; i < args.length; i += 2) opt[args[i].replace(/^--/, "")] = args[i + 1];
const secs = Number(opt.seconds);
const TICK = 100;  // USER_HZ of /proc/<pid>/stat on Linux
const cpu = (pid) => { const f = fs.readFileSync(`/proc/${pid}/stat`, "utf8").split(") ")[1].split(" "); return (Number(f[11]) + Number(f[12])) / TICK; };
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
(async () => {
  fs.rmSync(opt.work, { recursive: true, force: true });
  const p = spawn(path.resolve(opt.cli), ["serve", "--simulate", "nav-fog", "--speed", "1", "--workdir", opt.work], { stdio: ["ignore", "pipe", "inherit"] });
  const url = await new Promise((res) => { let o = ""; p.stdout.on("data", (d) => { o += d; const m = o.match(/open: (\S+)/); if (m) res(m[1]); }); });
  await sleep(2000);
  let c0 = cpu(p.pid), t0 = Date.now();
  await sleep(secs * 1000 / 2);
  const idle = (cpu(p.pid) - c0) / ((Date.now() - t0) / 1000);
  const profile = fs.mkdtempSync(path.join(os.tmpdir(), "strapcal-chromium-"));
  const ctx = await chromium.launchPersistentContext(profile, { executablePath: opt.chromium, headless: true,
    viewport: { width: 1280, height: 1000 }, args: ["--no-sandbox", "--disable-gpu", "--no-first-run"] });
  const page = await ctx.newPage();
  await page.goto(url);
  await sleep(3000);
  await page.evaluate(() => { window.strapcalLatency.length = 0; });
  c0 = cpu(p.pid); t0 = Date.now();
  await sleep(secs * 1000);
  const open = (cpu(p.pid) - c0) / ((Date.now() - t0) / 1000);
  const lat = (await page.evaluate(() => window.strapcalLatency)).sort((a, b) => a - b);
  const st = await page.evaluate(() => window.strapcalState);
  const q = (f) => lat[Math.min(lat.length - 1, Math.floor(f * lat.length))];
  await ctx.close();
  fs.rmSync(profile, { recursive: true, force: true });
  p.kill("SIGTERM");
  console.log(`cores: ${os.cpus().length}; load average ${os.loadavg().map((x) => x.toFixed(2)).join(" ")}`);
  console.log(`server CPU, streaming 200 Hz x 6 channels, no page open (baseline): ${(100 * idle).toFixed(1)} % of one core`);
  console.log(`server CPU, the same with the page open:                          ${(100 * open).toFixed(1)} % of one core`);
  console.log(`latency pty arrival -> drawn on the plot: median ${q(0.5).toFixed(1)} ms, p95 ${q(0.95).toFixed(1)} ms, max ${lat[lat.length - 1].toFixed(1)} ms (${lat.length} plot updates in ${secs} s)`);
  console.log(`samples recorded: ${st.samples}, bad lines ${st.bad_lines}`);
})().catch((e) => { console.error(e); process.exit(1); });
