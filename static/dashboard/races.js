// The Live tab's shared races: put participants (and simulated chasers) into one race
// (POST /api/races), and the open races with their members' readiness (GET /api/races, every
// 2 s while the tab shows), each with Cancel.

import { api } from "./api.js";
import { $, h } from "./dom.js";

const REFRESH_MS = 2000;

function memberText(m) {
  const state = m.dropped_s !== null ? `left at ${m.dropped_s.toFixed(1)} s` : m.ready ? "ready" : m.connected ? "not ready" : "not connected";
  return `${m.participant_id} (chaser ${m.chaser}): ${state}`;
}

function raceRow(race) {
  const cancel = h("button", { class: "secondary", text: "Cancel", "data-cancel-race": race.id });
  cancel.addEventListener("click", async () => {
    await api(`/api/races/${race.id}`, { method: "DELETE" });
    await loadRaces();
  });
  return h(
    "tr",
    { "data-race": race.id },
    h("td", {}, String(race.id)),
    h("td", {}, race.race),
    h("td", {}, race.controller),
    h("td", { "data-role": "phase" }, race.phase),
    h("td", { "data-role": "members" }, race.members.map(memberText).join("; ")),
    h("td", {}, race.note || ""),
    h("td", {}, cancel),
  );
}

/** Show the open shared races. */
export async function loadRaces() {
  const races = await api("/api/races");
  $("#races-table tbody").replaceChildren(...races.map(raceRow));
  $("#races-empty").hidden = races.length > 0;
}

export function setUpRaces() {
  const form = $("#new-race");
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const data = new FormData(form);
    const body = {
      participants: String(data.get("participants") || "").split(",").map((s) => s.trim()).filter(Boolean),
      race: String(data.get("race") || "").trim(),
      controller: data.get("controller"),
      seed: Number(data.get("seed") || 0),
    };
    $("#race-error").textContent = "";
    try {
      await api("/api/races", { method: "POST", body });
      form.reset();
      await loadRaces();
    } catch (e) {
      $("#race-error").textContent = e.message;
    }
  });
  setInterval(() => {
    if (!$("#tab-live").hidden) loadRaces().catch(() => {});
  }, REFRESH_MS);
}
