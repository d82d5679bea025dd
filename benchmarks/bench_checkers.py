"""Model-checking speed: Storm from arrays vs PRISM-language text, builtin vs Storm.

(a) A DTMC built and checked with stormpy from its sparse arrays, against the same chain
    written as a PRISM-language file and parsed/built by stormpy. The text route is
    super-linear (seconds at 10^4 states, minutes at 10^5), so it is measured
    only at small sizes, a power law is fitted, and its 10^6-state time is *extrapolated*
    (printed as such). The arrays route is measured at every size up to 10^6.
(b) The built-in scipy checker against Storm on the same 10^5-state chain.
(d) PRISM's explicit engine (the prism backend: explicit files, ``-ex -gs -absolute
    -epsilon 1e-10 -maxiters``) beside Storm from arrays, on the same chains: wall time of
    the whole backend call (PRISM: file writing, the JVM start, PRISM's build and check)
    and PRISM's own reported construction and checking times. Needs a PRISM
    (``LTLSAFE_PRISM``); skipped without one.

Each chain: n states, 3 random successors per state plus a 5 % exit to an absorbing "done"
state; the property is the expected number of steps to "done" (plus P=? [F "done"] in (b)).

Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_checkers.py
(d) alone: LTLSAFE_PRISM=/path/to/prism-dist .venv/bin/python benchmarks/bench_checkers.py \
    --text-sizes "" --array-sizes "" --builtin-size 0 --io-size 0 --prism-sizes 1000,10000,100000
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time

import numpy as np
import scipy.sparse as sp

from ltlsafe.verify import DTMC, check
from ltlsafe.verify.check import resolve_all
from ltlsafe.verify.check.backends import storm as storm_backend
from ltlsafe.verify.model import prism_io

PROPERTY = 'R{"steps"}=? [F "done"]'


def random_chain(n: int, seed: int = 0) -> DTMC:
    rng = np.random.default_rng(seed)
    k = 3
    rows = np.concatenate([np.repeat(np.arange(n - 1), k), np.arange(n - 1)])
    cols = np.concatenate([rng.integers(0, n - 1, (n - 1) * k), np.full(n - 1, n - 1)])
    vals = np.concatenate([rng.random((n - 1) * k) * 0.95 / 1.5, np.full(n - 1, 0.05)])
    m = sp.csr_array((vals, (rows, cols)), shape=(n, n))
    m.sum_duplicates()
    sums = np.asarray(m.sum(axis=1)).reshape(-1)
    sums[n - 1] = 1.0
    m = sp.csr_array(sp.diags_array(1.0 / sums) @ m)
    m = m + sp.csr_array(([1.0], ([n - 1], [n - 1])), shape=(n, n))
    done = np.zeros(n, bool)
    done[n - 1] = True
    initial = np.zeros(n)
    initial[0] = 1.0
    return DTMC(m, initial, {"done": done}, {"steps": (~done).astype(float)})


def arrays_route(d: DTMC) -> tuple[float, float, float]:
    """(build s, check s, value) for stormpy from arrays."""
    props = resolve_all(d, [PROPERTY])
    t0 = time.perf_counter()
    model = storm_backend.build_model(d)
    t1 = time.perf_counter()
    value = storm_backend.check_model(model, d, props)[0]
    return t1 - t0, time.perf_counter() - t1, value


def text_route(d: DTMC) -> tuple[float, float, float, float]:
    """(write s, parse+build s, check s, value) through a generated .pm file."""
    import stormpy

    with tempfile.TemporaryDirectory() as tmp:
        pm = os.path.join(tmp, "chain.pm")
        t0 = time.perf_counter()
        prism_io.write_prism_language(d, pm)
        t1 = time.perf_counter()
        program = stormpy.parse_prism_program(pm)
        model = stormpy.build_model(program)
        t2 = time.perf_counter()
        formula = stormpy.parse_properties(PROPERTY, program)[0]
        result = stormpy.model_checking(model, formula, environment=storm_backend.environment())
        value = float(result.get_value(model.initial_states[0]))
        t3 = time.perf_counter()
    return t1 - t0, t2 - t1, t3 - t2, value


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--text-sizes", default="1000,3000,10000,20000")
    parser.add_argument("--array-sizes", default="1000,3000,10000,20000,100000,1000000")
    parser.add_argument("--builtin-size", type=int, default=100_000, help="0 skips (b)")
    parser.add_argument("--io-size", type=int, default=300_000, help="0 skips (c)")
    parser.add_argument("--prism-sizes", default="1000,10000,100000", help='"" skips (d)')
    args = parser.parse_args()
    text_sizes = [int(s) for s in args.text_sizes.split(",") if s]
    array_sizes = [int(s) for s in args.array_sizes.split(",") if s]

    arrays_route(random_chain(100))  # warm-up: the first stormpy call pays for loading it
    print("(a) stormpy: from arrays vs PRISM-language text (expected steps to done)")
    print(
        f"{'states':>9} {'arrays build':>12} {'check':>7} {'total':>7} | "
        f"{'text write':>10} {'parse+build':>11} {'check':>7} {'total':>8} | {'ratio':>6}"
    )
    array_total: dict[int, float] = {}
    text_total: dict[int, float] = {}
    if not (text_sizes or array_sizes):
        print("  (skipped)")
    for n in sorted(set(text_sizes) | set(array_sizes)):
        d = random_chain(n)
        b, c, v = arrays_route(d)
        array_total[n] = b + c
        line = f"{n:>9} {b:>12.3f} {c:>7.3f} {b + c:>7.3f} | "
        if n in text_sizes:
            w, pb, tc, tv = text_route(d)
            assert abs(tv - v) <= 1e-6 * abs(v), (tv, v)  # same chain, same answer
            text_total[n] = w + pb + tc
            line += f"{w:>10.3f} {pb:>11.3f} {tc:>7.3f} {text_total[n]:>8.3f} | "
            line += f"{text_total[n] / array_total[n]:>5.0f}x"
        else:
            line += f"{'-':>10} {'-':>11} {'-':>7} {'-':>8} |"
        print(line, flush=True)
    if len(text_total) >= 2:
        xs = np.log(np.array(sorted(text_total), dtype=float))
        ys = np.log(np.array([text_total[n] for n in sorted(text_total)]))
        slope, intercept = np.polyfit(xs[-3:], ys[-3:], 1)  # the largest sizes: the trend
        big = max(array_sizes)
        predicted = math.exp(intercept + slope * math.log(big))
        print(
            f"text route grows as n^{slope:.2f} (fit on its {min(3, len(xs))} largest sizes); "
            f"EXTRAPOLATED to {big} states: {predicted:.0f} s vs arrays measured "
            f"{array_total.get(big, float('nan')):.2f} s -> ratio ~{predicted / array_total.get(big, float('nan')):.0f}x"
        )

    if args.builtin_size:
        builtin_vs_storm(args.builtin_size)
    if args.io_size:
        explicit_io(args.io_size)
    prism_sizes = [int(x) for x in args.prism_sizes.split(",") if x]
    if prism_sizes:
        prism_vs_storm(prism_sizes)


def prism_vs_storm(sizes: list[int]) -> None:
    import re
    import subprocess

    from ltlsafe.verify.check.backends import prism as prism_backend

    print("\n(d) PRISM explicit engine vs Storm from arrays (expected steps, P[F<=20], P[G])")
    exe = prism_backend.prism_executable()
    if exe is None:
        print("  (skipped: no PRISM; set LTLSAFE_PRISM)")
        return
    props = [PROPERTY, 'P=? [F<=20 "done"]', 'P=? [G !"done"]']
    real_run = subprocess.run
    print(
        f"{'states':>9} {'storm total':>11} | {'prism total':>11} {'build':>7} {'check':>7} | "
        f"{'prism/storm':>11} | max rel diff"
    )
    captured: dict[str, str] = {}

    def spy(cmd, **kwargs):  # keep PRISM's own timing lines
        done = real_run(cmd, **kwargs)
        captured["out"] = done.stdout
        return done

    for n in sizes:
        d = random_chain(n, seed=3)
        t0 = time.perf_counter()
        storm_values = check(d, props, "storm")
        t1 = time.perf_counter()
        prism_backend.subprocess.run = spy  # type: ignore[assignment]
        try:
            prism_values = check(d, props, "prism")
        finally:
            prism_backend.subprocess.run = real_run  # type: ignore[assignment]
        t2 = time.perf_counter()
        out = captured.get("out", "")
        build = sum(map(float, re.findall(r"Time for model construction: ([\d.]+)", out)))
        checking = sum(map(float, re.findall(r"Time for model checking: ([\d.]+)", out)))
        rel = max(abs(a - b) / max(abs(a), 1e-300) for a, b in zip(storm_values, prism_values))
        assert rel <= 1e-6, (storm_values, prism_values)  # same chain, same answer
        print(
            f"{n:>9} {t1 - t0:>10.3f}s | {t2 - t1:>10.3f}s {build:>6.2f}s {checking:>6.2f}s | "
            f"{(t2 - t1) / (t1 - t0):>10.0f}x | {rel:.1e}",
            flush=True,
        )


def explicit_io(n: int) -> None:
    d = random_chain(n, seed=2)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        files = prism_io.write_prism_explicit(d, os.path.join(tmp, "m"))
        t1 = time.perf_counter()
        back = prism_io.read_prism_explicit(files.tra, files.lab, files.srew)
        t2 = time.perf_counter()
    assert back.equals(d)
    print(
        f"\n(c) PRISM explicit files, {n} states / {d.n_transitions} transitions: "
        f"write {t1 - t0:.2f} s, read + validate {t2 - t1:.2f} s (round trip exact)"
    )


def builtin_vs_storm(n: int) -> None:
    print(f"\n(b) builtin (scipy) vs stormpy on {n} states (build + check, three properties)")
    d = random_chain(n, seed=1)
    props = [PROPERTY, 'P=? [F<=20 "done"]', 'P=? [G !"done"]']
    t0 = time.perf_counter()
    storm_values = check(d, props, "storm")
    t1 = time.perf_counter()
    builtin_values = check(d, props, "builtin")
    t2 = time.perf_counter()
    for p, a, bv in zip(props, storm_values, builtin_values):
        rel = abs(a - bv) / max(abs(a), 1e-300)
        print(f"  {p:28s} storm {a:.12g}  builtin {bv:.12g}  rel diff {rel:.1e}")
    print(
        f"  storm {t1 - t0:.3f} s, builtin {t2 - t1:.3f} s, builtin/storm = {(t2 - t1) / (t1 - t0):.2f}"
    )


if __name__ == "__main__":
    main()
