"""Soak of the planning service: minutes of mixed valid and hostile requests at ~80% of its measured capacity.

The service runs as `uniclothdiff serve` runs it, in its own process (so its RSS is its own), on a free loopback
port. First its capacity: the valid mix (three plans to one estimate) sent back to back by two clients, so the
engine is never idle and decoding overlaps it as under load, in requests per second (one client alone overstates
it: on two cores its back-to-back plans ran at about twice the engine speed of the mixed load). Then `--minutes`
of open-loop load, each stream at a fixed rate with its own phase, as a robot's control loop replans at a fixed
period (the closed-loop trials' arrangement):

    /v1/plan       the check request (a fused cloud in, a held-out mesh as the goal)  } together `--load` (0.8)
    /v1/estimate   the same cloud                                                     } of the capacity, 3 : 1
    hostile        a rotation of malformed and invalid bodies (400, 413, 415, 422), 2 per second
    /healthz       1 per second

`--arrivals poisson` draws exponential gaps at the same mean rates instead (bursts: at 80% an M/G/1 queue
waits about twice the service time on average, and far longer at p99, whatever the server does).
Every 10 s the server's RSS (/proc/PID/status VmRSS) is sampled. The summary (JSON, then a markdown table)
gives p50 / p95 / p99 latency per endpoint (client wall time), status counts, the plans' queue and engine
time, and RSS at minute 2 and at the end. Exits 1 on any 5xx or dropped request.

    python benchmarks/serve_soak.py [--bundle models/bundle] [--minutes 10] [--load 0.8] [--threads 1]
                                    [--budget 2,8,5] [--arrivals fixed|poisson] [--out soak.json]
"""
from __future__ import annotations

import argparse
import heapq
import io
import json
import os
import socket
import subprocess
import sys
import threading
import time
import zipfile
from collections import Counter, defaultdict
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import numpy as np

from uniclothdiff.serve.stage import check_paths, read_state_file
from uniclothdiff.serve.wire import JSON, NPZ, encode_json, encode_npz

SAMPLE_S = 10.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for {pid}")


def states(bundle: Path, garment: str) -> tuple[dict, dict]:
    """The bundle's check request, or (a bundle without one) a cloud around the template and the template lifted."""
    paths = check_paths(bundle, garment)
    if paths["observation"].exists():
        return read_state_file(paths["observation"]), read_state_file(paths["goal"])
    v = np.load(bundle / garment / "template.npz", allow_pickle=False)["vertices"].astype(np.float64)
    rng = np.random.default_rng(0)
    cloud = v[rng.integers(0, len(v), 2048)] + rng.normal(0, 0.003, (2048, 3)) * [1, 1, 0.2] + [0, 0, 0.005]
    goal = v + [0.0, 0.0, 0.02]
    return {"points": cloud.astype(np.float32)}, {"mesh": goal}


def hostile(garment: str, cloud: np.ndarray, limits: dict) -> list[tuple[str, bytes, str]]:
    """(name, body, content type) of requests the service must refuse with a 4xx."""
    pts = cloud.tolist()
    ok = {"garment": garment, "observation": {"points": pts}, "goal": {"points": pts}}
    over = np.tile(cloud, (limits["max_points"] // len(cloud) + 1, 1))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:  # small, unpacks above the limit
        zf.writestr("points.npy", b"\0" * (limits["max_body_bytes"] + 1))
    bomb = buf.getvalue()
    return [("not json", b"{garment: cloth", JSON), ("text body", b"hello", "text/plain"),
            ("empty body", b"", JSON), ("unknown garment", encode_json({**ok, "garment": "sock"}), JSON),
            ("points (N, 2)", encode_json({**ok, "observation": {"points": cloud[:, :2]}}), JSON),
            ("NaN point", json.dumps({**ok, "observation": {"points": pts[:-1] + [[0, 0, float("nan")]]}}).encode(),
             JSON),
            ("no state", encode_json({**ok, "goal": {}}), JSON),
            ("budget over the cap", encode_json({**ok, "budget": {"samples": limits["max_samples"] + 1}}), JSON),
            ("too many points", encode_npz({"garment": garment, "points": over.astype(np.float32)}), NPZ),
            ("npz garbage", b"PK\x03\x04 not really", NPZ), ("unpacks above the body limit", bomb, NPZ)]


class Recorder:
    def __init__(self):
        self.lock = threading.Lock()
        self.rows: list[tuple] = []  # (stream, t_send, latency_s, status, queue_s, engine_s)

    def add(self, *row) -> None:
        with self.lock:
            self.rows.append(row)


def send(client_of, rec: Recorder, stream: str, path: str, body: bytes | None, ct: str | None, t0: float) -> None:
    client = client_of()
    start = time.perf_counter()
    try:
        if body is None:
            r = client.get(path)
        else:
            r = client.post(path, content=body, headers={"Content-Type": ct})
        status, timing = r.status_code, (r.json().get("timing") if r.status_code == 200 and body else None) or {}
    except httpx.HTTPError as err:
        status, timing = f"dropped ({type(err).__name__})", {}
    rec.add(stream, start - t0, time.perf_counter() - start, status, timing.get("queue_s"), timing.get("total_s"))


def capacity(url: str, jobs: list[tuple[str, bytes]], seconds: float, clients: int = 2) -> float:
    """Requests per second of jobs (path, body), cycled, served back to back by `clients` clients for `seconds`
    (after a warm-up of each path)."""
    k, lock, done = iter(range(10**9)), threading.Lock(), []

    def client(deadline: float) -> None:
        with httpx.Client(base_url=url, timeout=120) as c:
            while time.perf_counter() < deadline:
                with lock:
                    path, body = jobs[next(k) % len(jobs)]
                c.post(path, content=body, headers={"Content-Type": JSON}).raise_for_status()
                done.append(time.perf_counter())

    for path, body in {p: b for p, b in jobs}.items():
        httpx.post(f"{url}{path}", content=body, headers={"Content-Type": JSON}, timeout=120).raise_for_status()
    t = time.perf_counter()
    with ThreadPoolExecutor(clients) as pool:
        list(pool.map(client, [t + seconds] * clients))
    return len(done) / (max(done) - t)


def schedule(streams: dict, seconds: float, arrivals: str, rng: np.random.Generator):
    """(time, stream) of every send: fixed periods with staggered phases, or exponential gaps (poisson)."""
    heap = [(rng.uniform(0, 1 / rate), name) for name, rate in streams.items()]
    heapq.heapify(heap)
    while heap:
        t, name = heapq.heappop(heap)
        if t >= seconds:
            continue
        yield t, name
        gap = 1 / streams[name] if arrivals == "fixed" else rng.exponential(1 / streams[name])
        heapq.heappush(heap, (t + gap, name))


def percentiles(x) -> dict:
    x = np.asarray(x, dtype=np.float64)
    return {f"p{q}_s": round(float(np.percentile(x, q)), 4) for q in (50, 95, 99)} if len(x) else {}


def summarise(rec: Recorder, rss: list[tuple[float, float, float]], meta: dict) -> dict:
    by = defaultdict(list)
    for row in rec.rows:
        by[row[0]].append(row)
    out = {**meta, "endpoints": {}}
    for stream, rows in sorted(by.items()):
        e = {"requests": len(rows), "statuses": dict(Counter(str(r[3]) for r in rows)),
             **percentiles([r[2] for r in rows])}
        if stream in ("plan", "estimate"):
            e["queue"] = percentiles([r[4] for r in rows if r[4] is not None])
            e["engine"] = percentiles([r[5] for r in rows if r[5] is not None])
        out["endpoints"][stream] = e
    at2 = next((m for t, m, _ in rss if t >= 120), rss[0][1])
    out["rss_mb"] = {"start": round(rss[0][1], 1), "minute_2": round(at2, 1), "end": round(rss[-1][1], 1),
                     "max": round(max(m for _, m, _ in rss), 1), "growth_after_minute_2_pct":
                     round(100 * (rss[-1][1] - at2) / at2, 2),
                     "samples_s_mb_load1": [[round(t), round(m, 1), round(la, 2)] for t, m, la in rss]}
    out["load_average_1min"] = {"median": round(float(np.median([la for *_, la in rss])), 2),
                                "max": round(max(la for *_, la in rss), 2), "cores": os.cpu_count()}
    minutes = defaultdict(list)
    for row in by.get("plan", []):
        minutes[int(row[1] // 60)].append(row)
    out["plan_per_minute"] = [{"minute": m + 1, "requests": len(rows), "busy_429": sum(r[3] == 429 for r in rows),
                               "p50_s": percentiles([r[2] for r in rows]).get("p50_s"),
                               "queue_p50_s": percentiles([r[4] for r in rows if r[4] is not None]).get("p50_s"),
                               "engine_p50_s": percentiles([r[5] for r in rows if r[5] is not None]).get("p50_s")}
                              for m, rows in sorted(minutes.items())]
    wall = max(r[1] + r[2] for r in rec.rows) - min(r[1] for r in rec.rows)
    out["engine_busy_fraction"] = round(sum(r[5] for r in rec.rows if r[5] is not None) / wall, 3)
    plan = out["endpoints"].get("plan", {})
    out["plan_p99_over_p50"] = round(plan["p99_s"] / plan["p50_s"], 2) if plan.get("p50_s") else None
    out["server_errors"] = sum(n for e in out["endpoints"].values() for s, n in e["statuses"].items()
                               if s.startswith("5") or s.startswith("dropped"))
    return out


def markdown(s: dict) -> str:
    lines = ["| endpoint | requests | p50 s | p95 s | p99 s | statuses |", "|---|---:|---:|---:|---:|---|"]
    for name, e in s["endpoints"].items():
        st = ", ".join(f"{k}: {v}" for k, v in sorted(e["statuses"].items()))
        lines.append(f"| {name} | {e['requests']} | {e['p50_s']:.3f} | {e['p95_s']:.3f} | {e['p99_s']:.3f} | {st} |")
    r = s["rss_mb"]
    lines.append(f"\nRSS {r['start']} MB at start, {r['minute_2']} MB at minute 2, {r['end']} MB at the end "
                 f"({r['growth_after_minute_2_pct']:+.2f}%); /v1/plan p99 / p50 = {s['plan_p99_over_p50']}; engine "
                 f"busy {100 * s['engine_busy_fraction']:.0f}% of the time; "
                 f"5xx or dropped: {s['server_errors']}; machine load average {s['load_average_1min']['median']} "
                 f"(median of the samples) on {s['load_average_1min']['cores']} cores")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bundle", type=Path, default=Path("models/bundle"))
    ap.add_argument("--garment", default=None, help="default: the bundle's first garment")
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--load", type=float, default=0.8, help="share of the engine's capacity kept busy")
    ap.add_argument("--arrivals", choices=["fixed", "poisson"], default="fixed")
    ap.add_argument("--threads", type=int, default=None, help="the server's torch threads (default: torch's)")
    ap.add_argument("--budget", default=None, metavar="ITERATIONS,SAMPLES,HORIZON",
                    help="the plans' planner budget (default: the bundle's plan params; the tiny test bundle's 1 x 2, "
                         "horizon 2, is far below a real planner's: 2,8,5 is the default study's)")
    ap.add_argument("--capacity-s", type=float, default=30.0, help="how long the capacity is measured")
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON summary here")
    args = ap.parse_args()
    if not (args.bundle / "manifest.json").exists():
        raise SystemExit(f"{args.bundle} is not built: run `dvc repro deploy` first")
    port = free_port()
    cmd = [sys.executable, "-m", "uniclothdiff.cli", "serve", "--bundle", str(args.bundle), "--port", str(port),
           "--log-level", "warning", *(["--threads", str(args.threads)] if args.threads else [])]
    server = subprocess.Popen(cmd, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    url = f"http://127.0.0.1:{port}"
    try:
        for _ in range(1200):
            try:
                health = httpx.get(f"{url}/healthz", timeout=2).json()
                break
            except httpx.HTTPError:
                if server.poll() is not None:
                    raise SystemExit(f"the service exited with {server.returncode}")
                time.sleep(0.1)
        else:
            raise SystemExit("the service did not start within 120 s")
        garment = args.garment or next(iter(health["garments"]))
        obs, goal = states(args.bundle, garment)
        budget = dict(zip(("iterations", "samples", "horizon"), map(int, (args.budget or "").split(",")))) \
            if args.budget else {}
        plans = [encode_json({"garment": garment, "observation": obs, "goal": goal, "seed": k, "budget": budget})
                 for k in range(16)]
        estimates = [encode_json({"garment": garment, "points": obs.get("points", goal.get("points")), "seed": k})
                     for k in range(16)] if "points" in obs else []
        bad = hostile(garment, np.asarray(obs.get("points", goal.get("mesh")), dtype=np.float32), health["limits"])
        plan_share = 0.75 if estimates else 1.0  # three plans to one estimate
        mix = [("/v1/estimate", estimates[k % len(estimates)]) if k % 4 == 3 and estimates
               else ("/v1/plan", plans[k % len(plans)]) for k in range(16)]
        cap = capacity(url, mix, args.capacity_s)
        streams = {"plan": args.load * plan_share * cap, "hostile": 2.0, "healthz": 1.0}
        if estimates:
            streams["estimate"] = args.load * (1 - plan_share) * cap
        print(f"capacity: {cap:.2f} requests/s of the valid mix back to back; load "
              f"{', '.join(f'{k} {v:.2f}/s' for k, v in streams.items())} ({args.arrivals} arrivals) for "
              f"{args.minutes:g} min", file=sys.stderr, flush=True)

        rec, local = Recorder(), threading.local()

        def client_of():
            if not hasattr(local, "c"):
                # idle connections dropped before the server's 5 s keep-alive ends: no reuse racing its close
                local.c = httpx.Client(base_url=url, timeout=300, limits=httpx.Limits(keepalive_expiry=2.0))
            return local.c

        counters = Counter()
        rss, seconds, t0 = [], args.minutes * 60, time.perf_counter()
        next_sample = 0.0
        rng = np.random.default_rng(0)
        with ThreadPoolExecutor(max_workers=64) as pool:
            for t, name in schedule(streams, seconds, args.arrivals, rng):
                while True:
                    now = time.perf_counter() - t0
                    if now >= next_sample:
                        rss.append((now, rss_mb(server.pid), os.getloadavg()[0]))
                        next_sample += SAMPLE_S
                    if now >= t:
                        break
                    time.sleep(min(t - now, max(next_sample - now, 0.0)))
                k = counters[name]
                counters[name] += 1
                if name == "plan":
                    job = ("/v1/plan", plans[k % len(plans)], JSON)
                elif name == "estimate":
                    job = ("/v1/estimate", estimates[k % len(estimates)], JSON)
                elif name == "hostile":
                    _, body, ct = bad[k % len(bad)]
                    job = ("/v1/plan" if k % 2 else "/v1/estimate", body, ct)
                else:
                    job = ("/healthz", None, None)
                pool.submit(send, client_of, rec, name, *job, t0)
        rss.append((time.perf_counter() - t0, rss_mb(server.pid), os.getloadavg()[0]))
    finally:
        server.terminate()
        server.wait(timeout=60)
    meta = {"bundle_id": health["bundle_id"], "garment": garment, "minutes": args.minutes, "load": args.load,
            "arrivals": args.arrivals, "budget": budget or "the bundle's", "capacity_per_s": round(cap, 3),
            "rates_per_s": {k: round(v, 3) for k, v in streams.items()}, "threads": health["threads"]}
    s = summarise(rec, rss, meta)
    text = json.dumps(s, indent=1)
    print(text)
    print(markdown(s))
    if args.out:
        args.out.write_text(text + "\n")
    sys.exit(1 if s["server_errors"] else 0)


if __name__ == "__main__":
    main()
