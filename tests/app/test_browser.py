"""The design page in a real browser (headless Chromium driven by Playwright), one served page:
load it, move a slider and see the objective and the figure change (timed), upload a bad file and
see the CLI's message with the page still working, verify with the micro model (progress bar and
intervals), download the policy and load it with load_policy (and the scenario with load_scenario),
push the flight speed over the limit and see the violation.

The server is ``python -m adrswarm app`` on a free port of 127.0.0.1, stopped at the end. Without
Chromium (``/usr/bin/chromium``) or the playwright package the test is skipped, unless
``ADRSWARM_REQUIRE_BROWSER=1`` (CI), where it fails. With ``ADRSWARM_SCREENSHOTS=DIR`` the
screenshots are also written to DIR (docs/figures holds the ones the docs show).
"""

from __future__ import annotations

import os
import shutil
import statistics
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from adrswarm import load_scenario
from adrswarm.app.page import css_class
from adrswarm.app.server import spawned
from adrswarm.cli import main
from adrswarm.policy import load_policy

CHROMIUM = "/usr/bin/chromium"
#: A short orchard flight: 2 s, 2000 robots, 500 flowers per plant (feasible: c_d dt = 0.28).
SCENARIO = ["pollination", "-p", "n_robots=2000", "-p", "flowers_per_plant=500", "-p", "t_end=2.0"]
#: Longest wait for one page reaction [s] (generous: CI machines are shared).
WAIT = 180.0
V_SLIDER = "." + css_class("motions.flight.velocity[0]") + " .noUi-handle"


def _browser():
    missing = None
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        missing = "the playwright package is not installed"
    if missing is None and not os.path.exists(CHROMIUM):
        missing = f"no Chromium at {CHROMIUM} (apt-get install chromium)"
    if missing is not None:
        if os.environ.get("ADRSWARM_REQUIRE_BROWSER") == "1":
            pytest.fail(f"ADRSWARM_REQUIRE_BROWSER=1 but {missing}")
        pytest.skip(missing)
    return sync_playwright


@pytest.fixture
def served():
    """``adrswarm app`` in a subprocess on a free port; yields its URL; stopped at the end."""
    with spawned(SCENARIO, timeout=WAIT) as url:
        yield url


def _text(page, selector: str) -> str:
    return page.locator(selector).first.inner_text().strip()


def _until(condition, what: str) -> None:
    start = time.perf_counter()
    while not condition():
        if time.perf_counter() - start > WAIT:
            raise AssertionError(f"{what} did not change within {WAIT} s")
        time.sleep(0.02)


def _until_changed(page, selector: str, old: str, what: str) -> tuple[str, float]:
    """Poll ``selector``'s text until it differs from ``old``; (new text, seconds waited)."""
    start = time.perf_counter()
    while time.perf_counter() - start < WAIT:
        new = _text(page, selector) if page.locator(selector).count() else old
        if new != old:
            return new, time.perf_counter() - start
        time.sleep(0.02)
    raise AssertionError(f"{what} did not change within {WAIT} s")


def _shot(page, tmp_path: Path, name: str) -> None:
    page.screenshot(path=str(tmp_path / name), full_page=True)
    target = os.environ.get("ADRSWARM_SCREENSHOTS")
    if target:
        Path(target).mkdir(parents=True, exist_ok=True)
        shutil.copy(tmp_path / name, Path(target) / name)


def test_the_design_page_in_a_browser(served, tmp_path, monkeypatch):
    sync_playwright = _browser()
    ratio = ".adr-at-end[data-name='ratio']"
    figure = ".adr-figure img"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 1000}, accept_downloads=True)
            errors = []
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            page.goto(served)
            page.wait_for_selector(ratio, timeout=WAIT * 1000)
            assert _text(page, ".adr-feasible") == "The robots can fly this design."
            assert "refine = 2" in _text(page, ".adr-note")  # the preview states its resolution
            _shot(page, tmp_path, "app_flow_loaded.png")

            # slider moves: v down one step at a time (new designs, so each is a macro run)
            handle = page.locator(V_SLIDER)
            times = []
            for _ in range(3):
                before_ratio, before_png = _text(page, ratio), page.locator(figure).get_attribute("src")
                handle.focus()
                handle.press("ArrowLeft")
                _, seconds = _until_changed(page, ratio, before_ratio, "the ratio after a slider move")
                times.append(seconds)
                _until(lambda old=before_png: page.locator(figure).get_attribute("src") != old, "the figure")
            title = _text(page, "." + css_class("motions.flight.velocity[0]") + " .bk-slider-title")
            v = float(title.rsplit(":", 1)[1])
            print(
                f"\nslider move -> objective shown: {statistics.median(times):.2f} s median of {len(times)} "
                f"({', '.join(f'{t:.2f}' for t in times)} s)"
            )

            # a bad file: the CLI's message, and the page carries on
            bad = b'name = "x"\n[time]\ndt = 0\n'
            monkeypatch.chdir(tmp_path)
            (tmp_path / "bad.toml").write_bytes(bad)
            cli = CliRunner().invoke(main, ["run", "bad.toml", "-o", "out.nc"]).stderr.strip()
            assert cli.startswith("error: bad.toml: ")
            page.locator(".adr-upload input[type=file]").set_input_files(
                files=[{"name": "bad.toml", "mimeType": "application/toml", "buffer": bad}]
            )
            page.wait_for_selector(".adr-error", timeout=WAIT * 1000)
            assert _text(page, ".adr-error") == cli
            _shot(page, tmp_path, "app_bad_file.png")

            # micro verification: progress bar, intervals beside the prediction
            page.locator(".adr-members input").fill("2")
            page.locator(".adr-members input").press("Enter")
            page.locator(".adr-verify button").click()
            page.wait_for_selector(".adr-progress", state="visible", timeout=WAIT * 1000)
            page.wait_for_selector(".adr-verification-table", timeout=WAIT * 1000)
            assert page.locator(".adr-progress progress").get_attribute("value") == "2"
            assert page.locator(".adr-ci").count() == 3 and "(2 runs)" in _text(page, ".adr-verification-table")
            _shot(page, tmp_path, "app_verification.png")

            # the policy file: downloaded, loaded with load_policy, flying the slider's v
            with page.expect_download(timeout=WAIT * 1000) as download:
                page.locator(".adr-policy button").click()
            path = tmp_path / "policy.json"
            download.value.save_as(path)
            policy = load_policy(path)
            assert download.value.suggested_filename == "pollination-policy.json"
            assert policy.tasks[0].velocity[0] == pytest.approx(v, abs=5e-4) and v < 8.2
            with page.expect_download(timeout=WAIT * 1000) as download:
                page.locator(".adr-scenario button").click()
            download.value.save_as(tmp_path / "design.toml")
            design = load_scenario(tmp_path / "design.toml")
            assert design.motions["flight"].velocity[0] == policy.tasks[0].velocity[0]
            assert design.options.macro.fv.refine == 8  # the scenario's own settings, not the preview's

            # a violation: the flight speed over the robots' top speed
            handle.focus()
            handle.press("End")
            page.wait_for_selector(".adr-violation-list", timeout=WAIT * 1000)
            text = _text(page, ".adr-violation-list")
            # the four tasks' identical violations are one folded line (fold_repeats)
            assert "1 robot-constraint violation" in text and "task B0 and 3 more (B1, B2, B3)" in text
            assert "exceeds max_flight_speed = 16.4" in text
            assert page.locator(".adr-policy button").is_disabled()
            _shot(page, tmp_path, "app_flow_violation.png")
            assert errors == []
        finally:
            browser.close()
