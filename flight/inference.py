"""Onnxruntime inference for the flight policies: sessions, model checks, the policy classes.

:func:`session_options` configures every session (1 intra-op and 1 inter-op thread,
sequential execution, every graph optimisation, no spin-waiting);
:func:`expected_signature`, :func:`check_signature` and :func:`check_model_metadata` are the
checks a loaded model passes; :class:`FlightPolicy` (one satellite's actor) and
:class:`JointFlightPolicy` (a centralised joint policy) run it. Policies are built and
verified by :func:`flight.policy.load_bundle`; neither class reads a file.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import onnxruntime as ort

from flight.errors import (
    CorruptModelError,
    ModelSignatureError,
    PolicyInputError,
    PolicyOutputError,
    PolicySelfTestError,
    SatelliteNotInBundleError,
    SpecMismatchError,
)
from interfaces.observation import ObservationSpec, global_state

SELFTEST_TOLERANCE = 1e-4
"""|logit| agreement asked of the self-test vectors: looser than the export's 1e-5 parity,
because the flight CPU (aarch64) may round differently from the ground's x86_64."""
INPUT_NAMES = ("obs", "action_mask")
OUTPUT_NAMES = ("logits", "action")
META_PREFIX = "eomarl."
"""Prefix of the ONNX metadata_props the exporter bakes in (covered by the file's sha256)."""


# ------------------------------------------------------------------------ sessions
def session_options() -> ort.SessionOptions:
    """1 intra-op and 1 inter-op thread, sequential, all graph optimisations, no spinning."""
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    opts.add_session_config_entry("session.inter_op.allow_spinning", "0")
    opts.log_severity_level = 3
    return opts


def create_session(data: bytes, path: Path) -> ort.InferenceSession:
    try:
        return ort.InferenceSession(data, sess_options=session_options(), providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises InvalidProtobuf, Fail, InvalidGraph, RuntimeException...
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise CorruptModelError(
            f"{path} is not a loadable ONNX model (truncated or corrupt): {type(exc).__name__}: {first[:200]}"
        ) from None


_ORT_TYPES = {"tensor(float)": "float32", "tensor(bool)": "bool", "tensor(int64)": "int64"}


def expected_signature(spec: ObservationSpec, n_satellites: int | None = None) -> dict:
    """{name: (dtype, shape)} of inputs and outputs; ``None`` marks the dynamic batch axis.

    Per-satellite actor when ``n_satellites`` is None, else the joint policy of that many.
    """
    a = spec.n_actions
    if n_satellites is None:
        return {
            "inputs": {"obs": ("float32", [None, spec.obs_dim]), "action_mask": ("bool", [None, a])},
            "outputs": {"logits": ("float32", [None, a]), "action": ("int64", [None])},
        }
    n = n_satellites
    return {
        "inputs": {"obs": ("float32", [None, n * spec.obs_dim]), "action_mask": ("bool", [None, n, a])},
        "outputs": {"logits": ("float32", [None, n, a]), "action": ("int64", [None, n])},
    }


def check_signature(session: ort.InferenceSession, expected: dict, path: Path) -> None:
    for kind, args in (("input", session.get_inputs()), ("output", session.get_outputs())):
        want = expected[kind + "s"]
        names = [x.name for x in args]
        if names != list(want):
            raise ModelSignatureError(f"{path}: {kind}s are {names}, expected {list(want)}")
        for arg in args:
            dtype, shape = want[arg.name]
            found_dtype = _ORT_TYPES.get(arg.type, arg.type)
            if found_dtype != dtype:
                raise ModelSignatureError(f"{path}: {kind} {arg.name!r} has dtype {found_dtype}, expected {dtype}")
            found = list(arg.shape)
            ok = len(found) == len(shape) and all(
                (isinstance(f, str) or f is None) if w is None else f == w for f, w in zip(found, shape, strict=True)
            )
            if not ok:
                show = ["batch" if w is None else w for w in shape]
                raise ModelSignatureError(
                    f"{path}: {kind} {arg.name!r} has shape {found}, expected {show} (batch axis dynamic)"
                )


def check_model_metadata(
    session: ort.InferenceSession, spec: ObservationSpec, satellites: Sequence[int], path: Path
) -> None:
    meta = session.get_modelmeta().custom_metadata_map
    found_hash = meta.get(META_PREFIX + "obs_spec_hash")
    if found_hash != spec.hash:
        raise SpecMismatchError(
            f"{path}: model was exported for observation spec hash {str(found_hash)[:12]}, "
            f"this flight build's {spec.name!r} has {spec.hash[:12]}"
        )
    found_sats = meta.get(META_PREFIX + "satellites")
    want = ",".join(str(s) for s in satellites)
    if found_sats != want:
        raise SatelliteNotInBundleError(
            f"{path}: model was exported for satellites {found_sats!r}, the manifest "
            f"assigns it to {want!r} (files swapped?)"
        )


# ------------------------------------------------------------------------ policies
class OnnxPolicy:
    """What the per-satellite and joint policies share: the session, spec, manifest, identity."""

    def __init__(
        self,
        session: ort.InferenceSession,
        spec: ObservationSpec,
        manifest: dict,
        path: Path,
        file: str,
        satellites: Sequence[int],
        bundle_id: str = "",
    ) -> None:
        self._session = session
        self.spec = spec
        self.manifest: Mapping[str, Any] = MappingProxyType(manifest)
        self.path = path
        self.file = file
        self.satellites = tuple(satellites)
        self.model_sha256: str = manifest["files"][file]["sha256"]
        self.bundle_id = bundle_id
        """sha256 of manifest.json (``sha256sum manifest.json``): names the bundle in event logs."""
        self.load_time_s = 0.0
        self.selftest_max_abs_diff = 0.0

    @property
    def algorithm(self) -> str:
        return self.manifest["algorithm"]

    def run_batch(self, obs: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Greedy actions and masked logits for a batch (ground-side parity checks, SITL)."""
        obs = np.ascontiguousarray(obs, dtype=np.float32)
        mask = np.ascontiguousarray(mask, dtype=bool)
        logits, action = self._session.run(list(OUTPUT_NAMES), {"obs": obs, "action_mask": mask})
        return action, logits

    def _selftest(self, entry: Mapping) -> None:
        test = entry["selftest"]
        if not test["obs"]:
            raise PolicySelfTestError(f"{self.path}: {entry['file']} has no self-test vectors in the manifest")
        try:
            obs = np.asarray(test["obs"], dtype=np.float32)
            mask = np.asarray(test["action_mask"], dtype=bool)
            want_logits = np.asarray(test["logits"], dtype=np.float32)
            want_action = np.asarray(test["action"], dtype=np.int64)
            action, logits = self.run_batch(obs, mask)
        except (ValueError, TypeError) as exc:
            raise PolicySelfTestError(f"{self.path}: self-test vectors unusable: {exc}") from None
        except Exception as exc:  # onnxruntime rejects the shapes
            raise PolicySelfTestError(
                f"{self.path}: self-test run failed: {type(exc).__name__}: {str(exc).splitlines()[0][:200]}"
            ) from None
        if logits.shape != want_logits.shape or action.shape != want_action.shape:
            raise PolicySelfTestError(
                f"{self.path}: self-test gave logits {logits.shape} / actions {action.shape}, "
                f"recorded {want_logits.shape} / {want_action.shape}"
            )
        if not np.isfinite(logits).all():
            raise PolicySelfTestError(f"{self.path}: self-test logits are not finite")
        diff = float(np.max(np.abs(logits - want_logits))) if logits.size else 0.0
        if not diff <= SELFTEST_TOLERANCE:
            raise PolicySelfTestError(
                f"{self.path}: self-test logits differ from the export's by {diff:.3g} "
                f"(tolerance {SELFTEST_TOLERANCE:g}): this onnxruntime computes a "
                "different function"
            )
        if not np.array_equal(action, want_action):
            raise PolicySelfTestError(
                f"{self.path}: self-test greedy actions {action.tolist()} differ from the "
                f"export's {want_action.tolist()}"
            )
        self.selftest_max_abs_diff = diff


class FlightPolicy(OnnxPolicy):
    """One satellite's verified actor. Build it with :func:`load_bundle`."""

    def __init__(
        self,
        session: ort.InferenceSession,
        spec: ObservationSpec,
        manifest: dict,
        path: Path,
        file: str,
        sat_id: int,
        bundle_id: str = "",
    ) -> None:
        super().__init__(session, spec, manifest, path, file, [sat_id], bundle_id)
        self.sat_id = sat_id
        self.obs_dim, self.n_actions = spec.obs_dim, spec.n_actions
        self._obs = np.zeros((1, self.obs_dim), dtype=np.float32)
        self._mask = np.ones((1, self.n_actions), dtype=bool)
        self._feed = {"obs": self._obs, "action_mask": self._mask}
        self._outputs = list(OUTPUT_NAMES)

    def decide(self, obs: np.ndarray, mask: np.ndarray) -> tuple[int, np.ndarray]:
        """Greedy valid action and masked logits (n_actions,) for one observation.

        ``obs``: (obs_dim,) real array (cast to float32); ``mask``: (n_actions,) bool, at least
        one True. Raises :class:`PolicyInputError` for a wrong shape/dtype, a non-finite
        observation or an all-False mask; :class:`PolicyOutputError` if the model misbehaves.
        """
        obs = np.asarray(obs)
        mask = np.asarray(mask)
        if obs.shape != (self.obs_dim,) or obs.dtype.kind != "f":
            raise PolicyInputError(
                f"observation must be a float array of shape ({self.obs_dim},), got {obs.dtype} {obs.shape}"
            )
        if mask.shape != (self.n_actions,) or mask.dtype != np.bool_:
            raise PolicyInputError(
                f"action mask must be a bool array of shape ({self.n_actions},), got {mask.dtype} {mask.shape}"
            )
        self._obs[0] = obs
        self._mask[0] = mask
        if not np.isfinite(self._obs).all():
            bad = [self.spec.fields[i] for i in np.flatnonzero(~np.isfinite(self._obs[0]))]
            raise PolicyInputError(f"observation has non-finite features {bad}")
        if not mask.any():
            raise PolicyInputError("action mask allows no action")
        logits, action = self._session.run(self._outputs, self._feed)
        chosen = int(action[0])
        if not (0 <= chosen < self.n_actions and mask[chosen]):
            raise PolicyOutputError(f"policy {self.file} chose action {chosen}, which the mask forbids")
        row = logits[0]
        if not np.isfinite(row).all():
            raise PolicyOutputError(f"policy {self.file} returned non-finite logits {row.tolist()}")
        return chosen, row

    def __repr__(self) -> str:
        return (
            f"FlightPolicy(sat_id={self.sat_id}, {self.manifest['algorithm']}, spec={self.spec.name}, "
            f"file={self.file}, sha256={self.model_sha256[:12]})"
        )


class JointFlightPolicy(OnnxPolicy):
    """A centralised (cppo) joint policy, for a hub that observes every satellite at once."""

    @property
    def n(self) -> int:
        """How many satellites the joint policy decides for."""
        return len(self.satellites)

    def decide(self, obs: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Greedy actions (N,) int64 and logits (N, A) from observations (N, obs_dim) and masks (N, A)."""
        obs = np.asarray(obs)
        mask = np.asarray(mask)
        want_obs, want_mask = (self.n, self.spec.obs_dim), (self.n, self.spec.n_actions)
        if obs.shape != want_obs or obs.dtype.kind != "f" or mask.shape != want_mask or mask.dtype != np.bool_:
            raise PolicyInputError(
                f"joint policy expects obs float {want_obs} and mask bool {want_mask}, "
                f"got {obs.dtype} {obs.shape} and {mask.dtype} {mask.shape}"
            )
        if not np.isfinite(obs).all():
            raise PolicyInputError("observation has non-finite features")
        if not mask.any(axis=-1).all():
            raise PolicyInputError(
                f"action mask allows no action for satellites {np.flatnonzero(~mask.any(axis=-1)).tolist()}"
            )
        action, logits = self.run_batch(global_state(obs[None]), mask[None])
        return action[0], logits[0]


def warm_up(policy: OnnxPolicy, calls: int = 8) -> None:
    """A few single-observation calls, so the first real decision does not pay for first-run allocations."""
    spec = policy.spec
    try:
        for _ in range(calls):
            if isinstance(policy, FlightPolicy):
                policy.decide(np.zeros(spec.obs_dim, dtype=np.float32), np.ones(spec.n_actions, dtype=bool))
            elif isinstance(policy, JointFlightPolicy):
                policy.decide(
                    np.zeros((policy.n, spec.obs_dim), dtype=np.float32),
                    np.ones((policy.n, spec.n_actions), dtype=bool),
                )
    except (PolicyInputError, PolicyOutputError) as exc:
        raise PolicySelfTestError(f"{policy.path}: warm-up failed: {exc}") from None
