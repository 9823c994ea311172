// Results: the study chart, the paired comparisons and the per-participant table (computed server-side).

import { api } from "./api.js";
import { blockingChart } from "./charts.js";
import { $, fillTable, h, percent, pValue, when } from "./dom.js";

function rate(cell) {
  return cell.n ? `${percent(cell.blocking_rate)} (${cell.blocking}/${cell.n})` : "–";
}

function ci(row) {
  return row.n ? `[${percent(row.ci_low)}, ${percent(row.ci_high)}]` : "–";
}

export async function loadResults() {
  const study = $("#results-study").value;
  const data = await api(`/api/results${study ? `?study_id=${study}` : ""}`);
  $("#results-chart").replaceChildren(
    data.chart.length ? blockingChart(data.chart) : h("p", { class: "muted" }, "No finished measured trial yet."),
  );
  fillTable(
    $("#comparisons-table"),
    data.comparisons.map((c) =>
      h(
        "tr",
        { "data-group": c.group },
        h("td", {}, c.group),
        h("td", { class: "num" }, rate(c.conventional)),
        h("td", { class: "num" }, rate(c.mixed)),
        h("td", { class: "num" }, c.pairs),
        h("td", { class: "num" }, c.only_conventional),
        h("td", { class: "num" }, c.only_mixed),
        h("td", { class: "num" }, c.unpaired),
        h("td", {}, c.method === "mcnemar" ? "McNemar (exact)" : c.method === "fisher" ? "Fisher exact" : "needs both controllers"),
        h("td", { class: "num", "data-role": "p" }, pValue(c.p_value)),
      ),
    ),
  );
  fillTable(
    $("#per-participant-table"),
    data.per_participant.map((r) =>
      h(
        "tr",
        { "data-participant": r.participant_id, "data-controller": r.controller, "data-opponent": r.opponent },
        h("td", {}, r.participant_id),
        h("td", {}, r.opponent),
        h("td", {}, r.controller),
        h("td", { class: "num", "data-role": "n" }, r.n),
        h("td", { class: "num" }, r.blocked),
        h("td", { class: "num" }, r.collision),
        h("td", { class: "num" }, r.overtaken),
        h("td", { class: "num" }, percent(r.blocking_rate)),
        h("td", { class: "num" }, ci(r)),
      ),
    ),
  );
  return data;
}

/** Fill the study filter of the results view from the stored studies. */
export function setStudyChoices(studies) {
  const select = $("#results-study");
  const current = select.value;
  select.replaceChildren(
    h("option", { value: "" }, "every study"),
    ...studies.map((s) => h("option", { value: s.id, selected: String(s.id) === current }, `study ${s.id} (${when(s.created_at)})`)),
  );
}
