// The setup screens before the races: the input check (which wheel, gamepad or keyboard) and the
// wheel's calibration, in plain language with pictures of what to press. Raw axes, button chips,
// the Gamepad API's id and mapping, profile names and dead zones show only with the
// "Experimenter details" switch on. Every message is recomputed each frame, so it goes away as
// soon as it stops being true.

import { CalibrationWizard, STEPS } from "./calibration.js";
import { MOVED_TRAVEL } from "./devices.js";
import { KEYS, mapPad } from "./mapping.js";
import { gamepadPicture, keysPicture, rigPicture, setKeys, setRig } from "./pictures.js";
import { calibrationFromProfile, parseGamepadId, pickProfile } from "./profiles.js";
import { $, banner, renderBars, renderChecklist } from "./ui.js";

const DETAILS_KEY = "racelab.experimenterDetails";

/** What each calibration step asks, for a wheel with pedals and for a gamepad. */
const STEP_WORDS = {
  wheel: {
    rest: { label: "Let go", ask: "Let go of the wheel so it sits straight, and take your feet off the pedals." },
    left: { label: "Full left", ask: "Turn the wheel all the way to the left, and hold it there." },
    right: { label: "Full right", ask: "Now turn the wheel all the way to the right, and hold it there." },
    throttle: { label: "Accelerator", ask: "Let the wheel go straight. Press the accelerator (the right pedal) all the way down, and hold it." },
    brake: { label: "Brake", ask: "Take your foot off the accelerator. Press the brake (the middle pedal) all the way down, and hold it." },
  },
  gamepad: {
    rest: { label: "Let go", ask: "Let go of the stick and both triggers." },
    left: { label: "Full left", ask: "Push the left stick all the way to the left, and hold it there." },
    right: { label: "Full right", ask: "Now push the left stick all the way to the right, and hold it there." },
    throttle: { label: "Speed up", ask: "Let the stick go. Press the right trigger (speed up) all the way, and hold it." },
    brake: { label: "Slow down", ask: "Release the right trigger. Press the left trigger (slow down) all the way, and hold it." },
  },
};

/** What each step shows in the picture. */
const STEP_POSES = {
  rest: {},
  left: { steer: 1, hints: ["left"], focus: ["wheel"] },
  right: { steer: -1, hints: ["right"], focus: ["wheel"] },
  throttle: { throttle: 1, hints: ["throttle"], focus: ["throttle"] },
  brake: { brake: 1, hints: ["brake"], focus: ["brake"] },
};

/** What a recorded step says. */
const STEP_GOT = {
  rest: "Got it: the resting position.",
  left: "Got it: full left.",
  right: "Got it: full right.",
  throttle: { wheel: "Got it: the accelerator.", gamepad: "Got it: speeding up." },
  brake: { wheel: "Got it: the brake.", gamepad: "Got it: slowing down." },
};

/** What went wrong in a step, in plain words. */
const STEP_RETRY = {
  wheel: {
    left: "The wheel did not seem to move. Turn it all the way to the left, hold it, and press the button again.",
    right: "Turn the wheel the other way, all the way to the right, hold it, and press the button again.",
    throttle: "Nothing moved. Press the accelerator all the way down, hold it, and press the button again.",
    brake: "Nothing moved. Press the brake all the way down, hold it, and press the button again.",
  },
  gamepad: {
    left: "The stick did not seem to move. Push it all the way to the left, hold it, and press the button again.",
    right: "Push the stick the other way, all the way to the right, and press the button again.",
    throttle: "Nothing moved. Press the right trigger all the way, hold it, and press the button again.",
    brake: "Nothing moved. Press the left trigger all the way, hold it, and press the button again.",
  },
};

/** "wheel" or "gamepad": how to talk about a pad with this profile. */
const kindOf = (profile) => (profile && profile.standard ? "gamepad" : "wheel");

/** A short, friendly name of a pad ("Logitech G29 Driving Force Racing Wheel"). */
const friendlyName = (pad) => parseGamepadId(pad.id).name || "Your controller";

/**
 * The check and calibration screens. `go(screen, frameHandler)` shows a screen, `done(device)`
 * is called with { kind: "keyboard" } or { kind: "gamepad", id, calibration } once it is stored.
 */
export class SetupScreens {
  constructor({ api, devices, page, go, done }) {
    Object.assign(this, { api, devices, page, go, done });
    this.env = page.env;
    this.checkPadIds = "";
    this.seenPads = new Map(); // id -> { name, kind } of every pad seen on the check screen
    this.wizard = null;
    this.keys = keysPicture();
    $("check-keys-picture").replaceChildren(this.keys);
    $("check-wheel-picture").replaceChildren(rigPicture({ pedals: false }));
    this.bindDetailsSwitch();
    this.bindCheck();
    this.bindCalibration();
  }

  // ---------------------------------------------------------------------------- details switch
  bindDetailsSwitch() {
    const toggle = $("details-toggle");
    let stored = false;
    try {
      stored = localStorage.getItem(DETAILS_KEY) === "1";
    } catch {
      stored = false;
    }
    toggle.checked = stored;
    const apply = () => {
      document.body.classList.toggle("details-on", toggle.checked);
      try {
        localStorage.setItem(DETAILS_KEY, toggle.checked ? "1" : "0");
      } catch {
        // private mode: the switch still works for this page
      }
    };
    toggle.addEventListener("change", apply);
    apply();
  }

  // ---------------------------------------------------------------------------- input check
  enterCheck() {
    this.checkPadIds = "";
    this.go("check", () => this.checkFrame());
  }

  /** For a pad: its profile, and which of its checks are done. */
  padChecks(pad) {
    const travel = this.devices.travelOf(pad.id);
    const profile = pickProfile(pad, this.env);
    if (profile) {
      const moved = (range) => travel.travel(range.control) >= MOVED_TRAVEL;
      const gamepad = kindOf(profile) === "gamepad";
      return {
        profile,
        items: [
          { key: "wheel", text: gamepad ? "Push the left stick left and right" : "Turn the wheel left and right", done: moved(profile.steering) },
          { key: "throttle", text: gamepad ? "Press the right trigger (speed up)" : "Press the accelerator (right pedal)", done: moved(profile.throttle) },
          { key: "brake", text: gamepad ? "Press the left trigger (slow down)" : "Press the brake (middle pedal)", done: moved(profile.brake) },
        ],
      };
    }
    const count = travel.moved().length;
    return {
      profile: null,
      items: [{ key: "controls", text: `Turn the wheel, then press each pedal once (${Math.min(count, 3)} of 3 done)`, done: count >= 3 }],
    };
  }

  buildPadBox(pad, index) {
    const profile = pickProfile(pad, this.env);
    const box = document.createElement("div");
    box.className = "pad";
    box.dataset.index = String(index);
    box.innerHTML = `<div class="pad-picture"></div>
      <div class="pad-text">
        <h2 class="pad-name"></h2>
        <p>Found it. Now do each of these once, so we know everything works:</p>
        <ul class="checklist big"></ul>
        <div class="details">
          <p class="small raw-id"></p><p class="small profile"></p>
          <div class="bars raw-axes"></div><div class="buttons"></div>
        </div>
      </div>`;
    box.querySelector(".pad-name").textContent = friendlyName(pad);
    box.querySelector(".raw-id").textContent = `Gamepad API id: ${pad.id} (mapping "${pad.mapping}")`;
    const picture = kindOf(profile) === "gamepad" ? gamepadPicture() : rigPicture();
    box.querySelector(".pad-picture").append(picture);
    return box;
  }

  checkFrame() {
    const devices = this.devices;
    const pads = devices.pads;
    const container = $("check-pads");
    const ids = pads.map((p) => p.id).join("|");
    if (ids !== this.checkPadIds) {
      this.checkPadIds = ids;
      container.replaceChildren(...pads.map((pad, i) => this.buildPadBox(pad, i)));
    }
    let ready = null;
    pads.forEach((pad, i) => {
      this.seenPads.set(pad.id, { name: friendlyName(pad), kind: kindOf(pickProfile(pad, this.env)) });
      const box = container.children[i];
      const checks = this.padChecks(pad);
      box.querySelector(".profile").textContent = checks.profile
        ? `Shipped profile: ${checks.profile.name} (${checks.profile.notes}); the calibration comes next.`
        : "No shipped profile for this device in this browser: the calibration will find its axes.";
      renderChecklist(box.querySelector(".checklist"), checks.items);
      const live = checks.profile ? mapPad(pad, calibrationFromProfile(checks.profile, pad.id), (c) => devices.travelOf(pad.id).untouched(c)) : {};
      const doneParts = checks.items.filter((item) => item.done).map((item) => item.key);
      if (doneParts.includes("controls")) doneParts.push("wheel", "throttle", "brake");
      setRig(box.querySelector(".picture"), {
        steer: live.steering || 0,
        throttle: live.throttle || 0,
        brake: live.brake || 0,
        done: doneParts,
        focus: checks.items.filter((item) => !item.done).map((item) => item.key),
      });
      if (document.body.classList.contains("details-on")) {
        renderBars(box.querySelector(".raw-axes"), pad.axes.map((value, index) => ({ label: `axis ${index}`, value, min: -1, max: 1 })));
        const buttons = box.querySelector(".buttons");
        if (buttons.childElementCount !== pad.buttons.length) {
          buttons.replaceChildren(...pad.buttons.map((_, index) => Object.assign(document.createElement("span"), { textContent: `b${index}` })));
        }
        pad.buttons.forEach((value, index) => buttons.children[index].classList.toggle("on", value >= 0.5));
      }
      if (!ready && checks.items.every((item) => item.done)) ready = { pad, profile: checks.profile };
    });
    const lost = pads.length === 0 ? [...this.seenPads.values()] : [];
    $("check-lost").hidden = lost.length === 0;
    $("check-lost").textContent = !lost.length
      ? ""
      : lost[0].kind === "gamepad"
        ? `${lost[0].name} is not connected any more: press a button on it to wake it.`
        : `${lost[0].name} is not connected any more: turn the wheel or press a pedal to wake it.`;
    this.page.checkReady = ready ? ready.pad.id : null;
    $("check-pad-continue").disabled = !ready;
    $("check-pad-continue").hidden = pads.length === 0;
    const shown = ready ? ready.profile : pads.length ? pickProfile(pads[0], this.env) : null;
    $("check-pad-continue").textContent = kindOf(shown) === "gamepad" ? "Continue with the gamepad" : "Continue with the wheel";
    $("check-choices").hidden = pads.length > 0;
    $("check-keyboard-continue").hidden = pads.length > 0;
    $("check-hint").textContent = pads.length
      ? "Try your controls: the picture moves with them."
      : "How will you drive? Pick one below.";
    const tried = devices.keysTried();
    const held = {};
    for (const [name, codes] of Object.entries(KEYS)) held[name] = codes.some((code) => devices.held.has(code));
    setKeys(this.keys, held, tried);
    const keyItems = [
      { key: "left", text: "Steer left (\u2190 or A)", done: tried.left },
      { key: "right", text: "Steer right (\u2192 or D)", done: tried.right },
      { key: "throttle", text: "Speed up (\u2191 or W)", done: tried.throttle },
      { key: "brake", text: "Slow down (\u2193 or S)", done: tried.brake },
    ];
    renderChecklist($("check-keys"), keyItems);
    const keysDone = keyItems.every((item) => item.done);
    $("check-keyboard-continue").disabled = !keysDone;
    $("check-keys-status").textContent = keysDone ? "All four keys work." : "";
  }

  bindCheck() {
    $("check-pad-continue").addEventListener("click", () => {
      const pad = this.devices.pad(this.page.checkReady);
      if (!pad) return;
      this.page.profile = pickProfile(pad, this.env);
      this.enterCalibration(pad);
    });
    $("check-keyboard-continue").addEventListener("click", async () => {
      const saved = this.page.setup.calibration;
      const replacing = saved && saved.device !== "keyboard";
      if (replacing && !this.keyboardConfirmed) {
        // a saved wheel calibration is replaced only on purpose: the first press asks
        this.keyboardConfirmed = true;
        $("check-keyboard-continue").textContent = "Replace it: drive with the keyboard";
        return banner(
          `A calibration of ${saved.gamepad_id || "a wheel"} is saved. Press the button again to drive with the keyboard instead.`,
          "info",
        );
      }
      try {
        this.page.setup.calibration = await this.api.calibrate({ device: "keyboard" }, saved ? saved.saved_at : null);
      } catch (error) {
        return banner(`The keyboard choice was not stored: ${error.message}`);
      }
      banner(null);
      this.done({ kind: "keyboard" });
    });
  }

  // ---------------------------------------------------------------------------- calibration
  enterCalibration(pad) {
    const profile = this.page.profile;
    const kind = kindOf(profile);
    this.kind = kind;
    this.wizard = new CalibrationWizard(pad.id, profile ? profile.name : null);
    this.page.calibrating = pad.id;
    this.padName = friendlyName(pad);
    $("calibrate-title").textContent = kind === "gamepad" ? "Set up your gamepad" : "Set up your wheel";
    $("calibrate-device").textContent =
      kind === "gamepad"
        ? "Five short steps tell the race where your stick and triggers are. Do what the picture shows, then press the button."
        : "Five short steps tell the race where your wheel and pedals are. Do what the picture shows, hold it, then press the button.";
    $("calibrate-device-details").textContent = profile
      ? `${pad.id}: starting from the shipped profile ${profile.name} (${profile.notes}).`
      : `${pad.id}: no shipped profile, so each step finds the control that moves.`;
    $("calibrate-found").replaceChildren();
    $("calibrate-dead-zone").value = String(profile ? profile.dead_zone : 0.02);
    $("calibrate-pedal-dead-zone").value = String(profile ? profile.pedal_dead_zone : 0.02);
    $("calibrate-invert").checked = false;
    $("calibrate-profile").hidden = !profile;
    const saved = this.page.setup.calibration;
    $("calibrate-saved").hidden = !(saved && saved.device === "gamepad" && saved.gamepad_id === pad.id);
    const picture = kind === "gamepad" ? gamepadPicture() : rigPicture();
    $("calibrate-picture").replaceChildren(picture);
    this.picture = picture;
    this.showMessage("");
    this.renderSteps();
    this.go("calibrate", () => this.calibrateFrame());
  }

  showMessage(text, ok = true) {
    $("calibrate-message").textContent = text;
    $("calibrate-message").classList.toggle("bad", !ok);
  }

  renderSteps() {
    const wizard = this.wizard;
    const words = STEP_WORDS[this.kind];
    $("calibrate-steps").replaceChildren(
      ...STEPS.map((step, i) => {
        const li = document.createElement("li");
        li.textContent = words[step.key].label;
        li.dataset.key = step.key;
        li.classList.toggle("done", i < wizard.step);
        li.classList.toggle("current", i === wizard.step);
        return li;
      }),
    );
    $("calibrate-ask").textContent = wizard.done
      ? this.kind === "gamepad"
        ? "All done. Try the stick and triggers: the picture and the bars follow them. Then save."
        : "All done. Try the wheel and pedals: the picture and the bars follow them. Then save."
      : `Step ${wizard.step + 1} of ${STEPS.length}: ${words[wizard.current.key].ask}`;
    $("calibrate-record").hidden = wizard.done;
    $("calibrate-try").hidden = !wizard.done;
    $("calibrate-save").disabled = !wizard.done;
    if (!wizard.done) setRig(this.picture, { ...STEP_POSES[wizard.current.key] });
  }

  /** The options fields, validated: { invert, deadZone, pedalDeadZone } or an error text. */
  calibrationOptions() {
    const read = (id) => Number.parseFloat($(id).value);
    const deadZone = read("calibrate-dead-zone");
    const pedalDeadZone = read("calibrate-pedal-dead-zone");
    for (const [name, value] of [["steering dead zone", deadZone], ["pedal dead zone", pedalDeadZone]]) {
      if (!(value >= 0 && value <= 0.5)) return { error: `The ${name} must be a number from 0 to 0.5 (Experimenter details).` };
    }
    return { invert: $("calibrate-invert").checked, deadZone, pedalDeadZone };
  }

  calibrateFrame() {
    const pad = this.devices.pad(this.page.calibrating);
    const lost = $("calibrate-lost");
    lost.hidden = Boolean(pad);
    lost.textContent = pad
      ? ""
      : this.kind === "gamepad"
        ? `${this.padName} is not connected any more: press a button on it to wake it.`
        : `${this.padName} is not connected any more: press a pedal to wake it.`;
    $("calibrate-record").disabled = !pad;
    if (!pad) return;
    if (document.body.classList.contains("details-on")) {
      renderBars($("calibrate-raw"), pad.axes.map((value, index) => ({ label: `axis ${index}`, value, min: -1, max: 1 })));
    }
    const options = this.calibrationOptions();
    if (!this.wizard.done || options.error) return;
    const travel = this.devices.travelOf(pad.id);
    const input = mapPad(pad, this.wizard.result(options), (c) => travel.untouched(c));
    setRig(this.picture, { steer: input.steering, throttle: input.throttle, brake: input.brake });
    const turn = Math.round(Math.abs(input.steering) * 100);
    const words = this.kind === "gamepad" ? ["Speed up", "Slow down"] : ["Accelerator", "Brake"];
    $("calibrate-steer").textContent = turn === 0 ? "Steering: straight" : `Steering: ${turn}% ${input.steering > 0 ? "left" : "right"}`;
    renderBars($("calibrate-preview"), [
      { label: words[0], value: input.throttle, min: 0, max: 1 },
      { label: words[1], value: input.brake, min: 0, max: 1 },
    ]);
    $("calibrate-preview").dataset.steering = String(input.steering);
  }

  bindCalibration() {
    $("calibrate-record").addEventListener("click", () => {
      const pad = this.devices.pad(this.page.calibrating);
      if (!pad || this.wizard.done) return;
      const key = this.wizard.current.key;
      const result = this.wizard.record(pad);
      if (result.ok) {
        const got = STEP_GOT[key];
        this.showMessage(typeof got === "string" ? got : got[this.kind]);
        $("calibrate-found").append(Object.assign(document.createElement("li"), { textContent: result.message }));
      } else {
        this.showMessage(STEP_RETRY[this.kind][key] || result.message, false);
      }
      this.renderSteps();
    });
    $("calibrate-restart").addEventListener("click", () => {
      const pad = this.devices.pad(this.page.calibrating);
      if (pad) this.enterCalibration(pad);
    });
    $("calibrate-save").addEventListener("click", () => {
      const options = this.calibrationOptions();
      if (options.error) return this.showMessage(options.error, false);
      this.saveCalibration(this.wizard.result(options));
    });
    $("calibrate-profile").addEventListener("click", () => {
      this.saveCalibration(calibrationFromProfile(this.page.profile, this.page.calibrating));
    });
    $("calibrate-saved").addEventListener("click", () => {
      this.done({ kind: "gamepad", id: this.page.calibrating, calibration: this.page.setup.calibration });
    });
  }

  async saveCalibration(calibration) {
    try {
      const saved = this.page.setup.calibration;
      this.page.setup.calibration = await this.api.calibrate(calibration, saved ? saved.saved_at : null);
    } catch (error) {
      return this.showMessage(`The calibration was not stored: ${error.message}`, false);
    }
    this.done({ kind: "gamepad", id: this.page.calibrating, calibration: this.page.setup.calibration });
  }
}
