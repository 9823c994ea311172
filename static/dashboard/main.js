// The dashboard: login, tabs, and wiring of each view.

import { ApiError, api, download, setToken, token } from "./api.js";
import { $, h } from "./dom.js";
import { startLive, stopLive } from "./live.js";
import { loadParticipants, setUpParticipants } from "./participants.js";
import { loadResults, setStudyChoices } from "./results.js";
import { loadStudies, resumeStudyJob, setUpStudies } from "./studies.js";
import { closeReplay, loadTrials, setParticipantChoices, setUpTrials } from "./trials.js";

const EXPORT_TABLES = ["participants", "plans", "studies", "trials", "ticks", "decisions", "data_dictionary"];
let settings = null;

function report(error) {
  console.error(error);
  if (error instanceof ApiError && (error.status === 401 || error.status === 403)) logout("The token was refused; log in again.");
}

async function refreshStudies() {
  const studies = await loadStudies(async (id) => {
    $("#results-study").value = String(id);
    showTab("results");
  });
  setStudyChoices(studies);
}

async function studyDone() {
  await refreshStudies();
  if (document.body.dataset.tab === "results") await loadResults();
}

const loaders = {
  participants: async () => setParticipantChoices(await loadParticipants()),
  live: async () => {},
  results: async () => {
    await refreshStudies();
    await loadResults();
  },
  trials: async () => {
    setParticipantChoices(await loadParticipants());
    await loadTrials();
  },
  studies: refreshStudies,
  export: async () => {},
};

function showTab(name) {
  for (const button of document.querySelectorAll("#tabs button")) button.classList.toggle("active", button.dataset.tab === name);
  for (const section of document.querySelectorAll("section.tab")) section.hidden = section.id !== `tab-${name}`;
  document.body.dataset.tab = name;
  if (name !== "trials") closeReplay();
  loaders[name]().catch(report);
}

function logout(message = "") {
  setToken(null);
  stopLive();
  $("#login").hidden = false;
  $("#tabs").hidden = true;
  $("#logout").hidden = true;
  for (const section of document.querySelectorAll("section.tab")) section.hidden = true;
  $("#login-error").textContent = message;
}

async function enter() {
  try {
    settings = await api("/api/settings");
  } catch (error) {
    logout(error instanceof ApiError && error.status === 403 ? "That is not the experimenter token." : error.message);
    return;
  }
  $("#login").hidden = true;
  $("#tabs").hidden = false;
  $("#logout").hidden = false;
  startLive(settings);
  showTab("participants");
  resumeStudyJob(studyDone).catch(report);
}

function setUpExport() {
  const status = $("#export-status");
  for (const fmt of ["csv", "json"]) {
    $(`#export-${fmt}`).addEventListener("click", async () => {
      status.textContent = "exporting…";
      try {
        await download(`/api/export?format=${fmt}`, `racelab-export-${fmt}.zip`);
        status.textContent = "";
      } catch (e) {
        status.textContent = e.message;
      }
    });
  }
  const list = $("#export-files");
  for (const table of EXPORT_TABLES) {
    for (const fmt of ["csv", "json"]) {
      const name = `${table}.${fmt}`;
      const link = h("a", { "data-file": name }, name);
      link.addEventListener("click", () => download(`/api/export/${name}`, name).catch((e) => (status.textContent = e.message)));
      list.append(h("li", {}, link));
    }
  }
}

function main() {
  $("#login-form").addEventListener("submit", (event) => {
    event.preventDefault();
    setToken($("#token-input").value.trim());
    $("#token-input").value = "";
    enter();
  });
  $("#logout").addEventListener("click", () => logout());
  for (const button of document.querySelectorAll("#tabs button")) button.addEventListener("click", () => showTab(button.dataset.tab));
  $("#results-refresh").addEventListener("click", () => loadResults().catch(report));
  $("#results-study").addEventListener("change", () => loadResults().catch(report));
  setUpParticipants();
  setUpTrials();
  setUpExport();
  setUpStudies(studyDone);
  if (token()) enter();
  else logout();
}

main();
