#!/usr/bin/env python3
"""A short query's latency beside long refined streams (issue 33's figure).

    python3 examples/fair_share.py http://127.0.0.1:8080 BIG_SESSION SMALL_SESSION \
        [--hogs 2] [--refine 16] [--queries 100]

Starts HOGS clients that each stream the nine extrapolated frames δ = 1.1 … 1.9 of
poses 0 → 1 of BIG_SESSION with REFINE refinement steps (frames outside the δ grid,
each refined on its own: the most expensive frames there are), and meanwhile asks
QUERIES single frames (δ = 0.5, no refinement) of SMALL_SESSION one after another,
100 ms apart. Prints the hogs' times and the queries' median, p95 and max in ms.
Standard library only.
"""
import argparse
import threading
import time
import urllib.error
import urllib.request


def get(url):
    with urllib.request.urlopen(url, timeout=600) as r:
        return r.status, len(r.read())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("base")
    ap.add_argument("big")
    ap.add_argument("small")
    ap.add_argument("--hogs", type=int, default=2)
    ap.add_argument("--refine", type=int, default=16)
    ap.add_argument("--queries", type=int, default=100)
    a = ap.parse_args()
    deltas = ",".join(f"1.{k}" for k in range(1, 10))
    hog = f"{a.base}/v1/sessions/{a.big}/frames?from=0&to=1&deltas={deltas}&refine={a.refine}"
    took = []

    def run_hog():
        t = time.time()
        try:
            status, n = get(hog)
        except urllib.error.HTTPError as e:
            status, n = e.code, 0
        took.append((status, n, time.time() - t))

    hogs = [threading.Thread(target=run_hog) for _ in range(a.hogs)]
    for h in hogs:
        h.start()
    time.sleep(1.0)
    frame = f"{a.base}/v1/sessions/{a.small}/frames?from=0&to=1&deltas=0.5"
    ms = []
    for _ in range(a.queries):
        t = time.time()
        get(frame)
        ms.append((time.time() - t) * 1e3)
        time.sleep(0.1)
    busy = sum(1 for h in hogs if h.is_alive())
    for h in hogs:
        h.join()
    ms.sort()
    for status, n, s in took:
        print(f"hog: {status}, {n} bytes in {s:.1f} s")
    print(f"{busy} of {a.hogs} hogs still streaming when the queries ended")
    p95 = ms[int(len(ms) * 0.95) - 1]
    print(
        f"short frame beside the hogs: median {ms[len(ms) // 2]:.1f} ms, "
        f"p95 {p95:.1f} ms, max {ms[-1]:.1f} ms ({len(ms)} queries)"
    )


if __name__ == "__main__":
    main()
