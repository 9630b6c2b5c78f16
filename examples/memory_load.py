#!/usr/bin/env python3
"""Resident memory of `shapeshift serve` under a mixed load (release build, 127.0.0.1):
four clients asking single frames and 4-weight blends of a ready cat session, plus an
upload of the cat (--upload-poses of its poses, a new session each time) every 2 s; RSS sampled each second
from /proc. Prints the cache accounting, RSS under load and RSS idle afterwards.

    python3 examples/memory_load.py [--cache-mb 64] [--seconds 60] [--env K=V …]
"""
import argparse, json, os, random, subprocess, sys, tempfile, threading, time, urllib.request

ap = argparse.ArgumentParser()
ap.add_argument("--cache-mb", default="64")
ap.add_argument("--seconds", type=int, default=60)
ap.add_argument("--bin", default="target/release/shapeshift")
ap.add_argument("--data", default=os.environ.get("SHAPESHIFT_DATA", "../shared/data"))
ap.add_argument("--env", action="append", default=[])
ap.add_argument("--upload-poses", type=int, default=10)
a = ap.parse_args()

cat = os.path.join(a.data, "cat-poses")
files = [os.path.join(cat, "cat-reference.obj")] + [os.path.join(cat, f"cat-{i:02}.obj") for i in range(1, 10)]
blobs = [open(f, "rb").read() for f in files]
tmp = tempfile.mkdtemp()
env = dict(os.environ, **dict(e.split("=", 1) for e in a.env))
srv = subprocess.Popen([a.bin, "serve", "--addr", "127.0.0.1:0", "--no-demo", "--data-dir", tmp,
                        "--cache-mb", a.cache_mb, "--queue", "64"], stdout=subprocess.PIPE,
                       stderr=subprocess.DEVNULL, env=env)
base = srv.stdout.readline().decode().split()[-1]

def req(method, path, body=None, ctype=None):
    r = urllib.request.Request(base + path, data=body, method=method)
    if ctype:
        r.add_header("content-type", ctype)
    with urllib.request.urlopen(r, timeout=120) as f:
        return f.read()

def upload(idx):
    b = "bound"
    parts = b"".join(b"--" + b.encode() + f'\r\nContent-Disposition: form-data; name="pose"; filename="p{k}.obj"\r\n\r\n'.encode() + blobs[k] + b"\r\n" for k in idx)
    body = parts + b"--" + b.encode() + b"--\r\n"
    return json.loads(req("POST", "/v1/sessions", body, "multipart/form-data; boundary=" + b))["id"]

def wait(sid):
    while json.loads(req("GET", f"/v1/sessions/{sid}"))["status"] != "ready":
        time.sleep(0.1)

def rss():
    for l in open(f"/proc/{srv.pid}/status"):
        if l.startswith("VmRSS:"):
            return int(l.split()[1]) // 1024

main = upload(range(10))
wait(main)
stop = time.time() + a.seconds
ready_times, made = [], []
def client():
    while time.time() < stop:
        if random.random() < 0.5:
            i, j = random.sample(range(10), 2)
            req("GET", f"/v1/sessions/{main}/frames?from={i}&to={j}&deltas={random.random():.3f}")
        else:
            w = [random.random() for _ in range(10)]
            req("POST", f"/v1/sessions/{main}/blend", json.dumps({"weights": w}).encode(), "application/json")
def uploader():
    while time.time() < stop:
        t = time.time()
        sid = upload(random.sample(range(10), a.upload_poses))
        made.append((sid, t))
        time.sleep(max(0, 2 - (time.time() - t)))
threads = [threading.Thread(target=client) for _ in range(4)] + [threading.Thread(target=uploader)]
for t in threads:
    t.start()
samples = []
while time.time() < stop:
    samples.append(rss())
    time.sleep(1)
for t in threads:
    t.join()
for sid, t in made:
    wait(sid)
    ready_times.append(json.loads(req("GET", f"/v1/sessions/{sid}"))["timings_ms"].get("extract", 0))
time.sleep(5)
idle = rss()
metrics = req("GET", "/metrics").decode()
cache = [l for l in metrics.splitlines() if l.startswith("shapeshift_cache_bytes")]
srv.terminate()
srv.wait()
half = samples[len(samples) // 2:]
print(json.dumps({"cache_mb": int(a.cache_mb), "env": a.env, "uploads": len(made),
                  "rss_mb_second_half": [min(half), max(half)], "rss_mb_peak": max(samples),
                  "rss_mb_idle": idle, "cache": cache}))
