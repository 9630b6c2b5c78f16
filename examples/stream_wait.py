#!/usr/bin/env python3
"""How long a lone frame waits behind a stream of the same session (issue 36's figure).

    python3 examples/stream_wait.py http://127.0.0.1:8080 SESSION \
        [--frames 81] [--rounds 3] [--alone 11]

On a session large enough that its frames run on the bulk pool (over 250,000
vertex-solves: ~320 K vertices and up), first asks ALONE lone frames (poses 0 → 1,
δ inside (0, 1), each δ new) one after another: their median is a frame's own cost.
Then, ROUNDS times: streams FRAMES f32 frames of poses 1 → 2 alone, reading
`frame_solve_seconds` from /metrics before and after, which gives the mean time of
one batch on one thread (a batched frame is observed as its batch's time over its
frames); then the same stream again with lone frames asked one after another while it
runs. A probe's wait is its latency less a lone frame's median; the figure is its
largest against one batch. Standard library only.
"""
import argparse
import re
import statistics
import threading
import time
import urllib.request

BATCH = 8  # frames per batched run (Prepared::batch_frames at this size)


def get(url):
    with urllib.request.urlopen(url, timeout=600) as r:
        return r.read()


def solve_seconds(base):
    text = get(f"{base}/metrics").decode()
    total = re.search(r"^\S*frame_solve_seconds_sum\S* (\S+)", text, re.M)
    count = re.search(r"^\S*frame_solve_seconds_count\S* (\S+)", text, re.M)
    return float(total.group(1)), float(count.group(1))


class Deltas:
    """A new δ inside (0, 1) on every call, so no two probes ask the same frame."""

    def __init__(self):
        self.k = 0

    def next(self):
        self.k += 1
        return 0.05 + (self.k * 0.6180339887) % 0.9


def lone(base, sid, d):
    t = time.time()
    get(f"{base}/v1/sessions/{sid}/frames?from=0&to=1&deltas={d:.6f}&format=f32")
    return time.time() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("base")
    ap.add_argument("session")
    ap.add_argument("--frames", type=int, default=81)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--alone", type=int, default=11)
    a = ap.parse_args()
    deltas = Deltas()
    stream = (
        f"{a.base}/v1/sessions/{a.session}/frames?from=1&to=2"
        f"&count={a.frames}&format=f32"
    )
    alone = sorted(lone(a.base, a.session, deltas.next()) for _ in range(a.alone))
    own = statistics.median(alone)
    print(f"lone frame alone: min {alone[0] * 1e3:.0f} ms, median {own * 1e3:.0f} ms")
    runs = (a.frames - 1 + BATCH - 1) // BATCH
    worst_ratio = 0.0
    for r in range(a.rounds):
        s0, n0 = solve_seconds(a.base)
        t = time.time()
        get(stream)
        took = time.time() - t
        s1, n1 = solve_seconds(a.base)
        # The stream's first frame is solved alone; the rest in runs of BATCH.
        batch = (s1 - s0 - own) / runs
        done = threading.Event()
        streamed = []

        def run():
            t = time.time()
            get(stream)
            streamed.append(time.time() - t)
            done.set()

        th = threading.Thread(target=run)
        th.start()
        time.sleep(0.05)
        waits = []
        while not done.is_set():
            waits.append(lone(a.base, a.session, deltas.next()) - own)
        th.join()
        # The last probe may have ended after the stream: it waited for less.
        waits.sort()
        worst = waits[-1]
        worst_ratio = max(worst_ratio, worst / batch)
        print(
            f"round {r + 1}: stream {took:.2f} s alone ({(n1 - n0):.0f} frames), "
            f"{streamed[0]:.2f} s with probes; one batch {batch * 1e3:.0f} ms; "
            f"{len(waits)} probes waited median {statistics.median(waits) * 1e3:.0f} ms, "
            f"max {worst * 1e3:.0f} ms ({worst / batch:.2f} batches)"
        )
    print(f"largest wait: {worst_ratio:.2f} batches")


if __name__ == "__main__":
    main()
