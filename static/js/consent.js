// The consent screen: the server's consent text (the experimenter's file given to
// `racelab serve --consent`, or the shipped template), and the answer, which names that text by
// its SHA-256. The server renders and sanitises the text (app/server/consent.py): what it sends
// as `html` holds no script, no event handler and no javascript: link. Declining takes a second,
// confirming step (focus on "go back"; Escape goes back too); agreeing does not. Once consent is
// given, the participant can print or download their copy (GET /api/me/consent/copy) at any time
// before the races and at the end.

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
    $("consent-decline").addEventListener("click", () => this.askDecline(true));
    $("consent-decline-back").addEventListener("click", () => this.askDecline(false));
    $("consent-decline-yes").addEventListener("click", () => this.answer(false));
    $("consent-decline-confirm").addEventListener("keydown", (event) => {
      if (event.key === "Escape") this.askDecline(false);
    });
    $("consent-copy-print").addEventListener("click", () => this.printCopy());
    $("consent-copy-download").addEventListener("click", () => this.downloadCopy());
  }

  /** Show (or close) the question that confirms a refusal; the first buttons wait meanwhile. */
  askDecline(asking) {
    $("consent-actions").hidden = asking;
    $("consent-decline-confirm").hidden = !asking;
    $(asking ? "consent-decline-back" : "consent-decline").focus();
  }

  /** Offer the copy of the consent given (on every screen but the race's; see join.css). */
  offerCopy() {
    $("consent-copy").hidden = false;
  }

  /** Print the copy from a hidden frame of this page (its print styles; nothing else printed). */
  async printCopy() {
    const html = await this.copy();
    if (html === null) return;
    document.getElementById("consent-copy-frame")?.remove();
    const frame = document.createElement("iframe");
    frame.id = "consent-copy-frame";
    frame.title = "Your copy of the consent";
    frame.className = "print-frame";
    frame.addEventListener("load", () => frame.contentWindow.print(), { once: true });
    frame.srcdoc = html;
    document.body.append(frame);
  }

  /** Save the copy as an HTML file (it opens in any browser, and prints from there). */
  async downloadCopy() {
    const html = await this.copy();
    if (html === null) return;
    const url = URL.createObjectURL(new Blob([html], { type: "text/html" }));
    const link = Object.assign(document.createElement("a"), { href: url, download: `consent-${this.page.setup.id}.html` });
    document.body.append(link);
    link.click();
    link.remove();
    setTimeout(() => URL.revokeObjectURL(url), 60000);
  }

  async copy() {
    try {
      const html = await this.api.consentCopy();
      if ($("banner").dataset.kind === "error") banner(null);
      return html;
    } catch (error) {
      banner(`Your copy could not be made: ${error.message}`);
      return null;
    }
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
    const buttons = [$("consent-agree"), $("consent-decline"), $("consent-decline-yes"), $("consent-decline-back")];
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
    if (agree) this.offerCopy();
    this.answered(agree);
  }
}
