// Pictures of what to press, drawn as inline SVG (no image files): a steering wheel with its
// pedals, a gamepad, and the keyboard's arrow keys. Each picture is built once, then `set...`
// moves its parts (wheel turned, pedals pressed, keys held) and marks the parts to use or done.

const SVG = "http://www.w3.org/2000/svg";

function svgElement(markup, label) {
  const template = document.createElement("template");
  template.innerHTML = markup.trim();
  const svg = template.content.firstElementChild;
  svg.setAttribute("role", "img");
  svg.setAttribute("aria-label", label);
  return svg;
}

let pictures = 0;

/** An arrow-head marker with an id of its own (an id shared with a hidden picture would not draw). */
function arrowHead() {
  const id = `arrow-head-${++pictures}`;
  return {
    id,
    defs: `<defs><marker id="${id}" viewBox="0 0 10 10" refX="5" refY="5" markerWidth="3" markerHeight="3" orient="auto-start-reverse"><path d="M0 0 L10 5 L0 10 z" fill="#1e5ae6"/></marker></defs>`,
  };
}

/** A steering wheel (left) and three pedals (right): clutch (unused), brake, accelerator. */
export function rigPicture({ pedals = true } = {}) {
  const head = arrowHead();
  const pedal = (key, x, label) => `
    <g class="pedal part" data-part="${key}">
      <rect class="pedal-body" x="${x}" y="94" width="40" height="70" rx="7"/>
      <rect class="pedal-fill" x="${x}" y="164" width="40" height="0" rx="7"/>
      <path class="hint down" d="M${x + 20} 40 v40" marker-end="url(#${head.id})"/>
      <text x="${x + 20}" y="190" text-anchor="middle">${label}</text>
    </g>`;
  const box = pedals
    ? `<g class="pedals">
        <rect class="plate" x="200" y="86" width="192" height="86" rx="8"/>
        ${pedal("clutch", 208, "")}
        ${pedal("brake", 268, "brake")}
        ${pedal("throttle", 328, "accelerator")}
      </g>`
    : "";
  return svgElement(
    `<svg xmlns="${SVG}" class="picture rig" viewBox="0 0 ${pedals ? 400 : 200} 200">
      ${head.defs}
      <g class="part" data-part="wheel">
        <path class="hint left" d="M66 22 A82 82 0 0 0 24 62" marker-end="url(#${head.id})"/>
        <path class="hint right" d="M134 22 A82 82 0 0 1 176 62" marker-end="url(#${head.id})"/>
        <g class="wheel" style="transform-origin: 100px 100px">
          <circle class="rim" cx="100" cy="100" r="66"/>
          <path class="spoke" d="M36 104 H82 M118 104 H164 M100 118 V164"/>
          <circle class="hub" cx="100" cy="104" r="18"/>
          <rect class="top-mark" x="94" y="27" width="12" height="14" rx="2"/>
        </g>
      </g>
      ${box}
    </svg>`,
    pedals ? "a steering wheel and its pedals" : "a steering wheel",
  );
}

/** A gamepad: left stick steers, right trigger speeds up, left trigger slows down. */
export function gamepadPicture() {
  const head = arrowHead();
  return svgElement(
    `<svg xmlns="${SVG}" class="picture gamepad" viewBox="0 0 300 196">
      ${head.defs}
      <g class="pedal part" data-part="brake">
        <rect class="pedal-body" x="58" y="28" width="54" height="26" rx="8"/>
        <rect class="pedal-fill" x="58" y="54" width="54" height="0" rx="8"/>
        <text x="85" y="20" text-anchor="middle">slow down</text>
      </g>
      <g class="pedal part" data-part="throttle">
        <rect class="pedal-body" x="188" y="28" width="54" height="26" rx="8"/>
        <rect class="pedal-fill" x="188" y="54" width="54" height="0" rx="8"/>
        <text x="215" y="20" text-anchor="middle">speed up</text>
      </g>
      <path class="body" d="M70 60 H230 C270 60 292 120 290 160 C288 186 256 190 236 166 L214 140 H86 L64 166 C44 190 12 186 10 160 C8 120 30 60 70 60 z"/>
      <g class="part" data-part="wheel">
        <path class="hint left" d="M68 152 H40" marker-end="url(#${head.id})"/>
        <path class="hint right" d="M120 152 H148" marker-end="url(#${head.id})"/>
        <circle class="stick-base" cx="94" cy="104" r="24"/>
        <circle class="stick" cx="94" cy="104" r="15"/>
      </g>
      <circle class="button-dot" cx="216" cy="92" r="8"/><circle class="button-dot" cx="236" cy="110" r="8"/>
      <circle class="button-dot" cx="196" cy="110" r="8"/><circle class="button-dot" cx="216" cy="128" r="8"/>
    </svg>`,
    "a gamepad",
  );
}

/**
 * Move a wheel or gamepad picture: steer in [-1, 1] (+ left), throttle and brake in [0, 1];
 * `hints` lists the arrows to show ("left", "right", "throttle", "brake"), `done` the parts
 * ("wheel", "throttle", "brake") to mark as checked, `focus` the parts to highlight.
 */
export function setRig(svg, { steer = 0, throttle = 0, brake = 0, hints = [], done = [], focus = [] } = {}) {
  const wheel = svg.querySelector(".wheel");
  if (wheel) wheel.style.transform = `rotate(${(-90 * clamp(steer, -1, 1)).toFixed(1)}deg)`;
  const stick = svg.querySelector(".stick");
  if (stick) stick.setAttribute("cx", String(94 - 10 * clamp(steer, -1, 1)));
  for (const [key, value] of [["throttle", throttle], ["brake", brake]]) {
    const part = svg.querySelector(`[data-part="${key}"]`);
    if (!part) continue;
    const body = part.querySelector(".pedal-body");
    const fill = part.querySelector(".pedal-fill");
    const top = Number(body.getAttribute("y"));
    const height = Number(body.getAttribute("height"));
    const v = clamp(value, 0, 1);
    fill.setAttribute("y", String(top + height * (1 - v)));
    fill.setAttribute("height", String(height * v));
  }
  for (const part of svg.querySelectorAll(".part")) {
    part.classList.toggle("done", done.includes(part.dataset.part));
    part.classList.toggle("focus", focus.includes(part.dataset.part));
  }
  for (const hint of svg.querySelectorAll(".hint")) {
    const part = hint.closest(".part").dataset.part;
    const name = hint.classList.contains("left") ? "left" : hint.classList.contains("right") ? "right" : part;
    hint.classList.toggle("shown", hints.includes(name));
  }
}

const clamp = (v, lo, hi) => (Number.isFinite(v) ? Math.min(Math.max(v, lo), hi) : 0);

/** The four arrow keys (inverted T), each named by what it does. */
export function keysPicture() {
  const key = (name, x, y, arrow, label, lx, ly) => `
    <g class="key" data-key="${name}">
      <rect x="${x}" y="${y}" width="56" height="56" rx="9"/>
      <path class="arrow" d="${arrow}"/>
      <text x="${lx}" y="${ly}" text-anchor="middle">${label}</text>
    </g>`;
  return svgElement(
    `<svg xmlns="${SVG}" class="picture keys" viewBox="0 0 300 176">
      ${key("throttle", 122, 14, "M150 28 l12 16 h-8 v14 h-8 v-14 h-8 z", "speed up", 228, 47)}
      ${key("left", 38, 78, "M52 106 l16 -12 v8 h14 v8 h-14 v8 z", "steer left", 66, 160)}
      ${key("brake", 122, 78, "M150 120 l12 -16 h-8 v-14 h-8 v14 h-8 z", "slow down", 150, 160)}
      ${key("right", 206, 78, "M248 106 l-16 -12 v8 h-14 v8 h14 v8 z", "steer right", 234, 160)}
    </svg>`,
    "the arrow keys: up speeds up, down slows down, left and right steer",
  );
}

/** Light the keys held now and mark those tried at least once: both { left, right, throttle, brake }. */
export function setKeys(svg, held, tried) {
  for (const element of svg.querySelectorAll(".key")) {
    element.classList.toggle("on", Boolean(held[element.dataset.key]));
    element.classList.toggle("done", Boolean(tried[element.dataset.key]));
  }
}
