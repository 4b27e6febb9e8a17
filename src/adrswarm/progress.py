"""The one progress bar: ``tqdm.auto`` (a widget in notebooks, text on a terminal), always closed."""

from __future__ import annotations

from contextlib import contextmanager

__all__ = ["progress_bar"]


@contextmanager
def progress_bar(enabled: bool, total: int, desc: str, unit: str = "step", initial: int = 0, **tqdm_options):
    """A tqdm bar of ``total`` units, closed when the block ends, by error too.

    When ``enabled`` is false the bar is disabled (its ``update`` costs nothing), so callers never
    branch on it.
    """
    from tqdm.auto import tqdm

    bar = tqdm(total=total, initial=initial, desc=desc, unit=unit, disable=not enabled, **tqdm_options)
    try:
        yield bar
    finally:
        bar.close()
