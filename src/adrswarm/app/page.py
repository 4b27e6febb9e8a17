r"""The design page (Panel): sliders, field, objectives, violations, verification, downloads.

One :class:`DesignPage` per browser session. Every slider move (on release) queues
:func:`adrswarm.app.update.compute_update` on the page's preview worker
(:class:`adrswarm.app.jobs.LatestJob`: latest move only, debounced); the event loop only applies
finished updates, so the page answers while a macro run is in flight. The micro verification
runs on a second worker and moves a progress bar member by member. Every refusal is shown in the
message box in the CLI's words and the session carries on.
"""

from __future__ import annotations

import html
import io
import logging
import math
import re
import time as _time
from collections.abc import Callable

from adrswarm.app.controls import Control, controls_for
from adrswarm.app.downloads import file_stem, policy_bytes, scenario_bytes
from adrswarm.app.figure import ROBOTS, field_choices
from adrswarm.app.jobs import LatestJob
from adrswarm.app.preview import Preview
from adrswarm.app.sources import KNOWN_ERRORS, builtin_names, load_map_upload, load_source, load_upload, one_line
from adrswarm.app.update import Update, compute_update
from adrswarm.app.verification import Verification, verify
from adrswarm.scenario import Scenario

__all__ = ["DesignPage", "css_class"]

log = logging.getLogger(__name__)

#: Slider positions between its bounds.
_SLIDER_STEPS = 200
#: Wait after a move before the preview starts, for a newer move [s].
DEBOUNCE = 0.05

_LOG_FORMAT = "return Number(Math.pow(10, tick).toPrecision(4)).toString()"
_LOG_INT_FORMAT = "return Math.round(Math.pow(10, tick)).toString()"
_LINEAR_FORMAT = "return Number(tick.toPrecision(4)).toString()"


def _fmt(x: float) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.4g}"


def css_class(name: str) -> str:
    """The CSS class of a control's slider: ``adr-control-motions-flight-velocity-0`` for
    ``motions.flight.velocity[0]``."""
    return "adr-control-" + re.sub(r"[^A-Za-z0-9]+", "-", name).strip("-")


def _lines(items, css: str) -> str:
    return "".join(f'<li class="{css}">{html.escape(str(i))}</li>' for i in items)


class DesignPage:
    """The page of one session, starting from ``scenario`` (named ``source`` on the page).

    describe : words a refusal on one line (``adrswarm app`` passes the CLI's own).
    """

    def __init__(
        self,
        scenario: Scenario,
        source: str = "",
        preview: Preview | None = None,
        seed: int = 0,
        describe: Callable[[BaseException], str] = one_line,
    ):
        import panel as pn

        self._pn = pn
        self._doc = pn.state.curdoc
        self.preview = preview or Preview()
        self.seed = int(seed)
        self.describe = describe
        self.preview_job = LatestJob("preview", debounce=DEBOUNCE)
        self.verify_job = LatestJob("verification")
        self.scenario = scenario
        self.controls: list[Control] = []
        self.sliders: dict = {}
        self.last: Update | None = None
        self.last_verification: Verification | None = None
        self._moved_at = _time.perf_counter()
        # until the first preview is shown, the preview chooses the field and time (opening_view)
        self._time_shown = False
        self._syncing = False  # the page itself sets the field choice: no new request
        self._closed = False

        names = builtin_names()
        self.builtin = pn.widgets.Select(
            label="Built-in scenario", options=names, value=source if source in names else None, width=280
        )
        self.upload = pn.widgets.FileInput(accept=".toml", label="Scenario file", css_classes=["adr-upload"])
        self.map_upload = pn.widgets.FileInput(
            accept=".yaml,.yml,.pgm,.png", multiple=True, label="Map (YAML + image)", css_classes=["adr-map-upload"]
        )
        self.message = pn.pane.HTML("", css_classes=["adr-message"], sizing_mode="stretch_width")
        self.source_label = pn.pane.HTML("", css_classes=["adr-source"])
        self.preview_note = pn.pane.HTML("", css_classes=["adr-preview-note"], sizing_mode="stretch_width")
        self.slider_box = pn.Column(css_classes=["adr-sliders"])
        self.time = pn.widgets.DiscreteSlider(label="time", options=[0.0], value=0.0, css_classes=["adr-time"])
        self.choice = pn.widgets.Select(label="field", options=[ROBOTS], value=ROBOTS, width=220)
        self.figure = pn.pane.PNG(None, width=620, css_classes=["adr-figure"])
        self.objectives = pn.pane.HTML("", css_classes=["adr-objectives"])
        self.violation_box = pn.pane.HTML("", css_classes=["adr-violations"], sizing_mode="stretch_width")
        self.status = pn.pane.HTML("", css_classes=["adr-status"])
        self.members = pn.widgets.IntInput(
            label="micro runs", value=4, start=2, end=64, width=120, css_classes=["adr-members"]
        )
        self.verify_button = pn.widgets.Button(
            label="Run micro verification", color="primary", css_classes=["adr-verify"]
        )
        self.progress = pn.indicators.Progress(value=0, max=4, visible=False, width=300, css_classes=["adr-progress"])
        self.verification = pn.pane.HTML("", css_classes=["adr-verification"], sizing_mode="stretch_width")
        self.policy_download = pn.widgets.FileDownload(
            callback=lambda: self._download(policy_bytes), label="Download policy (JSON)", css_classes=["adr-policy"]
        )
        self.scenario_download = pn.widgets.FileDownload(
            callback=lambda: self._download(scenario_bytes),
            label="Download scenario (TOML)",
            css_classes=["adr-scenario"],
        )

        self.builtin.param.watch(self._on_builtin, "value")
        self.upload.param.watch(self._on_upload, "value")
        self.map_upload.param.watch(self._on_map_upload, "value")
        self.time.param.watch(self._on_time, "value_throttled")
        self.choice.param.watch(self._on_time, "value")
        self.verify_button.on_click(self._on_verify)
        if self._doc is not None and self._doc.session_context is not None:
            pn.state.on_session_destroyed(lambda context: self.close(timeout=0))  # never block the event loop
        self.set_scenario(scenario, source)

    # ------------------------------------------------------------------ layout
    def view(self):
        pn = self._pn
        sidebar = pn.Column(
            pn.pane.Markdown("## adrswarm design"),
            self.builtin,
            self.upload,
            pn.pane.Markdown("Occupancy map (ROS map_server: the YAML and its PGM or PNG)"),
            self.map_upload,
            self.source_label,
            self.message,
            pn.pane.Markdown("### Decision variables"),
            self.slider_box,
            self.preview_note,
            width=340,
        )
        main = pn.Column(
            pn.Row(self.time, self.choice),
            self.figure,
            self.objectives,
            self.status,
            self.violation_box,
            pn.pane.Markdown("### Micro verification"),
            pn.Row(self.members, self.verify_button),
            self.progress,
            self.verification,
            pn.Row(self.policy_download, self.scenario_download),
            sizing_mode="stretch_width",
        )
        return pn.Row(sidebar, main, sizing_mode="stretch_width")

    def close(self, timeout: float | None = None) -> None:
        """Stop the page's workers (the session ended); a verification stops after its current
        member. ``timeout``: how long to wait for them [s] (None: until they end)."""
        self._closed = True
        self.preview_job.close(timeout)
        self.verify_job.cancel()
        self.verify_job.close(timeout)

    # ------------------------------------------------------------------ event loop
    def _on_loop(self, func) -> None:
        """Run ``func`` on the session's event loop (at once when there is no server session)."""
        doc = self._doc
        if doc is None or doc.session_context is None:
            self._guarded(func)
            return
        from panel.io.state import set_curdoc

        def run():
            with set_curdoc(doc):
                self._guarded(func)

        doc.add_next_tick_callback(run)

    def _guarded(self, func) -> None:
        try:
            func()
        except Exception as exc:  # noqa: BLE001 - the page reports it and lives on
            log.exception("the design page failed to apply an update")
            self.show_message(f"{type(exc).__name__}: {self.describe(exc)}")

    def show_message(self, text: str = "") -> None:
        """The message box: one error line, or nothing."""
        self.message.object = f'<div class="adr-error">error: {html.escape(text)}</div>' if text else ""

    # ------------------------------------------------------------------ scenario
    def set_scenario(self, scenario: Scenario, source: str = "") -> None:
        """Show ``scenario``: new sliders, a new preview."""
        self.scenario = scenario
        self.controls = controls_for(scenario)
        self.sliders = {}
        widgets = []
        for control in self.controls:
            slider = self._slider(control)
            slider.param.watch(self._on_move, "value_throttled")
            self.sliders[control.name] = slider
            widgets.append(slider)
        self.slider_box.objects = widgets
        self.source_label.object = html.escape(f"{source or scenario.name}: {scenario.description}")
        note = html.escape(self.preview.settings.describe(scenario))
        self.preview_note.object = f'<span class="adr-note">{note}</span>'
        choices = field_choices(scenario)
        self.choice.options = choices
        self._time_shown = False
        self._set_choice(ROBOTS)
        stem = file_stem(scenario)
        self.policy_download.filename = f"{stem}-policy.json"
        self.scenario_download.filename = f"{stem}.toml"
        self.verification.object = ""
        self.progress.visible = False
        self.request_update()

    def _set_choice(self, choice: str) -> None:
        """Show ``choice`` in the field menu without requesting a preview for it."""
        self._syncing = True
        try:
            self.choice.value = choice
        finally:
            self._syncing = False

    def _slider(self, control: Control):
        from bokeh.models import CustomJSTickFormatter

        pn = self._pn
        v = control.variable
        unit = f" [{control.unit}]" if control.unit else ""
        if v.log:
            low, high, value = math.log10(v.lower), math.log10(v.upper), math.log10(control.value)
            code = _LOG_INT_FORMAT if control.integer else _LOG_FORMAT
        else:
            low, high, value, code = v.lower, v.upper, control.value, _LINEAR_FORMAT
        return pn.widgets.FloatSlider(
            label=f"{control.label}{unit}",
            start=low,
            end=high,
            value=value,
            step=(high - low) / _SLIDER_STEPS,
            format=CustomJSTickFormatter(code=code),
            css_classes=["adr-control", css_class(control.name)],
            sizing_mode="stretch_width",
        )

    def values(self) -> dict[str, float]:
        """The sliders' values in the variables' units (a slider not moved keeps the exact value)."""
        out = {}
        for control in self.controls:
            slider = self.sliders[control.name]
            position = slider.value
            v = control.variable
            start = math.log10(control.value) if v.log else control.value
            if math.isclose(position, start, rel_tol=0, abs_tol=1e-12):
                out[control.name] = control.value
                continue
            value = 10.0**position if v.log else position
            out[control.name] = min(max(value, v.lower), v.upper)
        return out

    def _on_builtin(self, event) -> None:
        if event.new is None:
            return
        try:
            scenario = load_source(event.new)
        except KNOWN_ERRORS as exc:
            self.show_message(self.describe(exc))
            return
        self.show_message()
        self.set_scenario(scenario, event.new)

    def _on_upload(self, event) -> None:
        if not event.new:
            return
        filename = self.upload.filename or "upload.toml"
        try:
            scenario = load_upload(filename, event.new)
        except KNOWN_ERRORS as exc:
            self.show_message(self.describe(exc))
            return
        self.show_message()
        self.builtin.value = None
        self.set_scenario(scenario, filename)

    def _on_map_upload(self, event) -> None:
        if not event.new:
            return
        names = self.map_upload.filename or []
        try:
            scenario = load_map_upload(self.scenario, dict(zip(names, event.new)))
        except KNOWN_ERRORS as exc:
            self.show_message(self.describe(exc))
            return
        self.show_message()
        self.set_scenario(scenario, f"{self.scenario.name} with the map {next(n for n in names if 'yam' in n)}")

    # ------------------------------------------------------------------ preview
    def _on_move(self, event) -> None:
        self.show_message()  # an earlier refusal (a bad file) no longer concerns what is shown
        self.request_update()

    def _on_time(self, event) -> None:
        if not self._syncing:
            self.request_update()

    def request_update(self) -> None:
        """Queue the preview of the sliders' design (the latest request wins)."""
        self._moved_at = _time.perf_counter()
        scenario, controls, values = self.scenario, list(self.controls), self.values()
        # None, None before the first preview is shown: the preview picks the opening view
        time, choice = (self.time.value, self.choice.value) if self._time_shown else (None, None)
        self.status.object = '<span class="adr-busy">computing the preview…</span>'
        self.preview_job.submit(
            lambda: compute_update(scenario, controls, values, self.preview, time, choice, self.describe),
            lambda update, error: self._on_loop(lambda: self._apply(update, error)),
        )

    def _apply(self, update: Update | None, error: BaseException | None) -> None:
        if error is not None:
            log.error("preview failed", exc_info=error)
            self.show_message(f"{type(error).__name__}: {self.describe(error)}")
            return
        if update.design is None or update.problems:
            self.violation_box.object = (
                '<div class="adr-refused"><b>Refused:</b><ul>' + _lines(update.problems, "adr-problem") + "</ul></div>"
            )
            self.status.object = ""
            self.policy_download.disabled = True
            self.last = update
            return
        options = {f"{t:g}": float(t) for t in update.times}
        if list(self.time.options) != list(options):
            self.time.options = options
        self.time.param.update(value=update.time)
        if self.choice.value != update.choice:
            self._set_choice(update.choice)
        self._time_shown = True
        self.figure.object = update.png
        self.objectives.object = self._objective_table(update)
        if update.violations:
            self.violation_box.object = (
                f'<div class="adr-violation-list"><b>{len(update.violations)} robot-constraint violation'
                f"{'s' if len(update.violations) != 1 else ''}:</b><ul>"
                + _lines(update.violations, "adr-violation")
                + "</ul></div>"
            )
        else:
            self.violation_box.object = '<div class="adr-feasible">The robots can fly this design.</div>'
        self.policy_download.disabled = bool(update.violations)
        self.verify_button.disabled = bool(update.violations)
        response = _time.perf_counter() - self._moved_at
        source = "from the cache" if update.cached else f"preview run {update.preview_seconds:.2f} s"
        self.status.object = (
            f'<span class="adr-timing">updated {response:.2f} s after the move ({source}, '
            f"update {update.total_seconds:.2f} s)</span>"
        )
        self.last = update  # last: a reader of ``last`` sees a page that shows it

    def _objective_table(self, update: Update) -> str:
        unit = self.scenario.units.time
        rows = "".join(
            f'<tr><td>{html.escape(name)}</td><td class="adr-at-time" data-name="{html.escape(name)}">'
            f'{_fmt(update.at_time[name])}</td><td class="adr-at-end" data-name="{html.escape(name)}">'
            f"{_fmt(value)}</td></tr>"
            for name, value in update.at_end.items()
        )
        end = float(update.times[-1])
        return (
            f'<table class="adr-objective-table"><tr><th>objective</th><th>at t = {update.time:g} {unit}</th>'
            f"<th>at t = {end:g} {unit}</th></tr>{rows}</table>"
        )

    # ------------------------------------------------------------------ verification
    def _on_verify(self, event) -> None:
        if self.last is None or not self.last.ok:
            self.show_message("no valid design to verify yet")
            return
        if self.last.violations:
            self.show_message("the robots cannot fly this design: " + "; ".join(self.last.violations))
            return
        design, n = self.last.design, int(self.members.value)
        self.progress.param.update(max=n, value=0, visible=True)
        self.verification.object = f'<span class="adr-busy">flying the policy {n} times in the micro model…</span>'
        self.verify_button.disabled = True

        def member(done, total):
            self._on_loop(lambda: setattr(self.progress, "value", done))

        self.verify_job.submit(
            lambda: verify(design, n=n, seed=self.seed, on_member=member, stop=lambda: self._closed),
            lambda result, error: self._on_loop(lambda: self._verified(result, error)),
        )

    def _verified(self, result: Verification | None, error: BaseException | None) -> None:
        self.verify_button.disabled = bool(self.last is not None and self.last.violations)
        if error is not None:
            self.progress.visible = False
            self.verification.object = ""
            if not isinstance(error, KNOWN_ERRORS):
                log.error("verification failed", exc_info=error)
            self.show_message(self.describe(error))
            return
        self.last_verification = result
        level = f"{100 * result.level:g} %"
        rows = "".join(
            f'<tr><td>{html.escape(r.name)}</td><td class="adr-prediction">{_fmt(r.prediction)}</td>'
            f'<td class="adr-mean">{_fmt(r.mean)}</td><td class="adr-ci">[{_fmt(r.low)}, {_fmt(r.high)}]</td>'
            f"<td>{'yes' if r.inside else 'no'}</td></tr>"
            for r in result.rows
        )
        self.verification.object = (
            f'<table class="adr-verification-table"><tr><th>objective</th><th>macro prediction</th>'
            f"<th>micro mean ({len(result.seeds)} runs)</th><th>{level} interval</th><th>inside</th></tr>{rows}</table>"
            f"<small>{len(result.seeds)} micro runs of the exported policy (encounter = policy) in "
            f"{result.wall_time:.1f} s</small>"
        )

    # ------------------------------------------------------------------ downloads
    def _design(self) -> Scenario:
        if self.last is None or self.last.design is None:
            raise ValueError("no valid design yet")
        return self.last.design

    def _download(self, make) -> io.BytesIO:
        """A download's bytes, ``make(design)``; a refusal is also shown in the message box."""
        try:
            return io.BytesIO(make(self._design()))
        except KNOWN_ERRORS as exc:
            self.show_message(self.describe(exc))
            raise
