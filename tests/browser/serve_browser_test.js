// strapcal serve in headless Chromium (playwright-core, the system's Chromium): walks a best6
// session through the page with the live simulator writing into a pseudo-terminal (strapcal
// simulate-live) that the server reads as a serial device (--device), calibrates, checks the result against the
// simulator's truth, saves it; then walks it again, kill -9 of the server in the middle
// of the fourth position, resumes on the same folder and checks the result against its truth
// (the drift of that walk, continued across the restart) and its scale factors against the first
// walk's (their combined sigma: the unit's drift goes on, so two walks are two recordings, and only
// the scale factors, not the biases, are the same quantity in both). Every check is at the bound
// for the number of checks (as SigmaBound in tests/test_util.hpp: a family-wise 1e-3).
// No console errors, no requests outside 127.0.0.1; screenshots of each step.
// Usage: node serve_browser_test.js --chromium PATH --cli STRAPCAL --work DIR
"use strict";
const fs = require("fs");
const os = require("os");
const path = require("path");
const { spawn, execFileSync } = require("child_process");
const { chromium } = require("playwright-core");

const args = process.argv.slice(2);
const opt = {};
for (let i = 0; i < args.length; i += 2) opt[args[i].replace(/^--/, "")] = args[i + 1];
const work = path.resolve(opt.work), cli = path.resolve(opt.cli);
const SEED = "11", DWELL = 45;
const problems = [];

// erfc, fractional error below 1.2e-7 (the Chebyshev fit of Numerical Recipes' erfcc).
function erfc(x) {
  const z = Math.abs(x), t = 1 / (1 + 0.5 * z);
  const r = t * Math.exp(-z * z - 1.26551223 + t * (1.00002368 + t * (0.37409196 + t * (0.09678418 +
            t * (-0.18628806 + t * (0.27886807 + t * (-1.13520398 + t * (1.48851587 +
            t * (-0.82215223 + t * 0.17087277)))))))));
  return x >= 0 ? r : 2 - r;
}
// The |z| that `checks` Gaussian checks all stay within with probability 1 - 1e-3.
function sigmaBound(checks) {
  const p = 1e-3 / Math.max(checks, 1);
  let lo = 0, hi = 40;
  for (let i = 0; i < 200; ++i) { const mid = 0.5 * (lo + hi); if (erfc(mid / Math.SQRT2) > p) lo = mid; else hi = mid; }
  return hi;
}
// 12 errors against truth per walk (K and B of both triads), 6 scale factors between the walks.
const BOUND = sigmaBound(12 + 12 + 6);
const children = [];

// The simulated unit on a pseudo-terminal; its stdin is the operator's hand ("place N").
function liveImu(truth) {
  return new Promise((resolve, reject) => {
    const p = spawn(cli, ["simulate-live", "--imu", "nav-fog", "--seed", SEED, "--speed", "30", "--truth", truth],
                    { stdio: ["pipe", "pipe", "inherit"] });
    children.push(p);
    let out = "";
    p.stdout.on("data", (d) => { out += d; const m = out.match(/device: (\S+)/); if (m) resolve({ proc: p, device: m[1] }); });
    p.on("exit", (code) => { if (!out.includes("device:")) reject(new Error(`simulate-live exited ${code}`)); });
  });
}

// source: ["--simulate", "nav-fog", "--seed", SEED] or ["--device", PATH, "--imu", "nav-fog"].
function serve(dir, source) {
  return new Promise((resolve, reject) => {
    const p = spawn(cli, ["serve", ...source, "--speed", "30", "--dwell", String(DWELL),
                          "--workdir", dir, "--store", path.join(work, "store")], { stdio: ["ignore", "pipe", "pipe"] });
    children.push(p);
    let out = "", err = "";
    p.stdout.on("data", (d) => {
      out += d;
      const m = out.match(/open: (http:\/\/127\.0\.0\.1:\d+\/\?token=[0-9a-f]+)/);
      if (m) resolve({ proc: p, url: m[1] });
    });
    p.stderr.on("data", (d) => { err += d; });
    p.on("exit", (code, sig) => { if (!out.includes("open:")) reject(new Error(`serve exited ${code} ${sig}: ${err}`)); });
  });
}

function watch(page, url, tag) {
  const origin = new URL(url).origin;
  const mine = { errors: [], active: true };
  page.on("console", (m) => { if (mine.active && (m.type() === "error" || m.type() === "warning")) mine.errors.push(`${tag}: console ${m.type()}: ${m.text()}`); });
  page.on("pageerror", (e) => { if (mine.active) mine.errors.push(`${tag}: page error: ${e.message}`); });
  page.on("request", (r) => {
    const u = r.url();
    if (!u.startsWith(origin + "/") && !u.startsWith("data:")) problems.push(`${tag}: network request outside 127.0.0.1: ${u}`);
  });
  return mine;
}

async function state(page) { return page.evaluate(() => window.strapcalState); }

async function waitState(page, pred, what, timeout = 60000) {
  const t0 = Date.now();
  for (;;) {
    const s = await state(page);
    if (s && pred(s)) return s;
    if (Date.now() - t0 > timeout) throw new Error("timed out waiting for " + what + "; state " + JSON.stringify(s && { current: s.current, notice: s.notice, errors: s.errors }));
    await page.waitForTimeout(100);
  }
}

// Places the unit at positions from..to-1 (place(k): the operator's hand, or the page's button
// for the simulator inside the server) and waits for each capture; onFourth: called in position 4.
const clickPlace = (page) => async () => page.click("#place");
async function walk(page, from, to, shots, onFourth, place = clickPlace(page)) {
  for (let k = from; k < to; ++k) {
    await waitState(page, (s) => s.current === k, `position ${k + 1} to be next`);
    await place(k);
    if (k === 3 && onFourth) {
      await waitState(page, (s) => s.current === 3 && s.capturing && s.captured_s > 5, "the 4th capture under way");
      await page.screenshot({ path: path.join(work, `${shots}-pos4-capturing.png`), fullPage: true });
      return onFourth();
    }
    await waitState(page, (s) => s.capturing, `capture of position ${k + 1} to start by itself`);
    await page.screenshot({ path: path.join(work, `${shots}-pos${k + 1}-capturing.png`), fullPage: true });
    await waitState(page, (s) => s.current === k + 1, `capture of position ${k + 1} to end`);
  }
}

async function calibrateAndSave(page, shots, serial) {
  await page.click("#calibrate");
  await page.waitForFunction(() => window.strapcalCalibration, null, { timeout: 60000 });
  const cal = await page.evaluate(() => window.strapcalCalibration);
  if (cal.status !== "converged") problems.push(`${shots}: calibration ${cal.status}: ${cal.message}`);
  await page.fill("#serial", serial);
  await page.click("#save");
  await page.waitForFunction(() => window.strapcalSaved, null, { timeout: 30000 });
  const saved = await page.evaluate(() => window.strapcalSaved);
  await page.waitForTimeout(300);
  await page.screenshot({ path: path.join(work, `${shots}-calibrated-saved.png`), fullPage: true });
  return { cal, saved };
}

function errorSigmas(obj, out = []) {
  if (Array.isArray(obj)) obj.forEach((v) => errorSigmas(v, out));
  else if (obj && typeof obj === "object")
    for (const [k, v] of Object.entries(obj)) {
      if (/_error_sigma$/.test(k) && typeof v === "number" && isFinite(v)) out.push([k, v]);
      else errorSigmas(v, out);
    }
  return out;
}

(async () => {
  const profile = fs.mkdtempSync(path.join(os.tmpdir(), "strapcal-chromium-"));
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: opt.chromium, headless: true, viewport: { width: 1280, height: 1000 },
    args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
           "--disable-component-update", "--disable-sync"],
  });
  let pageErrors = [];
  try {
    // 1. The uninterrupted walk, with a page reload in the second position: the unit is moved by
    //    hand (stdin of simulate-live); the page recognises each attitude and captures by itself.
    const dirA = path.join(work, "walk"), truthA = path.join(work, "walk-truth.json");
    const imu = await liveImu(truthA);
    const hand = async (k) => { imu.proc.stdin.write(`place ${k + 1}\n`); };
    const srvA = await serve(dirA, ["--device", imu.device, "--imu", "nav-fog"]);
    const page = await context.newPage();
    pageErrors.push(watch(page, srvA.url, "walk"));
    await page.goto(srvA.url);
    await waitState(page, (s) => s.samples > 0, "samples");
    await page.screenshot({ path: path.join(work, "walk-0-start.png"), fullPage: true });
    await walk(page, 0, 2, "walk", null, hand);
    await page.reload();
    await waitState(page, (s) => s.current === 2, "the state after a reload");
    await walk(page, 2, 6, "walk", null, hand);
    const a = await calibrateAndSave(page, "walk", "NAV-FOG-11");
    const latency = (await page.evaluate(() => window.strapcalLatency)).slice().sort((x, y) => x - y);
    const pct = (p) => latency[Math.min(latency.length - 1, Math.floor(p * latency.length))];
    console.log(`latency sample arrival on the pty -> drawn on the plot: median ${pct(0.5)} ms, p95 ${pct(0.95)} ms ` +
                `(${latency.length} updates)`);
    // The HTML report of the calibration, opened from the page's link.
    const rep = await context.newPage();
    pageErrors.push(watch(rep, srvA.url, "report"));
    await rep.goto(await page.getAttribute("#report", "href").then((h) => new URL(h, srvA.url).href));
    await rep.waitForFunction(() => window.strapcalReady === true, null, { timeout: 30000 });
    await rep.screenshot({ path: path.join(work, "walk-report.png"), fullPage: true });
    await rep.close();
    // Against truth.
    const cmp = path.join(work, "walk-compare.json");
    execFileSync(cli, ["compare", a.saved.saved, "--truth", truthA, "--json", cmp, "--quiet", "--force"]);
    const sig = errorSigmas(JSON.parse(fs.readFileSync(cmp, "utf8")));
    const worst = sig.reduce((w, s) => (Math.abs(s[1]) > Math.abs(w[1]) ? s : w), ["none", 0]);
    console.log(`walk: ${sig.length} errors against truth, largest ${worst[1].toFixed(2)} sigma (${worst[0]})`);
    if (sig.length < 12) problems.push(`walk: only ${sig.length} errors against truth`);
    for (const [k, v] of sig) if (Math.abs(v) > BOUND) problems.push(`walk: ${k} = ${v.toFixed(2)} sigma from truth (> ${BOUND.toFixed(2)})`);
    // A stream that stops is shown on the page as an error; the samples stay.
    imu.proc.stdin.write("pause\n");
    await page.waitForFunction(() => /the stream stopped/.test(document.getElementById("errors").textContent), null, { timeout: 20000 });
    await page.screenshot({ path: path.join(work, "walk-stream-stopped.png"), fullPage: true });
    await page.close();
    srvA.proc.kill("SIGTERM");
    imu.proc.stdin.end("quit\n");

    // 2. The same unit simulated inside the server (the page's button places it), kill -9 in the
    //    middle of the fourth position, then resumed: the simulator resumes with the placement.
    const dirB = path.join(work, "resume"), sim = ["--simulate", "nav-fog", "--seed", SEED];
    let srvB = await serve(dirB, sim);
    const pb = await context.newPage();
    const wb = watch(pb, srvB.url, "before kill");
    await pb.goto(srvB.url);
    await walk(pb, 0, 6, "resume", async () => {
      // Hold the stream so that the capture cannot end before the kill lands, however loaded the machine.
      await pb.evaluate((u) => fetch(u, { method: "POST", body: JSON.stringify({ paused: true }) }),
                        new URL("/api/sim/pause" + new URL(srvB.url).search, srvB.url).href);
      const s = await pb.evaluate((u) => fetch(u).then((r) => r.json()), new URL("/api/status" + new URL(srvB.url).search, srvB.url).href);
      if (s.current !== 3) problems.push(`resume: the 4th capture ended before the kill (next ${s.current + 1})`);
      wb.active = false;  // the old page loses its server: its connection errors are expected
      srvB.proc.kill("SIGKILL");
    });
    await new Promise((r) => (srvB.proc.exitCode !== null || srvB.proc.signalCode !== null ? r() : srvB.proc.once("exit", r)));
    pageErrors.push({ errors: wb.errors });
    await pb.close();
    srvB = await serve(dirB, sim);
    const pc = await context.newPage();
    pageErrors.push(watch(pc, srvB.url, "resumed"));
    await pc.goto(srvB.url);
    const s0 = await waitState(pc, (s) => s.samples > 0, "the resumed session");
    console.log(`resumed: next position ${s0.current + 1} (${s0.positions[s0.current].label}); notice "${s0.notice}"`);
    if (s0.current !== 3) problems.push(`resume: next position is ${s0.current + 1}, expected 4`);
    await pc.screenshot({ path: path.join(work, "resume-after-kill.png"), fullPage: true });
    // The simulated unit is still in the fourth position: its capture starts by itself.
    await waitState(pc, (s) => s.current === 4, "the 4th capture after the resume");
    await walk(pc, 4, 6, "resume");
    const b = await calibrateAndSave(pc, "resume", "NAV-FOG-11");
    if (!b.saved.earlier.length) problems.push("resume: the store lists no earlier calibration of NAV-FOG-11");
    else console.log(`store: earlier calibration ${b.saved.earlier[0].file} differs by at most ${b.saved.earlier[0].max_sigma.toFixed(3)} sigma`);
    // Against the resumed folder's truth: session_bias is the mean drift over the placed samples
    // of both server processes (the restarted simulator continues the mean it finds there).
    const cmpB = path.join(work, "resume-compare.json");
    execFileSync(cli, ["compare", b.saved.saved, "--truth", path.join(dirB, "truth.json"), "--json", cmpB, "--quiet", "--force"]);
    const sigB = errorSigmas(JSON.parse(fs.readFileSync(cmpB, "utf8")));
    const worstT = sigB.reduce((w, s) => (Math.abs(s[1]) > Math.abs(w[1]) ? s : w), ["none", 0]);
    console.log(`resume: ${sigB.length} errors against truth, largest ${worstT[1].toFixed(2)} sigma (${worstT[0]})`);
    if (sigB.length < 12) problems.push(`resume: only ${sigB.length} errors against truth`);
    for (const [k, v] of sigB) if (Math.abs(v) > BOUND) problems.push(`resume: ${k} = ${v.toFixed(2)} sigma from truth (> ${BOUND.toFixed(2)})`);
    // Against the first walk: the same unit, but its drift went on between other placement times,
    // so the biases are two different session biases (each checked against its own truth above);
    // the scale factors are the same quantity and agree within their combined sigma.
    const A = JSON.parse(fs.readFileSync(a.saved.saved, "utf8")), B = JSON.parse(fs.readFileSync(b.saved.saved, "utf8"));
    let worstB = 0;
    for (const t of ["gyro", "accel"])
      for (let i = 0; i < 3; ++i) {
        const ds = Math.abs(A[t].scale_factor[i] - B[t].scale_factor[i]) / Math.hypot(A[t].scale_factor_sd[i], B[t].scale_factor_sd[i]);
        worstB = Math.max(worstB, ds);
        if (ds > BOUND) problems.push(`resume: ${t} K[${i}] differs from the uninterrupted walk by ${ds.toFixed(2)} combined sigma (> ${BOUND.toFixed(2)})`);
      }
    console.log(`resume: scale factors differ from the uninterrupted walk by at most ${worstB.toFixed(2)} combined sigma`);
    await pc.close();
    srvB.proc.kill("SIGTERM");
  } finally {
    for (const c of children) if (c.exitCode === null && c.signalCode === null) c.kill("SIGTERM");
    await context.close();
    fs.rmSync(profile, { recursive: true, force: true });
  }
  for (const p of pageErrors) problems.push(...p.errors);
  if (problems.length) {
    console.error("FAILED:\n  " + problems.join("\n  "));
    process.exit(1);
  }
  console.log(`PASSED: screenshots in ${work}`);
})().catch((e) => {
  console.error("FAILED: " + (e && e.stack || e));
  for (const c of children) if (c.exitCode === null && c.signalCode === null) c.kill("SIGKILL");
  process.exit(1);
});
