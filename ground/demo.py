"""``make demo``: the whole pipeline on small defaults (grows as the pipeline does)."""

from __future__ import annotations

import sys

from ground.cli import app


def main() -> None:
    app(["sim", "rollout", "cluster", "--policy", "random", "--policy", "greedy", "--episodes", "4"],
        standalone_mode=True)


if __name__ == "__main__":
    sys.exit(main())
