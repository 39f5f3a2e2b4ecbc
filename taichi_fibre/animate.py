"""Animations of a virtual test: bonds coloured by normal stress, displacements magnified."""
from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import FibreError
from .units import display
from .specimen import perpendicular


@dataclass
class Frames:
    """Snapshots of fibre 0 of a batch, taken between kernel launches."""

    pos0: np.ndarray                          # fibre 0's ball positions at the start [m]
    pairs: np.ndarray | None = None
    positions: list[np.ndarray] = field(default_factory=list)
    stress: list[np.ndarray] = field(default_factory=list)    # bond normal stress [Pa], NaN once broken
    time: list[float] = field(default_factory=list)
    force: list[float] = field(default_factory=list)

    def __call__(self, batch) -> None:
        balls, bonds = batch.balls(0), batch.bonds(0)
        if self.pairs is None:
            self.pairs = bonds.pairs
        self.positions.append(balls.pos.copy())
        self.stress.append(np.where(bonds.broken, np.nan, bonds.normal_force / bonds.area))
        self.time.append(balls.time_s)
        self.force.append(batch.reading(0).force_N)


def render(frames: Frames, axis: np.ndarray, strength: float, path: Path, magnify: float = 10.0, fps: int = 12) -> None:
    """Write a GIF (Pillow) or MP4 (needs ffmpeg) of the fibre in its own plane.

    The colour scale runs from 0 to the largest bond stress reached; broken bonds are not drawn.
    """
    from matplotlib import animation
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    path = Path(path)
    if path.suffix not in (".gif", ".mp4"):
        raise FibreError(f"{path}: the animation must be a .gif or .mp4 file")
    if path.suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise FibreError(f"{path}: MP4 needs ffmpeg on the PATH; write a .gif instead")
    if not frames.positions:
        raise FibreError("no frames were recorded")
    t1 = perpendicular(axis)

    def plane(p):
        u = frames.pos0 @ axis + magnify * ((p - frames.pos0) @ axis)
        v = frames.pos0 @ t1 + magnify * ((p - frames.pos0) @ t1)
        return display(np.column_stack([u, v]), "length")

    fig = Figure(figsize=(7.0, 2.8))  # no pyplot: no global figure manager, no backend switch
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    first = plane(frames.positions[0])
    lines = LineCollection(first[frames.pairs], cmap="viridis", linewidths=4)
    top = np.nanmax([np.nanmax(s) if np.isfinite(s).any() else 0.0 for s in frames.stress])
    lines.set_clim(0.0, display(max(top, 1e-9 * strength), "pressure"))
    ax.add_collection(lines)
    dots, = ax.plot(first[:, 0], first[:, 1], "o", ms=1.2, color="0.2")
    span = np.concatenate([plane(p) for p in (frames.positions[0], frames.positions[-1])])
    pad = 0.05 * np.ptp(span[:, 0]) + 1e-3
    ax.set_xlim(span[:, 0].min() - pad, span[:, 0].max() + pad)
    ax.set_ylim(span[:, 1].min() - 1.0, span[:, 1].max() + 1.0)
    ax.set_xlabel(f"position along the fibre [mm] (displacements x{magnify:g})")
    fig.colorbar(lines, ax=ax, label="bond normal stress [MPa]")
    ax.set_ylabel("across [mm]")
    title = ax.set_title("")
    fig.tight_layout()

    def draw(k):
        p = plane(frames.positions[k])
        lines.set_segments(p[frames.pairs])
        lines.set_array(display(frames.stress[k], "pressure"))
        dots.set_data(p[:, 0], p[:, 1])
        title.set_text(f"t = {display(frames.time[k], 'short_time'):.2f} us (simulated), force {frames.force[k]:.3g} N")
        return lines, dots, title

    anim = animation.FuncAnimation(fig, draw, frames=len(frames.positions), blit=False)
    if path.suffix == ".gif":
        class MarkedGif(animation.PillowWriter):  # the GIF's comment says who wrote it
            def finish(self):
                self._frames[0].save(self.outfile, save_all=True, append_images=self._frames[1:],
                                     duration=int(1000 / self.fps), loop=0, comment=MARK)

        writer = MarkedGif(fps=fps)
    else:
        writer = animation.FFMpegWriter(fps=fps, metadata={"comment": MARK})
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))  # a new file, never a user's
    try:
        anim.save(tmp, writer=writer)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


MARK = "written by fibre animate"


def written_by_animate(path: Path) -> bool:
    """Whether ``path`` is an animation this module wrote (its comment says so): --force may replace it."""
    try:
        return path.is_file() and not path.is_symlink() and MARK.encode() in path.read_bytes()
    except OSError:
        return False
