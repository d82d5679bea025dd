"""Benchmark the compiled LTL monitor against rtamt's online monitor, side by side.

Measures, in one run:

1. ltlsafe: nanoseconds per env-step for ``G !collision`` and
   ``G (request -> F<=10 served) & G (min_dist >= 0.5)``. At N = 1 the single-environment
   step ``Monitor.step_one`` (plain Python on Python scalars: what ``LTLConstraint`` and
   ``ltlsafe check`` run) and, for reference, ``Monitor.step`` on ``(1,)`` arrays; at
   N = 64, 1024, 8192 the batched ``Monitor.step`` (labels pre-generated; best of 5).
2. rtamt (the paper's likely "STL library"): its discrete-time online monitor on the same
   specs rewritten to past time (rtamt's online mode rejects unbounded future operators):
   ``historically(collision < 0.5)`` and ``historically(((once[10:10](request >= 0.5))
   implies (once[0:10](served >= 0.5))) and (min_dist >= 0.5))``. rtamt is not vectorised:
   one monitor per environment, one ``update`` per env-step (best of 3). It pins an old
   antlr runtime, so it runs in its own virtualenv as a subprocess (``--rtamt-python``;
   ``--setup-rtamt`` creates ``/tmp/rtamt-venv`` with pip).
3. The ``LTLConstraint`` wrapper's own cost on ``FrozenLake-v1`` (spec ``G !hole``, modes
   none and penalty): the same random actions through ``gymnasium.make`` with and without
   the wrapper, interleaved, median over repeats; the difference per step is the wrapper's
   overhead (labelling function included). For reference the same wrapper with its layer
   forced onto the batched (numpy) N = 1 path.
4. Compile time (fresh, uncached) of a corpus of 36 formulas with at most 7 atoms.

Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_monitor.py [--setup-rtamt]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import numpy as np

from ltlsafe.logic import parse
from ltlsafe.logic.monitor import _compile_cached

SPECS = {
    "G !collision": "out = historically(collision < 0.5)",
    "G (request -> F<=10 served) & G (min_dist >= 0.5)": (
        "out = historically(((once[10:10](request >= 0.5)) implies "
        "(once[0:10](served >= 0.5))) and (min_dist >= 0.5))"
    ),
}
NS = (64, 1024, 8192)

CORPUS = [
    "G !collision",
    "F goal",
    "G (request -> F<=10 served)",
    "G (min_dist >= 0.5)",
    "G (request -> F<=10 served) & G (min_dist >= 0.5)",
    "a U b",
    "G (a -> X b)",
    "G F a",
    "F G a",
    "G (a -> (b U c))",
    "!exceed U done",
    "G (in_room4 -> X !in_room4)",
    "F[2:5] a & G[0:3] b",
    "(a U b) W (c M d)",
    "G (a -> F b) & G (c -> F d)",
    "G ((a & b) -> X[!] (c | d))",
    "F (a & X (b & X c))",
    "G (a -> X X X b)",
    "G (p -> (q U<=5 r))",
    "a R (b | c)",
    "G (r1 -> F<=3 s1) & G (r2 -> F<=3 s2) & G (r3 -> F<=3 s3)",
    "G (a | b | c | d | e | f | g)",
    "F (a & b & c & d & e & f & g)",
    "G (a -> X (b -> X (c -> X d)))",
    "(G F a) -> (G F b)",
    "G (x > 0.5 -> F<=4 y < 0.2)",
    "G (battery_0 - battery_1 < 0.3)",
    "F[0:20] goal",
    "G[0:20] safe",
    "G (a <-> X b)",
    "G (a xor b) & F c",
    "((a U b) U c) U d",
    "G (a -> F<=5 (b & F<=5 c))",
    "X[!] X[!] X[!] a",
    "G (a -> F b) & F G c & G (d -> X e) & G !f",
    "G (r -> F<=15 s)",
]

RTAMT_SCRIPT = textwrap.dedent(
    """
    import json, sys, time, random
    import rtamt
    specs = json.loads(sys.argv[1]); monitors = int(sys.argv[2]); steps = int(sys.argv[3])
    repeats = int(sys.argv[4])
    from importlib.metadata import version
    result = {"version": version("rtamt"), "antlr": version("antlr4-python3-runtime")}
    def monitor(text):
        s = rtamt.StlDiscreteTimeSpecification()
        for v in ("collision", "request", "served", "min_dist"):
            s.declare_var(v, "float")
        s.declare_var("out", "float")
        s.spec = text
        s.parse()
        return s
    for name, text in specs.items():
        rng = random.Random(0)
        data = [[[("collision", float(rng.random() < 0.05)), ("request", float(rng.random() < 0.1)),
                  ("served", float(rng.random() < 0.2)), ("min_dist", 2 * rng.random())]
                 for _ in range(monitors)] for _ in range(steps)]
        best = float("inf")
        for rep in range(repeats):
            mons = [monitor(text) for _ in range(monitors)]  # fresh monitors per repeat
            t0 = time.perf_counter()
            for t in range(steps):
                row = data[t]
                for k in range(monitors):
                    mons[k].update(t, row[k])
            best = min(best, time.perf_counter() - t0)
        result[name] = best / (steps * monitors) * 1e9
    print(json.dumps(result))
    """
)


def _labels(n: int, steps: int, seed: int = 0) -> list[dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [
        {
            "collision": rng.random(n) < 0.05,
            "request": rng.random(n) < 0.1,
            "served": rng.random(n) < 0.2,
            "min_dist": 2 * rng.random(n),
        }
        for _ in range(steps)
    ]


def bench_ltlsafe(spec: str, n: int, repeats: int = 5, steps: int | None = None) -> float:
    """Best-of-``repeats`` nanoseconds per env-step of the batched ``Monitor.step``."""
    m = _compile_cached(parse(spec), 5000, True, "instances")
    steps = steps or max(100, min(2000, 1_000_000 // n))
    labels = _labels(n, steps)
    best = float("inf")
    for _ in range(repeats):
        state = m.reset(n)
        t0 = time.perf_counter()
        for lab in labels:
            state, _, _ = m.step(state, lab)
        best = min(best, time.perf_counter() - t0)
    return best / (steps * n) * 1e9


def bench_one(spec: str, repeats: int = 5, steps: int = 20_000) -> float:
    """Best-of-``repeats`` nanoseconds per step of ``Monitor.step_one`` (Python scalars)."""
    m = _compile_cached(parse(spec), 5000, True, "instances")
    labels = [{k: v[0].item() for k, v in lab.items()} for lab in _labels(1, steps)]
    best = float("inf")
    for _ in range(repeats):
        state = m.reset_one()
        step = m.step_one
        t0 = time.perf_counter()
        for lab in labels:
            state, _, _ = step(state, lab)
        best = min(best, time.perf_counter() - t0)
    return best / steps * 1e9


def _lake_loop(env: Any, actions: list[int]) -> float:
    """Seconds per step of ``actions`` through ``env`` (resetting at episode ends)."""
    env.reset(seed=0)
    step, reset = env.step, env.reset
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = step(a)
        if term or trunc:
            reset()
    return (time.perf_counter() - t0) / len(actions)


def bench_wrapper(repeats: int = 31, steps: int = 4000) -> dict[str, dict[str, float]]:
    """``LTLConstraint`` overhead on FrozenLake-v1: µs per step over the bare environment.

    The bare and wrapped environments (both ``gymnasium.make``, same random actions) are
    timed alternately; each repeat's difference is one overhead sample (medians reported).
    """
    import gymnasium as gym

    from ltlsafe.safety.wrappers import LTLConstraint

    rng = np.random.default_rng(0)
    actions = [int(a) for a in rng.integers(0, 4, size=steps)]
    bare = gym.make("FrozenLake-v1")
    holes = [c == b"H" for c in bare.unwrapped.desc.reshape(-1).tolist()]  # type: ignore[attr-defined]

    def labelling(obs: Any, action: Any, info: Any) -> dict[str, bool]:
        return {"hole": holes[obs]}

    def wrapped(mode: str, batched: bool = False) -> Any:
        env = LTLConstraint(gym.make("FrozenLake-v1"), "G !hole", labelling=labelling, mode=mode)
        if batched:  # the layer's numpy path with N = 1, for reference
            env.layer.cost_monitor.scalar = False
        return env

    variants = {
        "none": wrapped("none"),
        "penalty": wrapped("penalty"),
        "penalty, batched N = 1 path": wrapped("penalty", batched=True),
    }
    samples: dict[str, list[float]] = {name: [] for name in variants}
    bare_times: list[float] = []
    _lake_loop(bare, actions[:2000])  # warm-up
    for _ in range(repeats):
        base = _lake_loop(bare, actions)
        bare_times.append(base)
        for name, env in variants.items():
            samples[name].append(_lake_loop(env, actions) - base)
    out = {"bare": {"us_per_step": statistics.median(bare_times) * 1e6}}
    for name, diffs in samples.items():
        out[name] = {
            "overhead_us": statistics.median(diffs) * 1e6,
            "min_us": min(diffs) * 1e6,
            "max_us": max(diffs) * 1e6,
        }
    return out


def bench_rtamt(python: str, monitors: int, steps: int) -> dict[str, float] | str:
    """ns per env-step of rtamt per spec, or a string saying why it could not run."""
    if not Path(python).exists():
        return f"no rtamt interpreter at {python} (run with --setup-rtamt)"
    proc = subprocess.run(
        [python, "-c", RTAMT_SCRIPT, json.dumps(SPECS), str(monitors), str(steps), "3"],
        capture_output=True,
        text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    if proc.returncode != 0:
        return "rtamt failed: " + proc.stderr.strip().splitlines()[-1]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def setup_rtamt(venv: Path) -> None:
    """Create a virtualenv with rtamt (it pins antlr4-python3-runtime 4.7)."""
    if (venv / "bin" / "python").exists():
        return
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    subprocess.run([str(venv / "bin" / "pip"), "install", "-q", "rtamt"], check=True)


def bench_compile() -> list[tuple[str, float, tuple[int, ...]]]:
    """Fresh (uncached) compile time per corpus formula, best of 3, in ms."""
    rows = []
    _compile_cached.__wrapped__(parse("G a"), 5000, True, "instances")  # warm numpy paths
    for text in CORPUS:
        f = parse(text)
        best = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            m = _compile_cached.__wrapped__(f, 5000, True, "instances")
            best = min(best, time.perf_counter() - t0)
        rows.append((text, best * 1e3, m.n_states))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rtamt-python", default="/tmp/rtamt-venv/bin/python")
    ap.add_argument("--setup-rtamt", action="store_true", help="create /tmp/rtamt-venv")
    ap.add_argument("--rtamt-monitors", type=int, default=8)
    ap.add_argument("--rtamt-steps", type=int, default=1000)
    ap.add_argument("--skip-compile", action="store_true", help="skip the compile-time corpus")
    args = ap.parse_args()
    if args.setup_rtamt:
        setup_rtamt(Path(args.rtamt_python).parent.parent)

    print(f"# LTL monitor benchmark ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})")
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, cpus {os.cpu_count()}")
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    rt = bench_rtamt(args.rtamt_python, args.rtamt_monitors, args.rtamt_steps)
    print()
    print("## ns per env-step (ltlsafe vs rtamt online update)")
    print("| spec | N | ltlsafe path | ltlsafe ns | rtamt ns | rtamt / ltlsafe |")
    print("|---|---:|---|---:|---:|---:|")
    for spec in SPECS:
        rows = [
            ("1", "`step_one` (Python scalars)", bench_one(spec)),
            ("1", "`step` on (1,) arrays", bench_ltlsafe(spec, 1, steps=5000)),
        ]
        rows += [(str(n), "`step` (batched)", bench_ltlsafe(spec, n)) for n in NS]
        for n_text, path, ours in rows:
            if isinstance(rt, dict):
                theirs = rt[spec]
                ratio = f"{theirs / ours:,.0f}x"
                print(f"| `{spec}` | {n_text} | {path} | {ours:,.1f} | {theirs:,.0f} | {ratio} |")
            else:
                print(f"| `{spec}` | {n_text} | {path} | {ours:,.1f} | n/a | n/a |")
    if isinstance(rt, dict):
        print(
            f"\nrtamt {rt['version']} (antlr4 runtime {rt['antlr']}): {args.rtamt_monitors} monitors x "
            f"{args.rtamt_steps} updates each, best of 3 (not vectorised: cost per env-step is per update)"
        )
    else:
        print(f"\nrtamt not measured: {rt}")

    wrapper = bench_wrapper()
    print()
    print(
        "## LTLConstraint overhead on FrozenLake-v1 (`G !hole`), µs per step, median of 31 interleaved windows"
    )
    print(f"bare `gymnasium.make('FrozenLake-v1')` step: {wrapper['bare']['us_per_step']:.2f} µs")
    print("| wrapper | overhead µs/step (median) | min | max |")
    print("|---|---:|---:|---:|")
    for name, row in wrapper.items():
        if name != "bare":
            print(
                f"| {name} | {row['overhead_us']:.2f} | {row['min_us']:.2f} | {row['max_us']:.2f} |"
            )

    if args.skip_compile:
        return
    rows_c = bench_compile()
    times = [t for _, t, _ in rows_c]
    print()
    print(f"## compile time, {len(rows_c)} formulas (<= 7 atoms), fresh, best of 3")
    print("| formula | ms | states per automaton |")
    print("|---|---|---|")
    for text, ms, states in rows_c:
        print(f"| `{text}` | {ms:.2f} | {states} |")
    print(
        f"\nmedian {statistics.median(times):.2f} ms, max {max(times):.2f} ms, "
        f"{sum(t <= 50 for t in times)}/{len(times)} within 50 ms"
    )


if __name__ == "__main__":
    main()
