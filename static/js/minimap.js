// A small top view of the race drawn from the state message (a canvas beside the HUD; the whole
// view when the server runs without Viser). Paper colours: ego blue, opponent red; best red,
// fail-safe black, mixed blue. In a race against several chasers the participant's robot is red
// and the other chasers orange and green in start order (app/viz/scene.py's colours).

/** The default track (SPEC.md); the page passes the server's from /api/me/setup. */
export const DEFAULT_TRACK = Object.freeze({ y_min: 0.65, y_max: 2.35, robot_size: 0.3 });
const BEHIND_M = 2.0;
const CONTACT_COLOUR = "#e8a317";
/** The chasers besides the participant's, in start order: orange, green. */
export const OTHER_CHASER_COLOURS = Object.freeze(["#eb8c00", "#28a046"]);

/** What the participant is told while their robot touches a wall (state.wall_contact), or "". */
export function wallContactText(side) {
  if (side > 0) return "Touching the left wall";
  if (side < 0) return "Touching the right wall";
  return "";
}
const AHEAD_M = 8.0;

/**
 * Draw `state` into `canvas`: the track window from 2 m behind to 8 m ahead of the opponent.
 * `poses` ({ ego, opponent }, default the state's) are where the robots are drawn: the page
 * passes the poses on the current arcs (motion.js) so that they move at the frame rate.
 */
export function drawMinimap(canvas, state, track = DEFAULT_TRACK, poses = null) {
  const drawn = poses || { ego: state.ego, opponent: state.opponent, chasers: state.chasers || [] };
  const TRACK = { yMin: track.y_min, yMax: track.y_max, robot: track.robot_size };
  const ctx = canvas.getContext("2d");
  const { width, height } = canvas;
  ctx.clearRect(0, 0, width, height);
  if (!state) return;
  const x0 = drawn.opponent.x - BEHIND_M;
  const scale = width / (BEHIND_M + AHEAD_M);
  const yMid = (TRACK.yMin + TRACK.yMax) / 2;
  const px = (x) => (x - x0) * scale;
  const py = (y) => height / 2 - (y - yMid) * scale;

  ctx.fillStyle = "#f4f4f0";
  ctx.fillRect(0, py(TRACK.yMax + TRACK.robot / 2), width, (TRACK.yMax - TRACK.yMin + TRACK.robot) * scale);
  const walls = [
    [TRACK.yMin - TRACK.robot / 2, -1],
    [TRACK.yMax + TRACK.robot / 2, 1],
  ];
  for (const [y, side] of walls) {
    const touched = state.wall_contact === side; // the wall the participant's robot touches flashes
    ctx.strokeStyle = touched ? CONTACT_COLOUR : "#777";
    ctx.lineWidth = touched ? 6 : 2;
    line(ctx, 0, py(y), width, py(y));
  }
  ctx.setLineDash([6, 6]);
  ctx.lineWidth = 1;
  line(ctx, 0, py(yMid), width, py(yMid));
  ctx.setLineDash([]);

  if (state.phase === "running" || state.phase === "finished") {
    const colours = { best: "#dc1e1e", fail_safe: "#141414", mixed: "#1e5ae6" };
    for (const [name, colour] of Object.entries(colours)) {
      const points = state[name] || [];
      if (points.length < 2) continue;
      ctx.strokeStyle = colour;
      ctx.lineWidth = 2;
      ctx.beginPath();
      points.forEach(([x, y], i) => (i ? ctx.lineTo(px(x), py(y)) : ctx.moveTo(px(x), py(y))));
      ctx.stroke();
    }
  }
  ctx.strokeStyle = "#c8c8c8";
  ctx.lineWidth = 1;
  for (let x = Math.ceil(x0); x <= x0 + BEHIND_M + AHEAD_M; x += 1) {
    line(ctx, px(x), py(TRACK.yMax + TRACK.robot / 2), px(x), py(TRACK.yMin - TRACK.robot / 2));
  }
  robot(ctx, drawn.ego, "#1e5ae6", px, py, TRACK.robot * scale);
  let other = 0;
  (drawn.chasers || []).forEach((pose, i) => {
    if (i === state.own_chaser) return; // the participant's robot is the opponent
    robot(ctx, pose, OTHER_CHASER_COLOURS[other++ % OTHER_CHASER_COLOURS.length], px, py, TRACK.robot * scale);
  });
  robot(ctx, drawn.opponent, "#dc2828", px, py, TRACK.robot * scale);
}

function line(ctx, x1, y1, x2, y2) {
  ctx.beginPath();
  ctx.moveTo(x1, y1);
  ctx.lineTo(x2, y2);
  ctx.stroke();
}

function robot(ctx, pose, colour, px, py, side) {
  ctx.save();
  ctx.translate(px(pose.x), py(pose.y));
  ctx.rotate(-pose.theta);
  ctx.fillStyle = colour;
  ctx.fillRect(-side / 2, -side / 2, side, side);
  ctx.fillStyle = "#fff"; // the front
  ctx.fillRect(side * 0.15, -side * 0.35, side * 0.3, side * 0.7);
  ctx.restore();
}
