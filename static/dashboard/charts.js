// SVG charts: the study's blocking rates, a trial's belief and P_c, paths, and the live top view.

import { pathOf, s, scale, ticks } from "./dom.js";

const CONTROLLER_COLORS = { conventional: "var(--conventional)", mixed: "var(--mixed)", safe: "var(--safe)" };
const LEVEL_COLORS = ["var(--level0)", "var(--level1)", "var(--level2)"];

function frame(width, height, label) {
  return s("svg", { width, height, viewBox: `0 0 ${width} ${height}`, role: "img", "aria-label": label });
}

function yAxis(svg, sy, values, x0, x1, format) {
  for (const v of values) {
    svg.append(s("line", { class: "gridline", x1: x0, x2: x1, y1: sy(v), y2: sy(v) }));
    svg.append(s("text", { x: x0 - 6, y: sy(v) + 4, "text-anchor": "end", text: format(v) }));
  }
}

/** The paper's result figure: blocking rate of each controller for each opponent group, 95 % CI whiskers. */
export function blockingChart(groups) {
  const barW = 30;
  const groupW = 2 * barW + 40;
  const left = 48;
  const top = 44;
  const plotH = 220;
  const width = Math.max(360, left + groups.length * groupW + 20);
  const height = top + plotH + 56;
  const svg = frame(width, height, "blocking rate per opponent and controller");
  const sy = scale(0, 1, top + plotH, top);
  yAxis(svg, sy, [0, 0.2, 0.4, 0.6, 0.8, 1], left, width - 10, (v) => `${Math.round(v * 100)} %`);
  svg.append(s("line", { class: "axis", x1: left, x2: width - 10, y1: sy(0), y2: sy(0) }));
  groups.forEach((group, g) => {
    const x0 = left + 20 + g * groupW;
    group.bars.forEach((bar, b) => {
      const x = x0 + b * barW;
      const color = CONTROLLER_COLORS[bar.controller] || "#999";
      if (bar.n > 0) {
        const y = sy(bar.blocking_rate);
        const rect = s("rect", {
          x: x + 2, y, width: barW - 4, height: sy(0) - y, fill: color,
          "data-opponent": group.opponent, "data-controller": bar.controller, "data-rate": bar.blocking_rate,
        });
        rect.append(s("title", { text: `${group.opponent} ${bar.controller}: ${(100 * bar.blocking_rate).toFixed(1)} % of ${bar.n}` }));
        svg.append(rect);
        const cx = x + barW / 2;
        svg.append(s("line", { x1: cx, x2: cx, y1: sy(bar.ci_low), y2: sy(bar.ci_high), stroke: "#111", "stroke-width": 1.2 }));
        for (const v of [bar.ci_low, bar.ci_high]) {
          svg.append(s("line", { x1: cx - 5, x2: cx + 5, y1: sy(v), y2: sy(v), stroke: "#111", "stroke-width": 1.2 }));
        }
        svg.append(s("text", { x: cx, y: sy(bar.ci_high) - 5, "text-anchor": "middle", text: `${Math.round(100 * bar.blocking_rate)}` }));
      }
      if (bar.paper !== null && bar.paper !== undefined) {
        const cx = x + barW / 2;
        const py = sy(bar.paper);
        svg.append(s("path", { d: `M${cx},${py - 5}L${cx + 5},${py}L${cx},${py + 5}L${cx - 5},${py}Z`, fill: "#fff", stroke: "#111" }));
      }
      svg.append(s("text", { x: x + barW / 2, y: sy(0) + 14, "text-anchor": "middle", class: "muted", text: `n=${bar.n}` }));
    });
    svg.append(s("text", { x: x0 + barW, y: sy(0) + 32, "text-anchor": "middle", "font-weight": 600, text: group.opponent }));
  });
  let lx = left;
  for (const [name, color] of Object.entries(CONTROLLER_COLORS)) {
    svg.append(s("rect", { x: lx, y: 8, width: 12, height: 12, fill: color }));
    svg.append(s("text", { x: lx + 16, y: 18, text: name }));
    lx += 100;
  }
  svg.append(s("path", { d: `M${lx + 6},${9}L${lx + 11},${14}L${lx + 6},${19}L${lx + 1},${14}Z`, fill: "#fff", stroke: "#111" }));
  svg.append(s("text", { x: lx + 16, y: 18, text: "paper" }));
  return svg;
}

/** Lines over time: series [{name, color, points: [[t, v], ...], step}], y in [0, yMax]. */
export function timeChart(series, { yMax = 1, width = 640, height = 220, label = "over time", yFormat = (v) => v.toFixed(1) } = {}) {
  const left = 44;
  const right = 110;
  const top = 12;
  const bottom = 30;
  const all = series.flatMap((line) => line.points.map((p) => p[0]));
  const tMax = Math.max(1, ...all);
  const svg = frame(width, height, label);
  const sx = scale(0, tMax, left, width - right);
  const sy = scale(0, yMax, height - bottom, top);
  yAxis(svg, sy, ticks(0, yMax, 4), left, width - right, yFormat);
  for (const t of ticks(0, tMax, 8)) {
    svg.append(s("text", { x: sx(t), y: height - bottom + 16, "text-anchor": "middle", text: `${t}` }));
  }
  svg.append(s("text", { x: width - right, y: height - 4, "text-anchor": "end", text: "t [s]" }));
  series.forEach((line, i) => {
    let points = line.points;
    if (line.step && points.length) {
      points = points.flatMap((p, k) => (k ? [[p[0], points[k - 1][1]], p] : [p]));
      points.push([tMax, points[points.length - 1][1]]);
    }
    svg.append(s("path", { d: pathOf(points, sx, sy), fill: "none", stroke: line.color, "stroke-width": line.width || 2, "data-series": line.name }));
    svg.append(s("line", { x1: width - right + 10, x2: width - right + 28, y1: top + 10 + i * 16, y2: top + 10 + i * 16, stroke: line.color, "stroke-width": 3 }));
    svg.append(s("text", { x: width - right + 32, y: top + 14 + i * 16, text: line.name }));
  });
  return svg;
}

export { LEVEL_COLORS };

/** Both robots' paths in the track frame [m], with the walls. paths: {ego: [[x, y]...], opponent: [...]}. */
export function pathsChart(paths, track, { width = 640, height = 200 } = {}) {
  const xs = [...paths.ego, ...paths.opponent].map((p) => p[0]);
  const xMin = Math.min(...xs) - 0.5;
  const xMax = Math.max(...xs) + 0.5;
  const wallLow = track.y_min - track.robot_size / 2;
  const wallHigh = track.y_max + track.robot_size / 2;
  const left = 40;
  const svg = frame(width, height, "paths of both robots");
  const sx = scale(xMin, xMax, left, width - 10);
  const sy = scale(wallLow - 0.1, wallHigh + 0.1, height - 26, 8);
  for (const x of ticks(xMin, xMax, 10)) {
    svg.append(s("line", { class: "gridline", x1: sx(x), x2: sx(x), y1: sy(wallLow), y2: sy(wallHigh) }));
    svg.append(s("text", { x: sx(x), y: height - 10, "text-anchor": "middle", text: `${x}` }));
  }
  for (const y of [wallLow, wallHigh]) {
    svg.append(s("line", { class: "axis", x1: sx(xMin), x2: sx(xMax), y1: sy(y), y2: sy(y), "stroke-width": 2 }));
  }
  for (const y of [track.y_min, (track.y_min + track.y_max) / 2, track.y_max]) {
    svg.append(s("line", { class: "gridline", x1: sx(xMin), x2: sx(xMax), y1: sy(y), y2: sy(y) }));
    svg.append(s("text", { x: left - 4, y: sy(y) + 4, "text-anchor": "end", text: y.toFixed(2) }));
  }
  for (const [role, color] of [["opponent", "var(--opponent)"], ["ego", "var(--ego)"]]) {
    svg.append(s("path", { d: pathOf(paths[role], sx, sy), fill: "none", stroke: color, "stroke-width": 2, "data-role": role }));
    const last = paths[role][paths[role].length - 1];
    if (last) svg.append(s("circle", { cx: sx(last[0]), cy: sy(last[1]), r: 4, fill: color }));
  }
  return svg;
}

/** A small top view of a live session: the track around the robots, both 0.3 m squares. */
export function topView(session, track, { width = 330, height = 110 } = {}) {
  const centre = (session.ego.x + session.opponent.x) / 2;
  const xMin = centre - 3;
  const xMax = centre + 3;
  const wallLow = track.y_min - track.robot_size / 2;
  const wallHigh = track.y_max + track.robot_size / 2;
  const svg = frame(width, height, "top view");
  const sx = scale(xMin, xMax, 0, width);
  const sy = scale(wallLow - 0.15, wallHigh + 0.15, height, 0);
  const metre = sx(1) - sx(0);
  svg.append(s("rect", { x: 0, y: sy(wallHigh), width, height: sy(wallLow) - sy(wallHigh), fill: "#f3f4f6" }));
  for (let x = Math.ceil(xMin); x <= xMax; x += 1) {
    svg.append(s("line", { x1: sx(x), x2: sx(x), y1: sy(wallLow), y2: sy(wallHigh), stroke: "#dfe2e6" }));
  }
  const middle = (track.y_min + track.y_max) / 2;
  svg.append(s("line", { x1: 0, x2: width, y1: sy(middle), y2: sy(middle), stroke: "#c4c8ce", "stroke-dasharray": "6 6" }));
  for (const y of [wallLow, wallHigh]) svg.append(s("line", { x1: 0, x2: width, y1: sy(y), y2: sy(y), stroke: "#6b7280", "stroke-width": 2 }));
  const size = track.robot_size * metre;
  for (const [role, color] of [["ego", "var(--ego)"], ["opponent", "var(--opponent)"]]) {
    const robot = session[role];
    const angle = (-robot.theta * 180) / Math.PI;
    svg.append(
      s("rect", {
        x: sx(robot.x) - size / 2, y: sy(robot.y) - size / 2, width: size, height: size, fill: color,
        transform: `rotate(${angle.toFixed(1)} ${sx(robot.x).toFixed(1)} ${sy(robot.y).toFixed(1)})`, "data-role": role,
      }),
    );
  }
  return svg;
}
