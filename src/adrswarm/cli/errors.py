"""One error path and one logging set-up for every command.

Every ``adrswarm`` command runs through :func:`run_main` (the group's ``main``), so each
failure is reported the same way:

* a known error (an adrswarm error class such as ``ScenarioError``, ``ExpressionError``,
  ``PolicyError``, ``OutputPathError``; a ``ValueError`` or ``KeyError`` that adrswarm raises on
  purpose; an ``OSError``; text that is not UTF-8) prints one line on stderr and exits 1;
* a click usage error (unknown option, bad option value) or an error marked ``usage_error``
  (a malformed ``KEY=VALUE``, ``--param`` with a file) prints one line and exits 2;
* anything else is a bug in adrswarm: one line naming the exception and where to report it,
  exit 70 (``EX_SOFTWARE``);
* ``--debug`` adds the traceback to both of the last two.

``-v`` (INFO), ``-vv`` (DEBUG) and ``-q`` (errors only, no progress bars) set the level of a
handler on the ``adrswarm`` logger for the time of one command; library modules only call
``logging.getLogger(__name__)``. The options are accepted before the command name
(``adrswarm -v run ...``) and after it (``adrswarm run ... -v``).
"""

from __future__ import annotations

import logging
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path

import click

__all__ = [
    "Session",
    "common_options",
    "describe",
    "fail_cleanly",
    "note",
    "progress_enabled",
    "say",
    "EXIT_BUG",
    "EXIT_USAGE",
]

EXIT_ERROR = 1
EXIT_USAGE = 2
EXIT_BUG = 70  # sysexits.h EX_SOFTWARE: an internal error
EXIT_INTERRUPTED = 130
_PACKAGE_DIR = Path(__file__).resolve().parents[1]
_LOG_FORMAT = "%(levelname)s %(name)s: %(message)s"


@dataclass
class Session:
    """The global options of one command line (``ctx.obj`` of every context)."""

    debug: bool = False
    verbose: int = 0
    quiet: bool = False
    handler: logging.Handler | None = None

    @property
    def level(self) -> int:
        if self.quiet:
            return logging.ERROR
        if self.verbose >= 2:
            return logging.DEBUG
        return logging.INFO if self.verbose == 1 else logging.WARNING

    def start_logging(self) -> None:
        """Attach a stderr handler to the ``adrswarm`` logger (the only one the CLI adds)."""
        logger = logging.getLogger("adrswarm")
        self.handler = logging.StreamHandler(sys.stderr)  # sys.stderr now: CliRunner swaps it per call
        self.handler.setFormatter(logging.Formatter(_LOG_FORMAT))
        logger.addHandler(self.handler)
        self._saved = (logger.level, logger.propagate)
        logger.propagate = False  # one line per record even when the root logger has a handler
        self.apply_level()

    def apply_level(self) -> None:
        if self.handler is not None:
            logging.getLogger("adrswarm").setLevel(self.level)
            self.handler.setLevel(self.level)

    def stop_logging(self) -> None:
        if self.handler is None:
            return
        logger = logging.getLogger("adrswarm")
        logger.removeHandler(self.handler)
        logger.setLevel(self._saved[0])
        logger.propagate = self._saved[1]
        self.handler = None


def _session() -> Session:
    ctx = click.get_current_context(silent=True)
    if ctx is None or not isinstance(ctx.obj, Session):
        return Session()
    return ctx.obj


def _set(field):
    def callback(ctx, param, value):
        session = ctx.ensure_object(Session)
        if field == "verbose":
            session.verbose += value  # -v before and after the command name add up
        elif value:
            setattr(session, field, True)
        session.apply_level()

    return callback


def common_options(func):
    """``--debug``, ``-v/--verbose`` and ``-q/--quiet``, on the group and on every command."""
    for option in reversed(
        [
            click.option(
                "--debug",
                is_flag=True,
                expose_value=False,
                callback=_set("debug"),
                help="Show the traceback of an error.",
            ),
            click.option(
                "-v",
                "--verbose",
                count=True,
                expose_value=False,
                callback=_set("verbose"),
                help="More diagnostics on stderr (-v: INFO, -vv: DEBUG).",
            ),
            click.option(
                "-q",
                "--quiet",
                is_flag=True,
                expose_value=False,
                callback=_set("quiet"),
                help="Errors only: no warnings, summaries or progress bars.",
            ),
        ]
    ):
        func = option(func)
    return func


def progress_enabled(progress: bool | None) -> bool:
    """A command's ``--progress/--no-progress`` value: off with ``-q``, else as given, else on
    when stderr is a terminal."""
    if _session().quiet:
        return False
    return sys.stderr.isatty() if progress is None else bool(progress)


def say(message: str) -> None:
    """A command's summary on stdout, unless ``-q``."""
    if not _session().quiet:
        click.echo(message)


def note(message: str) -> None:
    """A notice for the person waiting (such as "compiling kernels"), on stderr unless ``-q``."""
    if not _session().quiet:
        click.echo(message, err=True)


# --------------------------------------------------------------------------- error reports
def _one_line(text: str) -> str:
    lines = [line.strip() for line in str(text).splitlines() if line.strip()]
    if len(lines) <= 1:
        return lines[0] if lines else ""
    head, rest = lines[0], lines[1:]
    return f"{head} {'; '.join(rest)}" if head.endswith(":") else "; ".join(lines)


def _raised_on_purpose(exc: BaseException) -> bool:
    """True when the innermost frame is adrswarm code and its line is a ``raise``: a refusal
    written on purpose (``raise ValueError("k must be > 0")``), not an accident in a library."""
    tb = exc.__traceback__
    if tb is None:
        return False
    frame = traceback.extract_tb(tb)[-1]
    try:
        inside = Path(frame.filename).resolve().is_relative_to(_PACKAGE_DIR)
    except OSError:
        return False
    return inside and (frame.line or "").lstrip().startswith("raise")


def _is_known(exc: BaseException) -> bool:
    if isinstance(exc, (OSError, UnicodeError)):
        return True
    if isinstance(exc, (ValueError, KeyError)) and type(exc).__module__.startswith("adrswarm"):
        return True
    return type(exc) in (ValueError, KeyError) and _raised_on_purpose(exc)


def describe(exc: BaseException) -> str:
    """The message of an error on one line."""
    if isinstance(exc, UnicodeDecodeError):
        return f"input is not UTF-8 text (byte {exc.object[exc.start : exc.start + 1]!r} at offset {exc.start})"
    if isinstance(exc, OSError) and exc.strerror:
        where = f": {exc.filename}" if exc.filename else ""
        return f"{exc.strerror}{where}"
    if isinstance(exc, KeyError) and len(exc.args) == 1 and isinstance(exc.args[0], str):
        return _one_line(exc.args[0])
    return _one_line(str(exc)) or type(exc).__name__


def _report_url() -> str:
    """Where to report a bug: the issue tracker (else the home page) in the package metadata."""
    from importlib.metadata import PackageNotFoundError, metadata

    try:
        urls = metadata("adrswarm").get_all("Project-URL") or []
    except PackageNotFoundError:
        urls = []
    pairs = [u.split(",", 1) for u in urls if "," in u]
    for label, url in pairs:
        if label.strip().lower() in ("issues", "bug tracker", "tracker", "bugs"):
            return url.strip()
    return pairs[0][1].strip() if pairs else "the adrswarm developers"


def fail_cleanly(exc: BaseException, *, debug: bool) -> int:
    """Report ``exc`` on stderr as described in the module docstring; return the exit code."""
    if isinstance(exc, getattr(click.exceptions, "NoArgsIsHelpError", ())):
        exc.show()  # a bare 'adrswarm' or 'adrswarm sweep': the help text, as click prints it
        return EXIT_USAGE
    if isinstance(exc, click.UsageError):
        hint = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
        click.echo(f"error: {_one_line(exc.format_message())}{hint}", err=True)
        return EXIT_USAGE
    if isinstance(exc, click.ClickException):
        click.echo(f"error: {_one_line(exc.format_message())}", err=True)
        return exc.exit_code
    if getattr(exc, "usage_error", False):  # e.g. a malformed KEY=VALUE (adrswarm.scenarios.AssignmentError)
        click.echo(f"error: {'; '.join(getattr(exc, 'problems', [])) or describe(exc)}", err=True)
        return EXIT_USAGE
    if isinstance(exc, (click.Abort, KeyboardInterrupt)):
        click.echo("interrupted", err=True)
        return EXIT_INTERRUPTED
    if debug:
        traceback.print_exception(exc, file=sys.stderr)
    if _is_known(exc):
        click.echo(f"error: {describe(exc)}", err=True)
        return EXIT_ERROR
    click.echo(
        f"error: this is a bug in adrswarm, please report it to {_report_url()} with the command line, "
        f"the output of 'adrswarm info' and of the command rerun with --debug: "
        f"{type(exc).__name__}: {describe(exc)}",
        err=True,
    )
    return EXIT_BUG


def run_main(group: click.Group, main, args, prog_name, complete_var, standalone_mode, extra) -> object:
    """``group.main`` with the one error path: ``main`` is click's own ``Group.main``."""
    if not standalone_mode:
        return main(group, args, prog_name, complete_var, standalone_mode, **extra)
    session = Session()
    session.start_logging()
    extra.setdefault("obj", session)
    code = 0
    try:
        rv = main(group, args, prog_name, complete_var, False, **extra)
        code = rv if isinstance(rv, int) else 0  # click returns the code of ctx.exit(n) / --help
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else EXIT_ERROR)
        if not isinstance(exc.code, (int, type(None))):
            click.echo(f"error: {exc.code}", err=True)
    except BaseException as exc:  # noqa: BLE001 - the one place every error is reported
        code = fail_cleanly(exc, debug=session.debug)
    finally:
        session.stop_logging()
    sys.exit(code)
