// Trajectory and CSV text to columns, in the browser (the API serves the files as they are).

// TUM (t x y z qx qy qz qw), KITTI poses (12 numbers, no stamps) or EuRoC CSV (ns, x, y, z, ...).
export function parseTrajectory(text) {
  const out = { t: [], x: [], y: [], z: [] };
  for (const line of text.split(/\r?\n/)) {
    const s = line.trim();
    if (!s || s.startsWith("#") || /^[a-z_#]/i.test(s)) continue;
    const v = s.split(/[\s,]+/).map(Number);
    if (v.some(Number.isNaN)) continue;
    if (v.length === 12) {
      out.t.push(out.t.length); out.x.push(v[3]); out.y.push(v[7]); out.z.push(v[11]);
    } else if (v.length >= 8) {
      const t = s.includes(",") && v[0] > 1e12 ? v[0] * 1e-9 : v[0];
      out.t.push(t); out.x.push(v[1]); out.y.push(v[2]); out.z.push(v[3]);
    }
  }
  return out;
}

// Apply an evaluation's alignment (4x4 matrix and scale: p' = s R p + t) to positions.
export function transformed(traj, matrix, scale = 1) {
  const out = { t: traj.t, x: [], y: [], z: [] };
  for (let i = 0; i < traj.x.length; i++) {
    const p = [traj.x[i] * scale, traj.y[i] * scale, traj.z[i] * scale];
    const [x, y, z] = [0, 1, 2].map((r) => matrix[r][0] * p[0] + matrix[r][1] * p[1]
      + matrix[r][2] * p[2] + matrix[r][3]);
    out.x.push(x); out.y.push(y); out.z.push(z);
  }
  return out;
}

// One CSV line to its cells; a quoted cell may hold commas and doubled quotes ("").
function csvCells(line) {
  if (!line.includes('"')) return line.split(",");
  const cells = [];
  let cell = "", quoted = false;
  for (let i = 0; i < line.length; i++) {
    const c = line[i];
    if (quoted && c === '"' && line[i + 1] === '"') { cell += '"'; i++; }
    else if (c === '"') quoted = !quoted;
    else if (c === "," && !quoted) { cells.push(cell); cell = ""; }
    else cell += c;
  }
  cells.push(cell);
  return cells;
}

// CSV with a header row to an array of objects; numeric fields become numbers.
export function parseCsv(text) {
  const lines = text.trim().split(/\r?\n/);
  if (lines.length < 2) return [];
  const header = csvCells(lines[0]);
  return lines.slice(1).map((line) => {
    const cells = csvCells(line);
    const row = {};
    header.forEach((name, i) => {
      const cell = cells[i] ?? "";
      row[name] = cell !== "" && !Number.isNaN(Number(cell)) ? Number(cell) : cell;
    });
    return row;
  });
}
