// The participant WebSocket's messages, as app/server/messages.py defines them (one source of
// their shapes there; tests/browser/test_protocol_keys.py checks that these keys match).

/** Keys of every client -> server message, sorted. */
export const CLIENT_KEYS = Object.freeze({
  input: ["brake", "raw", "seq", "steering", "t_client", "throttle", "type"],
  start: ["type"],
  ping: ["type"],
});

/** Keys of the server's state message, sorted. */
export const STATE_KEYS = Object.freeze([
  "belief", "best", "controller_hidden", "countdown", "ego", "fail_safe", "gap", "input_stale",
  "last_seq", "mixed", "opponent", "outcome", "phase", "potential", "practice", "t", "time_left",
  "trial", "trials", "type",
]);

/** Phases of a trial: ready -> countdown -> running -> finished -> (next) ready ... -> done. */
export const PHASES = Object.freeze(["ready", "countdown", "running", "finished", "done"]);

/** Most input messages per second the page sends [1/s] (the server refuses more than 120). */
export const MAX_INPUT_RATE_HZ = 60;

const clip = (v, lo, hi) => (Number.isFinite(v) ? Math.min(Math.max(v, lo), hi) : 0);

/**
 * An input message: steering [-1, 1] (+1 full left), throttle and brake [0, 1], a sequence
 * number (integer, increasing) and the client's clock tClient [ms] (performance.now()).
 */
export function inputMessage(seq, tClient, { steering, throttle, brake }) {
  return {
    type: "input",
    seq: Math.max(0, Math.floor(seq)),
    t_client: Math.max(0, Number.isFinite(tClient) ? tClient : 0),
    steering: clip(steering, -1, 1),
    throttle: clip(throttle, 0, 1),
    brake: clip(brake, 0, 1),
  };
}

/** Leave 'ready': start the next trial's countdown. */
export const startMessage = () => ({ type: "start" });

/** Keep-alive; the server answers with a state message. */
export const pingMessage = () => ({ type: "ping" });

/** A server message from its JSON text: a state (every STATE_KEYS key present) or an error. */
export function parseServerMessage(text) {
  const message = JSON.parse(text);
  if (message === null || typeof message !== "object") throw new Error("not a JSON object");
  if (message.type === "error") return message;
  if (message.type !== "state") throw new Error(`unknown message type ${message.type}`);
  const missing = STATE_KEYS.filter((key) => !(key in message));
  if (missing.length) throw new Error(`state message without ${missing.join(", ")}`);
  return message;
}
