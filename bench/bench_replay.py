"""Benchmark: reading and summarizing a run log, as `contactplan replay` does (figures aside).

Run ``python bench/bench_replay.py LOG [--repeat 2] [--baseline REV]``. Reports the wall time
of `load_run` (scanning the MCAP file, decoding the messages into series) and of
`summarize_run` (the analyses: tracking, slides, rolls, balance, unplanned contacts), the best
of `--repeat` runs, each in a fresh process. ``--baseline REV`` runs the same with the code of
git revision REV (its tracked files, unpacked into a temporary folder), interleaved with the
current code's runs, and prints the speed-up; both must read the log to the same message
count and the same tracking errors. A campaign reads each failed trial's log this way, and a
user waits for it on every replay. Timings are reported, not asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from bench_plan import export_revision  # noqa: E402


def read_once(log: Path) -> dict[str, Any]:
    """Time one `load_run` and one `summarize_run` of `log` in this process."""
    import contactplan
    from contactplan.analysis.rundata import load_run
    from contactplan.analysis.summary import summarize_run

    started = time.perf_counter()
    run = load_run(log)
    loaded = time.perf_counter()
    summary = summarize_run(run)
    done = time.perf_counter()
    tracking = summary["tracking"]["desired_vs_truth"]["overall"]
    return {"load": loaded - started, "summarize": done - loaded,
            "messages": run.info.messages, "tracking_rms": tracking["rms_norm_m"],
            "code": str(Path(contactplan.__file__).resolve())}


def read_in_subprocess(code: Path, log: Path) -> dict[str, Any]:
    """`read_once` run by the code in `code` (first on PYTHONPATH), in a new process."""
    environment = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(code)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch) / "result.json"
        subprocess.run([sys.executable, str(Path(__file__).resolve()), "--read-once", str(log),
                        str(out)], env=environment, cwd=str(code), check=True)
        record = json.loads(out.read_text())
    if not Path(record["code"]).is_relative_to(code.resolve()):
        raise RuntimeError(f"ran {record['code']}, not the code in {code}")
    return record


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", type=Path, nargs="?", help="a run.mcap")
    parser.add_argument("--repeat", type=int, default=2, help="runs per code, best reported")
    parser.add_argument("--baseline", help="git revision to compare with")
    parser.add_argument("--read-once", nargs=2, metavar=("LOG", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.read_once:
        log, out = args.read_once
        Path(out).write_text(json.dumps(read_once(Path(log))))
        return 0
    if args.log is None:
        parser.error("give the run.mcap to read")
    log = args.log.resolve()
    print(f"log {log} ({log.stat().st_size / 1e6:.1f} MB); load average "
          f"{os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as folder:
        codes = {"current": ROOT}
        if args.baseline:
            codes["baseline"] = export_revision(args.baseline, Path(folder))
        runs: dict[str, list[dict[str, Any]]] = {name: [] for name in codes}
        for _ in range(args.repeat):
            for name, code in codes.items():  # interleaved: the machine's drift hits both
                runs[name].append(read_in_subprocess(code, log))
    best = {name: min(r, key=lambda x: x["load"] + x["summarize"]) for name, r in runs.items()}
    for name, record in best.items():
        print(f"  {name:<9} load_run {record['load']:6.2f} s   summarize_run "
              f"{record['summarize']:6.2f} s   ({record['messages']} messages)")
    if "baseline" in best:
        old, new = best["baseline"], best["current"]
        print(f"  speed-up vs {args.baseline}: load_run {old['load'] / new['load']:.2f}x, "
              f"both {(old['load'] + old['summarize']) / (new['load'] + new['summarize']):.2f}x")
        same = old["messages"] == new["messages"] and abs(
            old["tracking_rms"] - new["tracking_rms"]) < 1e-12
        print(f"  same messages and tracking errors as the baseline: {same}")
        if not same:
            return 1
    print(f"load average at end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
