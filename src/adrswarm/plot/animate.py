r"""Animations of a flight: the fields frame by frame, tracked robots on top (``animate``).

One row per species, one column per Result (a second Result beside the first, with their
difference A - B when both are on one grid). Every panel of a species keeps one colour scale
for the whole flight (0 to the largest value of that species over every frame and Result; the
difference symmetric about 0), so frames compare. Robots tracked by the micro model (option
``track``: ``positions``, ``robot_species``) are drawn over their Result's panels as dots
coloured by their current species; robots gone through an open side are not drawn. 3-D Results
show the (y, x) slice through the middle z cell (or the cell holding ``z``) with every robot
projected onto it; 1-D Results are lines over x with the robots as ticks along the bottom.

The figure is built once and each frame only updates artists (image data, line data, scatter
offsets and colours, the time label). A GIF (Pillow, always available) is rendered by blitting:
axes, ticks and colour bars are drawn once and each frame redraws only those artists; an MP4 is
written by matplotlib's ``animation`` through ffmpeg, when it is installed. Without a file,
:func:`animate` returns the ``FuncAnimation``. Files are written atomically.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib import animation
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from adrswarm.atomic import atomic_path
from adrswarm.plot.common import (
    DIVERGING,
    as_results,
    extent_of,
    labels_for,
    same_grid,
    species_index,
    symmetric_limit,
    units,
    upper_limit,
    z_index,
)
from adrswarm.plot.walls import draw_environment
from adrswarm.progress import progress_bar

__all__ = ["animate", "AnimationError", "FORMATS", "flight_frames"]

log = logging.getLogger(__name__)

#: File suffix -> matplotlib writer name.
FORMATS = {".gif": "pillow", ".mp4": "ffmpeg"}


class AnimationError(ValueError):
    """An animation that cannot be written (unknown format, ffmpeg missing); the message says why."""


def _species(results: list[xr.Dataset], species: Sequence[str] | None) -> list[str]:
    if species:
        for r in results:
            for s in species:
                species_index(r, s)
        return list(species)
    first = results[0]
    names = [str(s) for s in first["species"].values]
    return [s for s in names if float(np.abs(first["mass"].sel(species=s)).max()) > 0] or names


def flight_frames(ds: xr.Dataset, species: Sequence[str], z: float | None = None) -> np.ndarray:
    """The drawn fields of every output time: [n_t, n_species, x] in 1-D, [n_t, n_species, y, x]
    in 2-D and 3-D (the z slice of :func:`adrswarm.plot.common.z_index`)."""
    c = ds["concentration"].values
    idx = [species_index(ds, s) for s in species]
    if c.ndim == 5:
        return c[:, idx, z_index(ds, z)]
    return c[:, idx]


def _writer(path: Path, fps: float):
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise AnimationError(f"animation file {path} must end in {' or '.join(FORMATS)}, not {suffix or 'nothing'!r}")
    name = FORMATS[suffix]
    if not animation.writers.is_available(name):
        raise AnimationError(
            f"writing {suffix} needs ffmpeg on the PATH (not found here); install ffmpeg "
            "(e.g. apt-get install ffmpeg) or write a .gif"
        )
    return animation.writers[name](fps=fps)


class _Robots:
    """The tracked robots of one Result, drawn as one scatter per panel."""

    def __init__(self, ds: xr.Dataset, colours: dict[int, str], dim: int):
        self.pos = ds["positions"].values  # [n_t, k, d]
        self.code = ds["robot_species"].values  # [n_t, k]
        self.colours = colours
        self.dim = dim
        self.artists = []

    def add_to(self, ax) -> None:
        if self.dim == 1:
            art = ax.scatter([], [], s=14, marker="|", transform=ax.get_xaxis_transform(), zorder=3)
        else:
            art = ax.scatter([], [], s=4, linewidths=0, alpha=0.85, zorder=3)
        self.artists.append(art)

    def update(self, t: int) -> None:
        flying = self.code[t] >= 0
        xy = (
            self.pos[t][flying][:, :2]
            if self.dim > 1
            else np.column_stack([self.pos[t][flying, 0], np.full(flying.sum(), 0.03)])
        )
        colours = [self.colours.get(int(c), "w") for c in self.code[t][flying]]
        for art in self.artists:
            art.set_offsets(xy.reshape(-1, 2))
            art.set_facecolors(colours)
            if self.dim == 1:
                art.set_edgecolors(colours)


def animate(
    results: Sequence[xr.Dataset] | xr.Dataset,
    path: str | os.PathLike | None = None,
    *,
    species: Sequence[str] | None = None,
    labels: Sequence[str] | None = None,
    difference: bool | None = None,
    z: float | None = None,
    fps: float = 8.0,
    dpi: int = 80,
    cmap: str = "viridis",
    progress: bool = False,
) -> animation.FuncAnimation | Path:
    """Animate one Result, or two side by side with their difference, one frame per output time.

    results : one Result or two on the same output times; path : ".gif" or ".mp4" file, written
    atomically (then the path is returned), or None (the ``FuncAnimation`` is returned; its
    Figure is ``anim._fig``, e.g. for ``anim.to_jshtml()`` in a notebook);
    species : rows (default every species with mass); difference : add an A - B column (default:
    when two Results are given); z : [length] slice of 3-D Results; fps : frames per second.
    """
    results = as_results(results)
    if not 1 <= len(results) <= 2:
        raise ValueError(f"animate draws one or two Results, got {len(results)}")
    labels = labels_for(results, labels)
    difference = len(results) == 2 if difference is None else bool(difference)
    if difference:
        if len(results) != 2:
            raise ValueError("the difference column needs two Results")
        same_grid(*results)
    times = results[0]["time"].values
    for r in results[1:]:
        if r["time"].shape != times.shape or not np.allclose(r["time"].values, times):
            raise ValueError(
                f"animate needs both Results at the same output times ({len(times)} and {r.sizes['time']} outputs)"
            )
    if len(times) == 0:
        raise ValueError("the Result has no output times")
    writer = _writer(Path(path), fps) if path is not None else None  # a bad format stops before any drawing
    names = _species(results, species)
    frames = [flight_frames(r, names, z) for r in results]
    dim = results[0]["concentration"].ndim - 2
    fig, draw = _build(results, labels, names, frames, difference, z, dim, cmap)
    if path is None:
        return _animation(fig, draw, len(times), fps)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with progress_bar(progress, len(times), "animate", unit="frame") as bar, atomic_path(path) as tmp:
        if path.suffix.lower() == ".gif":
            _write_gif(fig, draw, len(times), tmp, fps, dpi, bar)
        else:
            side = tmp.with_name(tmp.name + path.suffix)  # ffmpeg picks the container by the suffix
            try:
                _animation(fig, draw, len(times), fps).save(
                    side, writer=writer, dpi=dpi, progress_callback=lambda i, n: bar.update(1)
                )
                os.replace(side, tmp)
            finally:
                side.unlink(missing_ok=True)
    log.info("wrote %s (%d frames)", path, len(times))
    return path


def _animation(fig: Figure, draw, n_frames: int, fps: float) -> animation.FuncAnimation:
    return animation.FuncAnimation(fig, draw, frames=n_frames, interval=1000.0 / fps, blit=False, repeat=False)


def _build(results, labels, names, frames, difference, z, dim, cmap) -> tuple[Figure, object]:
    """The figure of the first frame and ``draw(t)``, which sets it to output ``t``."""
    ref = results[0]
    n_rows, n_cols = len(names), len(results) + bool(difference)
    unit_t, unit_c, unit_x = units(ref, "time"), units(ref, "concentration"), units(ref, "x")
    species_names = [str(s) for s in ref["species"].values]
    colours = {i: f"C{i % 10}" for i in range(len(species_names))}
    tracked = [_Robots(r, colours, dim) if "positions" in r else None for r in results]
    diffs = frames[0] - frames[1] if difference else None
    if dim == 1:
        fig = Figure(figsize=(4.4 * n_cols + 0.4, 2.4 * n_rows + 0.8), layout="constrained")
    else:
        x0, x1, y0, y1 = extent_of(ref)
        aspect = (y1 - y0) / max(x1 - x0, 1e-12)
        fig = Figure(figsize=(4.0 * n_cols + 1.2, (4.0 * aspect + 0.7) * n_rows + 0.7), layout="constrained")
    axes = fig.subplots(n_rows, n_cols, squeeze=False)
    updaters = []
    for i, s in enumerate(names):
        top = upper_limit(f[:, i] for f in frames)
        for j in range(n_cols):
            ax = axes[i, j]
            is_diff = difference and j == n_cols - 1
            data = diffs[:, i] if is_diff else frames[j][:, i]
            limit = symmetric_limit([data]) if is_diff else top
            lo = -limit if is_diff else 0.0
            if dim == 1:
                (line,) = ax.plot(ref["x"].values, data[0], color="C3" if is_diff else "C0")
                ax.set_ylim(1.05 * lo, 1.05 * limit)
                ax.set_xlabel(f"x [{unit_x}]")
                ax.set_ylabel(f"{s} [{unit_c}]")
                updaters.append((line, lambda t, line=line, data=data: line.set_ydata(data[t])))
            else:
                im = ax.imshow(
                    data[0],
                    origin="lower",
                    extent=extent_of(ref),
                    vmin=lo,
                    vmax=limit,
                    cmap=DIVERGING if is_diff else cmap,
                    interpolation="nearest",
                )
                ax.set_xlabel(f"x [{unit_x}]")
                ax.set_ylabel(f"y [{unit_x}]")
                if is_diff or j == len(results) - 1:
                    label = f"{s} difference [{unit_c}]" if is_diff else f"{s} [{unit_c}]"
                    fig.colorbar(im, ax=ax if is_diff else list(axes[i, : len(results)]), label=label, shrink=0.85)
                updaters.append((im, lambda t, im=im, data=data: im.set_data(data[t])))
                draw_environment(ax, ref, z)
            ax.set_title(f"{labels[0]} - {labels[1]}: {s}" if is_diff else f"{labels[j]}: {s}", fontsize=9)
            if not is_diff and tracked[j] is not None:
                tracked[j].add_to(ax)
    robots = [t for t in tracked if t is not None]
    if robots:
        seen = sorted({int(c) for t in robots for c in np.unique(t.code) if c >= 0})
        handles = [
            Line2D([], [], marker="o", linestyle="none", color=colours[c], markeredgecolor="k", label=species_names[c])
            for c in seen
        ]
        fig.legend(
            handles=handles,
            loc="outside lower center",
            ncol=max(1, len(handles)),
            fontsize=8,
            title="tracked robots by species",
            title_fontsize=8,
        )
    where = ""
    if dim == 3:
        where = f", slice z = {float(ref['z'].values[z_index(ref, z)]):g} {units(ref, 'z')}"
    times = ref["time"].values
    clock = fig.suptitle("")

    changing = [artist for artist, _ in updaters] + [a for r in robots for a in r.artists] + [clock]

    def draw(t: int) -> list:
        """Set every changing artist to output ``t``; returns them."""
        for _, update in updaters:
            update(t)
        for r in robots:
            r.update(t)
        clock.set_text(f"{ref.attrs.get('scenario_name', '')}  t = {times[t]:.3g} {unit_t}{where}")
        return changing

    draw(0)
    # The layout is solved once, on the first frame; frames only change data, so it stays right
    # (solving it per frame was half the drawing time).
    fig.draw_without_rendering()
    fig.set_layout_engine("none")
    return fig, draw


def _write_gif(fig: Figure, draw, n_frames: int, path: Path, fps: float, dpi: int, bar) -> None:
    """Render the frames by blitting on an Agg canvas and write them with Pillow (as matplotlib's
    PillowWriter does): the axes, ticks and colour bars are drawn once, each frame only redraws
    the artists ``draw`` changes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    canvas = FigureCanvasAgg(fig)
    fig.set_dpi(dpi)
    changing = draw(0)
    for artist in changing:
        artist.set_animated(True)  # left out of the full draw: the background holds the rest
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    frames = []
    for t in range(n_frames):
        canvas.restore_region(background)
        for artist in draw(t):
            fig.draw_artist(artist)
        frames.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy()))
        bar.update(1)
    frames[0].save(path, format="GIF", save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)
