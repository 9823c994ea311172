// SVG charts: the results' rate charts, a trial's belief, P_c and paths, and the live top view.
// Colours and fonts are written into the SVG (no CSS variables), so a downloaded chart looks the same.

import { pathOf, s, scale, ticks } from "./dom.js";

export const COLORS = {
  ego: "#1e5ae6",
  opponent: "#dc2828",
  egoPath: "#1e5ae6",
  opponentPath: "#dc2828",
  wall: "#4b5563",
  grid: "#e5e7eb",
  axis: "#9aa1ab",
  text: "#1f2328",
  muted: "#6b7280",
};
/** The chasers besides the participant's in a race against several, in start order: orange, green. */
export const OTHER_CHASER_COLORS = ["#eb8c00", "#28a046"];
export const CONTROLLER_COLORS = { conventional: "#8a8a8a", mixed: "#1e5ae6", safe: "#2e9e5b" };
export const LEVEL_COLORS = ["#3c9a3c", "#e6a028", "#aa5ac8"];
const OTHER_CONTROLLER = "#c07a2c";
const FONT = "font-family: system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif; font-size: 11px";

export function controllerColor(name) {
  return CONTROLLER_COLORS[name] || OTHER_CONTROLLER;
}

function frame(width, height, label) {
  const svg = s("svg", {
    xmlns: "http://www.w3.org/2000/svg", width, height, viewBox: `0 0 ${width} ${height}`, role: "img", "aria-label": label,
    style: FONT,
  });
  svg.append(s("rect", { x: 0, y: 0, width, height, fill: "#fff" }));
  return svg;
}

function text(x, y, content, attrs = {}) {
  return s("text", { x, y, fill: COLORS.text, ...attrs, text: content });
}

function yAxis(svg, sy, values, x0, x1, format) {
  for (const v of values) {
    svg.append(s("line", { stroke: COLORS.grid, x1: x0, x2: x1, y1: sy(v), y2: sy(v) }));
    svg.append(text(x0 - 6, sy(v) + 4, format(v), { "text-anchor": "end" }));
  }
}

function yTitle(svg, x, yMid, title) {
  svg.append(text(x, yMid, title, { transform: `rotate(-90 ${x} ${yMid})`, "text-anchor": "middle", "font-weight": 600 }));
}

function diamond(cx, cy, r = 5) {
  return s("path", { d: `M${cx},${cy - r}L${cx + r},${cy}L${cx},${cy + r}L${cx - r},${cy}Z`, fill: "#fff", stroke: "#111", "stroke-width": 1.3 });
}

const MIN_SLOT = 46; // px per bar: room for "100 %"
const MAX_SLOT = 96;
const MIN_GAP = 28;
const ABBREVIATIONS = { conventional: "conv", mixed: "mixed", safe: "safe" };

export function pText(p) {
  if (p === null || p === undefined) return "–";
  return p < 0.001 ? p.toExponential(1) : p < 0.01 ? p.toFixed(4) : p.toFixed(3);
}

/**
 * The paper's rate of a cell, drawn for simulated opponents only: the paper's human rates come from
 * its own participants, not a reference for these (null when there is none to draw).
 */
function paperRate(group, cellData, metric) {
  if (group.opponent === "human") return null;
  const rate = cellData.paper ? cellData.paper[metric] : null;
  return rate === null || rate === undefined ? null : rate;
}

/**
 * One rate for every group and controller: bars with 95 % Wilson whiskers, % labels, n, the paper's rate (◇)
 * and, for a tested rate, each pair's p-value under the group. Groups wrap into rows so that every bar has
 * room for its label: labels never overlap.
 */
export function rateChart(groups, metric, { width = 1200, title = metric, yTitle: axisTitle = "trials [%]" } = {}) {
  const controllers = groups.length ? groups[0].cells.map((c) => c.controller) : [];
  const left = 62;
  const right = 16;
  const plotW = width - left - right;
  const perRow = Math.max(1, Math.min(groups.length, Math.floor(plotW / (controllers.length * MIN_SLOT + MIN_GAP))));
  const groupW = plotW / perRow; // the groups share the width; each bar gets at least MIN_SLOT for its label
  const slot = Math.min(MAX_SLOT, (groupW - MIN_GAP) / controllers.length);
  const gap = groupW - controllers.length * slot;
  const rows = Math.max(1, Math.ceil(groups.length / perRow));
  const tested = groups.some((g) => g.tests.some((t) => t.metric === metric));
  const testLines = tested ? Math.max(1, ...groups.map((g) => g.tests.filter((t) => t.metric === metric).length)) : 0;
  // legend entries, wrapped onto as many lines as the width needs
  const entries = controllers.map((name) => [22 + 7 * name.length, (x, y) => [
    s("rect", { x, y: y - 10, width: 12, height: 12, fill: controllerColor(name) }),
    text(x + 16, y, name),
  ]]);
  entries.push([150, (x, y) => [
    s("line", { x1: x + 6, x2: x + 6, y1: y - 11, y2: y + 3, stroke: "#111", "stroke-width": 1.2 }),
    text(x + 14, y, "95 % Wilson interval"),
  ]]);
  if (groups.some((g) => g.cells.some((c) => paperRate(g, c, metric) !== null))) {
    entries.push([120, (x, y) => [diamond(x + 6, y - 4), text(x + 16, y, "the paper's rate")]]);
  }
  if (tested) entries.push([300, (x, y) => [text(x, y, "p: McNemar (pairs) or Fisher, trials as independent", { fill: COLORS.muted })]]);
  const legendNodes = [];
  let lx = left;
  let ly = 40;
  for (const [w, draw] of entries) {
    if (lx + w > width - right && lx > left) {
      lx = left;
      ly += 18;
    }
    legendNodes.push(...draw(lx, ly));
    lx += w;
  }
  const top = ly + 16;
  const plotH = 200;
  const rowH = 24 + plotH + 50 + testLines * 14;
  const height = top + rows * rowH + 18;
  const svg = frame(width, height, `${title} per group and controller`);
  svg.dataset.metric = metric;
  svg.append(text(left, 18, title, { "font-weight": 700, "font-size": "13px" }), ...legendNodes);
  svg.append(text(left + plotW / 2, height - 8, "group: simulated opponent kind, the humans pooled, each participant", {
    "text-anchor": "middle", "font-weight": 600,
  }));

  groups.forEach((group, g) => {
    const row = Math.floor(g / perRow);
    const col = g % perRow;
    const y0 = top + row * rowH + 24;
    const sy = scale(0, 1, y0 + plotH, y0);
    if (col === 0) {
      yAxis(svg, sy, [0, 0.25, 0.5, 0.75, 1], left, left + Math.min(groups.length - g, perRow) * groupW, (v) => `${Math.round(v * 100)} %`);
      yTitle(svg, 14, y0 + plotH / 2, axisTitle);
      svg.append(s("line", { stroke: COLORS.axis, x1: left, x2: left + Math.min(groups.length - g, perRow) * groupW, y1: sy(0), y2: sy(0) }));
    }
    const x0 = left + col * groupW + gap / 2;
    group.cells.forEach((cellData, b) => {
      const x = x0 + b * slot;
      const cx = x + slot / 2;
      const r = cellData.rates[metric];
      const paper = paperRate(group, cellData, metric);
      let labelTop = sy(0);
      if (cellData.n > 0) {
        const y = sy(r.rate);
        const rect = s("rect", {
          x: x + 5, y, width: slot - 10, height: Math.max(0, sy(0) - y), fill: controllerColor(cellData.controller),
          "data-group": group.group, "data-opponent": group.opponent, "data-controller": cellData.controller, "data-rate": r.rate,
        });
        rect.append(s("title", { text: `${group.group} ${cellData.controller}: ${r.count} of ${cellData.n} (${(100 * r.rate).toFixed(1)} %), 95 % CI ${(100 * r.ci_low).toFixed(1)}–${(100 * r.ci_high).toFixed(1)} %` }));
        svg.append(rect);
        svg.append(s("line", { x1: cx, x2: cx, y1: sy(r.ci_low), y2: sy(r.ci_high), stroke: "#111", "stroke-width": 1.2 }));
        for (const v of [r.ci_low, r.ci_high]) svg.append(s("line", { x1: cx - 5, x2: cx + 5, y1: sy(v), y2: sy(v), stroke: "#111", "stroke-width": 1.2 }));
        labelTop = sy(r.ci_high);
      }
      if (paper !== null) {
        const mark = diamond(cx, sy(paper));
        Object.assign(mark.dataset, { role: "paper", group: group.group, controller: cellData.controller });
        svg.append(mark);
        labelTop = Math.min(labelTop, sy(paper) - 5);
      }
      if (cellData.n > 0) {
        svg.append(text(cx, labelTop - 4, `${Math.round(100 * r.rate)} %`, { "text-anchor": "middle", "data-role": "label", "font-weight": 600 }));
      }
      svg.append(text(cx, sy(0) + 14, `n ${cellData.n}`, { "text-anchor": "middle", fill: COLORS.muted }));
    });
    const fits = Math.max(4, Math.floor((groupW - 8) / 7.5)); // characters of 11 px bold text in the group's width
    const shown = group.participant_id || (group.group === "human" ? "humans pooled" : group.group);
    const tail = Math.ceil((fits - 1) * 0.6); // a long id keeps its end, where ids usually differ
    const name = shown.length > fits ? `${shown.slice(0, fits - 1 - tail)}…${shown.slice(-tail)}` : shown;
    const label = text(x0 + (controllers.length * slot) / 2, sy(0) + 30, name, { "text-anchor": "middle", "font-weight": 600, "data-role": "group" });
    label.append(s("title", { text: group.group }));
    svg.append(label);
    group.tests
      .filter((t) => t.metric === metric)
      .forEach((t, i) => {
        const pair = group.cells.length > 2 ? `${ABBREVIATIONS[t.first] || t.first}–${ABBREVIATIONS[t.second] || t.second} ` : "";
        const line = text(x0 + (controllers.length * slot) / 2, sy(0) + 44 + i * 14, `${pair}p ${pText(t.p_value)}`, {
          "text-anchor": "middle", fill: t.p_value !== null && t.p_value < 0.05 ? "#b42318" : COLORS.muted,
          "data-group": group.group, "data-test": `${t.first}-${t.second}`, "data-p": t.p_value,
        });
        const how = t.method === "mcnemar" ? `exact McNemar on ${t.pairs} pairs` : "Fisher's exact test (no pairs)";
        line.append(s("title", { text: `${t.first} vs ${t.second}, ${how}${t.note ? `; ${t.note}` : ""}` }));
        svg.append(line);
      });
  });
  return svg;
}

const UP = "#1e5ae6";
const DOWN = "#c2410c";
const FLAT = "#8a8a8a";

function clamp01(v) {
  return Math.max(0, Math.min(1, v));
}

/**
 * The paired plot of one participant-level comparison: one line per participant from the first controller's rate
 * to the second's (blue up, orange down, grey level; overlapping lines darken), each controller's mean rate with
 * its 95 % t interval on top (black), the mean and median difference and the tests' p under the title.
 */
export function pairedChart(comparison, { width = 420, title = "" } = {}) {
  const { first, second, participants, summary } = comparison;
  const left = 62;
  const right = 24;
  const top = 88;
  const plotH = 230;
  const height = top + plotH + 64;
  const svg = frame(width, height, `${title}: ${first} vs ${second} by participant`);
  svg.dataset.metric = comparison.metric;
  svg.dataset.pair = `${first}-${second}`;
  const sy = scale(0, 1, top + plotH, top);
  const xs = [left + (width - left - right) * 0.25, left + (width - left - right) * 0.75];
  svg.append(text(left, 18, title, { "font-weight": 700, "font-size": "13px" }));
  const tests = Object.fromEntries(comparison.tests.map((t) => [t.method, t]));
  const mean = summary.difference_mean;
  const median = summary.difference_median;
  const signed = (v) => (v === null || v === undefined ? "–" : `${v >= 0 ? "+" : "−"}${Math.abs(100 * v).toFixed(1)}`);
  const range = (lo, hi) => (lo === null || lo === undefined ? "" : ` [${signed(lo)}, ${signed(hi)}]`);
  svg.append(text(left, 36, `n ${summary.n} · ${second} − ${first}: mean ${signed(mean.mean)}${range(mean.ci_low, mean.ci_high)} %`, { fill: COLORS.muted }));
  svg.append(text(left, 51, `median ${signed(median.median)}${range(median.ci_low, median.ci_high)} % (order statistics)`, { fill: COLORS.muted }));
  const p = (t) => (t.estimable ? `p ${pText(t.p_value)}` : "not estimable");
  const gee = tests.gee_logistic;
  const odds = gee.estimable ? `OR ${gee.odds_ratio.toFixed(2)} [${gee.ci_low.toFixed(2)}, ${gee.ci_high.toFixed(2)}] ` : "";
  const line = text(left, 66, `Wilcoxon ${p(tests.wilcoxon_signed_rank)} · sign ${p(tests.sign_test)} · GEE ${odds}${p(gee)}`, { fill: COLORS.muted, "data-role": "tests" });
  line.append(s("title", { text: comparison.tests.map((t) => `${t.method}: ${t.estimable ? `p = ${t.p_value}` : t.reason}`).join("\n") }));
  svg.append(line);
  yAxis(svg, sy, [0, 0.25, 0.5, 0.75, 1], left, width - right, (v) => `${Math.round(v * 100)} %`);
  yTitle(svg, 14, top + plotH / 2, `${comparison.metric} rate [%]`);
  svg.append(s("line", { stroke: COLORS.axis, x1: left, x2: width - right, y1: sy(0), y2: sy(0) }));
  for (const row of participants) {
    const [a, b] = [row.first.rate, row.second.rate];
    const color = b > a ? UP : b < a ? DOWN : FLAT;
    const g = s("g", { "data-participant": row.participant_id, "data-first": a, "data-second": b, "data-role": "participant" });
    g.append(
      s("line", { x1: xs[0], x2: xs[1], y1: sy(a), y2: sy(b), stroke: color, "stroke-width": 1.6, "stroke-opacity": 0.5 }),
      s("circle", { cx: xs[0], cy: sy(a), r: 3, fill: color, "fill-opacity": 0.6 }),
      s("circle", { cx: xs[1], cy: sy(b), r: 3, fill: color, "fill-opacity": 0.6 }),
      s("title", { text: `${row.participant_id}: ${first} ${row.first.count}/${row.first.n}, ${second} ${row.second.count}/${row.second.n} (${signed(row.difference)} %)` }),
    );
    svg.append(g);
  }
  const means = [summary.first_mean, summary.second_mean];
  const mx = [xs[0] - 14, xs[1] + 14]; // beside the participants' dots
  if (means.every((m) => m.mean !== null)) {
    svg.append(s("line", { x1: mx[0], x2: mx[1], y1: sy(means[0].mean), y2: sy(means[1].mean), stroke: "#111", "stroke-width": 3, "data-role": "mean" }));
  }
  means.forEach((m, i) => {
    if (m.mean === null) return;
    const x = mx[i];
    if (m.ci_low !== null) {
      svg.append(s("line", { x1: x, x2: x, y1: sy(clamp01(m.ci_low)), y2: sy(clamp01(m.ci_high)), stroke: "#111", "stroke-width": 1.6, "data-role": "mean-ci" }));
      for (const v of [m.ci_low, m.ci_high]) svg.append(s("line", { x1: x - 5, x2: x + 5, y1: sy(clamp01(v)), y2: sy(clamp01(v)), stroke: "#111", "stroke-width": 1.6 }));
    }
    svg.append(s("rect", { x: x - 5, y: sy(m.mean) - 5, width: 10, height: 10, fill: "#111", "data-role": "mean-point", "data-mean": m.mean }));
    svg.append(text(x + (i ? 9 : -9), sy(m.mean) + 4, `${Math.round(100 * m.mean)} %`, { "text-anchor": i ? "start" : "end", "font-weight": 600 }));
  });
  // participants on the same line: how many, over the middle of it (and over the mean line)
  const shared = new Map();
  for (const row of participants) {
    const key = `${row.first.rate},${row.second.rate}`;
    shared.set(key, (shared.get(key) || 0) + 1);
  }
  for (const [key, count] of shared) {
    if (count < 2) continue;
    const [a, b] = key.split(",").map(Number);
    svg.append(text((xs[0] + xs[1]) / 2, (sy(a) + sy(b)) / 2 - 4, `×${count}`, {
      "text-anchor": "middle", fill: COLORS.muted, stroke: "#fff", "stroke-width": 3, "paint-order": "stroke", "data-role": "shared",
    }));
  }
  [first, second].forEach((name, i) => {
    svg.append(s("rect", { x: xs[i] - 40, y: sy(0) + 10, width: 10, height: 10, fill: controllerColor(name) }));
    svg.append(text(xs[i] - 26, sy(0) + 19, name, { "font-weight": 600 }));
  });
  const legend = sy(0) + 44;
  let lx = left - 40;
  for (const [color, label] of [[UP, "up"], [DOWN, "down"], [FLAT, "level"]]) {
    svg.append(s("line", { x1: lx, x2: lx + 16, y1: legend - 4, y2: legend - 4, stroke: color, "stroke-width": 1.6 }), text(lx + 20, legend, label));
    lx += 30 + 6.5 * label.length;
  }
  svg.append(
    text(lx, legend, "(a participant)", { fill: COLORS.muted }),
    s("rect", { x: lx + 96, y: legend - 9, width: 10, height: 10, fill: "#111" }),
    text(lx + 110, legend, "mean, 95 % t interval"),
  );
  return svg;
}

/** Lines over time: series [{name, color, points: [[t, v], ...], step}], y in [yMin, yMax]. */
export function timeChart(series, { yMin = 0, yMax = 1, width = 720, height = 220, label = "over time", yTitle: title = "", yFormat = (v) => v.toFixed(1), tMax: tEnd, guides = [] } = {}) {
  const left = 62;
  const right = 130;
  const top = 12;
  const bottom = 40;
  const all = series.flatMap((line) => line.points.map((p) => p[0]));
  const tMax = tEnd ?? Math.max(1, ...all);
  const svg = frame(width, height, label);
  const sx = scale(0, tMax, left, width - right);
  const sy = scale(yMin, yMax, height - bottom, top);
  yAxis(svg, sy, ticks(yMin, yMax, 4), left, width - right, yFormat);
  if (title) yTitle(svg, 16, (top + height - bottom) / 2, title);
  svg.append(s("line", { stroke: COLORS.axis, x1: left, x2: width - right, y1: sy(yMin), y2: sy(yMin) }));
  if (yMin < 0) svg.append(s("line", { stroke: COLORS.axis, "stroke-dasharray": "2 3", x1: left, x2: width - right, y1: sy(0), y2: sy(0) }));
  for (const t of ticks(0, tMax, 8)) {
    svg.append(s("line", { stroke: COLORS.axis, x1: sx(t), x2: sx(t), y1: sy(yMin), y2: sy(yMin) + 4 }));
    svg.append(text(sx(t), height - bottom + 16, `${t}`, { "text-anchor": "middle" }));
  }
  svg.append(text((left + width - right) / 2, height - 6, "race time t [s]", { "text-anchor": "middle", "font-weight": 600 }));
  for (const guide of guides) {
    svg.append(s("line", { x1: left, x2: width - right, y1: sy(guide.value), y2: sy(guide.value), stroke: guide.color || "#444", "stroke-dasharray": "5 4" }));
  }
  const legend = [...series, ...guides.map((g) => ({ ...g, dashed: true }))];
  series.forEach((line) => {
    let points = line.points;
    if (line.step && points.length) {
      points = points.flatMap((p, k) => (k ? [[p[0], points[k - 1][1]], p] : [p]));
      points.push([tMax, points[points.length - 1][1]]);
    }
    svg.append(s("path", { d: pathOf(points, sx, sy), fill: "none", stroke: line.color, "stroke-width": line.width || 2, "data-series": line.key || line.name }));
  });
  legend.forEach((line, i) => {
    const y = top + 10 + i * 16;
    svg.append(s("line", { x1: width - right + 12, x2: width - right + 32, y1: y, y2: y, stroke: line.color, "stroke-width": line.dashed ? 1.5 : 3, "stroke-dasharray": line.dashed ? "5 4" : undefined }));
    svg.append(text(width - right + 36, y + 4, line.name));
  });
  return svg;
}

/**
 * Both robots' paths in the track frame [m] at equal scale on both axes, with the walls, the start (○),
 * the end (●) and a time mark every `markEvery` seconds. paths: {ego: [[t, x, y]...], opponent: [...]}.
 */
export function pathsChart(paths, track, { width = 900, names = { ego: "ego robot", opponent: "opponent" }, markEvery = 2 } = {}) {
  const others = paths.others || []; // the other chasers of a race against several, in start order
  const all = [...paths.ego, ...paths.opponent, ...others.flat()];
  const xs = all.map((p) => p[1]);
  const ys = all.map((p) => p[2]);
  const wallLow = track.y_min - track.robot_size / 2;
  const wallHigh = track.y_max + track.robot_size / 2;
  const xMin = Math.floor(Math.min(...xs) - 0.5);
  const xMax = Math.ceil(Math.max(...xs) + 0.5);
  const yLow = Math.min(wallLow, ...ys) - 0.15;
  const yHigh = Math.max(wallHigh, ...ys) + 0.15;
  const left = 62;
  const right = 16;
  const top = 34;
  const bottom = 40;
  const metre = (width - left - right) / (xMax - xMin);
  const plotH = (yHigh - yLow) * metre;
  const height = Math.round(top + plotH + bottom);
  const svg = frame(width, height, "paths of both robots (equal scale)");
  const sx = scale(xMin, xMax, left, width - right);
  const sy = (y) => top + (yHigh - y) * metre;
  for (const x of ticks(xMin, xMax, 12)) {
    svg.append(s("line", { stroke: COLORS.grid, x1: sx(x), x2: sx(x), y1: sy(yHigh), y2: sy(yLow) }));
    svg.append(text(sx(x), sy(yLow) + 14, `${x}`, { "text-anchor": "middle" }));
  }
  svg.append(text((left + width - right) / 2, height - 6, "x along the track [m]", { "text-anchor": "middle", "font-weight": 600 }));
  for (const y of [track.y_min, (track.y_min + track.y_max) / 2, track.y_max]) {
    svg.append(s("line", { stroke: COLORS.grid, "stroke-dasharray": "3 3", x1: sx(xMin), x2: sx(xMax), y1: sy(y), y2: sy(y) }));
    svg.append(text(left - 6, sy(y) + 4, y.toFixed(2), { "text-anchor": "end" }));
  }
  yTitle(svg, 14, top + plotH / 2, "y [m]");
  for (const y of [wallLow, wallHigh]) {
    svg.append(s("line", { stroke: COLORS.wall, x1: sx(xMin), x2: sx(xMax), y1: sy(y), y2: sy(y), "stroke-width": 2.5, "data-role": "wall" }));
  }
  others.forEach((points, i) => {
    const color = OTHER_CHASER_COLORS[i % OTHER_CHASER_COLORS.length];
    if (!points.length) return;
    svg.append(s("path", { d: pathOf(points.map((p) => [p[1], p[2]]), sx, sy), fill: "none", stroke: color, "stroke-width": 2.2, "data-role": `other-${i + 1}` }));
    const [first, last] = [points[0], points[points.length - 1]];
    svg.append(s("circle", { cx: sx(first[1]), cy: sy(first[2]), r: 4.5, fill: "#fff", stroke: color, "stroke-width": 2 }));
    svg.append(s("circle", { cx: sx(last[1]), cy: sy(last[2]), r: 4.5, fill: color }));
  });
  for (const role of ["opponent", "ego"]) {
    const color = role === "ego" ? COLORS.egoPath : COLORS.opponentPath;
    const points = paths[role];
    if (!points.length) continue;
    svg.append(s("path", { d: pathOf(points.map((p) => [p[1], p[2]]), sx, sy), fill: "none", stroke: color, "stroke-width": 2.2, "data-role": role }));
    const first = points[0];
    const last = points[points.length - 1];
    svg.append(s("circle", { cx: sx(first[1]), cy: sy(first[2]), r: 4.5, fill: "#fff", stroke: color, "stroke-width": 2 }));
    svg.append(s("circle", { cx: sx(last[1]), cy: sy(last[2]), r: 4.5, fill: color }));
    let next = markEvery;
    for (const [t, x, y] of points) {
      if (t + 1e-9 < next) continue;
      svg.append(s("circle", { cx: sx(x), cy: sy(y), r: 2.5, fill: color, "data-mark": role }));
      if (role === "ego") svg.append(text(sx(x), sy(y) - 6, `${Math.round(t)} s`, { "text-anchor": "middle", "font-size": "10px", fill: COLORS.muted }));
      next += markEvery;
    }
  }
  svg.geometry = { sx, sy, metre, track };
  svg.append(s("g", { "data-role": "cursor" }));
  // legend
  let lx = left;
  const entries = [
    ["ego", COLORS.egoPath, names.ego],
    ["opponent", COLORS.opponentPath, names.opponent],
    ...others.map((_, i) => [`other-${i + 1}`, OTHER_CHASER_COLORS[i % OTHER_CHASER_COLORS.length], (names.others || [])[i] || `chaser ${i + 2}`]),
  ];
  for (const [, color, name] of entries) {
    svg.append(s("line", { x1: lx, x2: lx + 20, y1: 14, y2: 14, stroke: color, "stroke-width": 3 }));
    svg.append(text(lx + 24, 18, name));
    lx += 34 + 6.5 * name.length;
  }
  svg.append(s("line", { x1: lx, x2: lx + 20, y1: 14, y2: 14, stroke: COLORS.wall, "stroke-width": 2.5 }));
  svg.append(text(lx + 24, 18, "walls"));
  lx += 70;
  svg.append(s("circle", { cx: lx + 4, cy: 14, r: 4, fill: "#fff", stroke: COLORS.text, "stroke-width": 1.5 }));
  svg.append(text(lx + 12, 18, "start"));
  svg.append(s("circle", { cx: lx + 54, cy: 14, r: 4, fill: COLORS.text }));
  svg.append(text(lx + 62, 18, "end"));
  svg.append(s("circle", { cx: lx + 98, cy: 14, r: 2.5, fill: COLORS.text }));
  svg.append(text(lx + 105, 18, `every ${markEvery} s (labelled on the ego path)`));
  return svg;
}

function niceLength(target) {
  return [0.5, 1, 2, 5, 10, 20, 50].find((v) => v >= target) || 100;
}

/**
 * A live session's top view at equal scale: a window along the track wide enough for both robots (at least
 * `minSpan` m), the walls, both 0.3 m robots with their heading, a scale bar and the window's x range [m].
 */
export function topView(robots, track, { width = 420, minSpan = 6, paused = false } = {}) {
  const wallLow = track.y_min - track.robot_size / 2;
  const wallHigh = track.y_max + track.robot_size / 2;
  const others = robots.others || []; // the other chasers of a race against several
  const xs = [robots.ego.x, robots.opponent.x, ...others.map((o) => o.x)];
  const span = Math.max(minSpan, Math.max(...xs) - Math.min(...xs) + 2);
  const centre = (Math.max(...xs) + Math.min(...xs)) / 2;
  const xMin = centre - span / 2;
  const xMax = centre + span / 2;
  const ys = [robots.ego.y, robots.opponent.y, ...others.map((o) => o.y)];
  const yLow = Math.min(wallLow, ...ys) - 0.2;
  const yHigh = Math.max(wallHigh, ...ys) + 0.2;
  const metre = width / span;
  const plotH = (yHigh - yLow) * metre;
  const height = Math.round(plotH + 24);
  const svg = frame(width, height, "top view of both robots");
  svg.dataset.xMin = xMin.toFixed(2);
  svg.dataset.xMax = xMax.toFixed(2);
  const sx = (x) => (x - xMin) * metre;
  const sy = (y) => (yHigh - y) * metre;
  svg.append(s("rect", { x: 0, y: sy(wallHigh), width, height: sy(wallLow) - sy(wallHigh), fill: paused ? "#fdf0d5" : "#f3f4f6" }));
  const step = span > 24 ? 5 : span > 12 ? 2 : 1;
  svg.dataset.grid = step;
  for (let x = Math.ceil(xMin / step) * step; x <= xMax; x += step) {
    svg.append(s("line", { x1: sx(x), x2: sx(x), y1: sy(wallLow), y2: sy(wallHigh), stroke: "#dfe2e6" }));
  }
  const middle = (track.y_min + track.y_max) / 2;
  svg.append(s("line", { x1: 0, x2: width, y1: sy(middle), y2: sy(middle), stroke: "#c4c8ce", "stroke-dasharray": "6 6" }));
  for (const y of [wallLow, wallHigh]) svg.append(s("line", { x1: 0, x2: width, y1: sy(y), y2: sy(y), stroke: COLORS.wall, "stroke-width": 2 }));
  const size = Math.max(6, track.robot_size * metre);
  const drawn = [
    ["ego", robots.ego, COLORS.ego],
    ["opponent", robots.opponent, COLORS.opponent],
    ...others.map((o, i) => [`chaser-${o.chaser}`, o, OTHER_CHASER_COLORS[i % OTHER_CHASER_COLORS.length]]),
  ];
  for (const [role, robot, colour] of drawn) {
    const angle = (-robot.theta * 180) / Math.PI;
    const cx = sx(robot.x);
    const cy = sy(robot.y);
    const group = s("g", { transform: `rotate(${angle.toFixed(1)} ${cx.toFixed(1)} ${cy.toFixed(1)})` });
    group.append(s("rect", { x: cx - size / 2, y: cy - size / 2, width: size, height: size, fill: colour, "data-role": role, "data-x": robot.x }));
    group.append(s("path", { d: `M${cx + size / 2},${cy}L${cx},${cy - size / 4}L${cx},${cy + size / 4}Z`, fill: "#fff" }));
    svg.append(group);
  }
  // scale bar and the window's x range, under the track
  const bar = niceLength(span / 6);
  const by = height - 8;
  svg.append(s("line", { x1: 8, x2: 8 + bar * metre, y1: by, y2: by, stroke: COLORS.text, "stroke-width": 2, "data-role": "scale" }));
  for (const x of [8, 8 + bar * metre]) svg.append(s("line", { x1: x, x2: x, y1: by - 4, y2: by + 1, stroke: COLORS.text, "stroke-width": 2 }));
  svg.append(text(14 + bar * metre, by + 4, `${bar} m`, { "data-role": "scale-label" }));
  svg.append(text(width - 6, by + 4, `x ${xMin.toFixed(1)} … ${xMax.toFixed(1)} m  →`, { "text-anchor": "end", fill: COLORS.muted }));
  return svg;
}

/** A standalone SVG document of `svg` (for downloads). */
export function svgText(svg) {
  return `<?xml version="1.0" encoding="UTF-8"?>\n${new XMLSerializer().serializeToString(svg)}`;
}

/** `svg` drawn into a PNG blob at `ratio` times its size. */
export function pngBlob(svg, ratio = 2) {
  return new Promise((resolve, reject) => {
    const width = Number(svg.getAttribute("width"));
    const height = Number(svg.getAttribute("height"));
    const image = new Image();
    image.onload = () => {
      const canvas = document.createElement("canvas");
      canvas.width = width * ratio;
      canvas.height = height * ratio;
      const context = canvas.getContext("2d");
      context.fillStyle = "#fff";
      context.fillRect(0, 0, canvas.width, canvas.height);
      context.drawImage(image, 0, 0, canvas.width, canvas.height);
      canvas.toBlob((blob) => (blob ? resolve(blob) : reject(new Error("PNG encoding failed"))), "image/png");
    };
    image.onerror = () => reject(new Error("the chart could not be drawn as PNG"));
    image.src = `data:image/svg+xml;charset=utf-8,${encodeURIComponent(svgText(svg))}`;
  });
}

const PLAN_COLORS = { best: "#dc1e1e", fail_safe: "#141414", mixed: "#1e5ae6" };

function robotAt(geometry, role, x, y, theta, color = COLORS[role]) {
  const { sx, sy, metre, track } = geometry;
  const size = Math.max(5, track.robot_size * metre);
  const cx = sx(x);
  const cy = sy(y);
  const group = s("g", { transform: `rotate(${((-theta * 180) / Math.PI).toFixed(1)} ${cx.toFixed(1)} ${cy.toFixed(1)})` });
  group.append(s("rect", { x: cx - size / 2, y: cy - size / 2, width: size, height: size, fill: color, "data-role": `${role}-now` }));
  group.append(s("path", { d: `M${cx + size / 2},${cy}L${cx},${cy - size / 4}L${cx},${cy + size / 4}Z`, fill: "#fff" }));
  return group;
}

/**
 * A timeline in race seconds under a paths chart: drag it, or play it, to put both robots where they were at
 * that time and draw the ego's three references of the decision then (best, fail-safe, mixed). rows (ticks) and
 * decisions as the telemetry endpoint gives them; returns the timeline's element.
 */
export function pathsTimeline(chart, rows, decisions, { dt = 0.2, others = [] } = {}) {
  const width = Number(chart.getAttribute("width"));
  const left = 62;
  const right = 16;
  const tMax = Math.max(dt, ...rows.map((t) => t.t));
  const svg = frame(width, 44, "timeline of the paths view");
  svg.dataset.role = "timeline";
  const sx = scale(0, tMax, left, width - right);
  svg.append(s("line", { x1: sx(0), x2: sx(tMax), y1: 14, y2: 14, stroke: COLORS.axis, "stroke-width": 4, "stroke-linecap": "round" }));
  for (const t of ticks(0, tMax, 10)) {
    svg.append(s("line", { x1: sx(t), x2: sx(t), y1: 18, y2: 23, stroke: COLORS.axis }));
    svg.append(text(sx(t), 34, `${t} s`, { "text-anchor": "middle" }));
  }
  const handle = s("circle", { cx: sx(0), cy: 14, r: 7, fill: COLORS.ego, stroke: "#fff", "stroke-width": 2, "data-role": "handle" });
  svg.append(handle);
  const readout = text(left - 12, 18, "", { "text-anchor": "end", "font-weight": 600, "data-role": "readout" });
  svg.append(readout);
  const cursor = chart.querySelector("[data-role=cursor]");
  const geometry = chart.geometry;
  function show(time) {
    const t = Math.min(tMax, Math.max(0, time));
    handle.setAttribute("cx", sx(t));
    readout.textContent = `${t.toFixed(1)} s`;
    svg.dataset.t = t.toFixed(2);
    const tick = [...rows].reverse().find((row) => row.t <= t + 1e-9) || rows[0];
    const decision = [...decisions].reverse().find((d) => d.t <= t + 1e-9);
    const nodes = [];
    if (decision) {
      for (const [name, color] of Object.entries(PLAN_COLORS)) {
        const points = decision[name] || [];
        if (points.length) {
          nodes.push(s("path", { d: pathOf(points, geometry.sx, geometry.sy), fill: "none", stroke: color, "stroke-width": 1.6, "stroke-dasharray": name === "mixed" ? undefined : "4 3", "data-plan": name }));
        }
      }
    }
    if (tick) {
      others.forEach((index, i) => {
        const [x, y, theta] = tick.chasers[index];
        nodes.push(robotAt(geometry, `other-${i + 1}`, x, y, theta, OTHER_CHASER_COLORS[i % OTHER_CHASER_COLORS.length]));
      });
      nodes.push(robotAt(geometry, "opponent", tick.opponent_x, tick.opponent_y, tick.opponent_theta));
      nodes.push(robotAt(geometry, "ego", tick.ego_x, tick.ego_y, tick.ego_theta));
    }
    cursor.replaceChildren(...nodes);
  }
  function timeAt(event) {
    const box = svg.getBoundingClientRect();
    const x = ((event.clientX - box.left) * width) / box.width;
    return ((x - left) / (width - left - right)) * tMax;
  }
  let dragging = false;
  svg.addEventListener("pointerdown", (event) => {
    dragging = true;
    svg.setPointerCapture(event.pointerId);
    show(timeAt(event));
  });
  svg.addEventListener("pointermove", (event) => dragging && show(timeAt(event)));
  svg.addEventListener("pointerup", () => (dragging = false));
  svg.style.cursor = "pointer";
  svg.show = show;
  show(0);
  return svg;
}
