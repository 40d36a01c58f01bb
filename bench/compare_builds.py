#!/usr/bin/env python3
"""Two builds of one Google Benchmark program, A / B, on the same machine in the same run.

    bench/compare_builds.py A_BINARY B_BINARY [--filter REGEX] [--isa baseline,avx2,avx512] [--rounds 3]

For every instruction-set path (RIGSOLVE_SKINNING_ISA) the two binaries run alternately, `--rounds`
times each (A B A B ...), so that drift in the machine's load falls on both; each run takes the
median of 3 repetitions. Prints, per benchmark and path, the median real time of A and of B over the
rounds and the ratio B / A (above 1: B is slower). Used for the kernel units' -O2 / -O3 choice
(docs/benchmarks.md, "Kernel build flags").
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile


def run(binary, isa, flt):
    env = dict(os.environ, RIGSOLVE_SKINNING_ISA=isa)
    with tempfile.NamedTemporaryFile(suffix=".json") as f:
        p = subprocess.run([binary, f"--benchmark_filter={flt}", "--benchmark_repetitions=3", "--benchmark_min_time=0.1",
                            "--benchmark_report_aggregates_only=true", f"--benchmark_out={f.name}",
                            "--benchmark_out_format=json"], capture_output=True, text=True, env=env)
        if p.returncode != 0:  # a path this CPU cannot run
            return None, p.stderr.strip().splitlines()[-1:] or [f"exit {p.returncode}"]
        report = json.load(open(f.name))
    times = {}
    for b in report["benchmarks"]:
        if b.get("aggregate_name") == "median":
            times[b["run_name"]] = b["real_time"] * {"ns": 1e-3, "us": 1.0, "ms": 1e3, "s": 1e6}[b["time_unit"]]
    return times, None


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--filter", default=r"^(lbs|dqs|cor|blend)(/rigid|/scaled-randrot)?/10k/pos\+nrm/threads:1/")
    ap.add_argument("--isa", default="baseline,avx2,avx512")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    print(f"A = {args.a}\nB = {args.b}\nfilter {args.filter}, {args.rounds} rounds, median of 3 repetitions each")
    print(f"{'path':9} {'benchmark':48} {'A (us)':>9} {'B (us)':>9} {'B / A':>7}")
    ratios = []
    for isa in args.isa.split(","):
        a_runs, b_runs = [], []
        for _ in range(args.rounds):
            a, why = run(args.a, isa, args.filter)
            b, why_b = run(args.b, isa, args.filter)
            if a is None or b is None:
                print(f"{isa:9} not run: {(why or why_b)[0]}")
                break
            a_runs.append(a)
            b_runs.append(b)
        if len(a_runs) < args.rounds:
            continue
        for name in a_runs[0]:
            a = statistics.median(r[name] for r in a_runs)
            b = statistics.median(r[name] for r in b_runs)
            ratios.append(b / a)
            print(f"{isa:9} {name.replace('/manual_time', ''):48} {a:9.1f} {b:9.1f} {b / a:7.3f}")
    print(f"geometric mean of B / A over {len(ratios)} rows: {statistics.geometric_mean(ratios):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
