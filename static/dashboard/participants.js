// Participants: create (with plan sizes), join link, status, notes, erase their data or delete them (each confirmed).

import { api } from "./api.js";
import { $, fillTable, h, when } from "./dom.js";

const STATUSES = ["new", "invited", "active", "done", "withdrawn"];
const LINKS_KEY = "racelab.joinLinks";
let publicUrl = location.origin;

/** The base URL of join links (the server's --public-url, or the address it listens on). */
export function setPublicUrl(url) {
  publicUrl = url || location.origin;
}

// Join links made in this tab, by participant: the server keeps tokens hashed, so a link can be shown
// again only where it was made (sessionStorage, like the experimenter token).
function knownLinks() {
  try {
    return JSON.parse(sessionStorage.getItem(LINKS_KEY) || "{}");
  } catch (_) {
    return {};
  }
}

function keepLink(id, link) {
  const links = knownLinks();
  links[id] = link;
  sessionStorage.setItem(LINKS_KEY, JSON.stringify(links));
}

function copyButton(link) {
  const copy = h("button", { class: "secondary", text: "Copy" });
  copy.addEventListener("click", async () => {
    try {
      await navigator.clipboard.writeText(link);
      copy.textContent = "Copied";
    } catch (_) {
      copy.textContent = "Select and copy";
    }
    setTimeout(() => (copy.textContent = "Copy"), 1500);
  });
  return copy;
}

export async function loadParticipants() {
  const people = (await api("/api/participants")).filter((p) => p.id !== "sim");
  fillTable($("#participants-table"), people.map(row));
  return people;
}

function planText(p) {
  const trials = p.plan ? p.plan.trials.length : 0;
  const practice = p.plan ? p.plan.practice_count : 0;
  return `${p.plan_position} / ${trials} (${practice} practice, ${p.plan ? p.plan.trials_per_controller : 0} per controller)`;
}

/** The race of a plan's trials ('human', or the chasers joined by '+'). */
function planRace(plan) {
  const first = plan && plan.trials && plan.trials[0];
  return (first && first.race) || "human";
}

/** The controllers a plan alternates, in the order of its first round of measured trials. */
export function planControllers(plan) {
  const names = [];
  for (const trial of (plan && plan.trials) || []) {
    if (!trial.practice && !names.includes(trial.controller)) names.push(trial.controller);
  }
  return names;
}

/** The realised order of a plan: its design and each block's controller ("blocked: mixed | conventional"). */
export function orderText(plan) {
  const design = plan && plan.design;
  if (!design) return plan && plan.trials && plan.trials.length ? "alternating" : "";
  const blocks = design.order === "blocked" ? design.blocks.join(" | ") : design.row.join(", ");
  const version = plan.protocol_version ? ` (protocol v${plan.protocol_version})` : "";
  return `${design.order}, ${design.counterbalancing}: ${blocks}${version}`;
}

/** Withdrawn and declined are final: no status brings the participant back, only new consent. */
const FINAL_STATUSES = ["withdrawn", "declined"];

function statusCell(p) {
  if (p.status === "deleted") return [h("span", { class: "badge stale", "data-role": "status", title: "data erased: only id, number and plan are kept" }, "deleted")];
  if (FINAL_STATUSES.includes(p.status)) {
    const reset = h("button", { class: "secondary", text: "Ask for consent again", "data-reset-consent": p.id });
    reset.addEventListener("click", async () => {
      if (!confirm(`Show ${p.id} the consent form again? They race again only if they consent anew.`)) return;
      try {
        await api(`/api/participants/${encodeURIComponent(p.id)}/consent/reset`, { method: "POST" });
      } catch (error) {
        return alert(`Not reset: ${error.message}`);
      }
      await loadParticipants();
    });
    return [h("span", { class: "badge stale", "data-role": "status" }, p.status), " ", reset];
  }
  const status = h("select", { "aria-label": `status of ${p.id}` });
  const choices = STATUSES.includes(p.status) ? STATUSES : [p.status, ...STATUSES];
  for (const name of choices) status.append(h("option", { value: name, selected: name === p.status }, name));
  status.addEventListener("change", async () => {
    if (status.value === "new") return;
    if (status.value === "withdrawn" && !confirm(`Withdraw ${p.id}? Nothing more is recorded; only their new consent brings them back.`)) {
      status.value = p.status;
      return;
    }
    try {
      await api(`/api/participants/${p.id}`, { method: "PATCH", body: { status: status.value } });
    } catch (error) {
      status.value = p.status;
      return alert(`Status not changed: ${error.message}`);
    }
    await loadParticipants();
  });
  return [status];
}

function row(p) {
  const notes = h("input", { value: p.notes || "", maxlength: 2000, size: 16, "aria-label": `notes of ${p.id}` });
  const save = h("button", { class: "secondary", text: "Save" });
  save.addEventListener("click", async () => {
    await api(`/api/participants/${p.id}`, { method: "PATCH", body: { notes: notes.value } });
    save.textContent = "Saved";
    setTimeout(() => (save.textContent = "Save"), 1500);
  });
  const actions = h("td", {});
  const relink = h("button", { class: "secondary", text: "New link", "data-relink": p.id });
  relink.addEventListener("click", async () => {
    if (!confirm(`Make a new join link for ${p.id}? The old link stops working.`)) return;
    showLink(await api(`/api/participants/${encodeURIComponent(p.id)}/link`, { method: "POST" }));
    await loadParticipants();
  });
  const remove = h("button", { class: "secondary", text: "Delete…", "data-delete": p.id });
  const original = [relink, " ", erase(p, actions), " ", remove];
  remove.addEventListener("click", () => actions.replaceChildren(confirmDelete(p.id, actions, original)));
  actions.append(...original);
  const link = knownLinks()[p.id];
  const linkCell = link
    ? h("td", { class: "link" }, h("code", { "data-link": p.id }, link), " ", copyButton(link))
    : h("td", { class: "muted" }, p.id === "sim" ? "" : "made elsewhere (New link makes one)");
  return h(
    "tr",
    { "data-participant": p.id },
    h("td", {}, p.id, ...(p.pilot ? [" ", h("span", { class: "badge", "data-role": "pilot" }, "pilot")] : [])),
    h("td", {}, ...statusCell(p)),
    h("td", {}, planText(p)),
    h("td", { "data-role": "controllers" }, planControllers(p.plan).join(", ")),
    h("td", { "data-role": "race" }, planRace(p.plan)),
    h("td", {}, p.plan && p.plan.first ? p.plan.first : ""),
    h("td", { "data-role": "order" }, orderText(p.plan)),
    h("td", {}, p.input_source),
    h("td", {}, when(p.created_at)),
    linkCell,
    h("td", {}, notes, " ", save),
    actions,
  );
}

function confirmDelete(id, cell, original) {
  const typed = h("input", { placeholder: `type ${id}`, size: 10, "aria-label": `confirm deleting ${id}` });
  const go = h("button", { class: "danger", text: "Delete all data" });
  const cancel = h("button", { class: "secondary", text: "Cancel" });
  const error = h("span", { class: "error" });
  go.addEventListener("click", async () => {
    try {
      await api(`/api/participants/${encodeURIComponent(id)}?confirm=${encodeURIComponent(typed.value)}`, { method: "DELETE" });
      await loadParticipants();
    } catch (e) {
      error.textContent = e.message;
    }
  });
  cancel.addEventListener("click", () => cell.replaceChildren(...original));
  return h("span", {}, typed, " ", go, " ", cancel, " ", error);
}

/** "Erase data…": the participant's data leaves the database file; a 'deleted' tombstone stays. */
function erase(p, cell) {
  const button = h("button", { class: "secondary", text: "Erase data…", "data-erase": p.id, disabled: p.status === "deleted" });
  button.addEventListener("click", () => {
    const shown = [...cell.childNodes];
    const typed = h("input", { placeholder: `type ${p.id}`, size: 10, "aria-label": `confirm erasing ${p.id}` });
    const go = h("button", { class: "danger", text: `Erase ${p.id}'s data`, "data-erase-confirm": p.id });
    const cancel = h("button", { class: "secondary", text: "Cancel" });
    const error = h("span", { class: "error" });
    go.addEventListener("click", async () => {
      try {
        await api(`/api/participants/${encodeURIComponent(p.id)}/data?confirm=${encodeURIComponent(typed.value)}`, { method: "DELETE" });
        await loadParticipants();
      } catch (e) {
        error.textContent = e.message;
      }
    });
    cancel.addEventListener("click", () => cell.replaceChildren(...shown));
    const what = h("span", { class: "muted", "data-role": "erase-warning" },
      `Erase every trial, tick, input, note, consent record and calibration of ${p.id} from the database file? Their id, number and plan stay as a 'deleted' tombstone. `);
    cell.replaceChildren(what, typed, " ", go, " ", cancel, " ", error);
  });
  return button;
}

function showLink(created) {
  const link = `${publicUrl}${created.join_url}`;
  keepLink(created.id, link);
  $("#join-link").replaceChildren(
    h("strong", {}, `Join link for ${created.id}`),
    " (also kept on their row in this tab; the server stores the token only hashed: \"New link\" makes another) ",
    h("br"),
    h("code", { id: "join-url" }, link),
    " ",
    copyButton(link),
  );
  $("#join-link").hidden = false;
}

let protocolInForce = null;

/** With a protocol file the server makes every plan from it: the form's plan fields go. */
export function setProtocol(protocol) {
  protocolInForce = protocol;
  for (const field of document.querySelectorAll("#new-participant [data-plan-field]")) field.hidden = Boolean(protocol);
  const note = $("#protocol-plan");
  note.hidden = !protocol;
  if (!protocol) return;
  const d = protocol.design;
  const frozen = protocol.frozen_at ? `frozen ${when(protocol.frozen_at)}` : "not frozen yet (it is, once a participant starts)";
  const link = protocol.self_registration_path ? ` Self-registration: ${publicUrl}${protocol.self_registration_path}ID (at most ${d.self_registration.cap}).` : "";
  note.textContent =
    `Plans follow protocol "${protocol.name}" v${protocol.version} (SHA-256 ${protocol.sha256.slice(0, 12)}…, ${frozen}): ` +
    `${d.order}, ${d.counterbalancing}, ${d.controllers.join(", ")}, ${d.trials_per_controller} per controller, ` +
    `${d.practice} practice${d.order === "blocked" ? " per block" : ""}; primary outcome ${d.primary_outcome} by ${d.analysis}.${link}`;
}

export function setUpParticipants() {
  const form = $("#new-participant");
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const data = new FormData(form);
    const body = {
      id: data.get("id").trim(),
      notes: data.get("notes") || "",
      input_source: data.get("input_source"),
      pilot: data.get("pilot") === "on",
      race: (data.get("race") || "human").trim(),
    };
    if (!protocolInForce) {
      Object.assign(body, {
        practice: Number(data.get("practice")),
        trials_per_controller: Number(data.get("trials_per_controller")),
        controllers: data.getAll("controllers"),
        order: data.get("order"),
        blocks_per_controller: Number(data.get("blocks_per_controller")),
        counterbalancing: data.get("counterbalancing"),
      });
    }
    if (data.get("seed") !== "") body.seed = Number(data.get("seed"));
    $("#participant-error").textContent = "";
    try {
      const created = await api("/api/participants", { method: "POST", body });
      showLink(created);
      form.reset();
      await loadParticipants();
    } catch (e) {
      $("#participant-error").textContent = e.message;
    }
  });
}
