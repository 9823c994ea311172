// The participant's HTTP calls, with their token; a failed call throws an ApiError with the
// server's message (FastAPI's "detail").

export class ApiError extends Error {
  constructor(status, message) {
    super(message);
    this.status = status;
  }
}

/** `credential()`: the page's current credential (its join token, then its session credential). */
export function participantApi(credential) {
  async function call(method, path, body) {
    const response = await fetch(path, {
      method,
      headers: { Authorization: `Bearer ${credential()}`, ...(body ? { "Content-Type": "application/json" } : {}) },
      body: body ? JSON.stringify(body) : undefined,
      cache: "no-store",
    });
    const data = await response.json().catch(() => ({}));
    if (!response.ok) {
      const detail = typeof data.detail === "string" ? data.detail : JSON.stringify(data.detail ?? data);
      throw new ApiError(response.status, detail || response.statusText);
    }
    return data;
  }
  return {
    setup: () => call("GET", "/api/me/setup"),
    consentForm: () => call("GET", "/api/me/consent"),
    /** The printable copy of the consent given, as an HTML page (text). */
    consentCopy: async () => {
      const response = await fetch("/api/me/consent/copy", { headers: { Authorization: `Bearer ${credential()}` }, cache: "no-store" });
      if (!response.ok) {
        const data = await response.json().catch(() => ({}));
        throw new ApiError(response.status, typeof data.detail === "string" ? data.detail : response.statusText);
      }
      return response.text();
    },
    consent: (agree, textSha256) => call("POST", "/api/me/consent", { agree, text_sha256: textSha256 }),
    session: () => call("POST", "/api/me/session"),
    /** `replaces`: the saved_at of the calibration the page showed (null: it showed none). */
    calibrate: (calibration, replaces = null) =>
      call("PUT", `/api/me/calibration${replaces ? `?replaces=${encodeURIComponent(replaces)}` : ""}`, calibration),
    view: () => call("POST", "/api/me/view"),
    questionnaire: () => call("GET", "/api/me/questionnaire"),
    answer: (body) => call("POST", "/api/me/answers", body),
    instructions: () => call("GET", "/api/me/instructions"),
    continueInstructions: (screen) => call("POST", `/api/me/instructions/${encodeURIComponent(screen)}/continue`),
  };
}
