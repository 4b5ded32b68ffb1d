"""The four studies of the paper's Sec. IV as grids of runs, and their budgets.

A :class:`Study` is a list of :class:`Condition` (a scenario preset, shown in one figure
panel) times algorithms times seeds. Budgets (env steps, seeds, hyperparameter overrides,
scenario overrides) come from ``ground/configs/studies.toml`` (``smoke`` or ``full``) or a
user TOML file of the same layout; :func:`load_budget` merges them into a :class:`Budget`.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from sim.config import ConfigError

STUDIES_FILE = Path(__file__).resolve().parent.parent / "configs" / "studies.toml"
MULTI_ALGOS = ("cppo", "ippo", "mappo", "happo")
ALGO_LABELS = {"ppo": "PPO", "cppo": "Cent. PPO", "ippo": "IPPO", "mappo": "MAPPO", "happo": "HAPPO"}


@dataclass(frozen=True)
class Condition:
    """One experimental condition: a scenario preset and its label in figures and tables."""

    key: str  # short id used in file names
    scenario: str  # sim.scenarios preset name
    label: str  # figure/table label
    panel: str = ""  # figure panel the condition belongs to ("" = its own)


@dataclass(frozen=True)
class Study:
    name: str
    title: str
    conditions: tuple[Condition, ...]
    algos: tuple[str, ...]
    reference: str  # which default condition the others are compared with (single studies)
    evaluate_actions: bool = False  # evaluate trained policies and count actions (coordination)
    description: str = ""


_DEFAULT = Condition("default", "single", "default (B=400, D=500, Bdr=4.3, img=S)")

STUDIES: dict[str, Study] = {
    s.name: s
    for s in (
        Study(
            "single-resources",
            "Single satellite, PPO: default vs limited resources (supplement Fig. 3 left)",
            (
                _DEFAULT,
                Condition("battery", "single-limited-battery", "limited battery (B=50 Wh)", "battery"),
                Condition("storage", "single-limited-storage", "limited storage (D=5 GB)", "storage"),
                Condition("baud", "single-limited-baud", "limited baud (Bdr=0.5 Mbps)", "baud"),
                Condition("image", "single-large-image", "large image (img=L)", "image"),
            ),
            ("ppo",),
            reference="default",
        ),
        Study(
            "single-randomness",
            "Single satellite, PPO: each randomisation factor (supplement Fig. 3 right)",
            (
                _DEFAULT,
                Condition("disturbance", "single-random-disturbance", "random attitude disturbance", "disturbance"),
                Condition("wheels", "single-random-wheels", "random initial wheel speeds", "wheels"),
                Condition("battery", "single-random-battery", "random initial battery", "battery"),
                Condition("storage", "single-random-storage", "random initial storage", "storage"),
                Condition("wheels-storage", "single-random-wheels-storage", "random wheels + storage",
                          "wheels-storage"),
            ),
            ("ppo",),
            reference="default",
        ),
        Study(
            "multi",
            "Four satellites: Cent. PPO, IPPO, MAPPO, HAPPO (paper Fig. 2)",
            (
                Condition("cluster", "cluster", "cluster, default resources"),
                Condition("cluster-limited", "cluster-limited-all", "cluster, limited resources (B=50, D=5, "
                          "Bdr=0.5, img=L)"),
                Condition("cluster-random", "cluster-random", "cluster, randomised (att., RW, B, D)"),
                Condition("walker", "walker", "Walker-delta, default resources"),
            ),
            MULTI_ALGOS,
            reference="cluster",
        ),
        Study(
            "coordination",
            "Cluster with heterogeneous storage 5/10/250/500 GB: capture-action frequencies (paper Fig. 3)",
            (Condition("hetero-storage", "cluster-hetero-storage", "cluster, storage 5/10/250/500 GB"),),
            MULTI_ALGOS,
            reference="hetero-storage",
            evaluate_actions=True,
        ),
    )
}


@dataclass(frozen=True)
class Budget:
    """What one configuration spends on a study (see ``studies.toml`` for each key)."""

    config: str
    seeds: tuple[int, ...]
    total_env_steps: int
    train: dict = field(default_factory=dict)
    preset: str | None = None
    scenario: dict = field(default_factory=dict)
    baseline_episodes: int = 32
    eval_episodes: int = 16
    checkpoint_every: int = 5
    curve_bins: int = 20

    def train_overrides(self) -> dict:
        return {**self.train, "total_env_steps": self.total_env_steps, "checkpoint_every": self.checkpoint_every}


_BUDGET_KEYS = {"seeds", "total_env_steps", "train", "preset", "scenario", "baseline_episodes", "eval_episodes",
                "checkpoint_every", "curve_bins"}


def _read_toml(path: Path) -> dict:
    try:
        return tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ConfigError(f"study budget file not found: {path}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"study budget file {path} is not valid TOML: {exc}") from None


def _merge(*layers: dict) -> dict:
    """Later layers win; the ``train`` and ``scenario`` tables merge key by key."""
    out: dict = {}
    for layer in layers:
        for key, value in layer.items():
            if key in ("train", "scenario") and isinstance(value, dict):
                out[key] = {**out.get(key, {}), **value}
            else:
                out[key] = value
    return out


def get_study(name: str) -> Study:
    if name not in STUDIES:
        raise ConfigError(f"unknown study {name!r}; known: {', '.join(STUDIES)}")
    return STUDIES[name]


def load_budget(study: str, config: str | Path = "smoke") -> Budget:
    """The budget of ``study`` in configuration ``config`` (``smoke``, ``full`` or a TOML path)."""
    get_study(study)
    text = str(config)
    if text.endswith(".toml") or Path(text).is_file():
        data = _read_toml(Path(text))
        stray = sorted(set(data) - _BUDGET_KEYS - {"defaults"} - set(STUDIES))
        if stray:
            raise ConfigError(f"study budget file {text}: unknown keys {stray}; known: {sorted(_BUDGET_KEYS)}, "
                              f"[defaults] and one table per study ({', '.join(STUDIES)})")
        top = {k: v for k, v in data.items() if k in _BUDGET_KEYS}
        layered = _merge(top, data.get("defaults", {}), data.get(study, {}))
        name = Path(text).stem
    else:
        base = _read_toml(STUDIES_FILE)
        if text not in base:
            raise ConfigError(f"unknown study configuration {text!r}; use smoke, full or a .toml budget file")
        layered = _merge(base[text].get("defaults", {}), base[text].get(study, {}))
        name = text
    unknown = sorted(set(layered) - _BUDGET_KEYS)
    if unknown:
        raise ConfigError(f"study budget {text!r}: unknown keys {unknown}; known: {sorted(_BUDGET_KEYS)}")
    missing = sorted({"seeds", "total_env_steps"} - set(layered))
    if missing:
        raise ConfigError(f"study budget {text!r} for {study} lacks {missing}")
    seeds = tuple(int(s) for s in layered["seeds"])
    if not seeds or len(set(seeds)) != len(seeds):
        raise ConfigError(f"study budget {text!r}: seeds must be distinct and non-empty, got {list(seeds)}")
    return Budget(
        config=name,
        seeds=seeds,
        total_env_steps=int(layered["total_env_steps"]),
        train=dict(layered.get("train", {})),
        preset=layered.get("preset"),
        scenario=dict(layered.get("scenario", {})),
        baseline_episodes=int(layered.get("baseline_episodes", 32)),
        eval_episodes=int(layered.get("eval_episodes", 16)),
        checkpoint_every=int(layered.get("checkpoint_every", 5)),
        curve_bins=int(layered.get("curve_bins", 20)),
    )
