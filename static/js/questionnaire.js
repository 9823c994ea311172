// The questionnaire screen: the items the server says are due, one at a time, each answered with
// the mouse, the keyboard (Tab to move, arrow keys to choose, Enter to go on) or a gamepad (d-pad
// or stick to choose, A to go on, B to skip an optional question). Each answer is posted at once
// with the time from the item shown to answered; the server checks it and says what is next, so
// a reload resumes at the first unanswered item (app/questionnaires/README.md).

import { $ } from "./ui.js";

/** Stick deflection that counts as a push, and the one it must fall back under before the next [-]. */
const PUSH = 0.6;
const RELEASE = 0.3;

/** Standard-mapping gamepad buttons: A, B, d-pad up, down, left, right. */
const BUTTON = { a: 0, b: 1, up: 12, down: 13, left: 14, right: 15 };

export class QuestionnaireScreen {
  /** `go(screen, frameHandler)` shows a screen; `devices` is the page's Devices. */
  constructor({ api, page, go, devices }) {
    Object.assign(this, { api, page, go, devices });
    this.due = null;
    this.item = null;
    this.value = null;
    this.shownAt = 0;
    this.done = null;
    this.sending = false;
    this.sticks = new Map(); // pad id -> last stick direction (-1, 0, +1)
    $("q-form").addEventListener("submit", (event) => {
      event.preventDefault();
      this.submit(false);
    });
    $("q-form").addEventListener("keydown", (event) => {
      if (event.key !== "Enter" || event.isComposing) return;
      const tag = event.target.tagName;
      if (tag === "BUTTON" || (tag === "TEXTAREA" && !(event.ctrlKey || event.metaKey))) return;
      event.preventDefault();
      this.submit(false);
    });
    $("q-skip").addEventListener("click", () => this.submit(true));
  }

  /** Show what is due (or call `done` at once when nothing is); `done()` once all is answered. */
  async open(done) {
    this.done = done;
    let answer;
    try {
      answer = await this.api.questionnaire();
    } catch (error) {
      this.message(`The questions could not be loaded (${error.message}). Reload the page.`);
      return;
    }
    this.show(answer.due);
  }

  show(due) {
    this.due = due;
    this.page.questionnaire = due;
    if (!due) {
      const done = this.done;
      this.done = null;
      done?.();
      return;
    }
    if (this.page.screen !== "questionnaire") this.go("questionnaire", (now) => this.frame(now));
    const index = due.items.findIndex((item) => item.id === due.next_item);
    this.item = due.items[index];
    this.value = null;
    $("q-title").textContent = due.title;
    $("q-intro").textContent = due.intro || "";
    $("q-intro").hidden = !due.intro;
    $("q-progress").textContent = `Question ${index + 1} of ${due.items.length}`;
    $("q-text").textContent = this.item.text;
    $("q-skip").hidden = this.item.required;
    $("q-screen-help").textContent = this.item.kind === "text"
      ? "Type your answer, then press Tab and Enter (or Ctrl+Enter) to go on."
      : "Choose with the mouse, the arrow keys or the gamepad's d-pad or stick; press Enter or A to go on.";
    this.message("");
    this.render();
    // a stick (or wheel) still turned from the race moves nothing until it has come back
    for (const pad of this.devices.pads) this.sticks.set(pad.id, Math.abs(pad.axes[0] ?? 0) >= RELEASE ? 1 : 0);
    this.shownAt = performance.now();
    this.focus();
  }

  render() {
    const control = $("q-control");
    control.replaceChildren();
    control.dataset.kind = this.item.kind;
    const item = this.item;
    if (item.kind === "likert" || item.kind === "choice") {
      const points = item.kind === "likert" ? Array.from({ length: item.points }, (_, i) => i + 1) : item.options;
      const group = document.createElement("div");
      group.className = item.kind === "likert" ? "points scale" : "points options";
      group.setAttribute("role", "radiogroup");
      group.setAttribute("aria-labelledby", "q-text");
      points.forEach((value, i) => {
        const label = document.createElement("label");
        label.className = "point";
        const input = document.createElement("input");
        input.type = "radio";
        input.name = "q-answer";
        input.value = String(value);
        input.addEventListener("change", () => this.set(value));
        const name = document.createElement("span");
        name.className = "point-label";
        name.textContent = String(value);
        label.append(input, name);
        if (item.kind === "likert") {
          const anchor = item.anchors.length === item.points ? item.anchors[i] : i === 0 ? item.anchors[0] : i === item.points - 1 ? item.anchors[1] : "";
          if (anchor) {
            const text = document.createElement("span");
            text.className = "anchor";
            text.textContent = anchor;
            label.append(text);
          }
        }
        group.append(label);
      });
      control.append(group);
    } else if (item.kind === "slider") {
      const input = document.createElement("input");
      input.type = "range";
      input.id = "q-slider";
      input.min = "0";
      input.max = "100";
      input.step = String(item.step);
      input.value = "50";
      input.className = "untouched";
      input.setAttribute("aria-labelledby", "q-text");
      input.setAttribute("aria-valuetext", "not set yet");
      input.addEventListener("input", () => this.set(Number(input.value)));
      const ends = document.createElement("div");
      ends.className = "slider-ends";
      for (const text of item.anchors) {
        const span = document.createElement("span");
        span.textContent = text;
        ends.append(span);
      }
      const shown = document.createElement("output");
      shown.id = "q-slider-value";
      shown.textContent = "Not set yet: move the slider.";
      control.append(input, ends, shown);
    } else {
      const area = document.createElement("textarea");
      area.id = "q-textarea";
      area.maxLength = item.max_length;
      area.rows = 4;
      area.setAttribute("aria-labelledby", "q-text");
      const count = document.createElement("p");
      count.className = "small";
      const update = () => {
        count.textContent = `${area.value.length} of ${item.max_length} characters`;
        this.value = area.value.trim() ? area.value : null;
      };
      area.addEventListener("input", update);
      update();
      control.append(area, count);
    }
  }

  /** The item's answer is now `value` (shown at once). */
  set(value) {
    this.value = value;
    const item = this.item;
    if (item.kind === "slider") {
      const input = $("q-slider");
      input.classList.remove("untouched");
      input.value = String(value);
      input.setAttribute("aria-valuetext", `${value}`);
      $("q-slider-value").textContent = `${value} (${item.anchors[0]} 0 \u2013 100 ${item.anchors[1]})`;
    } else if (item.kind !== "text") {
      for (const input of $("q-control").querySelectorAll("input[type=radio]")) {
        input.checked = input.value === String(value);
        input.closest("label").classList.toggle("chosen", input.checked);
      }
    }
    this.message("");
  }

  /** Keyboard focus on the item's control: the chosen point, else the first one. */
  focus() {
    const control = $("q-control");
    const target = control.querySelector("input:checked") || control.querySelector("input, textarea");
    target?.focus({ preventScroll: true });
  }

  /** Move the answer one step (a gamepad push): -1 towards the start, +1 towards the end. */
  step(direction) {
    const item = this.item;
    if (!item || item.kind === "text") return;
    if (item.kind === "slider") {
      const from = this.value ?? 50 - direction * item.step; // the first push sets the middle
      this.set(Math.min(100, Math.max(0, from + direction * item.step)));
    } else {
      const values = item.kind === "likert" ? Array.from({ length: item.points }, (_, i) => i + 1) : item.options;
      const at = values.indexOf(this.value);
      const next = at < 0 ? (direction > 0 ? 0 : values.length - 1) : Math.min(values.length - 1, Math.max(0, at + direction));
      this.set(values[next]);
    }
    this.focus();
  }

  /** Each animation frame on this screen: the gamepads' d-pad, stick and buttons. */
  frame() {
    if (this.page.screen !== "questionnaire" || !this.item) return;
    for (const pad of this.devices.pads) {
      const standard = pad.mapping === "standard";
      for (const button of this.devices.newButtonPresses(pad.id)) {
        if (button === BUTTON.a) this.submit(false);
        else if (button === BUTTON.b && !this.item.required) this.submit(true);
        else if (standard && (button === BUTTON.left || button === BUTTON.up)) this.step(-1);
        else if (standard && (button === BUTTON.right || button === BUTTON.down)) this.step(1);
      }
      // the stick (or a wheel's steering) left / right; a standard pad's stick up / down too
      const x = pad.axes[0] ?? 0;
      const y = standard ? (pad.axes[1] ?? 0) : 0;
      const push = Math.abs(x) >= Math.abs(y) ? x : y;
      const last = this.sticks.get(pad.id) ?? 0;
      if (last === 0 && Math.abs(push) >= PUSH) {
        this.sticks.set(pad.id, Math.sign(push));
        this.step(Math.sign(push));
      } else if (last !== 0 && Math.abs(push) < RELEASE) {
        this.sticks.set(pad.id, 0);
      }
    }
  }

  message(text) {
    $("q-message").textContent = text;
  }

  /** Post the answer (`skip`: none, for an optional item); show the next item or finish. */
  async submit(skip) {
    if (!this.item || this.sending) return;
    const item = this.item;
    const value = skip ? null : this.value;
    if (value === null && item.required) {
      this.message(item.kind === "slider" ? "Please move the slider to your answer first." : item.kind === "text" ? "Please write an answer first." : "Please choose an answer first.");
      return;
    }
    this.sending = true;
    $("q-next").disabled = true;
    try {
      const answer = await this.api.answer({
        questionnaire_id: this.due.questionnaire_id,
        questionnaire_sha256: this.due.questionnaire_sha256,
        after_index: this.due.after_index,
        item_id: item.id,
        value,
        duration_s: Math.max(0, (performance.now() - this.shownAt) / 1000),
      });
      this.show(answer.due);
    } catch (error) {
      if (error.status === 409) {
        const fresh = await this.api.questionnaire().catch(() => null);
        if (fresh) this.show(fresh.due);
        this.message(error.message);
      } else {
        this.message(`That answer was not saved: ${error.message}`);
      }
    } finally {
      this.sending = false;
      $("q-next").disabled = false;
    }
  }
}
