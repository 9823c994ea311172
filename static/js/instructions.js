// The protocol's instruction screens (start of the study, before each block, end): the server
// says which one is due (GET /api/me/instructions: its sanitised HTML, rendered from the
// protocol's Markdown as the consent text is) and holds the next race until the participant
// presses Continue (POST /api/me/instructions/SCREEN/continue). Continue is a button (Enter or
// Space when it has the focus, as it has when the screen opens) and any button of the gamepad the
// participant drives with. A reload asks the server again, so it shows the same screen.

import { $, banner } from "./ui.js";

export class InstructionScreens {
  /** `go(screen, frameHandler)` shows a page screen; `devices` reads the gamepads. */
  constructor({ api, page, devices, go }) {
    Object.assign(this, { api, page, devices, go });
    this.showing = null; // the promise of the screens being shown, while they are
    this.pressed = null; // resolves the wait for Continue
    $("instructions-continue").addEventListener("click", () => this.pressed?.());
  }

  /** Show every screen due now, one after the other; resolves once none is due. */
  showDue() {
    this.showing ??= this.run().finally(() => (this.showing = null));
    return this.showing;
  }

  async run() {
    let screen = await this.api.instructions();
    while (screen.screen) {
      this.display(screen);
      await new Promise((resolve) => (this.pressed = resolve));
      this.pressed = null;
      const button = $("instructions-continue");
      button.disabled = true;
      try {
        screen = await this.api.continueInstructions(screen.screen);
        banner(null);
      } catch (error) {
        banner(`Could not go on: ${error.message}`);
        screen = await this.api.instructions(); // the server's due screen (a stale page shows it)
      } finally {
        button.disabled = false;
      }
    }
  }

  display(screen) {
    this.page.instructions = { screen: screen.screen, kind: screen.kind, block: screen.block };
    $("instructions-text").innerHTML = screen.html; // sanitised by the server (app/server/consent.py)
    $("instructions-text").scrollTop = 0;
    this.go("instructions", () => this.frame());
    window.scrollTo(0, 0);
    $("instructions-continue").focus();
  }

  /** Each animation frame (the page has just read the gamepads): a button of the gamepad the
   * participant drives with continues; of any gamepad when they drive with none (yet). */
  frame() {
    const device = this.page.device;
    const ids = device && device.kind === "gamepad" ? [device.id] : this.devices.pads.map((pad) => pad.id);
    const pressed = ids.filter((id) => this.devices.newButtonPresses(id).length > 0).length > 0;
    if (pressed && this.pressed) this.pressed();
  }
}
