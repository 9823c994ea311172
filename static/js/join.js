// The participant page's flow: join link -> consent -> input check -> calibration -> races
// (ready -> countdown -> race -> result -> next) -> thanks. Reads the devices on every animation
// frame and sends the input on the session's WebSocket at up to 60 Hz.

import { participantApi } from "./api.js";
import { Connection } from "./connection.js";
import { ConsentScreen } from "./consent.js";
import { Devices } from "./devices.js";
import { mapKeys, mapPad } from "./mapping.js";
import { drawMinimap } from "./minimap.js";
import { detectBrowser, detectOs } from "./profiles.js";
import { MAX_INPUT_RATE_HZ, inputMessage, startMessage } from "./protocol.js";
import { SetupScreens } from "./setup.js";
import { $, banner, renderBars, showScreen } from "./ui.js";

const OUTCOMES = {
  overtaken: "You overtook the robot!",
  blocked: "Blocked: the robot held you off.",
  collision: "Collision: the robots touched.",
};

const token = new URLSearchParams(location.search).get("token") || "";
const api = participantApi(token);
const devices = new Devices(window);
const env = { browser: detectBrowser(navigator.userAgent), os: detectOs(navigator.userAgent) };

/** What the page knows; window.__racelab exposes it read-only for debugging and the tests. */
const page = {
  env,
  setup: null,
  screen: "loading",
  device: null, // { kind: "gamepad", id, calibration } or { kind: "keyboard" }
  profile: null,
  connection: null,
  state: null,
  seq: 0,
  sent: 0,
  lastSentAt: -Infinity,
  lastInput: null,
  lastResult: null,
  interrupted: false,
  startPending: false,
  viewUrl: null,
};
window.__racelab = page;

let frameHandler = null;

function go(screen, handler = null) {
  page.screen = screen;
  frameHandler = handler;
  showScreen(screen);
}

function fail(text) {
  $("error-text").textContent = text;
  go("error");
}

function frame(now) {
  devices.poll();
  try {
    frameHandler?.(now);
  } catch (error) {
    console.error(error);
  }
  requestAnimationFrame(frame);
}

// ------------------------------------------------------------------------------ start and consent
async function main() {
  requestAnimationFrame(frame);
  if (!token) return fail("This link has no participant token. Open the full link the experimenter gave you.");
  try {
    page.setup = await api.setup();
  } catch (error) {
    return fail(`This join link does not work (${error.message}). Ask the experimenter for a new one.`);
  }
  const { consent, position, trials } = page.setup;
  $("thanks-trials").textContent = String(trials);
  if (consent && consent.given === false) return go("declined");
  if (position >= trials) return go("thanks");
  if (consent && consent.given) return enterCheck();
  try {
    await consentScreen.load();
  } catch (error) {
    return fail(`The consent text could not be loaded (${error.message}). Ask the experimenter.`);
  }
  go("consent");
}

// ------------------------------------------------------------------------------ consent and setup
// (static/js/consent.js and static/js/setup.js): consent -> input check -> calibration -> races
const consentScreen = new ConsentScreen({
  api,
  page,
  answered: (agree) => (agree ? enterCheck() : go("declined")),
});
const setupScreens = new SetupScreens({
  api,
  devices,
  page,
  go,
  done: (device) => {
    page.device = device;
    enterRace();
  },
});

function enterCheck() {
  setupScreens.enterCheck();
}

// ------------------------------------------------------------------------------ races
function enterRace() {
  go("race", raceFrame);
  $("hud-device").textContent =
    page.device.kind === "keyboard" ? "Driving with the keyboard." : `Driving with ${page.device.id}.`;
  $("hud-help").textContent =
    page.device.kind === "keyboard"
      ? "\u2190/A \u2192/D steer, \u2191/W throttle, \u2193/S brake; Enter starts a race."
      : "Throttle and brake pedals, wheel to steer; any wheel button (or Enter) starts a race.";
  openView();
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  page.connection = new Connection(`${scheme}://${location.host}/ws?token=${encodeURIComponent(token)}`, {
    onOpen: () => {
      banner(page.dropped ? "Reconnected." : null, "info");
      if (page.dropped) setTimeout(() => $("banner").dataset.kind === "info" && banner(null), 2500);
      page.dropped = false;
    },
    onMessage: onServerMessage,
    onDrop: onDrop,
    onFatal: (reason) => fail(`The race server closed the connection: ${reason}.`),
  });
  devices.onKey = (event) => {
    if ((event.code === "Enter" || event.code === "Space") && page.screen === "race") requestStart();
  };
}

async function openView() {
  const large = $("minimap-large");
  if (!page.setup.live_view) {
    large.hidden = false;
    return;
  }
  try {
    const pairing = await api.view();
    const wsScheme = location.protocol === "https:" ? "wss" : "ws";
    const base = `${location.protocol}//${location.hostname}:${pairing.viser_port}`;
    const socket = `${wsScheme}://${location.hostname}:${pairing.viser_port}${pairing.path}`;
    page.viewUrl = `${base}/?websocket=${encodeURIComponent(socket)}`;
    $("viser").src = page.viewUrl;
    $("viser").hidden = false;
  } catch (error) {
    large.hidden = false;
    banner(`The 3D view is not available (${error.message}); the top view is shown instead.`, "info");
  }
}

async function onDrop(attempt) {
  page.dropped = true;
  banner(`Connection to the race server lost: reconnecting (attempt ${attempt})\u2026`);
  try {
    const setup = await api.setup();
    if (setup.status === "declined") page.connection.close();
  } catch (error) {
    if (error.status === 401 || error.status === 403) {
      page.connection.close();
      fail(`This join link no longer works (${error.message}).`);
    }
  }
}

function onServerMessage(message) {
  if (message.type === "error") {
    console.warn("server:", message.message);
    return;
  }
  const previous = page.state;
  page.state = message;
  if (message.phase !== "ready") page.startPending = false;
  if (message.phase === "finished" && message.outcome) {
    page.lastResult = { outcome: message.outcome, trial: message.trial, practice: message.practice };
  }
  if (message.phase === "ready" && previous && ["countdown", "running"].includes(previous.phase)) {
    page.interrupted = previous.trial === message.trial;
  }
  if (message.phase === "countdown") page.interrupted = false;
  if (message.phase === "done") {
    page.connection.close();
    go("thanks");
    return;
  }
  renderHud(message);
}

function requestStart() {
  if (!page.state || page.state.phase !== "ready" || page.startPending) return;
  if (page.connection.send(startMessage())) page.startPending = true;
}

$("start").addEventListener("click", requestStart);

function renderHud(state) {
  $("hud-trial").textContent = `${state.trial} of ${state.trials}`;
  $("hud-practice").hidden = !state.practice;
  const racing = ["countdown", "running", "finished"].includes(state.phase);
  $("hud-time").textContent = racing ? `${state.time_left.toFixed(1)} s` : "\u2013";
  $("hud-gap").textContent = !racing
    ? "\u2013"
    : state.gap >= 0
      ? `blue ahead by ${state.gap.toFixed(2)} m`
      : `you lead by ${(-state.gap).toFixed(2)} m`;
  $("hud-stale").hidden = !(state.phase === "running" && state.input_stale);
  const result = page.lastResult;
  const outcome = $("hud-outcome");
  outcome.hidden = !result;
  if (result) {
    outcome.textContent = `Trial ${result.trial}: ${OUTCOMES[result.outcome] || result.outcome}`;
    outcome.className = `outcome ${result.outcome}`;
    outcome.dataset.outcome = result.outcome;
  }
  const overlay = $("overlay");
  const title = $("overlay-title");
  const text = $("overlay-text");
  overlay.hidden = state.phase === "running";
  overlay.dataset.phase = state.phase;
  title.classList.toggle("countdown", state.phase === "countdown");
  $("start").hidden = state.phase !== "ready";
  $("start").disabled = page.startPending;
  if (state.phase === "ready") {
    title.textContent = `Trial ${state.trial} of ${state.trials}${state.practice ? " (practice)" : ""}`;
    const notes = [];
    if (page.interrupted) notes.push("The connection dropped during the last race, so it will be repeated.");
    else if (result) notes.push(`Last race: ${OUTCOMES[result.outcome] || result.outcome}`);
    notes.push("Press Start, Enter or any button on the wheel when you are ready.");
    text.textContent = notes.join(" ");
  } else if (state.phase === "countdown") {
    title.textContent = String(Math.max(1, Math.ceil(state.countdown - 1e-9)));
    text.textContent = "Get ready\u2026";
  } else if (state.phase === "finished") {
    title.textContent = OUTCOMES[state.outcome] || state.outcome || "";
    text.textContent = "";
  }
}

function currentInput() {
  if (page.device.kind === "keyboard") return mapKeys(devices.held);
  const pad = devices.pad(page.device.id);
  if (!pad) return null;
  const travel = devices.travelOf(pad.id);
  return mapPad(pad, page.device.calibration, (c) => travel.untouched(c));
}

function raceFrame(now) {
  const input = currentInput();
  page.lastInput = input;
  renderBars($("hud-inputs"), [
    { label: "steering", value: input ? input.steering : 0, min: -1, max: 1 },
    { label: "throttle", value: input ? input.throttle : 0, min: 0, max: 1 },
    { label: "brake", value: input ? input.brake : 0, min: 0, max: 1 },
  ]);
  if (page.device.kind === "gamepad" && !input) {
    $("hud-device").textContent = `${page.device.id} is not connected: press a pedal to wake it.`;
  }
  const state = page.state;
  if (state) {
    drawMinimap($("minimap"), state, page.setup.track);
    if (!$("minimap-large").hidden) drawMinimap($("minimap-large"), state, page.setup.track);
  }
  const pressed = page.device.kind === "gamepad" ? devices.newButtonPresses(page.device.id) : [];
  if (pressed.length && state && state.phase === "ready") requestStart();
  const live = state && (state.phase === "countdown" || state.phase === "running");
  if (input && live && now - page.lastSentAt >= 1000 / MAX_INPUT_RATE_HZ - 1) {
    page.seq += 1;
    if (page.connection.send(inputMessage(page.seq, now, input))) {
      page.sent += 1;
      page.lastSentAt = now;
    }
  }
}

main();
