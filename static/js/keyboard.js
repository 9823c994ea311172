// Keyboard driving like a racing game's: steering, throttle and brake move towards what the held
// keys ask for (full lock, full pedal; 0 when released) at fixed rates, with the real time elapsed
// between two samples. Plain functions and one class, no DOM. The times are the server's
// `keyboard.*` settings (controllers/config.py), stored with each trial.

import { mapKeys } from "./mapping.js";

/** The server's defaults (`keyboard.*`), used until the page has the server's own [s]. */
export const DEFAULT_RAMP = Object.freeze({ steer_s: 0.6, centre_s: 0.3, pedal_s: 0.3, pedal_release_s: 0.2 });

const rate = (seconds) => (seconds > 0 ? 1 / seconds : Infinity);

/**
 * `value` after `dt` [s] of moving towards `target`: away from 0 at `away` [1/s] (units per
 * second), towards 0 at `back` [1/s]. A change of sign goes back to 0 first, then away: the two
 * parts of one sample are each at their own rate.
 */
export function rampTowards(value, target, dt, away, back) {
  let left = Math.max(0, dt);
  for (let part = 0; part < 2 && value !== target; part++) {
    const outwards = value === 0 || (Math.sign(target - value) === Math.sign(value) && target !== 0);
    const speed = outwards ? away : back;
    // going back: stop at the target if it lies between here and 0, else at 0
    const stop = outwards || Math.sign(target) === Math.sign(value) ? target : 0;
    const distance = Math.abs(stop - value);
    const reach = speed * left; // an infinite rate (a time of 0 s) gets there at once
    if (speed === Infinity || reach >= distance) {
      value = stop;
      left = Math.max(0, left - distance / speed);
    } else {
      value += Math.sign(stop - value) * reach;
      left = 0;
    }
  }
  return value;
}

/** The ramped inputs of the keyboard: `update(held, nowMs)` once per sample. */
export class KeyboardRamp {
  constructor(times = DEFAULT_RAMP) {
    this.setTimes(times);
    this.value = { steering: 0, throttle: 0, brake: 0 };
    this.lastMs = null;
  }

  /** Use the ramp times { steer_s, centre_s, pedal_s, pedal_release_s } [s] (missing: the defaults). */
  setTimes(times) {
    const t = { ...DEFAULT_RAMP, ...(times || {}) };
    this.times = t;
    this.rates = {
      steering: [rate(t.steer_s), rate(t.centre_s)],
      pedal: [rate(t.pedal_s), rate(t.pedal_release_s)],
    };
  }

  /** Back to centre and released, with no time elapsed. */
  reset() {
    this.value = { steering: 0, throttle: 0, brake: 0 };
    this.lastMs = null;
  }

  /** The inputs at `nowMs` [ms] (performance.now()) with the keys `held` (codes) since the last call. */
  update(held, nowMs) {
    const dt = this.lastMs === null ? 0 : Math.max((nowMs - this.lastMs) / 1000, 0);
    this.lastMs = nowMs;
    const target = mapKeys(held);
    const [steerAway, steerBack] = this.rates.steering;
    const [pedalAway, pedalBack] = this.rates.pedal;
    const v = this.value;
    this.value = {
      steering: rampTowards(v.steering, target.steering, dt, steerAway, steerBack),
      throttle: rampTowards(v.throttle, target.throttle, dt, pedalAway, pedalBack),
      brake: rampTowards(v.brake, target.brake, dt, pedalAway, pedalBack),
    };
    return { ...this.value };
  }
}
