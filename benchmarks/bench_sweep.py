"""Design sweeps: 400 designs of the fig14 design (21 drones, 30 s, nonlinear) flown by a sweep
against the same designs run one by one with ``run()`` in a loop, as a user would otherwise.

    python benchmarks/bench_sweep.py [--repeats 5]

Every method runs as a fresh Python process (interpreter, imports, engine and worker start all
included; the numba cache warm, as after a first run), so each row is what a user waits for:

- loop:            ``for d in designs: run(Scenario.from_dict(d))`` in one process
- sweep, threads:  ``formation-designer sweep`` on the embedded default (one in-process worker,
                   a thread per core)
- sweep, processes: the same on an embedded cluster of processes (one per core, one thread each)
- loopback cluster: ``--scheduler`` to a running ``dask scheduler`` with two ``dask worker``
                   processes on 127.0.0.1 (their start not counted: a cluster is already up)

Prints medians over the repeats, designs per second, the ratio to the loop and each process's
peak memory (ru_maxrss of the process that ran the flights; for the clusters, of the client);
then the loop and the sweep inside a process that is already up (Dask's import and the engine's
start and close counted for the sweep).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable

SWEEP = {
    "base": json.loads((ROOT / "scenarios" / "fig14_viviani_v21.json").read_text()),
    "vary": [{"path": "formation.spacing", "min": 0.3, "max": 1.5, "count": 20},
             {"path": "controller.pole_scale", "min": 0.5, "max": 2.0, "count": 20, "scale": "log"}],
}  # fmt: skip

LOOP = """
import json, resource, sys, time
from quadcore import Scenario, run
from quadcore.sweep import Sweep, design_dict, designs
spec = json.load(open(sys.argv[1]))
sw = Sweep.from_dict(spec)
base = sw.base.to_dict()
for values in designs(sw):
    run(Scenario.from_dict(design_dict(base, sw.paths, values)))
print("maxrss_mb", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
"""

# the same inside a process that is already up (quadcore imported, its kernels loaded by one flight):
# the loop alone, and the sweep with Dask's import and the engine's start and close
INSIDE_LOOP = """
import json, sys, time
from quadcore import Scenario, run
from quadcore.sweep import Sweep, design_dict, designs
sw = Sweep.from_dict(json.load(open(sys.argv[1])))
base = sw.base.to_dict()
run(sw.base)
t = time.perf_counter()
for values in designs(sw):
    run(Scenario.from_dict(design_dict(base, sw.paths, values)))
print("inside_s", time.perf_counter() - t)
print("maxrss_mb 0")
"""

INSIDE_SWEEP = """
import json, sys, time
from quadcore import run
from quadcore.sweep import Sweep
sw = Sweep.from_dict(json.load(open(sys.argv[1])))
run(sw.base)
t = time.perf_counter()
from quadcore.sweep import Engine, run_sweep  # (Dask is imported when the engine starts)
e = Engine()
table = run_sweep(sw, engine=e)
e.close()
print("inside_s", time.perf_counter() - t)
print("maxrss_mb 0")
"""

SWEEP_CLI = """
import resource, sys
from app.cli import main
code = main(["sweep", *sys.argv[1:], "--quiet"])
print("maxrss_mb", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
sys.exit(code)
"""

SWEEP_PROCESSES = """
import json, resource, sys
from distributed import LocalCluster
from quadcore.sweep import Engine, Sweep, run_sweep
if __name__ == "__main__":
    sw = Sweep.from_dict(json.load(open(sys.argv[1])))
    with LocalCluster(processes=True, n_workers=2, threads_per_worker=1, dashboard_address="127.0.0.1:0", host="127.0.0.1") as c:
        e = Engine(scheduler=c.scheduler_address)
        t = run_sweep(sw, engine=e)
        e.close()
    assert t.status == "done" and len(t.rows) == sw.n_designs
    print("maxrss_mb", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
"""


def timed(args: list[str]) -> tuple[float, float]:
    """(wall time, peak memory MB) of a whole process; for the INSIDE scripts, the time they print."""
    t = time.perf_counter()
    p = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    wall = time.perf_counter() - t
    if p.returncode != 0:
        raise SystemExit(f"{args[:3]} failed:\n{p.stdout}\n{p.stderr}")
    lines = p.stdout.splitlines()
    inside = [float(line.split()[1]) for line in lines if line.startswith("inside_s")]
    rss = next(float(line.split()[1]) for line in lines if line.startswith("maxrss_mb"))
    return (inside[0] if inside else wall), rss


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    spec = tmp / "sweep.json"
    spec.write_text(json.dumps(SWEEP))
    (tmp / "loop.py").write_text(LOOP)
    (tmp / "cli.py").write_text(SWEEP_CLI)
    (tmp / "procs.py").write_text(SWEEP_PROCESSES)
    (tmp / "inside_loop.py").write_text(INSIDE_LOOP)
    (tmp / "inside_sweep.py").write_text(INSIDE_SWEEP)
    n = 400
    subprocess.run([PY, str(tmp / "cli.py"), str(spec)], cwd=ROOT, capture_output=True, env={**os.environ, "PYTHONPATH": str(ROOT)})  # compile

    methods = {
        "loop of run() (baseline)": [PY, str(tmp / "loop.py"), str(spec)],
        "sweep, embedded threads (default)": [PY, str(tmp / "cli.py"), str(spec)],
        "sweep, embedded processes": [PY, str(tmp / "procs.py"), str(spec)],
        "inside a running process: loop of run()": [PY, str(tmp / "inside_loop.py"), str(spec)],
        "inside a running process: sweep (Dask import, engine start and close included)": [PY, str(tmp / "inside_sweep.py"), str(spec)],
    }
    results: dict[str, list[tuple[float, float]]] = {k: [] for k in methods}
    for _ in range(args.repeats):  # interleaved, so that the machine's noise hits every method alike
        for name, cmd in methods.items():
            results[name].append(timed(cmd))

    # then a loopback cluster that is already up (its idle processes would disturb the rows above)
    port = free_port()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs = [subprocess.Popen([PY, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]  # fmt: skip
    time.sleep(2.0)
    for _ in range(2):
        procs.append(subprocess.Popen([PY, "-m", "distributed.cli.dask_worker", f"tcp://127.0.0.1:{port}", "--nthreads", "1",
                                       "--no-dashboard", "--host", "127.0.0.1"], env=env, cwd=tmp,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))  # fmt: skip
    time.sleep(4.0)
    cluster = "sweep, loopback cluster (2 workers, already up)"
    cmd = [PY, str(tmp / "cli.py"), str(spec), "--scheduler", f"tcp://127.0.0.1:{port}"]
    results[cluster] = []
    try:
        timed(cmd)  # the workers load the kernels once
        for _ in range(args.repeats):
            results[cluster].append(timed(cmd))
    finally:
        for p in procs:
            p.terminate()
    base = statistics.median(w for w, _ in results["loop of run() (baseline)"])
    inside = statistics.median(w for w, _ in results.pop("inside a running process: loop of run()"))
    inside_sweep = statistics.median(w for w, _ in results.pop("inside a running process: sweep (Dask import, engine start and close included)"))
    print(f"{n} designs of fig14_viviani_v21 (21 drones, 30 s at 100 Hz, nonlinear), {os.cpu_count()} cores; "
          f"medians of {args.repeats}, whole processes:\n")
    print("| method | wall time | designs/s | vs the loop | peak memory |")
    print("|---|---|---|---|---|")
    for name, rs in results.items():
        w = statistics.median(x for x, _ in rs)
        m = statistics.median(x for _, x in rs)
        print(f"| {name} | {w:.2f} s | {n / w:.0f} | {base / w:.2f}x | {m:.0f} MB |")
    print("\nInside a process that is already up (quadcore imported, kernels loaded):\n")
    print("| method | time | designs/s | vs the loop |")
    print("|---|---|---|---|")
    print(f"| loop of run() | {inside:.2f} s | {n / inside:.0f} | 1.00x |")
    print(f"| sweep, embedded threads (Dask import, engine start and close included) | {inside_sweep:.2f} s | {n / inside_sweep:.0f} "
          f"| {inside / inside_sweep:.2f}x |")


if __name__ == "__main__":
    main()
