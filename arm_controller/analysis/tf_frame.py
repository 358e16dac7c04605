"""One frame of a bag's ``/tf`` drawn to a PNG: a check anyone can run that the arm the bag shows is the arm that ran.

    python -m arm_controller.analysis.tf_frame BAG [--time 3.0] [--out frame.png]

reads the bag's ``/tf`` (tf2_msgs/TFMessage, as the recorder writes it: one transform
per URDF joint, parent link -> child link), takes the message nearest to ``--time``
seconds after the bag's start, composes the transforms from the root link, and draws
every link's origin and the joints between them, seen from the side (x-z) and from above
(x-y), with matplotlib (Agg: no display). It prints where each link's origin is, the
last one (the end effector) first::

    t = 3.000 s: tool at x = 0.2712, y = 0.0000, z = -0.5412 m in base_link (3 transforms); frame.png

A bag that cannot be read or has no ``/tf`` is one line, exit status 2. The bag is read
with rosbags' AnyReader and the type definitions the bag carries (nothing registered).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from arm_controller import wire
from arm_controller.wire import EXIT_BAD_INPUT
from arm_sim.links import rotation_matrix

PROG = "tf_frame"
FloatArray = npt.NDArray[np.float64]


class TfFrameError(Exception):
    """A bag whose /tf cannot be drawn (one line)."""


@dataclass(frozen=True)
class Frame:
    """Every link of one /tf message, placed in the root link's frame."""

    time_s: float  # after the bag's start
    root: str
    parents: dict[str, str]  # child link -> parent link
    origins: dict[str, FloatArray]  # link -> its origin in the root's frame
    orientations: dict[str, FloatArray]  # link -> its orientation in the root's frame

    @property
    def tip(self) -> str:
        """The link farthest down the tree from the root (the end effector of a chain)."""

        def depth(link: str) -> int:
            n = 0
            while link in self.parents:
                link, n = self.parents[link], n + 1
            return n

        return max(self.origins, key=lambda link: (depth(link), link))


def compose(transforms: Sequence[tuple[str, str, FloatArray, FloatArray]], time_s: float = 0.0) -> Frame:
    """The links of ``transforms`` ((parent, child, rotation, translation), child in parent) in the root's frame."""
    local = {child: (parent, r, p) for parent, child, r, p in transforms}
    roots = sorted({parent for parent, _, _, _ in transforms} - set(local))
    if len(roots) != 1:
        raise TfFrameError(f"the transforms form {len(roots)} trees (roots {roots}); expected one arm")
    root = roots[0]
    origins: dict[str, FloatArray] = {root: np.zeros(3)}
    orientations: dict[str, FloatArray] = {root: np.eye(3)}

    def place(link: str, seen: tuple[str, ...] = ()) -> None:
        if link in origins:
            return
        if link in seen:
            raise TfFrameError(f"the transforms have a loop through {link!r}")
        parent, r, p = local[link]
        place(parent, (*seen, link))
        orientations[link] = orientations[parent] @ r
        origins[link] = origins[parent] + orientations[parent] @ p

    for child in local:
        place(child)
    return Frame(time_s=time_s, root=root, parents={c: v[0] for c, v in local.items()}, origins=origins,
                 orientations=orientations)


def read_frame(bag: Path, time_s: float) -> Frame:
    """The /tf message of ``bag`` nearest to ``time_s`` after its start, composed (:func:`compose`)."""
    from rosbags.highlevel import AnyReader, AnyReaderError

    bag = Path(bag)
    if not bag.exists():
        raise TfFrameError(f"{bag}: no such bag")
    try:
        with AnyReader([bag]) as reader:
            conns = [c for c in reader.connections if c.topic == wire.TF]
            if not conns:
                raise TfFrameError(f"{bag}: no {wire.TF} in the bag (recorded before the arm was made visible?)")
            target = reader.start_time + round(time_s * 1e9)
            best: tuple[int, bytes, str] | None = None  # (log time, CDR, type) of the nearest so far
            for conn, stamp, raw in reader.messages(connections=conns):
                if best is None or abs(stamp - target) < abs(best[0] - target):
                    best = (stamp, bytes(raw), conn.msgtype)
                elif stamp > target:
                    break
            if best is None:
                raise TfFrameError(f"{bag}: {wire.TF} holds no message")
            stamp, raw, msgtype = best
            message: Any = reader.deserialize(raw, msgtype)
            start = reader.start_time
    except (AnyReaderError, OSError, KeyError, ValueError) as exc:
        raise TfFrameError(f"{bag}: not a readable bag ({exc})") from None
    transforms = []
    for t in message.transforms:
        q, p = t.transform.rotation, t.transform.translation
        transforms.append((t.header.frame_id, t.child_frame_id, rotation_matrix(q.x, q.y, q.z, q.w),
                           np.array([p.x, p.y, p.z])))
    if not transforms:
        raise TfFrameError(f"{bag}: the {wire.TF} message at {(stamp - start) * 1e-9:.3f} s is empty")
    return compose(transforms, (stamp - start) * 1e-9)


def draw(frame: Frame, out: Path, title: str = "") -> Path:
    """The side (x-z) and top (x-y) views of ``frame`` as a PNG at ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 5), constrained_layout=True)
    points = np.array(list(frame.origins.values()))
    span = max(0.1, float(np.max(np.abs(points))) * 1.3)  # room for the labels
    for ax, (i, j, name) in zip(axes, ((0, 2, "side (x-z)"), (0, 1, "top (x-y)")), strict=True):
        for child, parent in frame.parents.items():
            a, b = frame.origins[parent], frame.origins[child]
            ax.plot([a[i], b[i]], [a[j], b[j]], "-", color="#1f77b4", linewidth=4, solid_capstyle="round")
        labels: dict[tuple[float, float], list[str]] = {}  # links at one point in this view share a label
        for link, p in frame.origins.items():
            marker = "s" if link == frame.root else ("*" if link == frame.tip else "o")
            ax.plot(p[i], p[j], marker, color="#d62728" if link == frame.tip else "#333333", markersize=9)
            labels.setdefault((round(float(p[i]), 4), round(float(p[j]), 4)), []).append(link)
        for (u, v), names in labels.items():
            ax.annotate(", ".join(names), (u, v), textcoords="offset points", xytext=(6, 6), fontsize=8,
                        annotation_clip=False)
        ax.set_xlim(-span, span)
        ax.set_ylim(-span, span)
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel(f"{'xyz'[i]} [m]")
        ax.set_ylabel(f"{'xyz'[j]} [m]")
        ax.set_title(f"{name}, in {frame.root}")
    fig.suptitle(title or f"/tf at t = {frame.time_s:.3f} s")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    parser = argparse.ArgumentParser(prog=f"python -m arm_controller.analysis.{PROG}",
                                     description="Draw one frame of a bag's /tf (the arm's links) to a PNG.")
    parser.add_argument("bag", type=Path, help="a bag recorded by the recorder (directory with metadata.yaml)")
    parser.add_argument("--time", type=float, default=0.0, help="seconds after the bag's start (default 0)")
    parser.add_argument("--out", type=Path, default=Path("frame.png"), help="the PNG to write (default frame.png)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Draw the frame; print where each link is; the exit status."""
    args = build_parser().parse_args(argv)
    if not (math.isfinite(args.time) and args.time >= 0.0):
        print(f"{PROG}: --time: got {args.time!r}; expected seconds >= 0", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        frame = read_frame(args.bag, args.time)
        out = draw(frame, args.out, f"{args.bag.name}: /tf at t = {frame.time_s:.3f} s")
    except TfFrameError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"{PROG}: --out {args.out}: cannot write ({exc.strerror or exc})", file=sys.stderr)
        return EXIT_BAD_INPUT
    tip = frame.origins[frame.tip]
    print(f"t = {frame.time_s:.3f} s: {frame.tip} at x = {tip[0]:.4f}, y = {tip[1]:.4f}, z = {tip[2]:.4f} m in "
          f"{frame.root} ({len(frame.parents)} transforms); {out}")
    for link, p in frame.origins.items():
        if link != frame.tip:
            print(f"  {link}: x = {p[0]:.4f}, y = {p[1]:.4f}, z = {p[2]:.4f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
