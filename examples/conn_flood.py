#!/usr/bin/env python3
"""A flood of silent connections against a running server (issue 33's figure).

    python3 examples/conn_flood.py http://127.0.0.1:8080 PID [--per-process 10200] \
        [--processes 2] [--hold 15]

PROCESSES child processes each open PER_PROCESS TCP connections that send nothing
and hold them HOLD seconds. Meanwhile /healthz is timed every second; the server's
RSS (PID's VmRSS) is printed before, at the flood's peak and 10 s after it closed.
Standard library only.
"""
import argparse
import multiprocessing
import socket
import time
import urllib.request


def rss_mb(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return 0.0


def flood(host, port, n, hold, ready):
    socks = []
    for _ in range(n):
        try:
            socks.append(socket.create_connection((host, port), timeout=5))
        except OSError:
            pass
    ready.put(len(socks))
    time.sleep(hold)
    for s in socks:
        s.close()


def healthz(base):
    t = time.time()
    try:
        with urllib.request.urlopen(f"{base}/healthz", timeout=10) as r:
            r.read()
            return r.status, (time.time() - t) * 1e3
    except Exception as e:  # a refused or timed-out probe is a result too
        return str(e), (time.time() - t) * 1e3


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("base")
    ap.add_argument("pid", type=int)
    ap.add_argument("--per-process", type=int, default=10200)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--hold", type=float, default=15)
    a = ap.parse_args()
    host, port = a.base.split("//")[1].split(":")
    before = rss_mb(a.pid)
    ready = multiprocessing.Queue()
    procs = [
        multiprocessing.Process(target=flood, args=(host, int(port), a.per_process, a.hold, ready))
        for _ in range(a.processes)
    ]
    for p in procs:
        p.start()
    opened = sum(ready.get() for _ in procs)
    peak, probes = before, []
    t = time.time()
    while any(p.is_alive() for p in procs):
        peak = max(peak, rss_mb(a.pid))
        probes.append(healthz(a.base))
        time.sleep(1)
    for p in procs:
        p.join()
    time.sleep(10)
    after = rss_mb(a.pid)
    ok = [ms for s, ms in probes if s == 200]
    print(f"{opened} silent connections opened by {a.processes} processes, held {a.hold:.0f} s")
    print(f"/healthz during the flood: {len(ok)} of {len(probes)} answered 200, "
          f"max {max(ok) if ok else float('nan'):.1f} ms; others: {[s for s, _ in probes if s != 200][:3]}")
    print(f"RSS before {before:.0f} MB, peak during {peak:.0f} MB, 10 s after {after:.0f} MB")


if __name__ == "__main__":
    main()
