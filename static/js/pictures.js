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

const arrowHead = `<marker id="arrow-head" viewBox="0 0 10 10" refX="5" refY="5" markerWidth="4" markerHeight="4" orient="auto-start-reverse"><path d="M0 0 L10 5 L0 10 z" fill="currentColor"/></marker>`;

/** A steering wheel (left) and three pedals (right): clutch (unused), brake, accelerator. */
export function rigPicture({ pedals = true } = {}) {
  const pedal = (key, x, label) => `
    <g class="pedal part" data-part="${key}">
      <rect class="pedal-body" x="${x}" y="92" width="30" height="70" rx="6"/>
      <rect class="pedal-fill" x="${x}" y="162" width="30" height="0" rx="6"/>
      <path class="hint down" d="M${x + 15} 52 v28" marker-end="url(#arrow-head)"/>
      <text x="${x + 15}" y="182" text-anchor="middle">${label}</text>
    </g>`;
  const box = pedals
    ? `<g class="pedals">
        <rect class="plate" x="196" y="84" width="124" height="86" rx="8"/>
        ${pedal("clutch", 202, "")}
        ${pedal("brake", 243, "brake")}
        ${pedal("throttle", 284, "accelerator")}
      </g>`
    : "";
  return svgElement(
    `<svg xmlns="${SVG}" class="picture rig" viewBox="0 0 ${pedals ? 330 : 200} 196">
      <defs>${arrowHead}</defs>
      <g class="part" data-part="wheel">
        <path class="hint left" d="M62 24 A82 82 0 0 0 22 70" marker-end="url(#arrow-head)"/>
        <path class="hint right" d="M138 24 A82 82 0 0 1 178 70" marker-end="url(#arrow-head)"/>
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
  return svgElement(
    `<svg xmlns="${SVG}" class="picture gamepad" viewBox="0 0 300 196">
      <defs>${arrowHead}</defs>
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
        <path class="hint left" d="M68 152 H40" marker-end="url(#arrow-head)"/>
        <path class="hint right" d="M120 152 H148" marker-end="url(#arrow-head)"/>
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
    `<svg xmlns="${SVG}" class="picture keys" viewBox="0 0 270 176">
      ${key("throttle", 107, 14, "M135 28 l12 16 h-8 v14 h-8 v-14 h-8 z", "speed up", 215, 47)}
      ${key("left", 43, 78, "M57 106 l16 -12 v8 h14 v8 h-14 v8 z", "steer left", 71, 160)}
      ${key("brake", 107, 78, "M135 120 l12 -16 h-8 v-14 h-8 v14 h-8 z", "slow down", 135, 160)}
      ${key("right", 171, 78, "M213 106 l-16 -12 v8 h-14 v8 h14 v8 z", "steer right", 199, 160)}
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
