"""Run specifications, the on-disk cache and failure reporting (with the fast well-mixed model)."""

import pytest

from adrswarm.reproduce.runs import RUN_ID_ATTR, execute, load, run_spec


def test_key_ignores_keyword_order_and_separates_what_differs():
    a = run_spec("micro", seed=0, params="par2", n_robots=1000, flowers_per_plant=1000)
    b = run_spec("micro", seed=0, flowers_per_plant=1000, n_robots=1000, params="par2")
    assert a.key == b.key and a.key.startswith("par2-N1000-micro-s0-")
    assert run_spec("micro", seed=1, params="par2").run_id != run_spec("micro", seed=0, params="par2").run_id
    assert run_spec("micro", params="par1", options={"r_sim": 2.0}).run_id != run_spec("micro", params="par1").run_id


def test_execute_runs_once_then_uses_the_cache(tmp_path):
    runs = [run_spec("wellmixed", params=p, t_end=0.5, output_every=0.25) for p in ("par1", "par2")]
    paths = execute(runs + runs[:1], tmp_path, workers=1, progress=False)
    assert set(paths) == {r.key for r in runs}
    stamps = {k: p.stat().st_mtime_ns for k, p in paths.items()}
    again = execute(runs, tmp_path, workers=1, progress=False)
    assert {k: p.stat().st_mtime_ns for k, p in again.items()} == stamps  # nothing rerun
    assert load(paths[runs[0].key]).attrs[RUN_ID_ATTR] == runs[0].run_id


def test_a_stand_in_result_is_never_taken_for_the_real_model(tmp_path):
    run = run_spec("macro", params="par1", t_end=0.5, output_every=0.25)
    path = execute([run], tmp_path, workers=1, progress=False, stand_in={"macro": "wellmixed"})[run.key]
    ds = load(path)
    assert ds.attrs["stand_in_for"] == "macro" and "stand-in" in ds.attrs["model"]
    assert ds.attrs[RUN_ID_ATTR] != run.run_id


def test_failed_runs_are_reported_by_name(tmp_path):
    good = run_spec("wellmixed", params="par1", t_end=0.5)
    bad = run_spec("wellmixed", params="par1", t_end=0.5, options={"method": "nonsense"})
    failures = {}
    paths = execute([good, bad], tmp_path, workers=1, progress=False, failures=failures)
    assert list(paths) == [good.key] and list(failures) == [bad.key]
    assert "method" in failures[bad.key]
    with pytest.raises(RuntimeError, match=bad.key):
        execute([bad], tmp_path, workers=1, progress=False)


def test_fig5_times_the_macro_model_with_the_papers_scheme(monkeypatch, tmp_path):
    """The macro default is the finite-volume method; Fig. 5's tau_macro must be the paper's SPH."""
    import importlib

    from adrswarm.reproduce import cost

    simulate_module = importlib.import_module("adrswarm.simulate")  # the module, not the function

    calls = []
    monkeypatch.setattr(simulate_module, "simulate", lambda sc, model, seed, **o: calls.append((model, o)))
    ctx = cost.Context(out=tmp_path, plan=None)
    cost._tau(ctx, "macro", 1000, 1)
    cost._tau(ctx, "micro", 1000, 1)
    assert calls[:2] == [("macro", {"method": "paper"})] * 2
    assert calls[2:] == [("micro", {})] * 2
