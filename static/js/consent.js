// The consent screen: the server's consent text (the experimenter's file given to
// `racelab serve --consent`, or the shipped template), and the answer, which names that text by
// its SHA-256. The server renders and sanitises the text (app/server/consent.py): what it sends
// as `html` holds no script, no event handler and no javascript: link.

import { $, banner } from "./ui.js";

const races = (n, kind) => `${n} ${kind} race${n === 1 ? "" : "s"}`;

export class ConsentScreen {
  /** `answered(agree)` is called once the server has stored the answer. */
  constructor({ api, page, answered }) {
    Object.assign(this, { api, page, answered });
    this.form = null;
    $("consent-text").addEventListener("scroll", () => this.updateScrollNote());
    new ResizeObserver(() => this.updateScrollNote()).observe($("consent-text")); // also when first shown
    $("consent-agree").addEventListener("click", () => this.answer(true));
    $("consent-decline").addEventListener("click", () => this.answer(false));
  }

  /** Fetch the current consent text and show it (with this participant's number of races). */
  async load() {
    this.form = await this.api.consentForm();
    this.page.consentForm = { name: this.form.name, text_sha256: this.form.text_sha256 };
    const article = $("consent-text");
    article.innerHTML = this.form.html;
    article.scrollTop = 0;
    this.updateScrollNote();
    $("consent-source").textContent = `Consent text: ${this.form.name} (${this.form.format}), SHA-256 ${this.form.text_sha256}`;
    const { trials } = this.page.setup;
    const practice = this.page.setup.practice_total ?? this.page.setup.practice;
    $("consent-plan").textContent =
      `This session: ${races(practice, "practice")} and ${races(trials - practice, "measured")}, each at most one minute.`;
  }

  /** "Scroll to read all of it" while part of the text is out of view below. */
  updateScrollNote() {
    const article = $("consent-text");
    const more = article.scrollHeight - article.scrollTop - article.clientHeight > 4;
    $("consent-scroll").hidden = !more;
  }

  async answer(agree) {
    const buttons = [$("consent-agree"), $("consent-decline")];
    buttons.forEach((b) => (b.disabled = true));
    try {
      await this.api.consent(agree, this.form.text_sha256);
    } catch (error) {
      buttons.forEach((b) => (b.disabled = false));
      if (error.status === 409 && /another consent text/.test(error.message)) {
        await this.load().catch(() => {});
        window.scrollTo(0, 0);
        return banner("The consent text has changed since this page opened: please read it again.");
      }
      return banner(`Your answer was not stored: ${error.message}`);
    }
    banner(null);
    this.answered(agree);
  }
}
