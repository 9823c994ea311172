// The dashboard: login, tabs, and wiring of each view.

import { ACTION_FAILED, ACTION_SUCCEEDED, ApiError, api, download, setToken, token } from "./api.js";
import { $, h, zoneName } from "./dom.js";
import { startLive, stopLive } from "./live.js";
import { loadRaces, setUpRaces } from "./races.js";
import { loadParticipants, setProtocol, setPublicUrl, setUpParticipants } from "./participants.js";
import { loadResults, setStudyChoices } from "./results.js";
import { loadStudies, resumeStudyJob, setUpStudies } from "./studies.js";
import { closeReplay, loadTrials, setUpTrials } from "./trials.js";

let settings = null;

/** A failed load or action shows in the error banner until a later action succeeds (api.js). */
function report(error) {
  console.error(error);
  if (error instanceof ApiError && (error.status === 401 || error.status === 403)) logout("The token was refused; log in again.");
  else showError(error.message);
}

function showError(message) {
  $("#error-banner").textContent = message;
  $("#error-banner").hidden = false;
}

/** Errors of earlier actions go once a later one succeeded: the banner, the forms' lines, the export's. */
function clearErrors() {
  $("#error-banner").hidden = true;
  $("#error-banner").textContent = "";
  for (const line of ["#participant-error", "#study-error"]) $(line).textContent = "";
  if ($("#export-status").className === "error") $("#export-status").textContent = "";
}

/** The consent text's unfilled placeholders, stated until the server runs a filled-in text. */
function consentWarning(consent) {
  const box = $("#consent-warning");
  const left = (consent && consent.placeholders) || [];
  box.hidden = left.length === 0;
  if (!left.length) return;
  box.replaceChildren(
    h("strong", {}, `The consent text (${consent.name}) has ${left.length} unfilled placeholder${left.length === 1 ? "" : "s"}: `),
    left.slice(0, 6).join(", ") + (left.length > 6 ? ", …" : ""),
    ". Participants see them as they are. Fill in a copy of data/consent_template.md and restart with ",
    h("code", {}, "racelab serve --consent FILE"),
    " (",
    h("code", {}, "--strict-consent"),
    " refuses to start while any is left).",
  );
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
  participants: loadParticipants,
  live: loadRaces,
  results: async () => {
    await refreshStudies();
    await loadResults();
  },
  trials: loadTrials,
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
  closeReplay();
  document.body.dataset.auth = "out";
  $("#login").hidden = false;
  $("#tabs").hidden = true;
  $("#logout").hidden = true;
  $("#zone").hidden = true;
  for (const section of document.querySelectorAll("section.tab")) section.hidden = true;
  $("#login-error").textContent = message;
  $("#consent-warning").hidden = true;
  $("#error-banner").hidden = true;
}

/** The controller checkboxes of a form: every controller the server has, its defaults checked. */
function setControllerChoices(fieldset, legend, controllers, defaults) {
  fieldset.replaceChildren(
    h("legend", {}, legend),
    ...controllers.map((name) =>
      h("label", {}, h("input", { type: "checkbox", name: "controllers", value: name, checked: defaults.includes(name) }), ` ${name}`),
    ),
  );
}

async function enter() {
  let server;
  try {
    [settings, server] = await Promise.all([api("/api/settings"), api("/api/dashboard/server")]);
  } catch (error) {
    logout(error instanceof ApiError && error.status === 403 ? "That is not the experimenter token." : error.message);
    return;
  }
  setPublicUrl(server.public_url);
  setProtocol(server.protocol || null);
  consentWarning(server.consent);
  setUpExportFiles(server.export_files || []);
  const defaults = server.default_controllers || ["conventional", "mixed"];
  setControllerChoices($("#study-controllers"), "Controllers", server.controllers, defaults);
  setControllerChoices($("#participant-controllers"), "Controllers of the plan", server.controllers, defaults);
  document.body.dataset.auth = "in";
  $("#login").hidden = true;
  $("#tabs").hidden = false;
  $("#logout").hidden = false;
  $("#zone").hidden = false;
  $("#zone").textContent = `times in ${zoneName()}`;
  startLive(settings);
  showTab("participants");
  resumeStudyJob(studyDone).catch(report);
}

function exportReport(info, filename) {
  const rows = (info.rows || "")
    .split(",")
    .filter(Boolean)
    .map((pair) => pair.replace("=", " "))
    .join(", ");
  const files = (info.files || "").split(",").filter(Boolean);
  const kib = `${(info.size / 1024).toFixed(1)} KiB`;
  return files.length ? `Exported ${filename} (${kib}): ${files.length} files; rows: ${rows}.` : `Exported ${filename} (${kib}${rows ? `; rows: ${rows}` : ""}).`;
}

function setUpExport() {
  const status = $("#export-status");
  for (const fmt of ["csv", "json"]) {
    $(`#export-${fmt}`).addEventListener("click", async () => {
      status.textContent = "exporting…";
      status.className = "muted";
      try {
        const filename = `racelab-export-${fmt}.zip`;
        const info = await download(`/api/export?format=${fmt}`, filename, {
          rows: "X-RaceLab-Export-Rows",
          files: "X-RaceLab-Export-Files",
        });
        status.textContent = exportReport(info, filename);
        status.className = "done";
      } catch (e) {
        status.textContent = e.message;
        status.className = "error";
      }
    });
  }
}

/** The single files, as the server lists them (every exported table and the data dictionary, each format). */
function setUpExportFiles(names) {
  const status = $("#export-status");
  const list = $("#export-files");
  list.replaceChildren(
    ...names.map((name) => {
      const link = h("a", { "data-file": name, href: "#" }, name);
      link.addEventListener("click", async (event) => {
        event.preventDefault();
        try {
          const info = await download(`/api/export/${name}`, name, { rows: "X-RaceLab-Export-Rows" });
          status.textContent = exportReport(info, name);
          status.className = "done";
        } catch (e) {
          status.textContent = e.message;
          status.className = "error";
        }
      });
      return h("li", {}, link);
    }),
  );
}

function main() {
  document.addEventListener(ACTION_SUCCEEDED, clearErrors);
  document.addEventListener(ACTION_FAILED, (event) => showError(event.detail));
  // an action whose failure no form shows (a button's request) still says so
  window.addEventListener("unhandledrejection", (event) => {
    if (!(event.reason instanceof ApiError)) return;
    event.preventDefault();
    report(event.reason);
  });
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
  $("#results-pilots").addEventListener("change", () => loadResults().catch(report));
  setUpParticipants();
  setUpRaces();
  setUpTrials();
  setUpExport();
  setUpStudies(studyDone);
  if (token()) enter();
  else logout();
}

main();
