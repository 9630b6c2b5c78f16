// The service's REST API as the page uses it: the bearer token, time limits, and every
// error turned into words a person understands. Paths are relative to the page, so the
// viewer works behind a path prefix too.

export class ApiError extends Error {
  constructor(status, code, message) {
    super(message);
    this.status = status;
    this.code = code;
  }
}

/// What to tell a person about a failed request.
export function describe(err) {
  if (!(err instanceof ApiError)) return `Something went wrong in the page: ${err.message || err}`;
  const m = err.message;
  switch (err.status) {
    case 0: return m;
    case 400: return `The request was refused: ${m}`;
    case 401: return 'The access token was refused. Reload the page to enter it again.';
    case 404: return `Not found (deleted, or expired?): ${m}`;
    case 409: return `The session is not ready yet: ${m}`;
    case 413: return `Too large for this server: ${m}`;
    case 415: return `This kind of file is not accepted: ${m}`;
    case 422: return `The input could not be used: ${m}`;
    case 429: return 'The server is busy with other uploads. Try again in a moment.';
    case 503: return `The server is not taking requests now: ${m}`;
    default:
      return err.status >= 500 ? `The server failed (${err.status}): ${m}` : `${err.status}: ${m}`;
  }
}

export class Api {
  /// `askToken()` resolves to a token typed by the person (asked once, on the first 401).
  constructor(askToken) {
    this.askToken = askToken;
    this.token = sessionStorage.getItem('shapeshift-token');
    /// Requests whose answer is still being read; the test hook shows it.
    this.inflight = 0;
    this.sent = 0;
  }

  /// A fetch whose body `read(response)` consumes within the time limit; the answer of
  /// `read`, or an ApiError. An abort by `signal` rejects with an AbortError.
  async request(path, { method = 'GET', body, headers = {}, signal, timeoutMs = 30000, read } = {}) {
    for (let attempt = 0; ; attempt++) {
      const limit = AbortSignal.timeout(timeoutMs);
      const all = signal ? AbortSignal.any([signal, limit]) : limit;
      const h = { ...headers };
      if (this.token) h.Authorization = `Bearer ${this.token}`;
      this.inflight++;
      this.sent++;
      try {
        const r = await fetch(path, { method, body, headers: h, signal: all });
        if (r.status === 401 && attempt === 0) {
          await r.body?.cancel();
          this.token = await this.askToken();
          sessionStorage.setItem('shapeshift-token', this.token);
          continue;
        }
        if (!r.ok) throw await errorOf(r);
        return read ? await read(r) : r;
      } catch (e) {
        if (e instanceof ApiError) throw e;
        if (limit.aborted) {
          throw new ApiError(0, 'timeout', `The server did not answer within ${timeoutMs / 1000} s.`);
        }
        if (e.name === 'AbortError') throw e;
        throw new ApiError(0, 'network', 'The server could not be reached: is shapeshift still running?');
      } finally {
        this.inflight--;
      }
    }
  }

  json(path, options = {}) {
    return this.request(path, { ...options, read: (r) => r.json() });
  }

  bytes(path, options = {}) {
    return this.request(path, { ...options, read: (r) => r.arrayBuffer() });
  }

  blob(path, options = {}) {
    return this.request(path, { ...options, read: (r) => r.blob() });
  }
}

/// Request options that POST `value` as JSON.
export function jsonBody(value, options = {}) {
  return { ...options, method: 'POST', body: JSON.stringify(value), headers: { 'Content-Type': 'application/json' } };
}

async function errorOf(r) {
  let code = 'http';
  let message = r.statusText || 'no reason given';
  try {
    const body = await r.json();
    if (body && body.error) {
      code = body.error.code;
      message = body.error.message;
    }
  } catch {
    // Not the JSON error shape (a proxy in between): keep the status text.
  }
  return new ApiError(r.status, code, message);
}
