"""The recordings that hold a refactor (rvas_gym.experiments.recordings): repeatable, and they catch a change."""

import numpy as np

from rvas_gym.experiments import recordings


def test_every_id_mode_and_kind_is_a_case():
    cs = recordings.cases()
    assert len(cs) == len(recordings._ids()) * 3 * 2 * 2 and ("RVAS-Climb-v0", "raw_sensors", "residual", "vector") in cs


def test_a_recording_repeats_to_the_bit_and_catches_a_change(tmp_path):
    """Two runs of a vector case (which autoresets within it) are bit-identical in every array; a
    perturbed copy is reported as differing, by how much, and passes only within a tolerance above it."""
    a = recordings.record_case("RVAS-v0", "estimated", "residual", "vector", steps=30, episode_steps=12)
    b = recordings.record_case("RVAS-v0", "estimated", "residual", "vector", steps=30, episode_steps=12)
    assert a["terminated"].sum() + a["truncated"].sum() >= 2, "no autoreset within the case"
    assert all(v == "identical" for _, v, _ in recordings.compare_arrays(a, b))
    c = dict(b, reward=b["reward"] + 1e-7)
    row = {n: (v, d) for n, v, d in recordings.compare_arrays(a, c)}["reward"]
    assert row[0] == "differs" and abs(row[1] - 1e-7) < 1e-9
    assert {n: v for n, v, _ in recordings.compare_arrays(a, c, atol=1e-6)}["reward"] == "within"
    assert {n: v for n, v, _ in recordings.compare_arrays(a, {k: v for k, v in b.items() if k != "obs"})}["obs"] == "missing"


def test_the_command_records_and_compares(tmp_path, capsys):
    assert recordings.main(["--out", str(tmp_path), "--only", "RVAS-v0__ground_truth__torque__single"]) == 0
    assert recordings.main(["--compare", str(tmp_path), "--only", "RVAS-v0__ground_truth__torque__single"]) == 0
    assert "1 of 1 cases pass" in capsys.readouterr().out
    f = tmp_path / "RVAS-v0__ground_truth__torque__single.npz"
    with np.load(f) as d:
        arrays = {k: d[k] for k in d.files}
    arrays["obs"] = arrays["obs"] * (1 + 1e-12)
    np.savez_compressed(f, **arrays)
    assert recordings.main(["--compare", str(tmp_path), "--only", "RVAS-v0__ground_truth__torque__single"]) == 1


def test_the_papers_numbers_are_recorded_and_repeat():
    """The paper's reproduction (two runs a surface here, to be quick) gives the same numbers twice:
    its rise times and overshoots per filter size, and section 5.2's slips, among them."""
    a, b = recordings.record_paper(runs=2), recordings.record_paper(runs=2)
    assert {"s4.rise.3", "s4.overshoot.10"} <= set(a) and any(k.startswith("s52.") for k in a)
    assert all(v == "identical" for _, v, _ in recordings.compare_arrays(a, b))
