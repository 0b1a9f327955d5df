#!/usr/bin/env python3
"""Compares fmimic's deformable CPD with pycpd 2.0.0 on the cases written by the Rust example.

    cargo run --release -p fmimic-shared --example cpd_reference -- target/cpd_reference
    ~/.cache/fmimic/venv/bin/python infra/bench/reference_cpd.py target/cpd_reference \
        [--fixture shared/src/geometry/testdata/cpd_deformable_pycpd.txt]

For every case directory (x.txt, y.txt, ty_truth.txt, ty_rust.txt, params.json) it runs
pycpd.DeformableRegistration with the same parameters and prints the max / mean |ΔTY| between
the two results (absolute, and relative to the diagonal of the target's bounding box), both
mean errors against the ground truth, the iteration counts, and the wall-time ratio
pycpd / Rust (medians over the same number of repeats). With --fixture it also writes the
"small_defaults" case and pycpd's result as the fixture of the Rust agreement test.
"""

import argparse
import json
from importlib.metadata import version
import pathlib
import statistics
import sys
import time

import numpy as np
import pycpd


def run_pycpd(x, y, params):
    reg = pycpd.DeformableRegistration(
        X=x,
        Y=y,
        alpha=params["lambda"],
        beta=params["beta"],
        w=params["w"],
        tolerance=params["tolerance"],
        max_iterations=params["max_iterations"],
    )
    ty, _ = reg.register()
    return ty, reg.iteration, reg.sigma2


def write_fixture(path, x, y, ty, params, iterations, sigma2):
    def block(name, m):
        rows = "\n".join(" ".join(f"{v:.17e}" for v in row) for row in m)
        return f"{name} {m.shape[0]} {m.shape[1]}\n{rows}\n"

    header = (
        f"# pycpd {version('pycpd')} "
        "DeformableRegistration on the small_defaults case of examples/cpd_reference.rs;\n"
        "# written by infra/bench/reference_cpd.py --fixture. Rows are points.\n"
        f"beta {params['beta']!r}\nlambda {params['lambda']!r}\nw {params['w']!r}\n"
        f"tolerance {params['tolerance']!r}\nmax_iterations {params['max_iterations']}\n"
        f"iterations {iterations}\nsigma2 {sigma2:.17e}\n"
    )
    pathlib.Path(path).write_text(header + block("X", x) + block("Y", y) + block("TY", ty))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("cases", type=pathlib.Path)
    parser.add_argument("--fixture", type=pathlib.Path)
    args = parser.parse_args()

    case_dirs = sorted(p.parent for p in args.cases.glob("*/params.json"))
    if not case_dirs:
        sys.exit(f"no cases under {args.cases}; run the cpd_reference example first")
    print(
        f"{'case':<18} {'M':>5} {'it rs/py':>9} {'max|dTY|':>10} {'mean|dTY|':>10} {'max rel':>9} "
        f"{'err rs':>8} {'err py':>8} {'rust ms':>9} {'pycpd ms':>9} {'py/rs':>6}"
    )
    for d in case_dirs:
        params = json.loads((d / "params.json").read_text())
        x, y = np.loadtxt(d / "x.txt", ndmin=2), np.loadtxt(d / "y.txt", ndmin=2)
        truth, ty_rust = np.loadtxt(d / "ty_truth.txt", ndmin=2), np.loadtxt(d / "ty_rust.txt", ndmin=2)
        times = []
        for _ in range(params["repeats"]):
            start = time.perf_counter()
            ty_py, iterations, sigma2 = run_pycpd(x, y, params)
            times.append(time.perf_counter() - start)
        py_s = statistics.median(times)
        delta = np.linalg.norm(ty_rust - ty_py, axis=1)
        diag = np.linalg.norm(x.max(axis=0) - x.min(axis=0))
        err_rs = np.linalg.norm(ty_rust - truth, axis=1).mean()
        err_py = np.linalg.norm(ty_py - truth, axis=1).mean()
        print(
            f"{d.name:<18} {len(y):>5} {params['rust_iterations']:>4}/{iterations:<4} {delta.max():>10.2e} "
            f"{delta.mean():>10.2e} {delta.max() / diag:>9.1e} {err_rs:>8.4f} {err_py:>8.4f} "
            f"{params['rust_median_s'] * 1e3:>9.2f} {py_s * 1e3:>9.2f} {py_s / params['rust_median_s']:>6.1f}"
        )
        if args.fixture and d.name == "small_defaults":
            write_fixture(args.fixture, x, y, ty_py, params, iterations, sigma2)
            print(f"wrote fixture {args.fixture}")


if __name__ == "__main__":
    main()
