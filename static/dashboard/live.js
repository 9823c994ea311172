// Live sessions: polled from /api/sessions; top view, phase, time, gap, belief, P_c, input health, lateness.

import { api } from "./api.js";
import { topView } from "./charts.js";
import { $, fixed, h } from "./dom.js";

const LEVEL_COLORS = ["var(--level0)", "var(--level1)", "var(--level2)"];

function bars(session, pcLim) {
  const grid = h("div", { class: "bars" });
  session.belief.forEach((p, k) => {
    grid.append(
      h("span", {}, `P(${k})`),
      h("div", { class: "bar" }, h("div", { style: `width:${(100 * p).toFixed(1)}%;background:${LEVEL_COLORS[k]}` })),
      h("span", { "data-belief": k }, p.toFixed(2)),
    );
  });
  grid.append(
    h("span", {}, "Pc"),
    h("div", { class: "bar" }, h("div", { style: `width:${Math.min(100, (100 * session.potential) / pcLim).toFixed(1)}%;background:#555` })),
    h("span", { "data-potential": "" }, session.potential.toFixed(2)),
  );
  return grid;
}

function control(session, action, label, cls = "secondary") {
  const button = h("button", { class: cls, text: label, "data-action": action });
  button.addEventListener("click", async () => {
    if (action === "abort" && button.dataset.armed !== "1") {
      button.dataset.armed = "1";
      button.textContent = "Confirm abort";
      setTimeout(() => {
        button.dataset.armed = "";
        button.textContent = label;
      }, 4000);
      return;
    }
    await api(`/api/sessions/${encodeURIComponent(session.participant_id)}/${action}`, { method: "POST" });
  });
  return button;
}

function details(session, settings) {
  const stale = session.input_stale && session.phase === "running";
  return [
    topView(session, settings.track),
    h(
      "dl",
      { class: "kv" },
      h("dt", {}, "Trial"), h("dd", {}, `${session.trial} of ${session.trials}`),
      h("dt", {}, "Time"), h("dd", { "data-role": "time" }, `${fixed(session.t, 1)} s`),
      h("dt", {}, "Gap (ego − opponent)"), h("dd", {}, `${fixed(session.gap, 2)} m`),
      h("dt", {}, "Input"), h("dd", {}, h("span", { class: `badge ${stale ? "stale" : "ok"}` }, stale ? "stale (released)" : "ok")),
      h("dt", {}, "Tick lateness"), h("dd", {}, `p99 ${fixed(session.lateness_p99_ms, 1)} ms, max ${fixed(session.lateness_max_ms, 1)} ms`),
    ),
    bars(session, settings.mixing.pc_lim),
  ];
}

const cards = new Map();

/** The card of a session: its buttons stay put, the rest is redrawn at every poll. */
function card(session) {
  let entry = cards.get(session.participant_id);
  if (!entry) {
    const badge = h("span", { class: "badge", "data-role": "phase" });
    const body = h("div", {});
    const root = h(
      "div",
      { class: "card", "data-session": session.participant_id },
      h("h3", {}, session.participant_id, badge),
      body,
      h(
        "div",
        { class: "row" },
        control(session, "pause", "Pause"),
        control(session, "resume", "Resume"),
        control(session, "abort", "Abort", "danger"),
      ),
    );
    entry = { root, body, badge };
    cards.set(session.participant_id, entry);
  }
  return entry;
}

function update(session, settings) {
  const entry = card(session);
  const phase = session.paused ? "paused" : session.phase;
  entry.root.dataset.phase = session.phase;
  entry.root.dataset.paused = session.paused ? "1" : "0";
  entry.badge.className = `badge ${phase}`;
  entry.badge.textContent = phase;
  entry.body.replaceChildren(...details(session, settings));
  return entry.root;
}

let timer = null;

export function startLive(settings) {
  async function poll() {
    try {
      const sessions = await api("/api/sessions");
      $("#live-empty").hidden = sessions.length > 0;
      const live = new Set(sessions.map((session) => session.participant_id));
      for (const id of [...cards.keys()]) if (!live.has(id)) cards.delete(id);
      const roots = sessions.map((session) => update(session, settings));
      const container = $("#live-sessions");
      if (roots.length !== container.children.length || roots.some((root, i) => container.children[i] !== root)) {
        container.replaceChildren(...roots);
      }
      $("#live-updated").textContent = `updated ${new Date().toLocaleTimeString()}`;
    } catch (e) {
      $("#live-updated").textContent = `not updated: ${e.message}`;
    }
  }
  stopLive();
  poll();
  timer = setInterval(poll, 400);
}

export function stopLive() {
  if (timer !== null) clearInterval(timer);
  timer = null;
}
