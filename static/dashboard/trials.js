// Trials: the filtered list, and one trial's belief and P_c over time, both paths, decisions, and its Viser replay.

import { api, blob, download } from "./api.js";
import { COLORS, LEVEL_COLORS, pathsChart, pathsTimeline, timeChart } from "./charts.js";
import { $, fillTable, fixed, h, when } from "./dom.js";

let replayUrl = null;
let currentTrial = null;

const FILTERS = ["participant_id", "study_id", "controller", "opponent", "outcome"];

function filterQuery() {
  const query = new URLSearchParams();
  for (const name of FILTERS) {
    const value = $(`#trials-filters [name=${name}]`).value;
    if (value) query.set(name, value);
  }
  // dates are the experimenter's local days: from the start of the first to the end of the last
  const from = $("#trials-filters [name=date_from]").value;
  const to = $("#trials-filters [name=date_to]").value;
  if (from) query.set("started_from", new Date(`${from}T00:00:00`).toISOString());
  if (to) {
    const end = new Date(`${to}T00:00:00`);
    end.setDate(end.getDate() + 1);
    query.set("started_before", end.toISOString());
  }
  return query.toString();
}

function setChoices(name, values, label = (v) => String(v)) {
  const select = $(`#trials-filters [name=${name}]`);
  const current = select.value;
  const all = values.map(String);
  if (current && !all.includes(current)) all.push(current);
  select.replaceChildren(h("option", { value: "" }, "all"), ...all.map((v) => h("option", { value: v, selected: v === current }, label(v))));
}

function outcomeText(t) {
  if (t.status === "finished") return t.outcome || "";
  if (t.status === "aborted") return `aborted${t.abort_reason ? ` (${t.abort_reason})` : ""}`;
  if (t.status === "invalid") return `invalid: not a result, repeated (${t.outcome || "no outcome"})`;
  return t.status;
}

/** A human trial's input health: stale steps of all, and whether the trial counts. */
export function inputHealthText(health) {
  if (!health || health.ticks === undefined) return "";
  const share = health.stale_share ?? (health.ticks ? health.stale_ticks / health.ticks : 0);
  const limit = health.max_stale_share === undefined ? "" : `, limit ${Math.round(health.max_stale_share * 100)} %`;
  return `stale ${health.stale_ticks}/${health.ticks} (${(share * 100).toFixed(1)} %${limit})`;
}

export async function loadTrials() {
  const data = await api(`/api/dashboard/trials?${filterQuery()}`);
  setChoices("participant_id", data.choices.participants);
  setChoices("study_id", data.choices.studies, (v) => `study ${v}`);
  setChoices("controller", data.choices.controllers);
  setChoices("opponent", data.choices.opponents);
  setChoices("outcome", data.choices.outcomes);
  fillTable(
    $("#trials-table"),
    data.trials.map((t) => {
      const tr = h(
        "tr",
        { "data-trial": t.id, class: currentTrial === t.id ? "selected" : undefined },
        h("td", { class: "num" }, t.id),
        h("td", { "data-role": "date" }, when(t.started_at)),
        h("td", {}, t.participant_id),
        h("td", { class: "num" }, t.study_id ?? ""),
        h("td", {}, t.controller),
        h("td", {}, t.opponent_kind),
        h("td", { class: "num" }, t.seed),
        h("td", {}, t.practice ? "practice" : ""),
        h("td", { "data-role": "outcome" }, outcomeText(t)),
        h("td", { "data-role": "input", class: t.status === "invalid" ? "bad" : undefined }, inputHealthText(t.input_health)),
        h("td", { class: "num" }, fixed(t.time_s, 1)),
        h("td", { class: "num" }, fixed(t.final_gap, 2)),
      );
      tr.addEventListener("click", () => showTrial(t.id));
      return tr;
    }),
  );
  $("#trials-more").textContent =
    data.total > data.shown ? `showing the newest ${data.shown} of ${data.total} matching trials` : `${data.total} matching trial(s)`;
  $("#trials-more").dataset.total = data.total;
  return data;
}

/** Stop the replay (its 3D view costs CPU even when out of sight). */
export function closeReplay() {
  const iframe = $("#replay-frame");
  iframe.hidden = true;
  iframe.removeAttribute("src");
  $("#replay-legend").hidden = true;
  if (replayUrl) URL.revokeObjectURL(replayUrl);
  replayUrl = null;
  $("#replay-status").textContent = "";
}

/** Which chaser (0-based, start order) the trial's opponent columns hold: in a race against several
 * the participant's, the first 'human' of the race's name (as app/viz/replay.py's own_chaser); else 0. */
function ownChaser(trial) {
  const kinds = String(trial.opponent_kind || "").split("+");
  return kinds.length > 1 && kinds.includes("human") ? kinds.indexOf("human") : 0;
}

/** In a race against several chasers, the chasers besides the trial's own (``ownChaser``), in start
 * order: [{index (0-based in ticks.chasers), kind}]; none in a two-robot race. */
export function otherChasers(trial) {
  const kinds = String(trial.opponent_kind || "").split("+");
  if (kinds.length < 2) return [];
  const own = ownChaser(trial);
  return kinds.map((kind, index) => ({ index, kind })).filter(({ index }) => index !== own);
}

function opponentName(trial) {
  if (String(trial.opponent_kind || "").includes("+")) return `chaser ${ownChaser(trial) + 1}: participant ${trial.participant_id}`;
  return trial.opponent_kind === "human" ? `opponent: participant ${trial.participant_id}` : `opponent: simulated ${trial.opponent_kind}`;
}

/** The person's steering, throttle and brake as the server used them at each step, and how they
 * raced (app/race/human_measures.py); nothing for a simulated opponent. */
function humanInputs(ticks, measures, { width, tMax }) {
  const driven = ticks.filter((t) => t.steering !== null && t.steering !== undefined);
  if (!driven.length) return [];
  const line = (key, name, color) => ({ name, key, color, step: true, points: driven.map((t) => [t.t, t[key]]) });
  const chart = timeChart(
    [line("steering", "steering", "#2563eb"), line("throttle", "throttle", "#16a34a"), line("brake", "brake", "#dc2626")],
    { yMin: -1, yMax: 1, height: 200, width, tMax, label: "the participant's inputs over time", yTitle: "input", yFormat: (v) => v.toFixed(1) },
  );
  chart.dataset.role = "inputs-chart";
  const m = measures || {};
  const note = h(
    "p",
    { class: "muted", "data-role": "human-measures" },
    `Steering -1 (right) .. +1 (left), throttle and brake 0 .. 1, as the server used them at each step. ` +
      `Closest gap ${fixed(m.closest_gap_m, 2)} m, closest distance ${fixed(m.closest_distance_m, 2)} m, ` +
      `${fixed(m.alongside_s, 1)} s alongside, ${m.passing_attempts ?? "–"} passing attempt(s).`,
  );
  return [chart, note];
}

export async function showTrial(id) {
  currentTrial = id;
  closeReplay();
  for (const tr of document.querySelectorAll("#trials-table tbody tr")) tr.classList.toggle("selected", Number(tr.dataset.trial) === id);
  const data = await api(`/api/trials/${id}/telemetry`);
  const trial = data.trial;
  const settings = trial.settings;
  $("#trial-detail").hidden = false;
  $("#trial-detail").dataset.trial = id;
  $("#trial-title").textContent =
    `Trial ${id}: ${trial.participant_id}, ${trial.controller} vs ${trial.opponent_kind}, seed ${trial.seed} — ` +
    `${trial.status}${trial.outcome ? `, ${trial.outcome} at ${fixed(trial.time_s, 1)} s, final gap ${fixed(trial.final_gap, 2)} m` : ""}`;
  $("#trial-source").textContent =
    `Started ${when(trial.started_at)}${trial.finished_at ? `, ended ${when(trial.finished_at)}` : ""}. ` +
    (trial.input_health ? `Input: ${inputHealthText(trial.input_health)}${trial.status === "invalid" ? ` — INVALID, not a result: ${trial.abort_reason}` : ""}. ` : "") +
    (trial.wall_contact_ticks != null
      ? `Wall contact: ${trial.wall_contact_ticks} ticks (${fixed(trial.wall_contact_ticks * settings.trial.dt, 1)} s). `
      : "") +
    (data.source === "stored"
      ? `${data.ticks.length} stored ticks, ${data.decisions.length} decisions.`
      : `Simulated trial: telemetry re-run from its stored settings and seed (${data.ticks.length} ticks) — ` +
        (data.reproduced ? "the re-run reproduces the stored outcome, time and gap." : "WARNING: the re-run differs from the stored result."));
  const decisions = data.decisions;
  const tMax = Math.max(settings.trial.dt, ...data.ticks.map((t) => t.t));
  const width = Math.max(560, Math.floor($("#trial-detail").clientWidth) - 4);
  const belief = [0, 1, 2].map((k) => ({
    name: `P(${k}): level ${k}`,
    key: `P(${k})`,
    color: LEVEL_COLORS[k],
    step: true,
    points: decisions.map((d) => [d.t, d.belief[k]]),
  }));
  const beliefChart = timeChart(belief, { yMax: 1, width, tMax, label: "belief over time", yTitle: "probability" });
  const pcLim = settings.mixing.pc_lim;
  const potential = { name: "Pc", color: "#444", step: true, width: 1.8, points: decisions.map((d) => [d.t, d.potential]) };
  const pcChart = timeChart([potential], {
    yMax: Math.max(pcLim * 1.25, 0.05, ...decisions.map((d) => d.potential)), height: 170, width, tMax,
    label: "P_c over time", yTitle: "Pc", yFormat: (v) => v.toFixed(2), guides: [{ name: `Pc,lim ${pcLim}`, value: pcLim, color: "#b42318" }],
  });
  const conventional = trial.controller === "conventional";
  $("#belief-chart").replaceChildren(
    beliefChart,
    pcChart,
    ...humanInputs(data.ticks, data.measures, { width, tMax }),
    conventional
      ? h("p", { class: "note", "data-role": "pc-note" }, "Pc is 0 by design here: the conventional controller holds the level-change potential at 0 and always follows the best trajectory (it never mixes in the fail-safe one).")
      : h("p", { class: "muted" }, `Mixing starts when Pc exceeds Pc,lim = ${pcLim}.`),
  );
  const paths = {
    ego: data.ticks.map((t) => [t.t, t.ego_x, t.ego_y]),
    opponent: data.ticks.map((t) => [t.t, t.opponent_x, t.opponent_y]),
    others: otherChasers(trial).map(({ index }) => data.ticks.map((t) => [t.t, t.chasers[index][0], t.chasers[index][1]])),
  };
  $("#paths-chart").replaceChildren(...(paths.ego.length ? pathsWithTimeline(paths, data, trial, width) : [h("p", { class: "muted" }, "No ticks.")]));
  fillTable(
    $("#decisions-table"),
    decisions.map((d) =>
      h(
        "tr",
        {},
        h("td", { class: "num" }, d.step),
        h("td", { class: "num" }, fixed(d.t, 1)),
        ...d.belief.map((p) => h("td", { class: "num" }, fixed(p, 3))),
        h("td", { class: "num" }, fixed(d.potential, 2)),
        h("td", { class: "num" }, d.estimated_level),
        h("td", { class: "num" }, d.fail_level),
        h("td", { class: "num" }, d.best_level),
        h("td", { class: "num" }, d.fail_safe_level),
      ),
    ),
  );
  $("#replay-duration").textContent = `${fixed(tMax, 1)} s`;
  const top = $("#trial-detail").getBoundingClientRect().top;
  if (top > window.innerHeight * 0.8) $("#trial-detail").scrollIntoView({ block: "start" }); // below the list
  return data;
}

let playing = null;

function pathsWithTimeline(paths, data, trial, width) {
  const settings = trial.settings;
  const chasers = otherChasers(trial);
  const others = chasers.map(({ index, kind }) => `chaser ${index + 1}: ${kind === "human" ? "another participant" : kind}`);
  const chart = pathsChart(paths, settings.track, { width, names: { ego: `ego robot (${trial.controller})`, opponent: opponentName(trial), others } });
  const timeline = pathsTimeline(chart, data.ticks, data.decisions, { dt: settings.trial.dt, others: chasers.map((c) => c.index) });
  const play = h("button", { class: "secondary", text: "Play", "data-action": "play-paths" });
  const tMax = Math.max(...data.ticks.map((t) => t.t));
  play.addEventListener("click", () => {
    if (playing !== null) {
      cancelAnimationFrame(playing);
      playing = null;
      play.textContent = "Play";
      return;
    }
    let t = Number(timeline.dataset.t);
    if (t >= tMax) t = 0;
    let last = performance.now();
    play.textContent = "Pause";
    const frame = (now) => {
      t += (now - last) / 1000;
      last = now;
      timeline.show(t);
      if (t >= tMax || !timeline.isConnected) {
        playing = null;
        play.textContent = "Play";
        return;
      }
      playing = requestAnimationFrame(frame);
    };
    playing = requestAnimationFrame(frame);
  });
  const caption = h(
    "span",
    { class: "muted" },
    "Drag the timeline (race time in seconds) or play it at 1x: every robot where it was then, and the ego's references of the decision then: ",
    h("span", { style: "color:#dc1e1e" }, "best (dashed red)"), ", ",
    h("span", {}, "fail-safe (dashed black)"), ", ",
    h("span", { style: "color:#1e5ae6" }, "mixed (blue)"), ".",
  );
  return [chart, timeline, h("div", { class: "row" }, play, caption)];
}

async function openReplay() {
  if (currentTrial === null) return;
  const id = currentTrial;
  closeReplay();
  $("#replay-status").textContent = "recording…";
  try {
    const recording = await blob(`/api/trials/${id}/replay.viser`);
    if (id !== currentTrial) return;
    replayUrl = URL.createObjectURL(recording);
    const iframe = $("#replay-frame");
    iframe.src = `/viser-client/?playbackPath=${encodeURIComponent(replayUrl)}`;
    iframe.hidden = false;
    $("#replay-legend").hidden = false;
    $("#replay-status").textContent = `${(recording.size / 1024).toFixed(0)} KiB recording`;
    $("#replay-block").scrollIntoView({ block: "start", behavior: "instant" });
  } catch (e) {
    $("#replay-status").textContent = `no replay: ${e.message}`;
  }
}

export function setUpTrials() {
  $("#trials-refresh").addEventListener("click", loadTrials);
  $("#trials-filters").addEventListener("change", loadTrials);
  $("#trials-filters").addEventListener("reset", (event) => {
    event.preventDefault(); // a select's default is its last choice (the options are rebuilt): clear by hand
    for (const field of event.target.elements) if (field.name) field.value = "";
    loadTrials();
  });
  $("#replay-open").addEventListener("click", openReplay);
  $("#replay-download").addEventListener("click", async () => {
    if (currentTrial === null) return;
    try {
      await download(`/api/trials/${currentTrial}/replay.viser`, `trial-${currentTrial}.viser`);
    } catch (e) {
      $("#replay-status").textContent = `no replay: ${e.message}`;
    }
  });
  for (const [name, color] of [["ego", COLORS.ego], ["opponent", COLORS.opponent]]) $(`#replay-legend [data-swatch=${name}]`).style.background = color;
}
