r"""Occupancy-grid maps in the ROS ``map_server`` format: a YAML file and a PGM or PNG image.

The YAML gives ``image`` (a path relative to the YAML file), ``resolution`` [length/pixel],
``origin`` ``[x, y, yaw]`` (the lower-left pixel's corner; yaw must be 0), ``negate`` (0 or 1),
``occupied_thresh`` and ``free_thresh`` (0..1). As ``map_server`` reads it, a pixel of value
``p`` (0..255, averaged over colour channels) has occupancy ``(255 - p) / 255`` (``p / 255`` when
negated); above ``occupied_thresh`` it is occupied, below ``free_thresh`` free, and between them
unknown, which robots cannot enter either (they treat it as occupied). The image's first row is
the map's top (largest y).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adrswarm.environment.shapes import WallKind, _Spec

__all__ = ["MapSpec", "OccupancyMap", "read_map", "MapError"]

_KEYS = {"image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode"}
_MAX_PIXELS = 10**8


class MapError(ValueError):
    """A map file that cannot be used, with one line saying why."""


class MapSpec(_Spec):
    """A scenario's ``map``: ``file`` the YAML path (relative paths are taken from the scenario
    file's directory when loaded from TOML, else from the working directory); ``kind`` of every
    occupied pixel's walls."""

    file: str
    kind: WallKind = "reflecting"


@dataclass(frozen=True, eq=False)  # holds an array: compared by identity
class OccupancyMap:
    """A read map: ``blocked`` bool [ny, nx] with row 0 at the lowest y (flipped from the image),
    ``origin`` [2] the lower-left corner and ``resolution`` the pixel size [length]."""

    blocked: np.ndarray
    origin: tuple[float, float]
    resolution: float

    @property
    def lower(self) -> np.ndarray:
        return np.asarray(self.origin, dtype=float)

    @property
    def upper(self) -> np.ndarray:
        ny, nx = self.blocked.shape
        return self.lower + self.resolution * np.array([nx, ny])

    def contains(self, points: np.ndarray) -> np.ndarray:
        """True for points [n, >= 2] in a blocked pixel or outside the map (outside is blocked)."""
        p = np.atleast_2d(points)
        ij = np.floor((p[:, :2] - self.lower) / self.resolution).astype(np.int64)
        ny, nx = self.blocked.shape
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)
        out = np.ones(len(p), dtype=bool)
        out[inside] = self.blocked[ij[inside, 1], ij[inside, 0]]
        return out

    def edges(self) -> np.ndarray:
        """The walls between free and blocked pixels (the map's border counts as blocked), as
        segments [n, 4] (x0, y0, x1, y1) with the free side on the left; collinear runs along a
        row or column are merged into one segment."""
        b = np.pad(self.blocked, 1, constant_values=True)
        free = ~b
        segments = []
        res, (x0, y0) = self.resolution, self.origin
        # horizontal walls: between rows r-1 and r of the padded array (y = y0 + (r - 1) res)
        for below_free, sign in ((free[:-1] & b[1:], 1), (b[:-1] & free[1:], -1)):
            for r, c0, c1 in _runs(below_free):
                y = y0 + r * res
                xa, xb = x0 + (c0 - 1) * res, x0 + (c1 - 1) * res
                # free below, blocked above: free side on the left when going in -x
                segments.append((xb, y, xa, y) if sign == 1 else (xa, y, xb, y))
        for left_free, sign in ((free[:, :-1] & b[:, 1:], 1), (b[:, :-1] & free[:, 1:], -1)):
            for c, r0, r1 in _runs(left_free.T):
                x = x0 + c * res
                ya, yb = y0 + (r0 - 1) * res, y0 + (r1 - 1) * res
                # free on the -x side: free on the left when going in +y
                segments.append((x, ya, x, yb) if sign == 1 else (x, yb, x, ya))
        return np.asarray(segments, dtype=np.float64).reshape(-1, 4)


def _runs(mask: np.ndarray):
    """(row, start, stop) of every run of True along the rows of mask [rows, cols]."""
    padded = np.pad(mask, ((0, 0), (1, 1)))
    change = np.diff(padded.astype(np.int8), axis=1)
    rows_s, starts = np.nonzero(change == 1)
    rows_e, stops = np.nonzero(change == -1)
    return zip(rows_s, starts, stops)


def read_map(path: str | Path, where: str = "map.file") -> OccupancyMap:
    """Read a ``map_server`` YAML and its image; raises :class:`MapError` (one line) when the
    YAML or image is missing, unreadable or inconsistent."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise MapError(f"{where}: no map YAML at {str(path)!r}")
    try:
        meta = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise MapError(f"{where}: {str(path)!r} is not readable YAML ({type(exc).__name__})") from None
    if not isinstance(meta, dict):
        raise MapError(f"{where}: {str(path)!r} must be a YAML mapping with image, resolution, origin")
    unknown = sorted(set(meta) - _KEYS)
    if unknown:
        raise MapError(f"{where}: {str(path)!r} has unknown keys {unknown}; allowed: {sorted(_KEYS)}")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise MapError(f"{where}: {str(path)!r} lacks the key {key!r}")
    resolution = _number(meta["resolution"], f"{where} resolution")
    if not resolution > 0:
        raise MapError(f"{where} resolution must be > 0, got {resolution:g}")
    origin = meta["origin"]
    if not isinstance(origin, list) or len(origin) not in (2, 3):
        raise MapError(f"{where} origin must be [x, y, yaw], got {origin!r}")
    origin = [_number(o, f"{where} origin") for o in origin]
    if len(origin) == 3 and origin[2] != 0.0:
        raise MapError(f"{where} origin yaw must be 0 (rotated maps are not supported), got {origin[2]:g}")
    negate = meta.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise MapError(f"{where} negate must be 0 or 1, got {negate!r}")
    occ = _number(meta.get("occupied_thresh", 0.65), f"{where} occupied_thresh")
    free = _number(meta.get("free_thresh", 0.196), f"{where} free_thresh")
    if not (0.0 <= free <= occ <= 1.0):
        raise MapError(f"{where}: need 0 <= free_thresh <= occupied_thresh <= 1, got {free:g} and {occ:g}")
    if meta.get("mode", "trinary") not in ("trinary", "scale", "raw"):
        raise MapError(f"{where} mode must be trinary, scale or raw, got {meta['mode']!r}")
    if not isinstance(meta["image"], str):
        raise MapError(f"{where} image must be a file name, got {meta['image']!r}")
    image_path = path.parent / meta["image"]
    pixels = read_image(image_path, where)
    p = pixels / 255.0
    occupancy = p if negate else 1.0 - p
    blocked = ~(occupancy < free)  # occupied and unknown pixels are both closed to robots
    if not np.any(~blocked):
        raise MapError(f"{where}: the map {str(path)!r} has no free pixel")
    return OccupancyMap(np.ascontiguousarray(blocked[::-1]), (origin[0], origin[1]), resolution)


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise MapError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def read_image(path: Path, where: str = "map.file") -> np.ndarray:
    """Grey values 0..255 as float64 [rows, cols] of a PGM (P2 or P5) or PNG image."""
    if not path.is_file():
        raise MapError(f"{where}: the map image {str(path)!r} does not exist")
    if path.suffix.lower() == ".png":
        import matplotlib.image as mpimg

        try:
            img = np.asarray(mpimg.imread(path), dtype=np.float64)
        except (OSError, ValueError, SyntaxError) as exc:
            raise MapError(f"{where}: the map image {str(path)!r} is not a readable PNG ({exc})") from None
        scale = 255.0 if img.max(initial=0.0) <= 1.0 else 1.0  # matplotlib gives PNGs as 0..1
        if img.ndim == 3:
            img = img[..., :3].mean(axis=2) if img.shape[2] >= 3 else img[..., 0]
        return img * scale
    return _read_pgm(path, where)


def _read_pgm(path: Path, where: str) -> np.ndarray:
    data = path.read_bytes()
    tokens: list[bytes] = []
    pos = 0
    # header: magic, width, height, maxval, separated by whitespace; '#' starts a comment line
    while len(tokens) < 4:
        while pos < len(data) and data[pos : pos + 1].isspace():
            pos += 1
        if pos < len(data) and data[pos : pos + 1] == b"#":
            while pos < len(data) and data[pos : pos + 1] not in (b"\n", b"\r"):
                pos += 1
            continue
        start = pos
        while pos < len(data) and not data[pos : pos + 1].isspace() and data[pos : pos + 1] != b"#":
            pos += 1
        if start == pos:
            raise MapError(f"{where}: the map image {str(path)!r} has a truncated PGM header")
        tokens.append(data[start:pos])
    magic = tokens[0]
    if magic not in (b"P2", b"P5"):
        raise MapError(f"{where}: the map image {str(path)!r} is not a PGM (P2/P5) or PNG image")
    try:
        width, height, maxval = (int(t) for t in tokens[1:])
    except ValueError:
        raise MapError(f"{where}: the map image {str(path)!r} has a malformed PGM header") from None
    if not (width > 0 and height > 0 and 0 < maxval < 65536) or width * height > _MAX_PIXELS:
        raise MapError(f"{where}: the map image {str(path)!r} has a bad size {width}x{height} or maxval {maxval}")
    if magic == b"P5":
        pos += 1  # one whitespace byte ends the header
        dtype = np.dtype(">u2") if maxval > 255 else np.uint8
        need = width * height * np.dtype(dtype).itemsize
        raw = data[pos : pos + need]
        if len(raw) < need:
            raise MapError(f"{where}: the map image {str(path)!r} holds fewer pixels than its {width}x{height} header")
        values = np.frombuffer(raw, dtype=dtype).astype(np.float64)
    else:
        try:
            values = np.array(data[pos:].split(), dtype=np.float64)
        except ValueError:
            raise MapError(f"{where}: the map image {str(path)!r} has non-numeric P2 pixels") from None
        if len(values) < width * height:
            raise MapError(f"{where}: the map image {str(path)!r} holds fewer pixels than its {width}x{height} header")
        values = values[: width * height]
    if np.any(values > maxval):
        raise MapError(f"{where}: the map image {str(path)!r} has pixels above its maxval {maxval}")
    return values.reshape(height, width) * (255.0 / maxval)


def write_pgm(path: str | Path, pixels: np.ndarray) -> None:
    """Write grey values uint8 [rows, cols] as a binary PGM (P5); row 0 is the image's top."""
    pixels = np.asarray(pixels, dtype=np.uint8)
    header = f"P5\n{pixels.shape[1]} {pixels.shape[0]}\n255\n".encode()
    Path(path).write_bytes(header + pixels.tobytes())
