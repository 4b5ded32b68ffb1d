"""``make bench``: run every benchmark module present and write bench/results/<name>.json.

Usage: ``python -m bench.run [--quick] [names...]``. Ratios inside one JSON are measured side
by side in the same run; absolute numbers on this shared 2-core machine are noisy.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import time
from datetime import UTC, datetime
from pathlib import Path

BENCHES = (
    "sim_bench",
    "train_bench",
    "train_scale_bench",
    "bundle_bench",
    "flight_bench",
    "flight_flood",
    "sitl_bench",
    "bound_bench",
    "sitl_realtime_bench",
    "bundle_tamper_bench",
    "link_fuzz_bench",
    "train_sigkill_bench",
)
RESULTS = Path(__file__).parent / "results"


def cpu_model() -> str:
    """The processor's model name (``/proc/cpuinfo``; ``platform.processor()`` elsewhere): absolute rates
    differ by up to 2x between machines, so each result says which one it came from."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="small sizes (CI smoke)")
    parser.add_argument("names", nargs="*", default=list(BENCHES))
    args = parser.parse_args(argv)
    RESULTS.mkdir(parents=True, exist_ok=True)
    for name in args.names:
        try:
            module = importlib.import_module(f"bench.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"bench.{name}":
                print(f"skip {name}: not present")
                continue
            raise
        print(f"== {name} ...", flush=True)
        t0, load_start = time.perf_counter(), os.getloadavg()
        result = module.run(quick=args.quick)
        result["_meta"] = {
            "quick": args.quick,
            "wall_s": round(time.perf_counter() - t0, 1),
            "load_average_1_5_15_start": [round(x, 2) for x in load_start],
            "load_average_1_5_15_end": [round(x, 2) for x in os.getloadavg()],
            "machine": platform.platform(),
            "cpu": cpu_model(),
            "python": platform.python_version(),
            "date": datetime.now(UTC).isoformat(timespec="seconds"),
        }
        out = RESULTS / f"{name.removesuffix('_bench')}.json"
        tmp = out.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(result, indent=2) + "\n")
        tmp.replace(out)
        print(json.dumps(result, indent=2)[:3000])


if __name__ == "__main__":
    main()
