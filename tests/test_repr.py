"""Short reprs and notebook HTML of Scenario and Policy, built from their summaries; every
progress bar is ``tqdm.auto`` through :mod:`adrswarm.progress`."""

from __future__ import annotations

import ast
from html.parser import HTMLParser
from pathlib import Path

import pytest

import adrswarm
from adrswarm import policy
from adrswarm.info import REPR_LIMIT, summary_html, summary_repr

PACKAGE = Path(adrswarm.__file__).resolve().parent


class _Checked(HTMLParser):
    """Collects text and fails on a closing tag that does not match the open one."""

    VOID = {"br", "hr", "img", "meta", "input"}

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.open, self.text = [], []

    def handle_starttag(self, tag, attrs):
        if tag not in self.VOID:
            self.open.append(tag)

    def handle_endtag(self, tag):
        assert self.open and self.open[-1] == tag, f"</{tag}> closes {self.open[-1:]}"
        self.open.pop()

    def handle_data(self, data):
        self.text.append(data)


def _parsed_text(markup: str) -> str:
    parser = _Checked()
    parser.feed(markup)
    parser.close()
    assert parser.open == [], f"unclosed tags {parser.open}"
    return " ".join(parser.text)


@pytest.fixture(scope="module")
def scenario():
    return adrswarm.scenarios.pollination(n_robots=1234)


def test_scenario_repr_is_short_and_informative(scenario):
    text = repr(scenario)
    assert len(text) < REPR_LIMIT + 20  # the pydantic dump was ~3,900 characters
    assert text.startswith("<Scenario 'pollination'") and text.endswith(">")
    for fragment in ["B0, B1, B2, B3", "U1", "W", "1234 robots", "t = 0 .. 6.2 s", "2-D box"]:
        assert fragment in text
    assert str(scenario) == scenario.summary()


def test_scenario_html_parses_and_escapes(scenario):
    odd = scenario.replace(name="rows <3 & 4>")
    markup = odd._repr_html_()
    text = _parsed_text(markup)
    assert "rows <3 & 4>" in text  # escaped in the markup, restored by the parser
    assert "<3 &" not in markup
    assert "1234 robots" in text and "t = 0 .. 6.2 s" in text


def test_policy_repr_is_short_and_names_its_parts():
    p = policy.from_scenario(adrswarm.scenarios.pollination())
    text = repr(p)
    assert len(text) < REPR_LIMIT + 20  # the full summary has one line per task and reaction
    assert text.startswith("<Policy for 'pollination'")
    assert f"{len(p.tasks)} tasks, {len(p.encounters)} encounters, {len(p.switches)} switches" in text
    assert "more lines: .summary()" in text
    html_text = _parsed_text(p._repr_html_())
    for e in p.encounters:  # the HTML keeps every line
        assert e.equation in html_text


def test_summary_repr_keeps_whole_lines_and_counts_the_rest():
    summary = "\n".join(["headline"] + [f"  line {i}: " + "x" * 50 for i in range(20)])
    text = summary_repr(summary, limit=200)
    assert len(text) <= 200
    kept = text.splitlines()
    assert kept[0] == "headline"
    assert all(line in summary.splitlines() for line in kept[:-1])
    assert kept[-1] == f"  ... {21 - len(kept[:-1])} more lines: .summary()"
    assert summary_repr("one line", limit=5) == "one line"  # the headline always stays
    assert summary_repr(summary, limit=10_000) == summary


def test_summary_html_of_a_headline_alone():
    assert _parsed_text(summary_html("just <this>")) == "just <this>"


def test_progress_bar_is_tqdm_auto(monkeypatch):
    import tqdm.auto

    from adrswarm.progress import progress_bar

    made = []

    class Recorder:
        def __init__(self, **kwargs):
            made.append(kwargs)
            self.n, self.closed = 0, False

        def update(self, n=1):
            self.n += n

        def close(self):
            self.closed = True

    monkeypatch.setattr(tqdm.auto, "tqdm", Recorder)
    with pytest.raises(RuntimeError), progress_bar(True, 5, "work", unit="run") as bar:
        bar.update(2)
        raise RuntimeError("stop")
    assert made == [{"total": 5, "initial": 0, "desc": "work", "unit": "run", "disable": False}]
    assert bar.n == 2 and bar.closed  # closed by the error too


def test_no_module_draws_its_own_bar():
    """Every bar goes through adrswarm.progress (tqdm.auto: a widget in notebooks)."""
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        if path.name == "progress.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            if any(n == "tqdm" or n.startswith("tqdm.") for n in names):
                offenders.append(f"{path.relative_to(PACKAGE)}:{node.lineno}")
    assert offenders == []
