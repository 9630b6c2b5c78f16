// The service's REST API as the page uses it: the JS client package (clients/js, served
// as viewer/client/index.js) with the page's token, and every error turned into words a
// person understands. The base is the page's, so the viewer works behind a path prefix.

import { Client, ShapeshiftError } from 'shapeshift-client';

/// What to tell a person about a failed request.
export function describe(err) {
  if (!(err instanceof ShapeshiftError)) return `Something went wrong in the page: ${err.message || err}`;
  const m = err.message;
  switch (err.status) {
    case 0:
      if (err.code === 'timeout') return 'The server did not answer in time.';
      if (err.code === 'network') return 'The server could not be reached: is shapeshift still running?';
      return m;
    case 400: return `The request was refused: ${m}`;
    case 401: return 'The access token was refused. Reload the page to enter it again.';
    case 404: return `Not found (deleted, or expired?): ${m}`;
    case 409: return `The session is not ready yet: ${m}`;
    case 413: return `Too large for this server: ${m}`;
    case 415: return `This kind of file is not accepted: ${m}`;
    case 422: return `The input could not be used: ${m}`;
    case 429: return 'The server is busy with other work. Try again in a moment.';
    case 503: return `The server is not taking requests now: ${m}`;
    default:
      return err.status >= 500 ? `The server failed (${err.status}): ${m}` : `${err.status}: ${m}`;
  }
}

/// The page's client: `askToken()` resolves to a token typed by the person (asked on a
/// 401, then kept for the tab).
export function pageClient(askToken) {
  return new Client(new URL('.', document.baseURI), {
    token: sessionStorage.getItem('shapeshift-token'),
    onUnauthorized: async () => {
      const token = await askToken();
      sessionStorage.setItem('shapeshift-token', token);
      return token;
    },
  });
}
