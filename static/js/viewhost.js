// Where the participant page loads its 3D view from.

/**
 * The host name the 3D view is loaded from. Chromium runs a frame of another *site* in its own
 * renderer process; Viser's rendering (in software: tens of ms a frame) then cannot hold up this
 * page's 60 Hz input loop. Loopback has two sites (localhost, 127.0.0.1), so the page swaps them;
 * elsewhere the server names a second host for the view (racelab serve --view-host).
 */
export function viewHost(configured, pageHost) {
  if (configured) return configured;
  if (pageHost === "localhost") return "127.0.0.1";
  if (pageHost === "127.0.0.1") return "localhost";
  return pageHost;
}
