// Browser gamepad profiles: where a wheel's steering and pedals show up in the Gamepad API, by
// device, browser and operating system. Wheels report mapping "" (no standard layout), their
// pedals rest at +1 and read -1 fully pressed, and the axis numbers differ between Chrome and
// Firefox and between Windows and Linux. A profile is only the starting point: the page's
// calibration records the real axes and ranges, and makes any other device work too.
//
// Axis numbers, and why:
// - Chrome on Windows reads non-XInput devices through Raw Input and puts each HID usage at
//   axes[usage - 0x30]: X 0, Y 1, Z 2, Rx 3, Ry 4, Rz 5, hat 9. A G920 in Edge (Chromium):
//   wheel 0, throttle 1, brake 2, clutch 5, D-pad on axis 9 (redphx/better-xcloud issue #425);
//   the same G920 layout is stream-racing-wheel's default (joetex/stream-racing-wheel,
//   KeybindProfiles.js), whose G29 users found the pedals shifted (its issue #3): the G29
//   reports X wheel, Y clutch, Z throttle, Rz brake, i.e. axes 0, 1, 2, 5.
// - Firefox on Windows numbers the HID axes in usage order without gaps, so Rz follows Z:
//   G29 0, (clutch 1), 2, 3 and G920 0, 1, 2. Inferred from that rule, not yet seen on a wheel.
// - Chrome and Firefox on Linux number the evdev axes in ABS code order, as SDL does, so the
//   layouts of data/devices/logitech_g29.json and logitech_g920.json apply (see their notes):
//   G29 wheel 0, clutch 1, throttle 2, brake 3; G920 wheel 0, throttle 1, brake 2.
// - macOS: no profile; the calibration finds the axes.

const WHEEL = { centre: 0, left: -1, right: 1 };
const PEDAL = { rest: 1, pressed: -1 };
const axis = (index) => ({ kind: "axis", index });
const button = (index) => ({ kind: "button", index });

function wheelProfile(name, device, browser, os, [steer, throttle, brake], notes) {
  return {
    name,
    device,
    browser,
    os,
    steering: { control: axis(steer), ...WHEEL },
    throttle: { control: axis(throttle), ...PEDAL },
    brake: { control: axis(brake), ...PEDAL },
    dead_zone: 0.01,
    pedal_dead_zone: 0.02,
    notes,
  };
}

const G29 = { name: "Logitech G29", products: ["c24f", "c260"], names: ["g29"] };
const G920 = { name: "Logitech G920", products: ["c262", "c261"], names: ["g920"] };

/** Every shipped profile. `device` is matched against the gamepad id, `browser` and `os` too. */
export const PROFILES = Object.freeze([
  wheelProfile("g29_chrome_windows", G29, "chrome", "windows", [0, 2, 5], "HID X/Y/Z/Rz at axes 0/1/2/5"),
  wheelProfile("g29_chrome_linux", G29, "chrome", "linux", [0, 2, 3], "evdev order, as the pygame profile"),
  wheelProfile("g29_firefox_windows", G29, "firefox", "windows", [0, 2, 3], "HID usages in order (inferred)"),
  wheelProfile("g29_firefox_linux", G29, "firefox", "linux", [0, 2, 3], "evdev order, as the pygame profile"),
  wheelProfile("g920_chrome_windows", G920, "chrome", "windows", [0, 1, 2], "reported for Edge"),
  wheelProfile("g920_chrome_linux", G920, "chrome", "linux", [0, 1, 2], "evdev order, as the pygame profile"),
  wheelProfile("g920_firefox_windows", G920, "firefox", "windows", [0, 1, 2], "HID usages in order (inferred)"),
  wheelProfile("g920_firefox_linux", G920, "firefox", "linux", [0, 1, 2], "evdev order, as the pygame profile"),
  {
    name: "standard_gamepad",
    device: { name: "Standard gamepad", products: [], names: [] },
    browser: "any",
    os: "any",
    standard: true,
    steering: { control: axis(0), ...WHEEL },
    throttle: { control: button(7), rest: 0, pressed: 1 },
    brake: { control: button(6), rest: 0, pressed: 1 },
    dead_zone: 0.08,
    pedal_dead_zone: 0.02,
    notes: "W3C standard layout: left stick X steers, right trigger (button 7) throttle, left trigger (6) brake",
  },
]);

/** "chrome" (Chrome, Chromium, Edge), "firefox" or "other", from a user agent string. */
export function detectBrowser(userAgent) {
  if (/Firefox\//.test(userAgent)) return "firefox";
  if (/(Chrome|Chromium|Edg)\//.test(userAgent)) return "chrome";
  return "other";
}

/** "windows", "linux", "mac" or "other", from a user agent string. */
export function detectOs(userAgent) {
  if (/Windows/.test(userAgent)) return "windows";
  if (/Mac OS X|Macintosh/.test(userAgent)) return "mac";
  if (/Linux|X11|CrOS/.test(userAgent)) return "linux";
  return "other";
}

/**
 * Vendor, product (4 hex digits each, lower case, or null) and name from a Gamepad API id:
 * Chrome writes "NAME (Vendor: 046d Product: c24f)" (maybe "STANDARD GAMEPAD" before Vendor; a
 * device without a name gives "Vendor: 046d Product: c24f" alone),
 * Firefox "46d-c24f-NAME".
 */
export function parseGamepadId(id) {
  const text = String(id || "");
  const chrome = text.match(/^(.*?)\s*\(?(?:STANDARD GAMEPAD\s*)?Vendor:\s*([0-9a-f]{1,4})\s+Product:\s*([0-9a-f]{1,4})\)?\s*$/i);
  if (chrome) return { vendor: pad4(chrome[2]), product: pad4(chrome[3]), name: chrome[1].trim() };
  const firefox = text.match(/^([0-9a-f]{1,4})-([0-9a-f]{1,4})-(.*)$/i);
  if (firefox) return { vendor: pad4(firefox[1]), product: pad4(firefox[2]), name: firefox[3].trim() };
  return { vendor: null, product: null, name: text.trim() };
}

const pad4 = (hex) => hex.toLowerCase().padStart(4, "0");

/** Whether a gamepad id names one of a profile's devices (by Logitech product id or by name). */
function matchesDevice(device, id) {
  const parsed = parseGamepadId(id);
  if (parsed.vendor === "046d" && device.products.includes(parsed.product)) return true;
  const name = parsed.name.toLowerCase();
  return device.names.some((n) => new RegExp(`\\b${n}\\b`).test(name));
}

/**
 * The profile for a gamepad { id, mapping } in this browser and OS, or null. A profile of the
 * same device, browser and OS wins; then the same device and browser; then the same device.
 * A pad with mapping "standard" that is no known wheel gets the standard gamepad profile.
 */
export function pickProfile(pad, { browser, os }) {
  let best = null;
  let bestScore = -1;
  for (const profile of PROFILES) {
    if (profile.standard || !matchesDevice(profile.device, pad.id)) continue;
    const score = (profile.browser === browser ? 2 : 0) + (profile.os === os ? 1 : 0);
    if (score > bestScore) [best, bestScore] = [profile, score];
  }
  if (best) return best;
  return pad.mapping === "standard" ? PROFILES.find((p) => p.standard) : null;
}

/**
 * What the participant calls the pad during the races: its shipped profile's device ("Logitech
 * G29"), else the name in its Gamepad API id without vendor and product numbers, else "your
 * wheel" (never the raw id "Vendor: 046d Product: c24f").
 */
export function deviceName(pad, env) {
  const profile = pickProfile(pad, env);
  if (profile && !profile.standard) return profile.device.name;
  const { name } = parseGamepadId(pad.id);
  if (name && !/vendor|product|^[0-9a-f]{1,4}(-[0-9a-f]{1,4})*$/i.test(name)) return name;
  return profile && profile.standard ? "your gamepad" : "your wheel";
}

/** A stored-calibration object from a profile (the page stores it when no calibration is done). */
export function calibrationFromProfile(profile, gamepadId) {
  return {
    device: "gamepad",
    gamepad_id: gamepadId,
    profile: profile.name,
    steering: structuredClone(profile.steering),
    throttle: structuredClone(profile.throttle),
    brake: structuredClone(profile.brake),
    invert_steering: false,
    dead_zone: profile.dead_zone,
    pedal_dead_zone: profile.pedal_dead_zone,
  };
}
