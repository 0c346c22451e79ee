// Cuts the first static position of a strapcal session out of its imu.csv and writes it in SI
// units (rad/s, m/s^2; nominal scale factor and bias), as input for `strapcal allan`.
// Usage: node static_window.js SESSION_DIR OUT.csv
"use strict";
const fs = require("fs");
const path = require("path");
const [dir, out] = process.argv.slice(2);
const s = JSON.parse(fs.readFileSync(path.join(dir, "session.json"), "utf8"));
const p = s.positions[0];
const g = s.nominal.gyro, a = s.nominal.accel;
const lines = fs.readFileSync(path.join(dir, "imu.csv"), "utf8").split("\n");
const o = ["t,gx,gy,gz,ax,ay,az"];
for (const line of lines.slice(1)) {
  if (!line) continue;
  const v = line.split(",").map(Number);
  if (v[0] < p.start_s || v[0] > p.end_s) continue;
  const r = [v[0].toFixed(6)];
  for (let i = 0; i < 3; i++) r.push(((v[1 + i] - g.bias[i]) / g.scale_factor[i]).toPrecision(9));
  for (let i = 0; i < 3; i++) r.push(((v[4 + i] - a.bias[i]) / a.scale_factor[i]).toPrecision(9));
  o.push(r.join(","));
}
fs.writeFileSync(out, o.join("\n") + "\n");
console.log(`${out}: ${o.length - 1} samples of position ${p.label} (${p.start_s}-${p.end_s} s)`);
