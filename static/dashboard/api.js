// The dashboard's HTTP client: the experimenter token (sessionStorage) sent as a Bearer header.

const TOKEN_KEY = "racelab.experimenterToken";

/** Event on `document` after an action (a request that changes something, or a download) succeeded. */
export const ACTION_SUCCEEDED = "racelab:action-succeeded";

/** Event on `document` (detail: the message) when an action failed where no form shows it. */
export const ACTION_FAILED = "racelab:action-failed";

export function actionFailed(message) {
  document.dispatchEvent(new CustomEvent(ACTION_FAILED, { detail: message }));
}

function succeeded() {
  document.dispatchEvent(new Event(ACTION_SUCCEEDED));
}

export class ApiError extends Error {
  constructor(status, message) {
    super(message);
    this.status = status;
  }
}

export function token() {
  return sessionStorage.getItem(TOKEN_KEY);
}

export function setToken(value) {
  if (value) sessionStorage.setItem(TOKEN_KEY, value);
  else sessionStorage.removeItem(TOKEN_KEY);
}

function headers(extra = {}) {
  return { Authorization: `Bearer ${token() || ""}`, ...extra };
}

async function failure(response) {
  let message = `${response.status} ${response.statusText}`;
  try {
    const body = await response.json();
    if (typeof body.detail === "string") message = body.detail;
    else if (Array.isArray(body.detail) && body.detail.length) {
      const first = body.detail[0];
      message = `${(first.loc || []).slice(1).join(".") || "request"}: ${first.msg}`;
    }
  } catch (_) {
    /* not JSON: keep the status line */
  }
  return new ApiError(response.status, message);
}

/** JSON from `path`; `body` (an object) is sent as JSON. Throws ApiError with the server's message. */
export async function api(path, { method = "GET", body } = {}) {
  const init = { method, headers: headers(body === undefined ? {} : { "Content-Type": "application/json" }) };
  if (body !== undefined) init.body = JSON.stringify(body);
  const response = await fetch(path, init);
  if (!response.ok) throw await failure(response);
  const data = await response.json();
  if (method !== "GET") succeeded();
  return data;
}

/** The response body of `path` as a Blob (for downloads and recordings). */
export async function blob(path) {
  return (await fetchBlob(path)).data;
}

async function fetchBlob(path) {
  const response = await fetch(path, { headers: headers() });
  if (!response.ok) throw await failure(response);
  return { data: await response.blob(), response };
}

/**
 * Download `path` as a file named `filename` (fetched with the token, saved through a blob URL).
 * Returns {size} [bytes] and, for each entry of `wanted` ({key: header name}), that response header.
 */
export async function download(path, filename, wanted = {}) {
  const { data, response } = await fetchBlob(path);
  const url = URL.createObjectURL(data);
  const link = document.createElement("a");
  link.href = url;
  link.download = filename;
  document.body.append(link);
  link.click();
  link.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60000);
  succeeded();
  const info = { size: data.size };
  for (const [key, header] of Object.entries(wanted)) info[key] = response.headers.get(header);
  return info;
}
