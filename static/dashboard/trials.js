// Trials: the list, and one trial's belief and P_c over time, both paths, decisions, and its Viser replay.

import { api, blob, download } from "./api.js";
import { LEVEL_COLORS, pathsChart, timeChart } from "./charts.js";
import { $, fillTable, fixed, h } from "./dom.js";

const SHOWN = 300;
let replayUrl = null;
let currentTrial = null;

export async function loadTrials() {
  const participant = $("#trials-participant").value;
  const trials = await api(`/api/trials${participant ? `?participant_id=${encodeURIComponent(participant)}` : ""}`);
  const newest = trials.slice(-SHOWN).reverse();
  fillTable(
    $("#trials-table"),
    newest.map((t) => {
      const tr = h(
        "tr",
        { "data-trial": t.id, class: currentTrial === t.id ? "selected" : undefined },
        h("td", { class: "num" }, t.id),
        h("td", {}, t.participant_id),
        h("td", {}, t.controller),
        h("td", {}, t.opponent_kind),
        h("td", { class: "num" }, t.seed),
        h("td", {}, t.status + (t.practice ? " (practice)" : "")),
        h("td", {}, t.outcome || ""),
        h("td", { class: "num" }, fixed(t.time_s, 1)),
        h("td", { class: "num" }, fixed(t.final_gap, 2)),
      );
      tr.addEventListener("click", () => showTrial(t.id));
      return tr;
    }),
  );
  $("#trials-more").textContent = trials.length > SHOWN ? `showing the newest ${SHOWN} of ${trials.length}` : `${trials.length} trial(s)`;
  return trials;
}

export function setParticipantChoices(people) {
  const select = $("#trials-participant");
  const current = select.value;
  const ids = [...people.map((p) => p.id), "sim"];
  select.replaceChildren(h("option", { value: "" }, "all"), ...ids.map((id) => h("option", { value: id, selected: id === current }, id)));
}

/** Stop the replay (its 3D view costs CPU even when out of sight). */
export function closeReplay() {
  const iframe = $("#replay-frame");
  iframe.hidden = true;
  iframe.removeAttribute("src");
  if (replayUrl) URL.revokeObjectURL(replayUrl);
  replayUrl = null;
  $("#replay-status").textContent = "";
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
    data.source === "stored"
      ? `${data.ticks.length} stored ticks, ${data.decisions.length} decisions.`
      : `Simulated trial: telemetry re-run from its stored settings and seed (${data.ticks.length} ticks) — ` +
        (data.reproduced ? "the re-run reproduces the stored outcome, time and gap." : "WARNING: the re-run differs from the stored result.");
  const decisions = data.decisions;
  const belief = [0, 1, 2].map((k) => ({
    name: `P(${k})`,
    color: LEVEL_COLORS[k],
    step: true,
    points: decisions.map((d) => [d.t, d.belief[k]]),
  }));
  const potential = { name: "Pc", color: "#444", step: true, width: 1.5, points: decisions.map((d) => [d.t, d.potential]) };
  $("#belief-chart").replaceChildren(
    timeChart(belief, { yMax: 1, label: "belief over time" }),
    timeChart([potential], { yMax: Math.max(settings.mixing.pc_lim, 0.05), height: 140, label: "P_c over time", yFormat: (v) => v.toFixed(2) }),
  );
  const paths = {
    ego: data.ticks.map((t) => [t.ego_x, t.ego_y]),
    opponent: data.ticks.map((t) => [t.opponent_x, t.opponent_y]),
  };
  $("#paths-chart").replaceChildren(paths.ego.length ? pathsChart(paths, settings.track) : h("p", { class: "muted" }, "No ticks."));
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
  return data;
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
    $("#replay-status").textContent = `${(recording.size / 1024).toFixed(0)} KiB recording; timeline below the view (play, pause, seek, speed)`;
  } catch (e) {
    $("#replay-status").textContent = `no replay: ${e.message}`;
  }
}

export function setUpTrials() {
  $("#trials-refresh").addEventListener("click", loadTrials);
  $("#trials-participant").addEventListener("change", loadTrials);
  $("#replay-open").addEventListener("click", openReplay);
  $("#replay-download").addEventListener("click", async () => {
    if (currentTrial === null) return;
    try {
      await download(`/api/trials/${currentTrial}/replay.viser`, `trial-${currentTrial}.viser`);
    } catch (e) {
      $("#replay-status").textContent = `no replay: ${e.message}`;
    }
  });
}
