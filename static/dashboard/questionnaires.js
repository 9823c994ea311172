// Results: the questionnaires' items by controller (app/questionnaires/results.py): each numeric item's
// mean per controller (each participant's mean first, then across participants, 95 % t interval), the
// exact Wilcoxon test on the participants' differences for each pair of controllers, scores such as the
// raw TLX, the counts of each choice, and how many text answers there are (their text is in the export).

import { pText } from "./charts.js";
import { $, fixed, h } from "./dom.js";

function meanCell(row) {
  if (!row || row.mean === null) return h("td", { class: "muted" }, "–");
  const interval = row.ci_low === null ? "" : ` [${fixed(row.ci_low, 1)}, ${fixed(row.ci_high, 1)}]`;
  return h("td", { class: "num", title: `${row.answers} answer(s) from ${row.n} participant(s)` }, `${fixed(row.mean, 2)}${interval} (n ${row.n})`);
}

function testCell(test) {
  if (!test) return h("td", { class: "muted" }, "–");
  if (!test.estimable) return h("td", { class: "muted", title: test.reason }, "not estimable");
  const significant = test.p_value < 0.05 ? " significant" : "";
  return h("td", { class: `num${significant}`, title: `${test.variant}, ${test.participants} participant(s)` }, pText(test.p_value));
}

function itemRow(item, columns, pairs) {
  const label = h("td", {}, item.score ? h("strong", {}, item.text) : item.text, h("span", { class: "muted" }, ` (${item.id})`));
  if (item.per_controller) {
    const byController = Object.fromEntries(item.per_controller.map((r) => [String(r.controller), r]));
    const tests = Object.fromEntries(item.tests.map((t) => [`${t.first}-${t.second}`, t]));
    const scale = item.scale ? ` ${item.scale[0]}–${item.scale[1]}` : "";
    return h("tr", { "data-item": item.id }, label, h("td", { class: "muted" }, `${item.kind}${scale}`),
      ...columns.map((c) => meanCell(byController[String(c)])), ...pairs.map((p) => testCell(tests[p])));
  }
  const blank = pairs.map(() => h("td", { class: "muted" }, "–"));
  if (item.counts) {
    const cells = columns.map((c) => {
      const counts = item.counts[String(c)] || {};
      return h("td", {}, Object.entries(counts).map(([option, n]) => `${option}: ${n}`).join(", "));
    });
    return h("tr", { "data-item": item.id }, label, h("td", { class: "muted" }, "choice"), ...cells, ...blank);
  }
  return h("tr", { "data-item": item.id }, label, h("td", { class: "muted" }, "text"),
    h("td", { colspan: columns.length, class: "muted" }, `${item.answers} answer(s): the texts are in the export (answers)`), ...blank);
}

/** Draw the questionnaire results (`data.questionnaires` of /api/results) into #questionnaire-results. */
export function showQuestionnaires(results) {
  const container = $("#questionnaire-results");
  if (!results || !results.questionnaires.length) {
    container.replaceChildren(h("p", { class: "muted" }, "No questionnaire answers yet (racelab serve --questionnaires)."));
    return;
  }
  const controllers = results.controllers;
  const pairs = controllers.flatMap((a, i) => controllers.slice(i + 1).map((b) => `${a}-${b}`));
  const excluded = results.excluded;
  const blocks = results.questionnaires.map((q) => {
    const columns = q.when === "end" ? [null] : controllers;
    const shownPairs = q.when === "end" ? [] : pairs;
    const head = h("tr", {}, h("th", {}, "Item"), h("th", {}, "Kind"),
      ...columns.map((c) => h("th", { title: "mean of the participants' means [95 % t interval] (participants)" }, c === null ? "all participants" : c)),
      ...shownPairs.map((p) => h("th", { title: "exact Wilcoxon signed-rank on the participants' differences" }, `Wilcoxon p ${p.replace("-", " vs ")}`)));
    const table = h("table", { class: "data", "data-questionnaire": q.questionnaire_id }, h("thead", {}, head),
      h("tbody", {}, ...q.items.map((item) => itemRow(item, columns, shownPairs))));
    return h("div", { class: "questionnaire" },
      h("h4", {}, `${q.title} `, h("span", { class: "muted" }, `(${q.questionnaire_id}, ${q.when.replace("_", " ")}, ${q.participants} participant(s), definition ${q.sha256.slice(0, 12)})`)),
      h("div", { class: "scroll-x" }, table));
  });
  const note = h("p", { class: "muted" }, "Each participant's mean under each controller first, then the mean across participants. ",
    `Left out: ${excluded.practice} answer(s) about practice, ${excluded.withdrawn} of withdrawn participants, ${excluded.skipped} skipped.`);
  container.replaceChildren(note, ...blocks);
}

const MEASURE_TEXT = {
  closest_gap_m: ["closest gap [m]", "the smallest ego x minus opponent x of a trial"],
  closest_distance_m: ["closest distance [m]", "the smallest distance between the robots' centres"],
  alongside_s: ["time alongside [s]", "time with the gap under one robot length"],
  passing_attempts: ["passing attempts", "times the participant came alongside from behind"],
};

/** How the participants raced (`data.human_measures` of /api/results: app/race/human_measures.py),
 * by controller as the questionnaire items, into #human-measures. */
export function showHumanMeasures(summary) {
  const container = $("#human-measures");
  if (!container) return;
  if (!summary || !summary.trials) {
    container.replaceChildren(h("p", { class: "muted" }, "No counted human trial yet."));
    return;
  }
  const controllers = summary.controllers;
  const pairs = controllers.flatMap((a, i) => controllers.slice(i + 1).map((b) => `${a}-${b}`));
  const items = Object.entries(summary.measures).map(([id, m]) => ({ ...m, id, text: MEASURE_TEXT[id][0], kind: MEASURE_TEXT[id][1], score: false }));
  const head = h("tr", {}, h("th", {}, "Measure"), h("th", {}, "What"),
    ...controllers.map((c) => h("th", { title: "mean of the participants' means [95 % t interval] (participants)" }, c)),
    ...pairs.map((p) => h("th", { title: "exact Wilcoxon signed-rank on the participants' differences" }, `Wilcoxon p ${p.replace("-", " vs ")}`)));
  container.replaceChildren(
    h("p", { class: "muted" }, `${summary.trials} counted human trial(s); each participant's mean under each controller first.`),
    h("div", { class: "scroll-x" }, h("table", { class: "data", "data-role": "human-measures" }, h("thead", {}, head),
      h("tbody", {}, ...items.map((item) => itemRow(item, controllers, pairs))))),
  );
}

