"""Seeded recordings of every environment, to hold a refactor to what the code did before it.

``python -m rvas_gym.experiments.recordings --out DIR`` drives every registered id in every observation and
action mode, as a single env and as a vector env of two (:data:`CASES`), with seeded random actions
and short episodes so that each run autoresets, and writes one ``.npz`` per case to ``DIR``:

- observations (the policy's), rewards, ``terminated`` and ``truncated``, per step;
- from ``info``: the reward's terms and the truth's and the estimate's main fields (position,
  velocity, slip ratio, vertical force, contact), NaN on a step whose ``info`` lacks them.

With them goes the paper's reproduction (``paper.npz``: the numbers of :mod:`rvas_gym.experiments.paper`'s
sections 4, 5.1 and 5.2, :func:`record_paper`).

``python -m rvas_gym.experiments.recordings --compare DIR`` runs the same cases on the code as it is now. For
each case and array it reports whether the new run is bit-identical to the recording or, if not,
the largest difference. It exits non-zero when any array differs by more than ``--rtol`` /
``--atol`` (default 0: bit-identical). Record before moving code, then compare after every step of
the move: arithmetic left unchanged must stay bit-identical, and a vectorised rounding change must
stay within a tolerance stated with its reason. The recordings are generated data: keep them
outside the repository (``out/`` is ignored).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

OBS_MODES = ("estimated", "ground_truth", "raw_sensors")
ACTION_MODES = ("torque", "residual")
KINDS = ("single", "vector")
STEPS = 60
"""Control steps per case (each vehicle's episodes last :data:`EPISODE_STEPS`, so it autoresets)."""
EPISODE_STEPS = 25
SEED = 0


def _ids() -> list[str]:
    import gymnasium as gym

    import rvas_gym  # noqa: F401 - registers the ids

    return sorted(k for k, spec in gym.registry.items() if spec.entry_point == "rvas_gym.envs.rvas_env:RVASEnv")


def cases() -> list[tuple[str, str, str, str]]:
    """Every ``(env id, obs_mode, action_mode, kind)`` recorded."""
    return [(i, o, a, k) for i in _ids() for o in OBS_MODES for a in ACTION_MODES for k in KINDS]


def _info_rows(info: dict, n: int) -> dict[str, np.ndarray]:
    """The recorded fields of one step's ``info`` as arrays with a leading vehicle axis of ``n``."""
    out: dict[str, np.ndarray] = {}
    for src in ("truth", "estimate"):
        d = info.get(src)
        if d is None:
            continue
        for name in ("position", "velocity", "slip_ratio", "vertical_force", "contact"):
            if name in d:
                out[f"{src}.{name}"] = np.asarray(d[name], float).reshape(n, -1)
    for name, value in info.items():
        if name.startswith("reward_"):
            out[f"info.{name}"] = np.asarray(value, float).reshape(n)
    return out


def record_case(env_id: str, obs_mode: str, action_mode: str, kind: str, steps: int = STEPS,
                episode_steps: int = EPISODE_STEPS, seed: int = SEED) -> dict[str, np.ndarray]:
    """One case's arrays, ``(steps, vehicles, ...)``: a single env is one vehicle and resets itself
    when its episode ends; the vector env of two autoresets in the same step (its ``autoreset_mode``)."""
    import gymnasium as gym

    import rvas_gym  # noqa: F401

    kw = {"obs_mode": obs_mode, "action_mode": action_mode}
    rng = np.random.default_rng(seed)
    rows: list[dict[str, np.ndarray]] = []

    if kind == "single":
        env = gym.make(env_id, max_episode_steps=episode_steps, **kw)
        n = 1
    else:
        env = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point",
                           max_episode_steps=episode_steps, **kw)
        n = 2
    try:
        env.reset(seed=seed)
        for _ in range(steps):
            action = rng.uniform(-1.0, 1.0, (n, 6)).astype(np.float32)
            obs, reward, term, trunc, info = env.step(action[0] if kind == "single" else action)
            policy = obs["policy"] if isinstance(obs, dict) else obs
            row = {"obs": np.asarray(policy, float).reshape(n, -1), "reward": np.asarray(reward, float).reshape(n),
                   "terminated": np.asarray(term, float).reshape(n), "truncated": np.asarray(trunc, float).reshape(n)}
            row.update(_info_rows(info, n))
            rows.append(row)
            if kind == "single" and (term or trunc):
                obs, _ = env.reset()
    finally:
        env.close()
    # a step whose info lacks a field (a vector env's autoreset step) records NaN there
    shapes = {}
    for row in rows:
        for k, v in row.items():
            shapes.setdefault(k, v.shape)
    return {k: np.stack([row.get(k, np.full(shape, np.nan)) for row in rows]) for k, shape in shapes.items()}


PAPER_CASE = ("paper",)
"""The paper's reproduction (:mod:`rvas_gym.experiments.paper`, sections 4, 5.1 and 5.2): its results' numbers."""


def _flatten(value, prefix: str, out: dict) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(v, f"{prefix}.{k}" if prefix else str(k), out)
        return
    try:
        arr = np.asarray(value, float)
    except (TypeError, ValueError):
        return  # text and other non-numbers are not recorded
    out[prefix] = arr


def record_paper(runs: int = 20) -> dict[str, np.ndarray]:
    """The numbers of the paper's reproduction, as ``rvas-paper`` computes them (its figures go
    to a temporary folder), keyed ``s4.<name>``, ``s51.<name>``, ``s52.<name>``."""
    import tempfile

    import matplotlib

    from rvas_gym.experiments import paper

    matplotlib.use("Agg")
    out: dict[str, np.ndarray] = {}
    with tempfile.TemporaryDirectory() as d:
        for key, res in (("s4", paper.section4(Path(d))[1]), ("s51", paper.section51(Path(d))[1]),
                         ("s52", paper.section52(Path(d), runs)[1])):
            _flatten(res, key, out)
    return out


def case_name(case) -> str:
    return "__".join(case)


def _record(case) -> dict[str, np.ndarray]:
    return record_paper() if case == PAPER_CASE else record_case(*case)


def compare_arrays(old: dict, new: dict, rtol: float = 0.0, atol: float = 0.0) -> list[tuple[str, str, float]]:
    """``(array, verdict, largest difference)`` per array of two recordings of a case: ``"identical"``,
    ``"within"`` the tolerance, ``"differs"``, ``"missing"`` or ``"new"``."""
    out = []
    for name in sorted(set(old) | set(new)):
        if name not in new:
            out.append((name, "missing", float("nan")))
        elif name not in old:
            out.append((name, "new", float("nan")))
        else:
            a, b = np.asarray(old[name], float), np.asarray(new[name], float)
            if a.shape != b.shape:
                out.append((name, "differs", float("inf")))
            elif np.array_equal(a, b, equal_nan=True):
                out.append((name, "identical", 0.0))
            else:
                diff = float(np.nanmax(np.abs(a - b)))
                ok = np.allclose(b, a, rtol=rtol, atol=atol, equal_nan=True)
                out.append((name, "within" if ok else "differs", diff))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Record every env id x obs mode x action mode x (single, vector), "
                                             "or compare the code as it is with such a recording.")
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--out", type=Path, help="folder to write the recordings to")
    g.add_argument("--compare", type=Path, help="folder of recordings to compare against")
    ap.add_argument("--rtol", type=float, default=0.0, help="relative tolerance of --compare (default 0)")
    ap.add_argument("--atol", type=float, default=0.0, help="absolute tolerance of --compare (default 0)")
    ap.add_argument("--only", default="", help="record or compare only the cases whose name contains this")
    args = ap.parse_args(argv)
    todo = [c for c in cases() + [PAPER_CASE] if args.only in case_name(c)]
    if not todo:
        ap.error(f"no case matches --only {args.only!r}")
    try:
        from tqdm import tqdm
        it = tqdm(todo, unit="case", disable=not sys.stderr.isatty())
    except ImportError:
        it = todo
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        for case in it:
            np.savez_compressed(args.out / f"{case_name(case)}.npz", **_record(case))
        print(f"wrote {len(todo)} recordings to {args.out}")
        return 0
    if not args.compare.is_dir():
        ap.error(f"--compare: {args.compare} is not a folder of recordings")
    bad = 0
    for case in it:
        path = args.compare / f"{case_name(case)}.npz"
        if not path.is_file():
            print(f"{case_name(case)}: no recording")
            bad += 1
            continue
        with np.load(path) as f:
            old = {k: f[k] for k in f.files}
        rows = compare_arrays(old, _record(case), args.rtol, args.atol)
        worst = [r for r in rows if r[1] != "identical"]
        bad += any(r[1] in ("differs", "missing") for r in rows)
        print(f"{case_name(case)}: " + ("identical" if not worst else
                                        ", ".join(f"{n} {v} ({d:.3g})" for n, v, d in worst)))
    print(f"{len(todo) - bad} of {len(todo)} cases pass")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
