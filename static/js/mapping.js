// Raw controller readings -> the inputs the server takes: steering in [-1, 1] (+1 a full LEFT
// turn), throttle and brake in [0, 1]. Plain functions, no DOM: the formulas are the ones
// app/server/calibration.py documents for the stored calibration.
//
// A calibration: { device: "gamepad", steering: { control, centre, left, right },
//   throttle: { control, rest, pressed }, brake: { control, rest, pressed },
//   invert_steering, dead_zone, pedal_dead_zone }, where control = { kind: "axis" | "button",
//   index } and every reading is raw: axes in [-1, 1], button values in [0, 1].

const clip = (v, lo, hi) => Math.min(Math.max(v, lo), hi);

/** A magnitude after a dead zone: 0 up to `zone`, then rescaled so that 1 still maps to 1. */
export function deadZoned(value, zone) {
  const magnitude = Math.abs(value);
  if (!(zone > 0)) return value;
  if (magnitude <= zone) return 0;
  return (Math.sign(value) * (magnitude - zone)) / (1 - zone);
}

/** Steering [-1, 1] (+ left) from a raw reading and its range { centre, left, right }. */
export function steeringFrom(raw, range, { invert = false, deadZone = 0 } = {}) {
  if (!Number.isFinite(raw)) return 0;
  const d = raw - range.centre;
  if (d === 0) return 0;
  const towardsLeft = d * (range.left - range.centre) > 0;
  const end = towardsLeft ? range.left : range.right;
  const fraction = clip(d / (end - range.centre), 0, 1);
  let s = towardsLeft ? fraction : -fraction;
  if (invert) s = -s;
  return deadZoned(s, deadZone);
}

/** Pedal travel [0, 1] from a raw reading and its range { rest, pressed }. */
export function pedalFrom(raw, range, deadZone = 0) {
  if (!Number.isFinite(raw)) return 0;
  const fraction = clip((raw - range.rest) / (range.pressed - range.rest), 0, 1);
  return deadZoned(fraction, deadZone);
}

/** The raw reading of `control` on a pad snapshot { axes: [..], buttons: [values] }, or NaN. */
export function readControl(pad, control) {
  const list = control.kind === "button" ? pad.buttons : pad.axes;
  const value = list ? list[control.index] : undefined;
  return typeof value === "number" ? value : NaN;
}

/**
 * The inputs from a pad snapshot under a calibration. `untouched(control)` tells whether a
 * control has not moved since the page first saw it: browsers report some pedals as exactly 0
 * until their first movement, which then counts as released.
 */
export function mapPad(pad, calibration, untouched = () => false) {
  const pedal = (range) => {
    const raw = readControl(pad, range.control);
    if (raw === 0 && range.rest !== 0 && untouched(range.control)) return 0;
    return pedalFrom(raw, range, calibration.pedal_dead_zone || 0);
  };
  return {
    steering: steeringFrom(readControl(pad, calibration.steering.control), calibration.steering, {
      invert: Boolean(calibration.invert_steering),
      deadZone: calibration.dead_zone || 0,
    }),
    throttle: pedal(calibration.throttle),
    brake: pedal(calibration.brake),
  };
}

/** Keys of the keyboard: arrows or WASD, by KeyboardEvent.code. */
export const KEYS = Object.freeze({
  left: ["ArrowLeft", "KeyA"],
  right: ["ArrowRight", "KeyD"],
  throttle: ["ArrowUp", "KeyW"],
  brake: ["ArrowDown", "KeyS"],
});

/** The inputs from the set of held keys (codes): full lock, full throttle, full brake. */
export function mapKeys(held) {
  const any = (codes) => codes.some((code) => held.has(code));
  return {
    steering: (any(KEYS.left) ? 1 : 0) - (any(KEYS.right) ? 1 : 0),
    throttle: any(KEYS.throttle) ? 1 : 0,
    brake: any(KEYS.brake) ? 1 : 0,
  };
}
