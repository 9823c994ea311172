// The participant WebSocket's messages, as app/live/protocol.py defines them (one source of
// their shapes there; tests/browser/test_page_modules.py checks that these keys match).

/** Keys of every client -> server message, sorted. */
export const CLIENT_KEYS = Object.freeze({
  input: ["brake", "raw", "seq", "steering", "t_client", "throttle", "type"],
  start: ["type"],
  ping: ["type"],
  health: ["device", "device_connected", "focused", "fps", "input_hz", "type", "visible"],
});

/** Keys of the server's state message, sorted. */
export const STATE_KEYS = Object.freeze([
  "aborted", "belief", "best", "chasers", "controller_hidden", "countdown", "ego", "fail_safe", "gap",
  "input_stale", "last_seq", "mixed", "motion", "opponent", "outcome", "own_chaser", "paused", "phase",
  "potential", "practice", "screen", "shared", "t", "time_left", "trial", "trials", "type", "waiting_for",
  "wall_contact",
]);

/** Keys of the server's motion message (sent between two states when the robot sub-steps). */
export const MOTION_KEYS = Object.freeze(["motion", "type"]);

/**
 * Phases of a trial: ready -> countdown -> running -> finished -> (questionnaire ->) next ready ... -> done;
 * an instruction screen of the protocol ("instructions") may come before a ready or done.
 */
export const PHASES = Object.freeze(["instructions", "ready", "countdown", "running", "finished", "questionnaire", "done"]);

/** Most input messages per second the page sends [1/s] (the server refuses more than 120). */
export const MAX_INPUT_RATE_HZ = 60;

const clip = (v, lo, hi) => (Number.isFinite(v) ? Math.min(Math.max(v, lo), hi) : 0);

/** Raw device values sent beside the mapped ones: at most 16 axes, 32 buttons, 8 keys. */
export const RAW_LIMITS = Object.freeze({ axes: 16, buttons: 32, keys: 8 });
const KEY_NAMES = new Set(["left", "right", "throttle", "brake"]);
const round4 = (v) => Math.round(v * 1e4) / 1e4;

/** The raw part of an input message: { axes, buttons } of a pad, or { keys } held. */
export function rawValues({ axes, buttons, keys } = {}) {
  const raw = {};
  if (axes) raw.axes = Array.from(axes).slice(0, RAW_LIMITS.axes).map((v) => round4(clip(v, -1, 1)));
  if (buttons) raw.buttons = Array.from(buttons).slice(0, RAW_LIMITS.buttons).map((v) => round4(clip(v, 0, 1)));
  if (keys) raw.keys = Array.from(keys).filter((k) => KEY_NAMES.has(k)).slice(0, RAW_LIMITS.keys);
  return raw;
}

/**
 * An input message: steering [-1, 1] (+1 full left), throttle and brake [0, 1], a sequence
 * number (integer, increasing), the client's clock tClient [ms] (performance.now()) and the
 * raw device values (see rawValues).
 */
export function inputMessage(seq, tClient, { steering, throttle, brake }, raw = null) {
  const message = {
    type: "input",
    seq: Math.max(0, Math.floor(seq)),
    t_client: Math.max(0, Number.isFinite(tClient) ? tClient : 0),
    steering: clip(steering, -1, 1),
    throttle: clip(throttle, 0, 1),
    brake: clip(brake, 0, 1),
  };
  if (raw) message.raw = rawValues(raw);
  return message;
}

/** Leave 'ready': start the next trial's countdown. */
export const startMessage = () => ({ type: "start" });

/** The page's health for the experimenter: frames and input samples per second, focus, device. */
export function healthMessage({ fps, inputHz, focused, visible, device, deviceConnected }) {
  const rate = (v) => Math.min(Math.max(Number.isFinite(v) ? v : 0, 0), 1000);
  return {
    type: "health",
    fps: rate(fps),
    input_hz: rate(inputHz),
    focused: Boolean(focused),
    visible: Boolean(visible),
    device: ["keyboard", "gamepad"].includes(device) ? device : "none",
    device_connected: device === "gamepad" ? Boolean(deviceConnected) : null,
  };
}

/** Keep-alive; the server answers with a state message. */
export const pingMessage = () => ({ type: "ping" });

/** A server message from its JSON text: a state (every STATE_KEYS key present) or an error. */
export function parseServerMessage(text) {
  const message = JSON.parse(text);
  if (message === null || typeof message !== "object") throw new Error("not a JSON object");
  if (message.type === "error" || message.type === "pong") return message;
  if (message.type === "motion") {
    if (!message.motion) throw new Error("motion message without motion");
    return message;
  }
  if (message.type !== "state") throw new Error(`unknown message type ${message.type}`);
  const missing = STATE_KEYS.filter((key) => !(key in message));
  if (missing.length) throw new Error(`state message without ${missing.join(", ")}`);
  return message;
}
