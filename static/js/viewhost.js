// Where the participant page loads its 3D view from, and at which resolution.

/** Device-pixel ratio of the 3D view when this browser renders WebGL in software [-]: a quarter
 * of the pixels, so that a frame takes a quarter of the time and the view keeps up with the race. */
export const SOFTWARE_VIEW_DPR = 0.5;

/** Whether this browser renders WebGL in software (SwiftShader, llvmpipe: no GPU). */
export function softwareWebgl(doc = document) {
  try {
    const gl = doc.createElement("canvas").getContext("webgl");
    if (!gl) return false;
    const info = gl.getExtension("WEBGL_debug_renderer_info");
    const renderer = String(info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER));
    return /swiftshader|llvmpipe|softpipe|software/i.test(renderer);
  } catch {
    return false;
  }
}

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
