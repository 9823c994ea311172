// The calibration wizard's logic (no DOM): record the pad at rest, at full left and right lock
// and with each pedal fully pressed, and find from those readings which control is which.

import { readControl } from "./mapping.js";

/** Smallest raw change that counts as the participant moving a control in a step [-]. */
export const RECORD_MIN_TRAVEL = 0.3;

/** The steps, in order, with what the participant is asked to do. */
export const STEPS = Object.freeze([
  { key: "rest", label: "Wheel centred, pedals released", ask: "Let go of the wheel so it sits centred, take your feet off both pedals, then press Record." },
  { key: "left", label: "Full left lock", ask: "Turn the wheel fully to the LEFT and hold it there, then press Record." },
  { key: "right", label: "Full right lock", ask: "Turn the wheel fully to the RIGHT and hold it there, then press Record." },
  { key: "throttle", label: "Throttle fully pressed", ask: "Press the THROTTLE (accelerator) pedal all the way down, then press Record." },
  { key: "brake", label: "Brake fully pressed", ask: "Release the throttle, press the BRAKE pedal all the way down, then press Record." },
]);

const same = (a, b) => a.kind === b.kind && a.index === b.index;

/** The control that changed most between two pad snapshots (not in `exclude`), or null. */
export function strongestChange(before, after, { exclude = [], kinds = ["axis", "button"] } = {}) {
  let best = null;
  for (const kind of kinds) {
    const count = (kind === "axis" ? after.axes : after.buttons).length;
    for (let index = 0; index < count; index++) {
      const control = { kind, index };
      if (exclude.some((c) => same(c, control))) continue;
      const from = readControl(before, control);
      const to = readControl(after, control);
      if (!Number.isFinite(from) || !Number.isFinite(to)) continue;
      const delta = to - from;
      if (!best || Math.abs(delta) > Math.abs(best.delta)) best = { control, from, to, delta };
    }
  }
  return best && Math.abs(best.delta) >= RECORD_MIN_TRAVEL ? best : null;
}

/** Steps through STEPS; `record(pad)` takes the current reading of the calibrated pad. */
export class CalibrationWizard {
  constructor(gamepadId, profileName = null) {
    this.gamepadId = gamepadId;
    this.profileName = profileName;
    this.step = 0;
    this.rest = null;
    this.steering = null;
    this.throttle = null;
    this.brake = null;
  }

  /** The current step ({ key, ask }), or null when every step is recorded. */
  get current() {
    return STEPS[this.step] || null;
  }

  get done() {
    return this.step >= STEPS.length;
  }

  /** Record the current step from a pad snapshot; { ok, message } says what happened. */
  record(pad) {
    const step = this.current;
    if (!step) return { ok: false, message: "Every step is recorded." };
    const used = [this.steering, this.throttle].filter(Boolean).map((r) => r.control);
    if (step.key === "rest") {
      this.rest = { axes: [...pad.axes], buttons: [...pad.buttons] };
      return this._next("Rest position recorded.");
    }
    if (step.key === "left") {
      const change = strongestChange(this.rest, pad, { kinds: ["axis"] });
      if (!change) return { ok: false, message: "The wheel did not move: turn it fully left, hold it, and press Record." };
      this.steering = { control: change.control, centre: change.from, left: change.to, right: null };
      return this._next(`Steering is axis ${change.control.index}.`);
    }
    if (step.key === "right") {
      const s = this.steering;
      const raw = readControl(pad, s.control);
      const ok = (raw - s.centre) * (s.left - s.centre) < 0 && Math.abs(raw - s.centre) >= RECORD_MIN_TRAVEL;
      if (!ok) return { ok: false, message: "Turn the wheel the other way, fully RIGHT, hold it, and press Record." };
      s.right = raw;
      return this._next("Right lock recorded.");
    }
    const change = strongestChange(this.rest, pad, { exclude: used });
    if (!change) return { ok: false, message: `Nothing moved: press the ${step.key} pedal all the way and press Record.` };
    this[step.key] = { control: change.control, rest: change.from, pressed: change.to };
    return this._next(`The ${step.key} is ${change.control.kind} ${change.control.index}.`);
  }

  _next(message) {
    this.step += 1;
    return { ok: true, message };
  }

  /** The calibration to store, with the participant's options. */
  result({ invert = false, deadZone = 0, pedalDeadZone = 0 } = {}) {
    if (!this.done) throw new Error("the calibration is not complete");
    return {
      device: "gamepad",
      gamepad_id: String(this.gamepadId).slice(0, 200),
      profile: this.profileName,
      steering: { ...this.steering },
      throttle: { ...this.throttle },
      brake: { ...this.brake },
      invert_steering: Boolean(invert),
      dead_zone: deadZone,
      pedal_dead_zone: pedalDeadZone,
    };
  }
}
