// Calls to the ERS HTTP API. Every failure becomes an ApiError carrying the service's
// error body ({error, detail, errors: [{field, message}]}) so the page can show it.

export class ApiError extends Error {
  constructor(status, body, retryAfter = null) {
    const detail = (body && body.detail) || `HTTP ${status}`;
    super(detail);
    this.status = status;
    this.code = (body && body.error) || "http_error";
    this.detail = detail;
    this.fields = (body && Array.isArray(body.errors)) ? body.errors : [];
    this.retryAfter = retryAfter;
  }
}

export async function api(method, path, { json, adminToken, signal } = {}) {
  const headers = { Accept: "application/json" };
  const init = { method, headers, signal, cache: "no-store" };
  if (json !== undefined) {
    headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(json);
  }
  if (adminToken) headers["X-Admin-Token"] = adminToken;
  let resp;
  try {
    resp = await fetch(path, init);
  } catch (err) {
    if (err && err.name === "AbortError") throw err;
    throw new ApiError(0, {
      error: "unreachable",
      detail: "the service does not answer (is `ers serve` running?)",
    });
  }
  let body = null;
  const text = await resp.text();
  if (text) {
    try {
      body = JSON.parse(text);
    } catch {
      body = { error: "bad_response", detail: `HTTP ${resp.status}: the answer is not JSON` };
    }
  }
  if (!resp.ok) {
    const ra = resp.headers.get("Retry-After");
    throw new ApiError(resp.status, body, ra === null ? null : Number(ra));
  }
  return { status: resp.status, body };
}
