// Small DOM helpers of the participant page: screens, the banner, live bars.

export const $ = (id) => document.getElementById(id);

/** Show one screen (a <section id="screen-NAME">) and hide the others. */
export function showScreen(name) {
  for (const section of document.querySelectorAll("section.screen")) {
    section.hidden = section.id !== `screen-${name}`;
  }
  document.body.dataset.screen = name;
}

/** The banner at the top: text (or null to hide) and a kind, "error" or "info". */
export function banner(text, kind = "error") {
  const element = $("banner");
  element.hidden = !text;
  element.textContent = text || "";
  element.className = `banner ${kind === "info" ? "info" : ""}`;
  element.dataset.kind = text ? kind : "";
}

/**
 * Render labelled bars into a grid container: rows [{ label, value, min, max }]. Bars that span
 * a negative range are drawn from the centre.
 */
export function renderBars(container, rows) {
  if (container.childElementCount !== rows.length * 3) {
    container.replaceChildren();
    for (const row of rows) {
      const label = document.createElement("span");
      const bar = document.createElement("div");
      const value = document.createElement("span");
      bar.className = "bar";
      bar.append(document.createElement("span"));
      value.className = "value";
      label.textContent = row.label;
      container.append(label, bar, value);
    }
  }
  rows.forEach((row, i) => {
    const label = container.children[i * 3];
    const bar = container.children[i * 3 + 1];
    const value = container.children[i * 3 + 2];
    label.textContent = row.label;
    const v = Number.isFinite(row.value) ? row.value : 0;
    const fraction = (Math.min(Math.max(v, row.min), row.max) - row.min) / (row.max - row.min);
    const fill = bar.firstChild;
    if (row.min < 0) {
      bar.classList.add("centred");
      const zero = -row.min / (row.max - row.min);
      fill.style.left = `${Math.min(zero, fraction) * 100}%`;
      fill.style.width = `${Math.abs(fraction - zero) * 100}%`;
    } else {
      fill.style.left = "0";
      fill.style.width = `${fraction * 100}%`;
    }
    value.textContent = row.text ?? v.toFixed(3);
    value.dataset.value = String(row.reading ?? v);
  });
}

/** A checklist <ul>: items [{ key, text, done }]. */
export function renderChecklist(list, items) {
  list.replaceChildren(
    ...items.map((item) => {
      const li = document.createElement("li");
      li.textContent = item.text;
      li.dataset.key = item.key;
      li.classList.toggle("done", item.done);
      return li;
    }),
  );
}
