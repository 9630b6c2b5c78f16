// A request channel where the newest wish wins, and the edge-length measure shown
// beside the view. (Frames are read by the client package, clients/js.)

/// At most one request in flight; a wish made meanwhile replaces any older waiting one,
/// so a slider drag never piles up requests and the last position is always drawn.
export class Channel {
  /// `fetchFrame(wish, signal)` resolves to positions; `draw(positions, wish)`;
  /// `fail(error)` for anything but an abort.
  constructor(fetchFrame, draw, fail) {
    this.fetchFrame = fetchFrame;
    this.draw = draw;
    this.fail = fail;
    this.wanted = null;
    this.busy = false;
    this.abort = new AbortController();
  }

  want(wish) {
    this.wanted = wish;
    if (!this.busy) this.pump();
  }

  /// Forgets waiting wishes and aborts the one in flight (a new session, a new mode).
  reset() {
    this.wanted = null;
    this.abort.abort();
    this.abort = new AbortController();
  }

  async pump() {
    this.busy = true;
    while (this.wanted) {
      const wish = this.wanted;
      this.wanted = null;
      const signal = this.abort.signal;
      try {
        const asked = performance.now();
        const positions = await this.fetchFrame(wish, signal);
        wish.fetchMs = performance.now() - asked;
        if (!signal.aborted) this.draw(positions, wish);
      } catch (e) {
        if (e.name !== 'AbortError') {
          this.wanted = null;
          this.fail(e);
        }
      }
    }
    this.busy = false;
  }
}

/// The mesh's unique edges as vertex pairs.
export function edgesOf(triangles, vertexCount) {
  const seen = new Set();
  const edges = [];
  for (let t = 0; t < triangles.length; t += 3) {
    for (let k = 0; k < 3; k++) {
      const a = triangles[t + k];
      const b = triangles[t + ((k + 1) % 3)];
      if (a === b) continue;
      const lo = Math.min(a, b);
      const hi = Math.max(a, b);
      const key = lo * vertexCount + hi;
      if (!seen.has(key)) {
        seen.add(key);
        edges.push(lo, hi);
      }
    }
  }
  return Uint32Array.from(edges);
}

export function edgeLengths(edges, p) {
  const out = new Float64Array(edges.length / 2);
  for (let e = 0; e < out.length; e++) {
    const a = edges[2 * e] * 3;
    const b = edges[2 * e + 1] * 3;
    out[e] = Math.hypot(p[a] - p[b], p[a + 1] - p[b + 1], p[a + 2] - p[b + 2]);
  }
  return out;
}

/// Mean relative change of the frame's edge lengths against the δ-blend of its end
/// poses' lengths (0 for a frame that keeps every edge as its ends have it).
export function edgeChange(edges, frame, fromLengths, toLengths, delta) {
  let sum = 0;
  let n = 0;
  for (let e = 0; e < fromLengths.length; e++) {
    const target = (1 - delta) * fromLengths[e] + delta * toLengths[e];
    if (!(target > 0)) continue;
    const a = edges[2 * e] * 3;
    const b = edges[2 * e + 1] * 3;
    const l = Math.hypot(frame[a] - frame[b], frame[a + 1] - frame[b + 1], frame[a + 2] - frame[b + 2]);
    sum += Math.abs(l - target) / target;
    n++;
  }
  return n ? sum / n : 0;
}
