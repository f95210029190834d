"""Accuracy of the C3D import's gap fill on real trials: a marker removed and filled again.

A gap of ``frames`` frames is punched into one marker of a real trial at every ``step``-th
position along it, filled by :func:`primopt.human.signals.fill_gaps_spline` (cubic spline)
and by linear interpolation, and compared with the recorded positions. Numbers:
``docs/benchmarks.md`` (C3D gap fill).

    python scripts/bench_gap_fill.py [--frames 14,20,30] [--step 5]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from primopt.human.readers import read_c3d
from primopt.human.signals import fill_gaps_spline

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "c3d"
TRIALS = ("F0_boire_05", "F3_boire_01", "F0_dents_05", "kinova_martin_boire_f3_1")


def bench(
    frames: tuple[int, ...] = (14, 20, 30),
    names: tuple[str, ...] = TRIALS,
    marker: str = "MET2",
    step: int = 5,
) -> list[dict]:
    """Worst and median fill error (mm) per trial and gap length, spline and linear."""
    rows = []
    for name in names:
        path = read_c3d(DATA / f"{name}.c3d").marker(marker)
        every = np.arange(path.shape[0])
        for length in frames:
            spline, linear = [], []
            for first in range(length, path.shape[0] - 2 * length, step):
                holed = path.copy()
                holed[first : first + length] = np.nan
                filled, mask = fill_gaps_spline(holed, length)
                line = np.column_stack(
                    [np.interp(every, every[~mask], holed[~mask, d]) for d in range(3)]
                )
                gap = slice(first, first + length)
                spline.append(np.linalg.norm(filled[gap] - path[gap], axis=1).max())
                linear.append(np.linalg.norm(line[gap] - path[gap], axis=1).max())
            rows.append(
                {
                    "trial": name,
                    "frames": length,
                    "gaps": len(spline),
                    "spline_max_mm": 1e3 * max(spline),
                    "spline_median_mm": 1e3 * float(np.median(spline)),
                    "linear_max_mm": 1e3 * max(linear),
                }
            )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", default="14,20,30", help="gap lengths, frames [14,20,30]")
    parser.add_argument("--step", type=int, default=5, help="frames between gaps [5]")
    args = parser.parse_args()
    frames = tuple(int(f) for f in args.frames.split(","))
    print("| trial | gap (frames) | gaps | spline worst / median (mm) | linear worst (mm) |")
    print("|---|---|---|---|---|")
    for r in bench(frames, step=args.step):
        print(
            f"| {r['trial']} | {r['frames']} | {r['gaps']} | {r['spline_max_mm']:.1f} / "
            f"{r['spline_median_mm']:.1f} | {r['linear_max_mm']:.1f} |"
        )


if __name__ == "__main__":
    main()
