// What the participant's hands do: the Gamepad API, read once per animation frame, and the
// keyboard. A wheel appears in navigator.getGamepads() only after its first input, so the list
// is read afresh every frame rather than trusted from the gamepadconnected event.

import { KEYS } from "./mapping.js";

/** Travel a control must show (max - min seen) to count as moved in the input check [-]. */
export const MOVED_TRAVEL = 0.5;

const controlKey = (control) => `${control.kind}${control.index}`;

/** A plain copy of a Gamepad: { index, id, mapping, axes: [..], buttons: [values] }. */
function snapshot(gamepad) {
  return {
    index: gamepad.index,
    id: String(gamepad.id),
    mapping: gamepad.mapping || "",
    axes: Array.from(gamepad.axes, Number),
    buttons: Array.from(gamepad.buttons, (b) => (typeof b === "number" ? b : Number(b.value))),
  };
}

/** Per pad: the first reading and the range seen of every control. */
class Travel {
  constructor(pad) {
    this.first = new Map();
    this.min = new Map();
    this.max = new Map();
    this.update(pad);
  }

  update(pad) {
    const note = (kind, values) =>
      values.forEach((value, index) => {
        const key = `${kind}${index}`;
        if (!Number.isFinite(value)) return;
        if (!this.first.has(key)) this.first.set(key, value);
        this.min.set(key, Math.min(this.min.get(key) ?? value, value));
        this.max.set(key, Math.max(this.max.get(key) ?? value, value));
      });
    note("axis", pad.axes);
    note("button", pad.buttons);
  }

  /** Travel seen of a control [-]. */
  travel(control) {
    const key = controlKey(control);
    return (this.max.get(key) ?? 0) - (this.min.get(key) ?? 0);
  }

  /** Whether a control still shows exactly its first reading. */
  untouched(control) {
    return this.travel(control) === 0;
  }

  /** Every control that moved at least MOVED_TRAVEL. */
  moved() {
    return [...this.max.keys()]
      .map((key) => ({ kind: key.startsWith("axis") ? "axis" : "button", index: Number(key.replace(/\D+/, "")) }))
      .filter((control) => this.travel(control) >= MOVED_TRAVEL);
  }
}

/** The gamepads and the keyboard of this page. */
export class Devices {
  constructor(win = window) {
    this.win = win;
    this.pads = [];
    this.travel = new Map();
    this.held = new Set();
    this.pressedOnce = new Set();
    this.buttonDown = new Map();
    this.onKey = null;
    win.addEventListener("keydown", (event) => this._key(event, true));
    win.addEventListener("keyup", (event) => this._key(event, false));
    win.addEventListener("blur", () => this.held.clear());
  }

  /** Read every connected gamepad (call once per animation frame); returns the snapshots. */
  poll() {
    const list = this.win.navigator.getGamepads ? this.win.navigator.getGamepads() : [];
    this.pads = Array.from(list || []).filter((g) => g && g.connected !== false).map(snapshot);
    for (const pad of this.pads) {
      const travel = this.travel.get(pad.id);
      if (travel) travel.update(pad);
      else this.travel.set(pad.id, new Travel(pad));
    }
    return this.pads;
  }

  /** The pad with this id, if connected. */
  pad(id) {
    return this.pads.find((p) => p.id === id) || null;
  }

  /** Travel bookkeeping of a pad (first readings, ranges seen). */
  travelOf(id) {
    return this.travel.get(id) || null;
  }

  /** Buttons of pad `id` that went down since the last call (for "press a button to start"). */
  newButtonPresses(id) {
    const pad = this.pad(id);
    if (!pad) return [];
    const before = this.buttonDown.get(id) || [];
    const now = pad.buttons.map((value) => value >= 0.5);
    this.buttonDown.set(id, now);
    return now.flatMap((down, i) => (down && !before[i] ? [i] : []));
  }

  _key(event, down) {
    const known = Object.values(KEYS).some((codes) => codes.includes(event.code));
    if (known) {
      if (event.target && /^(INPUT|TEXTAREA|SELECT)$/.test(event.target.tagName)) return;
      event.preventDefault();
      if (down) {
        this.held.add(event.code);
        this.pressedOnce.add(event.code);
      } else {
        this.held.delete(event.code);
      }
    }
    if (down && this.onKey) this.onKey(event);
  }

  /** Which of the four keyboard controls were pressed at least once. */
  keysTried() {
    const tried = {};
    for (const [name, codes] of Object.entries(KEYS)) tried[name] = codes.some((c) => this.pressedOnce.has(c));
    return tried;
  }
}
