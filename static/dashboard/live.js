// Live sessions, pushed over /api/dashboard/live/socket (the answer of /api/dashboard/live): the race as it is now (top view with both robots, time, gap,
// belief, P_c, input), or between trials the next trial and the last outcome; tick lateness against its target.

import { actionFailed, api, token } from "./api.js";
import { LEVEL_COLORS, OTHER_CHASER_COLORS, topView } from "./charts.js";
import { $, clock, fixed, h } from "./dom.js";

const OUTCOME_TEXT = { blocked: "blocked", collision: "collision (counts as blocked)", overtaken: "overtaken" };

function bars(now, pcLim) {
  const grid = h("div", { class: "bars" });
  now.belief.forEach((p, k) => {
    grid.append(
      h("span", {}, `P(${k})`),
      h("div", { class: "bar" }, h("div", { style: `width:${(100 * p).toFixed(1)}%;background:${LEVEL_COLORS[k]}` })),
      h("span", { "data-belief": k }, p.toFixed(2)),
    );
  });
  grid.append(
    h("span", {}, "Pc"),
    h("div", { class: "bar" }, h("div", { style: `width:${Math.min(100, (100 * now.potential) / pcLim).toFixed(1)}%;background:#555` })),
    h("span", { "data-potential": "" }, now.potential.toFixed(2)),
  );
  return grid;
}

function control(session, action, label, cls = "secondary") {
  const button = h("button", { class: cls, text: label, "data-action": action });
  button.addEventListener("click", () => send(session, action));
  return button;
}

async function send(session, action) {
  try {
    await api(`/api/sessions/${encodeURIComponent(session.participant_id)}/${action}`, { method: "POST" });
  } catch (error) {
    actionFailed(`${action} of ${session.participant_id} failed: ${error.message}`);
  }
}

/**
 * Abort asks first, and the question stays until it is answered ("Abort the race" or "Keep
 * racing"), Escape is pressed, or the race ends. Returns { root, button, disarm }.
 */
function abortControl(session) {
  const button = h("button", { class: "danger", text: "Abort", "data-action": "abort" });
  const yes = h("button", { class: "danger", text: "Abort the race", "data-action": "abort-confirm" });
  const no = h("button", { class: "secondary", text: "Keep racing", "data-action": "abort-cancel" });
  const question = h(
    "span",
    { class: "confirm-abort", role: "alertdialog", "aria-label": `abort the race of ${session.participant_id}?`, hidden: true },
    "Abort this race? It is stored as aborted and repeated. ",
    yes,
    no,
  );
  const armed = () => !question.hidden;
  const disarm = () => {
    const focused = question.contains(document.activeElement);
    question.hidden = true;
    button.hidden = false;
    if (focused) button.focus();
  };
  button.addEventListener("click", () => {
    button.hidden = true;
    question.hidden = false;
    no.focus();
  });
  yes.addEventListener("click", () => {
    disarm();
    send(session, "abort");
  });
  no.addEventListener("click", disarm);
  document.addEventListener("keydown", (event) => event.key === "Escape" && armed() && disarm());
  return { root: h("span", {}, button, question), button, disarm, armed };
}

function trialName(n, total, practice) {
  return `trial ${n} of ${total} (${practice ? "practice" : "measured"})`;
}

function lastText(last) {
  if (!last) return "none yet";
  const kind = last.practice ? "practice" : "measured";
  const which = last.plan_index === null || last.plan_index === undefined ? `trial ${last.id}` : `trial ${last.plan_index + 1}`;
  if (last.status === "aborted") return `${which} (${kind}, ${last.controller}): aborted${last.abort_reason ? ` — ${last.abort_reason}` : ""}`;
  if (last.status === "invalid") return `${which} (${kind}, ${last.controller}): INVALID, repeated — ${last.abort_reason || "stale input"}`;
  return `${which} (${kind}, ${last.controller}): ${OUTCOME_TEXT[last.outcome] || last.outcome} at ${fixed(last.time_s, 1)} s, final gap ${fixed(last.final_gap, 2)} m`;
}

/** The input as the server gets it: live or stale, stale steps so far against the limit, the
 * rate received, and a warning the moment the page says it samples but the server gets nothing. */
export function inputRow(input) {
  const bad = input.stale_now || input.over || input.disagree;
  const limit = `${Math.round(input.max_stale_share * 100)} %`;
  return h(
    "span",
    { "data-role": "input", "data-bad": bad ? "1" : "0", "data-disagree": input.disagree ? "1" : "0" },
    h("span", { class: `badge ${bad ? "stale" : "ok"}` }, input.stale_now ? "stale (released)" : "live"),
    ` ${input.received_hz.toFixed(0)} messages/s; stale ${input.stale_ticks} of ${input.ticks} steps (${(input.stale_share * 100).toFixed(1)} %, invalid above ${limit})`,
    input.disagree ? h("strong", { class: "warn" }, " — the page says it sends input, but the server gets none") : "",
  );
}

function latenessRow(lateness, target) {
  if (!lateness.ticks) return h("span", { class: "muted" }, "no ticks yet");
  const over = lateness.over.length > 0;
  return h(
    "span",
    { "data-role": "lateness", "data-over": over ? "1" : "0" },
    h("span", { class: `badge ${over ? "stale" : "ok"}` }, over ? `over target (${lateness.over.join(", ")})` : "within target"),
    ` p99 ${fixed(lateness.p99_ms, 1)} ms, max ${fixed(lateness.max_ms, 1)} ms `,
    h("span", { class: "muted" }, `(${lateness.of === "current" ? "this" : "last"} trial, ${lateness.ticks} ticks; target p99 ≤ ${target.p99} ms, max ≤ ${target.max} ms)`),
  );
}

/** Belief and P_c of the ego's model of each chaser of a race against several (labelled by chaser). */
function rivalBars(now, pcLim) {
  const out = h("div", { class: "rivals", "data-role": "rivals" });
  for (const rival of now.rivals) {
    const grid = bars(rival, pcLim);
    grid.dataset.chaser = rival.chaser;
    const threat = rival.threat ? " — the most threatening" : "";
    out.append(h("div", { class: "muted" }, `chaser ${rival.chaser} (${rival.kind})${threat}`), grid);
  }
  return out;
}

function legend(view, robots) {
  const others = (robots && robots.others) || [];
  return h(
    "div",
    { class: "legend" },
    h("span", { class: "swatch", style: "background:#1e5ae6" }), "ego robot ",
    h("span", { class: "swatch", style: "background:#dc2828" }), "participant ",
    ...others.flatMap((o, i) => [
      h("span", { class: "swatch", style: `background:${OTHER_CHASER_COLORS[i % OTHER_CHASER_COLORS.length]}` }),
      `chaser ${o.chaser} (${o.kind}) `,
    ]),
    h("span", { class: "muted" }, `▸ heading; a grey line every ${view.dataset.grid} m; ${others.length ? "every robot" : "both robots"} always in view`),
  );
}

function view(robots, settings, paused = false) {
  const svg = topView(robots, settings.track, { paused });
  return [svg, legend(svg, robots)];
}

function details(session, settings, target) {
  const now = session.now;
  const next = session.next;
  const out = [];
  const kv = h("dl", { class: "kv" });
  if (now) {
    out.push(...view(now, settings, session.paused));
    kv.append(
      h("dt", {}, "Trial"), h("dd", { "data-role": "trial" }, trialName(now.trial, session.trials, now.practice)),
      h("dt", {}, "Time"), h("dd", { "data-role": "time" }, `${fixed(now.t, 1)} s of ${settings.trial.duration_s} s`),
      h("dt", {}, "Gap (ego − participant)"), h("dd", { "data-role": "gap" }, `${fixed(now.gap, 2)} m`),
    );
    if (session.phase === "finished") kv.append(h("dt", {}, "Outcome"), h("dd", { "data-role": "outcome" }, OUTCOME_TEXT[now.outcome] || now.outcome));
    else kv.append(h("dt", {}, "Input"), h("dd", {}, inputRow(session.input)));
  } else if (session.phase === "countdown" && session.input) {
    kv.append(h("dt", {}, "Input"), h("dd", {}, inputRow(session.input)));
  } else {
    if (next) out.push(...view(next, settings));
    const nextText = next
      ? `${trialName(next.trial, session.trials, next.practice)}${next.countdown_s !== null ? `, starts in ${next.countdown_s.toFixed(1)} s` : ""} — robots at its start`
      : "none: the plan is done";
    kv.append(h("dt", {}, "Next"), h("dd", { "data-role": "next" }, nextText));
  }
  if (session.shared_race !== null && session.shared_race !== undefined) {
    kv.append(h("dt", {}, "Shared race"), h("dd", { "data-role": "shared-race" }, `race ${session.shared_race} (below), outside the plan`));
  }
  kv.append(
    h("dt", {}, "Last trial"), h("dd", { "data-role": "last" }, lastText(session.last)),
    h("dt", {}, "Tick lateness"), h("dd", {}, latenessRow(session.lateness, target)),
  );
  out.push(kv);
  if (now && session.phase === "running") {
    out.push(now.rivals && now.rivals.length ? rivalBars(now, settings.mixing.pc_lim) : bars(now, settings.mixing.pc_lim));
  }
  return out;
}

const cards = new Map();

/** The card of a session: its buttons and slots stay put, the rest is redrawn at every poll. */
function card(session) {
  let entry = cards.get(session.participant_id);
  if (!entry) {
    const badge = h("span", { class: "badge", "data-role": "phase" });
    const banner = h("div", { class: "paused-banner", hidden: true }, "PAUSED — the race waits for Resume");
    const body = h("div", {});
    const pause = control(session, "pause", "Pause");
    const resume = control(session, "resume", "Resume");
    const abort = abortControl(session);
    const root = h(
      "div",
      { class: "card", "data-session": session.participant_id },
      h("h3", {}, session.participant_id, badge),
      banner,
      body,
      // The participant page's health reports (frame rate, input rate, 3D view, focus).
      h("div", { class: "slot", "data-slot": "page-health" }),
      h(
        "div",
        { class: "row" },
        pause,
        resume,
        abort.root,
        // The "Watch in 3D" action of the live observer.
        h("span", { class: "slot", "data-slot": "watch-3d" }),
      ),
    );
    const health = root.querySelector('[data-slot="page-health"]');
    const watch = root.querySelector('[data-slot="watch-3d"]');
    entry = { root, body, badge, banner, pause, resume, abort, health, watch };
    cards.set(session.participant_id, entry);
  }
  return entry;
}

function update(session, settings, target) {
  const entry = card(session);
  const racing = session.phase === "running";
  const phase = session.paused && racing ? "paused" : session.phase;
  entry.root.dataset.phase = session.phase;
  entry.root.dataset.paused = session.paused ? "1" : "0";
  entry.root.classList.toggle("paused", session.paused && racing);
  entry.banner.hidden = !(session.paused && racing);
  entry.badge.className = `badge ${phase}`;
  entry.badge.textContent = phase === "instructions" && session.screen ? `instructions: ${session.screen}` : phase;
  entry.pause.disabled = !racing || session.paused;
  entry.resume.disabled = !session.paused;
  entry.resume.className = session.paused ? "" : "secondary";
  const abortable = ["countdown", "running"].includes(session.phase);
  entry.abort.button.disabled = !abortable;
  if (!abortable && entry.abort.armed()) entry.abort.disarm(); // the race ended meanwhile
  entry.body.replaceChildren(...details(session, settings, target));
  entry.health.replaceChildren(...pageHealth(session.page, session.phase, session.input));
  if (session.watchable && !entry.watch.childElementCount) entry.watch.append(watchButton(session));
  return entry.root;
}

/** Warnings of the participant page's own report: what would make a race a bad measurement. */
export function healthWarnings(page, phase) {
  const racing = phase === "countdown" || phase === "running";
  const out = [];
  if (!page.reporting) out.push(page.report_age_s === null ? "the page has not reported yet" : `no report for ${page.report_age_s.toFixed(0)} s`);
  if (page.reporting) {
    if (!page.focused) out.push("the page does not have the keyboard (focus lost)");
    if (!page.visible) out.push("the page is hidden (another tab or window)");
    if (page.device === "gamepad" && page.device_connected === false) out.push("the wheel is not connected");
    if (page.input_hz < 50 && racing) out.push(`input sampled at ${page.input_hz.toFixed(0)} Hz (< 50)`);
    if (page.fps < 10 && racing) out.push(`the page draws ${page.fps.toFixed(0)} frames per second (< 10)`);
  }
  if (page.view === "frozen") out.push("the 3D view is frozen: it draws none of the frames it is sent");
  if (page.view === "none" && racing) out.push("no 3D view is connected");
  return out;
}

function pageHealth(page, phase, input = null) {
  if (!page) return [];
  const warnings = healthWarnings(page, phase);
  if (input && input.disagree) warnings.push("the page says it sends input, but the server gets none");
  const facts = page.reporting
    ? `${page.fps.toFixed(0)} fps, input ${page.input_hz.toFixed(0)} Hz, ${page.device}${page.focused ? ", focused" : ""}`
    : "no report";
  const view = { drawing: "drawing", frozen: "FROZEN", paired: "paired (idle)", none: "not connected", off: "off (--no-viser)" }[page.view] || page.view;
  return [
    h(
      "div",
      { class: "page-health", "data-role": "page-health", "data-ok": warnings.length ? "0" : "1" },
      h("span", { class: `badge ${warnings.length ? "stale" : "ok"}` }, warnings.length ? "page: check" : "page: ok"),
      ` Participant page: ${facts}; 3D view ${view}`,
      page.observers ? h("span", { class: "muted" }, ` (${page.observers} watching)`) : "",
      ...warnings.map((w) => h("div", { class: "warning", "data-warning": "" }, `⚠ ${w}`)),
    ),
  ];
}

function watchButton(session) {
  const button = h("button", { class: "secondary", text: "Watch in 3D", "data-action": "watch" });
  button.addEventListener("click", async () => {
    // the window opens on the click (pop-up rules), then goes to the observer's Viser client
    const view = window.open("about:blank", `watch-${session.participant_id}`);
    const pairing = await api(`/api/sessions/${encodeURIComponent(session.participant_id)}/observe`, { method: "POST" });
    // one use: the observer's client on this server's own port (over wss when the dashboard is https)
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const socket = `${scheme}://${location.host}${pairing.path}`;
    const url = `${location.origin}/viser-client/?websocket=${encodeURIComponent(socket)}`;
    if (view) view.location = url;
    button.dataset.url = url;
  });
  return button;
}

function studyNotice(study) {
  const notice = $("#live-study");
  notice.hidden = !study;
  if (!study) return;
  notice.textContent =
    `Simulated study ${study.study_id ?? ""} is running (${study.done} of ${study.total} trials, ${study.workers} worker process(es)): ` +
    "it shares this machine's cores with the races below; watch their tick lateness.";
}

let latest = null;

/** The last live answer (sessions racing now), for the study launcher's warning. */
export function lastLive() {
  return latest;
}

/** The database under the Live header: free space, or why nothing can be stored (races stop). */
function storeNotice(store) {
  const line = $("#live-store");
  if (!line || !store) return;
  const free = store.free_bytes === null ? "free space unknown" : `${(store.free_bytes / 2 ** 30).toFixed(2)} GiB free`;
  let text = `Database: takes writes, ${free}`;
  if (store.fault) text = `Database cannot be written: ${store.fault}. Races are stopped and none can start.`;
  else if (store.low_space) text = `Database disk nearly full: ${free}, a race needs ${(store.min_free_bytes / 2 ** 20).toFixed(0)} MiB. No race can start.`;
  if (store.recovered_to) text += ` Its data was copied to ${store.recovered_to}.`;
  if (store.dropped_rows) text += ` ${store.dropped_rows} telemetry rows were lost.`;
  line.textContent = text;
  line.dataset.bad = store.fault || store.low_space || store.dropped_rows ? "1" : "0";
  line.className = line.dataset.bad === "1" ? "store-line bad" : "store-line muted";
}

/** Draw one Live answer (the socket's message, as GET /api/dashboard/live answers). */
function render(data, settings) {
  latest = data;
  const sessions = data.sessions;
  $("#live-empty").hidden = sessions.length > 0;
  studyNotice(data.study);
  storeNotice(data.store);
  const live = new Set(sessions.map((session) => session.participant_id));
  for (const id of [...cards.keys()]) if (!live.has(id)) cards.delete(id);
  const roots = sessions.map((session) => update(session, settings, data.lateness_target_ms));
  const container = $("#live-sessions");
  if (roots.length !== container.children.length || roots.some((root, i) => container.children[i] !== root)) {
    container.replaceChildren(...roots);
  }
}

/** Cards as they last were, marked stale, their controls off, while the server cannot be reached. */
function markStale(since, attempt) {
  const container = $("#live-sessions");
  container.dataset.stale = "1";
  for (const button of container.querySelectorAll("button")) button.disabled = true;
  const line = $("#live-updated");
  line.dataset.state = "unreachable";
  line.textContent = `server unreachable since ${since}: these cards show that moment, their controls are off; reconnecting${attempt > 1 ? ` (attempt ${attempt})` : ""}…`;
}

function markLive() {
  const container = $("#live-sessions");
  if (container.dataset.stale === "1") {
    container.dataset.stale = "0";
    for (const button of container.querySelectorAll("button")) button.disabled = false;
  }
  const line = $("#live-updated");
  line.dataset.state = "live";
  line.textContent = `live, updated ${clock()}`;
}

/** Longest silence of the live socket before the server is called unreachable [ms] (it sends at
 * least every 2 s: app/server/routers/dashboard_push.py). */
const SILENCE_MS = 5000;
const MAX_RETRY_MS = 5000;

let feed = null;

/** The Live tab's socket: the token first, then every change pushed; reconnects after a drop. */
class LiveFeed {
  constructor(settings) {
    this.settings = settings;
    this.closed = false;
    this.attempt = 0;
    this.since = null;
    this.silence = null;
    this._open();
  }

  close() {
    this.closed = true;
    clearTimeout(this.silence);
    if (this.socket) this.socket.close(1000, "tab closed");
  }

  _open() {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const socket = new WebSocket(`${scheme}://${location.host}/api/dashboard/live/socket`);
    this.socket = socket;
    socket.addEventListener("open", () => socket.send(JSON.stringify({ token: token() })));
    socket.addEventListener("message", (event) => {
      this.attempt = 0;
      this.since = null;
      this._listen();
      markLive(); // first: the cards' own rules then disable what cannot be used now
      render(JSON.parse(event.data), this.settings);
    });
    socket.addEventListener("close", (event) => {
      if (this.socket !== socket || this.closed) return;
      this._drop(event.code === 4403 ? "the server refused the token" : null);
    });
  }

  /** Call the server unreachable when it stays silent (a cable pulled sends no close). */
  _listen() {
    clearTimeout(this.silence);
    this.silence = setTimeout(() => {
      if (this.socket) this.socket.close();
      this._drop(null);
    }, SILENCE_MS);
  }

  _drop(refusal) {
    clearTimeout(this.silence);
    const socket = this.socket;
    this.socket = null;
    if (socket && socket.readyState <= WebSocket.OPEN) socket.close();
    if (refusal) {
      $("#live-updated").textContent = `not live: ${refusal}`;
      return;
    }
    this.since = this.since || clock();
    this.attempt += 1;
    markStale(this.since, this.attempt);
    const delay = Math.min(MAX_RETRY_MS, 500 * 2 ** (this.attempt - 1));
    setTimeout(() => this.closed || this.socket || this._open(), delay);
  }
}

export function startLive(settings) {
  stopLive();
  feed = new LiveFeed(settings);
}

export function stopLive() {
  if (feed !== null) feed.close();
  feed = null;
}
