"""A fake Gamepad API device for chromium, as a wheel shows itself: for the view benchmark and the tests.

``FAKE_GAMEPAD`` is an init script; once a page runs it, ``navigator.getGamepads()`` returns the
fake pad after ``window.__fakePad.plug(...)``, in every frame of the page.
"""

FAKE_GAMEPAD = """
(() => {
  // A fake Gamepad API device, as a wheel shows itself: not there until "plugged", mapping "",
  // fresh Gamepad objects on every navigator.getGamepads() call. Tests drive it through
  // window.__fakePad.plug(id, mapping, axes, buttonCount) and .set({axes: {i: v}, buttons: {i: v}}).
  const state = { present: false, id: "", mapping: "", axes: [], buttons: [] };
  window.__fakePad = {
    plug(id, mapping, axes, buttonCount) {
      Object.assign(state, { present: true, id, mapping, axes: axes.slice(), buttons: new Array(buttonCount).fill(0) });
    },
    unplug() { state.present = false; },
    set({ axes = {}, buttons = {} } = {}) {
      for (const [i, v] of Object.entries(axes)) state.axes[Number(i)] = v;
      for (const [i, v] of Object.entries(buttons)) state.buttons[Number(i)] = v;
    },
    state,
  };
  const build = () => ({
    index: 0, id: state.id, mapping: state.mapping, connected: true, timestamp: performance.now(),
    axes: state.axes.slice(),
    buttons: state.buttons.map((v) => ({ pressed: v >= 0.5, touched: v > 0, value: v })),
  });
  Object.defineProperty(Navigator.prototype, "getGamepads", {
    configurable: true,
    value: () => [state.present ? build() : null, null, null, null],
  });
})();
"""
"""Init script: ``navigator.getGamepads`` returns the fake pad once plugged (in every frame of the page)."""

G29_CHROME_ID = "Logitech G29 Driving Force Racing Wheel (Vendor: 046d Product: c24f)"
"""What Chrome calls a G29 in its Gamepad API ``id``."""
