// The participant page's flow: join link -> consent -> (the protocol's start screen) -> input
// check -> calibration -> races (ready -> countdown -> race -> result -> questions, when due ->
// next, with the protocol's instruction screens between blocks) -> (end screen) -> thanks. During the races the devices are
// sampled on a 60 Hz timer (not on animation frames, which drop to 9-20 fps when the 3D view
// renders in software) and each sample is sent on the session's WebSocket; animation frames
// only draw. The top view moves the robots along each step's arcs (motion.js).

import { participantApi } from "./api.js";
import { Connection } from "./connection.js";
import { ConsentScreen } from "./consent.js";
import { Devices } from "./devices.js";
import { InstructionScreens } from "./instructions.js";
import { KeyboardRamp } from "./keyboard.js";
import { KEYS, mapPad } from "./mapping.js";
import { drawMinimap, wallContactText } from "./minimap.js";
import { posesAt } from "./motion.js";
import { SOFTWARE_VIEW_DPR, softwareWebgl, viewHost } from "./viewhost.js";
import { detectBrowser, detectOs, deviceName } from "./profiles.js";
import { MAX_INPUT_RATE_HZ, healthMessage, inputMessage, startMessage } from "./protocol.js";
import { QuestionnaireScreen } from "./questionnaire.js";
import { SetupScreens } from "./setup.js";
import { $, banner, renderBars, showScreen } from "./ui.js";

const OUTCOMES = {
  overtaken: "You overtook the robot!",
  blocked: "Blocked: the robot held you off.",
  collision: "Collision: the robots touched.",
  chaser_collision: "Collision: two chasers touched.",
};

/** The line about a finished race; in a race against several chasers, whose overtake it was. */
function outcomeText(result) {
  if (result.outcome === "overtaken" && result.others && !result.ownPassed) {
    return "Another chaser overtook the robot.";
  }
  return OUTCOMES[result.outcome] || result.outcome;
}

/** Where the page keeps its session credential (per tab; it survives a reload and a reopened tab). */
const CREDENTIAL_KEY = "racelab-page-credential";
let credential = "";
const api = participantApi(() => credential);
const devices = new Devices(window);
const keyboard = new KeyboardRamp(); // the server's ramp times once the setup is read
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
  leftShared: false, // the page has just come back from a shared race to its own plan
  viewUrl: null,
  motion: null, // { motion, arrived: performance.now() at arrival }
  focused: true,
  frameTimes: [], // performance.now() of recent animation frames (page health)
  sampleTimes: [], // performance.now() of recent input samples (page health)
  drawn: null, // { ego, opponent } poses the top view drew last
};
window.__racelab = page;

let frameHandler = null;

function go(screen, handler = null) {
  page.screen = screen;
  frameHandler = handler;
  showScreen(screen);
}

function fail(text, title = "Something is wrong") {
  $("error-title").textContent = title;
  $("error-text").textContent = text;
  go("error");
}

function frame(now) {
  if (page.screen !== "race") devices.poll(); // the races sample on their own timer
  keepRecent(page.frameTimes, now);
  try {
    frameHandler?.(now);
  } catch (error) {
    console.error(error);
  }
  requestAnimationFrame(frame);
}

/** Keep the last second of timestamps [ms] in `list`, with `now` added. */
function keepRecent(list, now) {
  list.push(now);
  while (list.length && list[0] < now - 1000) list.shift();
}

// ------------------------------------------------------------------------------ start and consent
/**
 * The join link's token is traded for a session credential at once, and removed from the address
 * bar and the history (it would otherwise sit in both); a reload then uses the credential.
 * False (and the error screen) when neither works.
 */
async function signIn() {
  const params = new URLSearchParams(location.search);
  const joinToken = params.get("token");
  if (joinToken) {
    credential = joinToken;
    try {
      credential = (await api.session()).credential;
    } catch (error) {
      fail(`This join link does not work (${error.message}). Ask the experimenter for a new one.`);
      return false;
    }
    sessionStorage.setItem(CREDENTIAL_KEY, credential);
    params.delete("token");
    const query = params.toString();
    history.replaceState(null, "", `${location.pathname}${query ? `?${query}` : ""}${location.hash}`);
    return true;
  }
  credential = sessionStorage.getItem(CREDENTIAL_KEY) || "";
  if (!credential) {
    fail("This link has no participant token. Open the full link the experimenter gave you.");
    return false;
  }
  return true;
}

async function main() {
  requestAnimationFrame(frame);
  if (!(await signIn())) return;
  try {
    page.setup = await api.setup();
  } catch (error) {
    sessionStorage.removeItem(CREDENTIAL_KEY);
    return fail(`This page's sign-in no longer works (${error.message}). Open your join link again, or ask the experimenter for a new one.`);
  }
  const { consent, position, trials } = page.setup;
  $("thanks-trials").textContent = String(trials);
  if (consent && consent.given === false) return go("declined");
  if (consent && consent.given) consentScreen.offerCopy();
  if (consent && consent.given && page.setup.questionnaire_due) {
    // a reload during a questionnaire: its next unanswered item first, then on as before
    return questionnaireScreen.open(() => (position >= trials && !page.setup.instructions ? go("thanks") : afterConsent()));
  }
  if (position >= trials && !page.setup.instructions) return go("thanks");
  if (consent && consent.given) return afterConsent();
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
  answered: (agree) => (agree ? afterConsent() : go("declined")),
});
const instructionScreens = new InstructionScreens({ api, page, devices, go });

/** The instruction screens due before the races (static/js/instructions.js), then the input check. */
async function afterConsent() {
  if (page.setup.instructions) {
    try {
      await instructionScreens.showDue();
    } catch (error) {
      return fail(`The instructions could not be loaded (${error.message}). Ask the experimenter.`);
    }
  }
  if (page.setup.position >= page.setup.trials) return go("thanks");
  enterCheck();
}

/** Between two blocks the server holds the next race until the instructions are read. */
function showInstructionsFromRace() {
  instructionScreens
    .showDue()
    .then(() => page.screen === "instructions" && go(page.state?.phase === "done" ? "thanks" : "race", raceFrame))
    .catch((error) => banner(`The instructions could not be loaded: ${error.message}`));
}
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

// (static/js/questionnaire.js) between races, while the server's phase is "questionnaire"
const questionnaireScreen = new QuestionnaireScreen({ api, page, go, devices });

function enterQuestionnaire() {
  if (page.screen === "questionnaire") return;
  questionnaireScreen.open(() => {
    go("race", raceFrame);
    if (page.state) renderHud(page.state);
  });
}

// ------------------------------------------------------------------------------ races
let sampler = null;

function enterRace() {
  keyboard.setTimes(page.setup.keyboard);
  go("race", raceFrame);
  if (page.device.kind === "gamepad") page.device.name = deviceName(devices.pad(page.device.id) || { id: page.device.id, mapping: "" }, env);
  $("hud-device").textContent =
    page.device.kind === "keyboard" ? "Driving with the keyboard." : `Driving with ${page.device.name}.`;
  $("hud-help").textContent =
    page.device.kind === "keyboard"
      ? "\u2190/A \u2192/D steer, \u2191/W throttle, \u2193/S brake; Enter starts a race."
      : "Throttle and brake pedals, wheel to steer; any wheel button (or Enter) starts a race.";
  openView();
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  page.connection = new Connection(`${scheme}://${location.host}/ws?token=${encodeURIComponent(credential)}`, {
    onOpen: () => {
      banner(page.dropped ? "Reconnected." : null, "info");
      if (page.dropped) {
        setTimeout(() => $("banner").dataset.kind === "info" && banner(null), 2500);
        openView(); // the server may have restarted: its 3D view needs a new pairing
      }
      page.dropped = false;
    },
    onMessage: onServerMessage,
    onDrop: onDrop,
    onFatal: (reason, code) =>
      fail(
        code === 4409
          ? "Your join link was opened in another tab or window, which drives now. Close this tab, or reload it to drive from here."
          : `The race server closed the connection: ${reason}.`,
        code === 4409 ? "This tab has stopped" : undefined,
      ),
  });
  devices.onKey = (event) => {
    if ((event.code === "Enter" || event.code === "Space") && page.screen === "race") requestStart();
  };
  // Clicks on the 3D view land on this shield, so the keyboard focus never moves into the frame.
  $("view-shield").addEventListener("pointerdown", (event) => {
    event.preventDefault();
    window.focus();
  });
  window.addEventListener("blur", () => setFocus(false));
  window.addEventListener("focus", () => setFocus(true));
  document.addEventListener("visibilitychange", () => setFocus(!document.hidden && document.hasFocus()));
  setFocus(document.hasFocus());
  if (sampler === null) sampler = setInterval(sampleInput, 1000 / MAX_INPUT_RATE_HZ);
  if (reporter === null) reporter = setInterval(reportHealth, 1000);
}

let reporter = null;

/** Once a second: how this page is doing, for the experimenter's Live card. */
function reportHealth() {
  if (!page.connection || !page.device) return;
  const now = performance.now();
  const recent = (list) => list.filter((t) => t >= now - 1000).length;
  page.connection.send(
    healthMessage({
      fps: recent(page.frameTimes),
      inputHz: recent(page.sampleTimes),
      focused: page.focused,
      visible: !document.hidden,
      device: page.device.kind,
      deviceConnected: page.device.kind === "gamepad" ? Boolean(page.lastInput) : null,
    }),
  );
}

/** The page has (or lost) the keyboard and the wheel: a participant must see it at once. */
function setFocus(focused) {
  page.focused = focused;
  const lost = $("hud-focus");
  lost.hidden = focused;
  lost.textContent =
    page.device && page.device.kind === "keyboard"
      ? "This window lost the keyboard: your keys do nothing. Click here to drive again."
      : "This window is in the background: click here so that your wheel drives again.";
}

$("hud-focus").addEventListener("click", () => window.focus());

async function openView() {
  const large = $("minimap-large");
  if (!page.setup.live_view) {
    large.hidden = false;
    return;
  }
  try {
    const pairing = await api.view();
    const wsScheme = location.protocol === "https:" ? "wss" : "ws";
    const host = viewHost(pairing.view_host, location.hostname) + (location.port ? `:${location.port}` : "");
    const socket = `${wsScheme}://${host}${pairing.path}`; // this server's port, proxied to Viser
    page.softwareWebgl ??= softwareWebgl();
    const dpr = page.softwareWebgl ? `&fixedDpr=${SOFTWARE_VIEW_DPR}` : "";
    page.viewUrl = `${location.protocol}//${host}${pairing.client_path}?websocket=${encodeURIComponent(socket)}${dpr}`;
    page.viewPairings = (page.viewPairings || 0) + 1;
    $("viser").src = page.viewUrl;
    $("viser").hidden = false;
    $("view-shield").hidden = false;
    large.hidden = true;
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
    if (message.message.startsWith("cannot start")) {
      page.startPending = false;
      banner(`The race cannot start: ${message.message.replace(/^cannot start( now)?: /, "")}`);
    }
    return;
  }
  if (message.type === "pong") return;
  if (message.type === "motion") {
    page.motion = { motion: message.motion, arrived: performance.now() };
    return;
  }
  const previous = page.state;
  page.state = message;
  if (previous && previous.shared !== message.shared) page.leftShared = Boolean(previous.shared);
  else if (message.phase !== "ready") page.leftShared = false;
  page.motion = message.motion ? { motion: message.motion, arrived: performance.now() } : null;
  if (message.phase !== "ready") page.startPending = false;
  if (previous && previous.phase !== message.phase && $("banner").dataset.kind === "error") banner(null);
  if (message.phase === "finished" && message.outcome) {
    const own = (message.chasers || [])[message.own_chaser];
    page.lastResult = {
      outcome: message.outcome,
      trial: message.trial,
      practice: message.practice,
      others: Math.max((message.chasers || []).length - 1, 0),
      ownPassed: Boolean(own && own.passed),
    };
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
  if (message.phase === "questionnaire") enterQuestionnaire();
  if (message.phase === "instructions" && page.screen === "race") showInstructionsFromRace();
  renderHud(message);
}

function requestStart() {
  if (!page.state || page.state.phase !== "ready" || page.startPending || page.state.paused) return;
  if (page.connection.send(startMessage())) page.startPending = true;
}

$("start").addEventListener("click", requestStart);

/** Whether `state` is the first measured trial after the practice ones. */
function practiceJustOver(state) {
  const practice = page.setup.practice;
  return practice > 0 && !state.practice && state.trial === practice + 1;
}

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
  $("hud-stale").hidden = !(["countdown", "running"].includes(state.phase) && state.input_stale);
  showWallContact(state.wall_contact);
  const result = page.lastResult;
  const outcome = $("hud-outcome");
  outcome.hidden = !result;
  if (result) {
    outcome.textContent = `Trial ${result.trial}: ${outcomeText(result)}`;
    outcome.className = `outcome ${result.outcome}`;
    outcome.dataset.outcome = result.outcome;
  }
  const overlay = $("overlay");
  const title = $("overlay-title");
  const text = $("overlay-text");
  overlay.hidden = state.phase === "running" && !state.paused;
  overlay.dataset.phase = state.paused ? "paused" : state.phase;
  title.classList.toggle("countdown", state.phase === "countdown" && !state.paused);
  $("start").hidden = state.phase !== "ready" || state.paused || state.waiting_for > 0;
  $("start").disabled = page.startPending;
  if (state.paused) {
    title.textContent = "Paused by the experimenter";
    text.textContent = "Please wait: the race goes on when the experimenter resumes it.";
  } else if (state.phase === "ready" && state.shared) {
    title.textContent = "A race together";
    const others = state.chasers.length - 1;
    const notes = [];
    if (state.aborted) notes.push(`The start was called off (${state.aborted}).`);
    notes.push(
      `You race the blue robot together with other chasers: you drive the red robot, the others are ${others === 1 ? "orange" : "orange and green"}.`,
    );
    notes.push(
      state.waiting_for > 0
        ? `Waiting for ${state.waiting_for} other participant${state.waiting_for === 1 ? "" : "s"} to press Start: the race starts for everyone together.`
        : "Press Start, Enter or any button on the wheel when you are ready; the race starts once everyone has.",
    );
    text.textContent = notes.join(" ");
  } else if (state.phase === "ready") {
    const measured = practiceJustOver(state);
    title.textContent = measured
      ? "Practice is over"
      : `Trial ${state.trial} of ${state.trials}${state.practice ? " (practice)" : ""}`;
    const notes = [];
    if (measured) notes.push(`The next ${state.trials - state.trial + 1} races count. Drive as well as you can.`);
    if (state.aborted && page.leftShared) notes.push(`The race together was stopped (${state.aborted}); your own races go on.`);
    else if (state.aborted) notes.push(`The last race did not count (${state.aborted}), so it will be repeated.`);
    else if (page.interrupted) notes.push("The connection dropped during the last race, so it will be repeated.");
    else if (result) notes.push(`Last race: ${outcomeText(result)}`);
    const others = Math.max((state.chasers || []).length - 1, 0);
    if (others) notes.push(`You drive the red robot; ${others === 1 ? "the orange one chases" : "the orange and green ones chase"} the blue robot too.`);
    notes.push(
      measured
        ? `Trial ${state.trial} of ${state.trials}: press Start, Enter or any button on the wheel when you are ready.`
        : "You start behind the blue robot, as shown. Press Start, Enter or any button on the wheel when you are ready.",
    );
    text.textContent = notes.join(" ");
  } else if (state.phase === "countdown" && state.countdown <= 1e-9) {
    // the countdown is over but no input reached the server: the race waits for it
    title.textContent = "Waiting for your controls";
    text.textContent =
      "The race starts as soon as the server gets your input. Keep this window in front and press a pedal or a key.";
  } else if (state.phase === "countdown") {
    title.textContent = String(Math.max(1, Math.ceil(state.countdown - 1e-9)));
    text.textContent = "Get ready\u2026";
  } else if (state.phase === "finished") {
    title.textContent = OUTCOMES[state.outcome] || state.outcome || "";
    text.textContent = "";
  } else if (state.phase === "questionnaire") {
    title.textContent = "A few questions";
    text.textContent = "";
  }
}

/** The device's reading at `now` [ms]: { input, raw } (input null when the wheel is not connected). */
function currentInput(now) {
  if (page.device.kind === "keyboard") {
    const input = keyboard.update(devices.held, now); // ramped towards the keys held
    const keys = ["left", "right", "throttle", "brake"].filter((name) => KEYS[name].some((c) => devices.held.has(c)));
    return { input, raw: { keys } };
  }
  const pad = devices.pad(page.device.id);
  if (!pad) return { input: null, raw: null };
  const travel = devices.travelOf(pad.id);
  return { input: mapPad(pad, page.device.calibration, (c) => travel.untouched(c)), raw: pad };
}

/** The 60 Hz input loop: read the device, keep the reading for the HUD, send it while racing. */
function sampleInput() {
  if (page.screen !== "race" || !page.device) return;
  const now = performance.now();
  if (page.device.kind === "gamepad") devices.poll();
  const { input, raw } = currentInput(now);
  page.lastInput = input;
  keepRecent(page.sampleTimes, now);
  const state = page.state;
  if (page.device.kind === "gamepad") {
    const pressed = devices.newButtonPresses(page.device.id);
    if (pressed.length && state && state.phase === "ready") requestStart();
  }
  const live = state && (state.phase === "countdown" || state.phase === "running");
  if (input && live) {
    page.seq += 1;
    if (page.connection.send(inputMessage(page.seq, now, input, raw))) {
      page.sent += 1;
      page.lastSentAt = now;
    }
  }
}

/** Where the top view draws the robots now: on the current arcs, else the state's poses. */
function drawnPoses(state, now) {
  if (page.motion) return posesAt(page.motion.motion, page.motion.arrived, now, page.setup.track);
  return { ego: state.ego, opponent: state.opponent, chasers: state.chasers || [] };
}

function raceFrame(now) {
  const input = page.lastInput;
  const steering = input ? input.steering : 0;
  renderBars($("hud-inputs"), [
    // drawn as the wheel turns: a left turn (+) fills to the left
    { label: "steering", value: -steering, min: -1, max: 1, text: steeringText(steering), reading: steering },
    { label: "throttle", value: input ? input.throttle : 0, min: 0, max: 1 },
    { label: "brake", value: input ? input.brake : 0, min: 0, max: 1 },
  ]);
  const device = $("hud-device");
  if (page.device.kind === "gamepad") {
    const connected = Boolean(input);
    const name = page.device.name;
    device.textContent = connected
      ? `Driving with ${name}.`
      : `${name.replace(/^your/, "Your")} is not connected: press a pedal to wake it.`;
    device.classList.toggle("warning", !connected);
  }
  const state = page.state;
  if (state) {
    const poses = drawnPoses(state, now);
    page.drawn = poses;
    drawMinimap($("minimap"), state, page.setup.track, poses);
    if (!$("minimap-large").hidden) drawMinimap($("minimap-large"), state, page.setup.track, poses);
  }
}

/** "Touching the left wall" on the HUD and over the view while the robot touches one (+1 / -1). */
function showWallContact(side) {
  const text = wallContactText(side);
  for (const id of ["hud-wall", "view-wall"]) {
    $(id).hidden = !text;
    $(id).textContent = text;
  }
}

function steeringText(steering) {
  if (Math.abs(steering) < 0.005) return "centre";
  return `${steering > 0 ? "left" : "right"} ${Math.abs(steering).toFixed(2)}`;
}

main();
