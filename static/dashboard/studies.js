// Simulated studies: launch one in the background, follow its progress, list the stored ones.

import { api } from "./api.js";
import { $, fillTable, h, when } from "./dom.js";
import { lastLive } from "./live.js";

let polling = null;

export async function loadStudies(onShow) {
  const studies = await api("/api/studies");
  fillTable(
    $("#studies-table"),
    studies
      .slice()
      .reverse()
      .map((s) => {
        const show = h("button", { class: "secondary", text: "Results" });
        show.addEventListener("click", () => onShow(s.id));
        return h(
          "tr",
          { "data-study": s.id },
          h("td", { class: "num" }, s.id),
          h("td", {}, when(s.created_at)),
          h("td", {}, s.status),
          h("td", {}, (s.config.opponents || []).join(", ")),
          h("td", {}, (s.config.controllers || []).join(", ")),
          h("td", { class: "num" }, s.config.trials),
          h("td", { class: "num" }, s.config.seed),
          h("td", { class: "num" }, s.stored_trials),
          h("td", {}, show),
        );
      }),
  );
  return studies;
}

function showJob(job) {
  $("#study-job").hidden = false;
  $("#study-job").dataset.status = job.status;
  $("#study-bar").style.width = `${(100 * job.fraction).toFixed(1)}%`;
  const eta = job.eta_s === null ? "" : `, about ${job.eta_s.toFixed(0)} s left`;
  const error = job.error ? ` — ${job.error}` : "";
  $("#study-progress").textContent =
    `Study ${job.study_id ?? "…"}: ${job.status}, ${job.done} of ${job.total} trials, ${job.elapsed_s.toFixed(1)} s${eta}${error}`;
  $("#study-cancel").hidden = job.status !== "running";
  $("#study-cancel").dataset.job = job.id;
}

function follow(jobId, onDone) {
  if (polling !== null) clearInterval(polling);
  polling = setInterval(async () => {
    try {
      const job = await api(`/api/studies/jobs/${jobId}`);
      showJob(job);
      if (job.status !== "running") {
        clearInterval(polling);
        polling = null;
        onDone(job);
      }
    } catch (e) {
      $("#study-error").textContent = e.message;
    }
  }, 400);
}

export function setUpStudies(onDone) {
  const form = $("#new-study");
  async function launch(body) {
    $("#study-error").textContent = "";
    $("#study-warning").hidden = true;
    try {
      const job = await api("/api/studies", { method: "POST", body });
      showJob(job);
      follow(job.id, onDone);
    } catch (e) {
      if (e.status === 409 && !body.while_racing && /racing now/.test(e.message)) warn(body, e.message);
      else $("#study-error").textContent = e.message;
    }
  }
  function warn(body, message) {
    const go = h("button", { class: "danger", text: "Start anyway", "data-action": "start-anyway" });
    go.addEventListener("click", () => launch({ ...body, while_racing: true }));
    const cancel = h("button", { class: "secondary", text: "Not now" });
    cancel.addEventListener("click", () => ($("#study-warning").hidden = true));
    $("#study-warning").replaceChildren(h("strong", {}, "Participants are racing. "), message.replace(/; send while_racing.*$/, "."), " ", go, " ", cancel);
    $("#study-warning").hidden = false;
  }
  form.addEventListener("submit", (event) => {
    event.preventDefault();
    const data = new FormData(form);
    const body = {
      opponents: data.getAll("opponents"),
      controllers: data.getAll("controllers"),
      trials: Number(data.get("trials")),
      seed: Number(data.get("seed")),
      workers: Number(data.get("workers")),
    };
    launch(body);
  });
  setInterval(() => {
    const live = lastLive();
    const racing = live ? live.racing : [];
    $("#study-racing").hidden = racing.length === 0 || !$("#study-warning").hidden;
    $("#study-racing").textContent = racing.length
      ? `${racing.length} participant(s) racing now (${racing.join(", ")}): a study started now slows their ticks; you will be asked to confirm.`
      : "";
  }, 1000);
  $("#study-cancel").addEventListener("click", async () => {
    await api(`/api/studies/jobs/${$("#study-cancel").dataset.job}/cancel`, { method: "POST" });
  });
}

/** Follow a study that is still running (launched before this page was opened). */
export async function resumeStudyJob(onDone) {
  const jobs = await api("/api/studies/jobs");
  const running = jobs.find((job) => job.status === "running");
  if (running) {
    showJob(running);
    follow(running.id, onDone);
  }
}
