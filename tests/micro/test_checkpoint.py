"""Checkpoints are verified before a resume: a checkpoint of another run, or a damaged one,
stops with one CheckpointError naming what differs, before any step; a good one resumes to
the uninterrupted Result."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

import adrswarm
from adrswarm.micro.state import CheckpointError, load_checkpoint, save_checkpoint

SEED = 5


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A scenario, its plain Result and a checkpoint written part-way (step 30 of 50)."""
    d = tmp_path_factory.mktemp("ckpt")
    sc = adrswarm.scenarios.pollination(n_robots=400, flowers_per_plant=300, t_end=0.1, output_every=0.02)
    plain = adrswarm.simulate(sc, model="micro", seed=SEED)
    path = d / "run.ckpt.npz"
    # checkpoints every 30 steps: the last one, at step 30, stays on disk
    adrswarm.simulate(sc, model="micro", seed=SEED, checkpoint=path, checkpoint_every=30)
    state, outputs, meta = load_checkpoint(path)
    assert state.step == 30
    return sc, plain, path, (state, outputs, meta)


def resume(sc, path, seed=SEED):
    return adrswarm.simulate(sc, model="micro", seed=seed, checkpoint=path, resume=True)


def edited(tmp_path, made, change):
    """A copy of the checkpoint with ``change(state, outputs, meta)`` applied."""
    _, _, _, (state, outputs, meta) = made
    state, outputs, meta = load_checkpoint(made[2])  # fresh copies
    change(state, outputs, meta)
    path = tmp_path / "edited.ckpt.npz"
    save_checkpoint(path, state, outputs, meta)
    return path


def test_a_good_checkpoint_resumes_to_the_plain_result(made, tmp_path):
    sc, plain, path, _ = made
    copy = tmp_path / "copy.ckpt.npz"
    copy.write_bytes(path.read_bytes())
    res = resume(sc, copy)
    np.testing.assert_array_equal(res["count"].values, plain["count"].values)
    assert res.attrs["complete"] == 1


def _set(field, value):
    def change(state, outputs, meta):
        setattr(state, field, value(getattr(state, field)))

    return change


def _meta(key, value):
    def change(state, outputs, meta):
        meta[key] = value

    return change


def _drop_output(state, outputs, meta):
    outputs["counts"] = outputs["counts"][:-1]


BROKEN = [
    ("step-past-end", _set("step", lambda s: 10**6), "step 1000000 is outside"),
    ("step-negative", _set("step", lambda s: -1), "step -1 is outside"),
    ("too-few-robots", _set("pos", lambda p: p[:10]), "holds 10 robots, this run has 400"),
    ("too-few-flowers", _set("spos", lambda p: p[:7]), "holds 7 stationary elements"),
    ("species-short", _set("spc", lambda s: s[:-1]), "array spc has shape"),
    ("pos-wrong-dim", _set("pos", lambda p: p[:, :1].copy()), "array pos has shape"),
    ("pos-dtype", _set("pos", lambda p: p.astype(np.float32)), "dtype float32"),
    ("created-shape", _set("created", lambda c: c[:, :3].copy()), "array created has shape"),
    ("species-code", _set("spc", lambda s: np.full_like(s, 99)), "species code"),
    ("robot-on-stationary-species", _set("spc", lambda s: np.full_like(s, 4)), "not a mobile species"),
    ("status-code", _set("status", lambda s: np.full_like(s, 7)), "status 7"),
    ("nan-position", _set("pos", lambda p: np.where(np.arange(len(p))[:, None] == 0, np.nan, p)), "non-finite"),
    ("outputs-missing-one", _drop_output, "outputs counts of shape"),
    ("seed-meta-missing", lambda s, o, m: m.pop("seed"), "another seed"),
    ("options-differ", _meta("options", {"encounter": "policy"}), "another options"),
]


@pytest.mark.parametrize("change, message", [b[1:] for b in BROKEN], ids=[b[0] for b in BROKEN])
def test_a_checkpoint_of_another_run_is_refused(made, tmp_path, change, message):
    sc = made[0]
    path = edited(tmp_path, made, change)
    with pytest.raises(CheckpointError, match="cannot be resumed") as info:
        resume(sc, path)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_another_seed_or_scenario_is_refused(made):
    sc, _, path, _ = made
    with pytest.raises(CheckpointError, match=r"another seed \(5, this run: 6\)"):
        resume(sc, path, seed=6)
    with pytest.raises(CheckpointError, match="another scenario_hash"):
        resume(sc.replace(time={"dt": 0.002, "t_end": 0.1, "output_every": 0.05}), path)


@pytest.mark.parametrize("content", [b"", b"not a zip file", "truncated"], ids=["empty", "text", "truncated"])
def test_an_unreadable_checkpoint_is_refused(made, tmp_path, content):
    path = tmp_path / "bad.ckpt.npz"
    path.write_bytes(made[2].read_bytes()[:300] if content == "truncated" else content)
    with pytest.raises(CheckpointError, match="not a readable micro checkpoint"):
        resume(made[0], path)


def test_checkpoint_metadata_must_be_a_table(made, tmp_path):
    state, outputs, _ = load_checkpoint(made[2])
    buffer = io.BytesIO()
    np.savez(
        buffer,
        **{f: getattr(state, f) for f in ("pos", "spc", "status", "spos", "sspc", "created")},
        out_counts=outputs["counts"],
        out_left=outputs["left"],
        scalars=np.array([30, 0]),
        meta=np.array(json.dumps([1, 2])),
    )
    path = tmp_path / "list-meta.ckpt.npz"
    path.write_bytes(buffer.getvalue())
    with pytest.raises(CheckpointError, match="metadata is not a table"):
        resume(made[0], path)


def test_checkpoints_leave_no_temporary(made, tmp_path):
    state, outputs, meta = load_checkpoint(made[2])
    save_checkpoint(tmp_path / "a.npz", state, outputs, meta)
    save_checkpoint(tmp_path / "a.npz", state, outputs, meta)
    assert [p.name for p in tmp_path.iterdir()] == ["a.npz"]
