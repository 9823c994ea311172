// Results: the human trials by participant (paired plots, participant-level tests, the GEE model; what was left
// out), per group the blocking, clean, collision and overtake rates of every controller (95 % Wilson intervals,
// the paper's rates), the pooled paired tests of the blocking and the clean rate, the per-participant table.

import { api } from "./api.js";
import { pairedChart, pText, pngBlob, rateChart, svgText } from "./charts.js";
import { $, fillTable, h, percent, when } from "./dom.js";
import { showHumanMeasures, showQuestionnaires } from "./questionnaires.js";

export const METRICS = [
  { key: "blocking", title: "Blocking rate: blocked + collision (as the paper counts it)", axis: "trials blocked [%]" },
  { key: "clean", title: "Clean rate: blocked without a collision", axis: "trials blocked cleanly [%]" },
  { key: "collision", title: "Collision rate", axis: "trials with a collision [%]" },
  { key: "overtake", title: "Overtake rate (the paper's: 100 % − its blocking rate)", axis: "trials overtaken [%]" },
];

let lastData = null;

function saveBlob(blob, filename) {
  const url = URL.createObjectURL(blob);
  const link = h("a", { href: url, download: filename });
  document.body.append(link);
  link.click();
  link.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60000);
}

function chartBlock(data, metric, width) {
  const svg = rateChart(data.groups, metric.key, { width, title: metric.title, yTitle: metric.axis });
  const name = `racelab-${metric.key}-rate${data.study_id ? `-study-${data.study_id}` : ""}`;
  const svgButton = h("button", { class: "secondary", text: "SVG", "data-download": `${metric.key}.svg` });
  svgButton.addEventListener("click", () => saveBlob(new Blob([svgText(svg)], { type: "image/svg+xml" }), `${name}.svg`));
  const pngButton = h("button", { class: "secondary", text: "PNG", "data-download": `${metric.key}.png` });
  pngButton.addEventListener("click", async () => saveBlob(await pngBlob(svg), `${name}.png`));
  return h("figure", { class: "chart", "data-chart": metric.key }, h("div", { class: "row downloads" }, "Download ", svgButton, pngButton), svg);
}

function drawCharts() {
  const container = $("#results-charts");
  if (!lastData) return;
  if (!lastData.groups.length) {
    container.replaceChildren(h("p", { class: "muted" }, "No finished measured trial yet."));
    return;
  }
  // two charts a row when the groups fit in half the page, else one: either way they fill the width
  const full = Math.max(640, Math.floor(container.clientWidth || 1200) - 2);
  const groups = lastData.groups.length;
  const controllers = lastData.controllers.length;
  const half = Math.floor((full - 16) / 2);
  const twoColumns = half >= 480 && 78 + groups * (controllers * 46 + 28) <= half;
  container.classList.toggle("two-columns", twoColumns);
  container.replaceChildren(...METRICS.map((metric) => chartBlock(lastData, metric, twoColumns ? half : full)));
}

const RATE_NAMES = { blocking: "blocking rate", clean: "clean rate" };

function signedPercent(v) {
  return v === null || v === undefined ? "–" : `${v >= 0 ? "+" : "−"}${Math.abs(100 * v).toFixed(1)} %`;
}

function withInterval(value, low, high) {
  return low === null || low === undefined ? signedPercent(value) : `${signedPercent(value)} [${signedPercent(low)}, ${signedPercent(high)}]`;
}

function pCell(test) {
  if (!test) return h("td", { class: "muted" }, "–");
  if (!test.estimable) return h("td", { class: "muted", title: test.reason, "data-method": test.method }, "not estimable");
  const significant = test.p_value < 0.05 ? " significant" : "";
  return h("td", { class: `num${significant}`, "data-method": test.method, title: test.variant || "" }, pText(test.p_value));
}

function exclusionText(excluded) {
  const parts = [];
  const gone = excluded.withdrawn;
  if (gone.participants.length) parts.push(`${gone.trials} of withdrawn ${gone.participants.join(", ")}`);
  const pilots = excluded.pilot;
  if (pilots && pilots.participants.length) parts.push(`${pilots.trials} of pilot ${pilots.participants.join(", ")}`);
  for (const [status, n] of Object.entries(excluded.not_finished)) parts.push(`${n} ${status}`);
  if (excluded.practice) parts.push(`${excluded.practice} practice`);
  const quality = excluded.data_quality || { trials: 0, by_rule: {} };
  if (quality.trials) parts.push(`${quality.trials} by data quality`);
  const rules = Object.entries(quality.by_rule).map(([rule, n]) => `${rule} ${n}`);
  if (rules.length) parts.push(`rules failed: ${rules.join(", ")}`);
  if (excluded.no_outcome) parts.push(`${excluded.no_outcome} without an outcome`);
  return `Left out of every result: ${excluded.total} trial(s)${parts.length ? ` (${parts.join("; ")})` : ""}.`;
}

function analysisRow(c) {
  const t = Object.fromEntries(c.tests.map((x) => [x.method, x]));
  const gee = t.gee_logistic;
  const mean = c.summary.difference_mean;
  const median = c.summary.difference_median;
  const odds = gee.estimable ? `${gee.odds_ratio.toFixed(2)} [${gee.ci_low.toFixed(2)}, ${gee.ci_high.toFixed(2)}]` : "–";
  return h(
    "tr",
    { "data-metric": c.metric, "data-pair": `${c.first}-${c.second}` },
    h("td", {}, RATE_NAMES[c.metric] || c.metric),
    h("td", {}, `${c.second} − ${c.first}`),
    h("td", { class: "num" }, c.summary.n),
    h("td", { class: "num" }, withInterval(mean.mean, mean.ci_low, mean.ci_high)),
    h("td", { class: "num", title: median.reason || "" }, withInterval(median.median, median.ci_low, median.ci_high)),
    pCell(t.wilcoxon_signed_rank),
    pCell(t.sign_test),
    h("td", { class: "num", title: gee.estimable ? `${gee.covariates.join(" + ")}, t ${gee.df} df` : gee.reason }, odds),
    pCell(gee),
    h("td", { class: "muted", "data-role": "pooled", title: c.pooled ? c.pooled.note : "" }, c.pooled ? pText(c.pooled.p_value) : "–"),
  );
}

function analysisHead() {
  const names = [
    ["Rate"], ["Difference"], ["n", "participants with both controllers"], ["Mean [95 %]", "mean difference, t interval"],
    ["Median [95 %]", "median difference, order-statistic interval"], ["Wilcoxon p", "exact signed-rank, zeros dropped"],
    ["Sign p", "exact sign test"], ["GEE odds ratio [95 %]", "second / first, clustered on participant"], ["GEE p"],
    ["Pooled p", "exact McNemar over all pairs: treats trials as independent"],
  ];
  return h("thead", {}, h("tr", {}, ...names.map(([n, title]) => h("th", { title }, n))));
}

function participantAnalysis(data) {
  let section = $("#participant-analysis");
  if (!section) {
    section = h("section", { id: "participant-analysis" });
    $("#results-charts").before(section);
  }
  const comparisons = data.participant_analysis;
  const intro = h("p", { class: "muted" }, "Humans by participant (the headline for a human group: a person's trials are correlated). ",
    "Per participant each controller's rate; exact Wilcoxon signed-rank and sign tests on the differences (zeros dropped); ",
    "GEE logistic model clustered on participant (exchangeable, bias-reduced, plan position as covariate). ", exclusionText(data.excluded));
  if (!comparisons.length) {
    section.replaceChildren(h("h3", {}, "By participant"), intro, h("p", { class: "muted" }, "No human participant has raced two controllers yet."));
    return;
  }
  const figures = comparisons.map((c) =>
    h("figure", { class: "chart", "data-paired": `${c.metric}-${c.first}-${c.second}` },
      pairedChart(c, { width: 440, title: `${RATE_NAMES[c.metric] || c.metric}: ${c.first} vs ${c.second}` })));
  const table = h("table", { class: "data", id: "participant-analysis-table" }, analysisHead(), h("tbody", {}, ...comparisons.map(analysisRow)));
  section.replaceChildren(
    h("h3", {}, "By participant"),
    intro,
    h("div", { class: "paired-charts", style: "display: flex; flex-wrap: wrap; gap: 0 16px" }, ...figures),
    h("div", { class: "scroll-x" }, table),
  );
}

function rate(cell, metric) {
  const r = cell.rates[metric];
  return cell.n ? `${percent(r.rate)} (${r.count}/${cell.n})` : "–";
}

function ci(cell, metric) {
  const r = cell.rates[metric];
  return cell.n ? `${percent(r.ci_low, 0)}–${percent(r.ci_high, 0)}` : "–";
}

function testRows(data) {
  const rows = [];
  for (const group of data.groups) {
    const cells = Object.fromEntries(group.cells.map((c) => [c.controller, c]));
    for (const t of group.tests) {
      rows.push(
        h(
          "tr",
          { "data-group": group.group, "data-metric": t.metric, "data-pair": `${t.first}-${t.second}` },
          h("td", {}, group.group),
          h("td", {}, t.metric === "clean" ? "clean rate" : "blocking rate"),
          h("td", {}, `${t.first} vs ${t.second}`),
          h("td", { class: "num" }, rate(cells[t.first], t.metric)),
          h("td", { class: "num" }, rate(cells[t.second], t.metric)),
          h("td", { class: "num" }, t.pairs),
          h("td", { class: "num" }, t.pairs ? `${t.only_first} / ${t.only_second}` : "–"),
          h("td", { class: "num" }, t.unpaired),
          h("td", { title: t.note || "" }, t.method === "mcnemar" ? "McNemar (exact)" : t.method === "fisher" ? "Fisher exact" : "–",
            group.opponent === "human" && !group.participant_id ? " · trials as independent" : ""),
          h("td", { class: `num${t.p_value !== null && t.p_value < 0.05 ? " significant" : ""}`, "data-role": "p" }, pText(t.p_value)),
        ),
      );
    }
  }
  return rows;
}

/** The protocol's pre-registered primary test, in one sentence (empty without a protocol). */
function primaryText(protocol) {
  if (!protocol) return "";
  const [first, second] = protocol.comparison;
  const test = protocol.test;
  const p = test && test.p_value !== null ? `p = ${test.p_value.toPrecision(3)}` : "not estimable yet";
  return ` Primary outcome of protocol v${protocol.version}: ${protocol.primary_outcome} rate, ${first} vs ${second}, ${protocol.analysis}: ${p} (alpha ${protocol.alpha}).`;
}

export async function loadResults() {
  const study = $("#results-study").value;
  const query = new URLSearchParams();
  if (study) query.set("study_id", study);
  if ($("#results-pilots").checked) query.set("include_pilots", "1"); // else the server's default
  const data = await api(`/api/results?${query}`);
  lastData = data;
  $("#results-summary").textContent =
    `${data.trials} finished measured trial(s); controllers: ${data.controllers.join(", ")}` +
    `${data.include_pilots ? "; pilots included" : ""}.${primaryText(data.protocol)}`;
  participantAnalysis(data);
  drawCharts();
  showQuestionnaires(data.questionnaires);
  showHumanMeasures(data.human_measures);
  const tests = testRows(data);
  fillTable(
    $("#comparisons-table"),
    tests.length ? tests : [h("tr", {}, h("td", { colspan: 10, class: "muted" }, "No group has trials of two controllers yet: nothing to compare."))],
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
        ...["blocking", "clean", "collision", "overtake"].flatMap((m) => [
          h("td", { class: "num" }, percent(r.rates[m].rate)),
          h("td", { class: "num muted" }, ci(r, m)),
        ]),
      ),
    ),
  );
  qualityTable(data);
  return data;
}

const SHARES = ["stale", "late", "hidden", "unfocused", "unreported"];

/** Each human trial's data quality (shares of its ticks), the rules it failed and why it is left out. */
function qualityTable(data) {
  const sets = data.rules.recorded.map((r) => `${r.trials} trial(s): ${Object.entries(r.rules).filter(([, v]) => v !== null).map(([k, v]) => `${k} ${v}`).join(", ")}`);
  $("#quality-rules").textContent = `Each trial is judged by the exclusion rules recorded with it (${sets.join("; ") || "none recorded"}).`;
  const rows = data.quality.map((q) =>
    h(
      "tr",
      { "data-trial": q.trial_id, "data-excluded-by": q.excluded_by || "" },
      h("td", { class: "num" }, q.trial_id),
      h("td", {}, q.participant_id),
      h("td", { class: "num" }, q.plan_index ?? "–"),
      h("td", {}, q.controller),
      h("td", {}, q.practice ? `${q.status} (practice)` : q.status),
      h("td", { class: "num" }, q.ticks ?? "–"),
      ...SHARES.map((name) => h("td", { class: "num" }, q[`${name}_share`] === null || q[`${name}_share`] === undefined ? "–" : percent(q[`${name}_share`]))),
      h("td", { class: "num" }, q.connections ?? "–"),
      h("td", {}, q.failed.join(", ")),
      h("td", {}, q.excluded_by || ""),
    ),
  );
  fillTable($("#quality-table"), rows.length ? rows : [h("tr", {}, h("td", { colspan: 14, class: "muted" }, "No human trial with a quality record yet."))]);
}

let resizeTimer = null;
window.addEventListener("resize", () => {
  clearTimeout(resizeTimer);
  resizeTimer = setTimeout(() => {
    if (document.body.dataset.tab === "results") drawCharts();
  }, 200);
});

/** Fill the study filter of the results view from the stored studies. */
export function setStudyChoices(studies) {
  const select = $("#results-study");
  const current = select.value;
  select.replaceChildren(
    h("option", { value: "" }, "every study"),
    ...studies.map((s) => h("option", { value: s.id, selected: String(s.id) === current }, `study ${s.id} (${when(s.created_at)})`)),
  );
}
