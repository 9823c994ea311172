// Motion between ticks, as app/viz/motion.py computes it: each robot moves along the exact arc
// of the (v, w) its step applied, from the step's start pose; the view samples the arc at its
// own frame rate and holds the end pose if the next message is late (it never extrapolates).

/** Pose after `elapsed` [s] on the arc of segment { x, y, theta, v, w }, y held in [yMin, yMax]. */
export function poseAfter(segment, elapsed, yMin = -Infinity, yMax = Infinity) {
  const { x, y, theta, v, w } = segment;
  let px;
  let py;
  if (Math.abs(w) < 1e-9) {
    px = x + v * elapsed * Math.cos(theta);
    py = y + v * elapsed * Math.sin(theta);
  } else {
    const next = theta + w * elapsed;
    const radius = v / w;
    px = x + radius * (Math.sin(next) - Math.sin(theta));
    py = y - radius * (Math.cos(next) - Math.cos(theta));
  }
  return { x: px, y: Math.min(Math.max(py, yMin), yMax), theta: theta + w * elapsed };
}

/**
 * Where the robots are `nowMs` after a motion { duration [s], ego, opponent, chasers } arrived at
 * `arrivedMs` (both on performance.now()'s clock): { ego, opponent, chasers } poses (`chasers`:
 * every chaser of a race against several, in start order; else empty).
 */
export function posesAt(motion, arrivedMs, nowMs, track) {
  const elapsed = Math.min(Math.max((nowMs - arrivedMs) / 1000, 0), motion.duration);
  const yMin = track ? track.y_min : -Infinity;
  const yMax = track ? track.y_max : Infinity;
  return {
    ego: poseAfter(motion.ego, elapsed, yMin, yMax),
    opponent: poseAfter(motion.opponent, elapsed, yMin, yMax),
    chasers: (motion.chasers || []).map((segment) => poseAfter(segment, elapsed, yMin, yMax)),
  };
}
