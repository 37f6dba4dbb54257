# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark of the transport grid (docs/design/product.md): ~46k + 49k points, N = 128, T = 10; and 80k + 80k.

Run: ``python tests/benchmarks/bench_transport.py [--runs 5] [--synthetic] [--skip-80k] [--all-pairs] [--against DIR]``

Points: contours (height) of two 1K shared materials when the shared sets are
present (paving_stones_130 → metal_plates_006 capped at 49k;
facade_005 → wood_floor_040 capped at 80k each), else realistic synthetic curve
points. Prints the median wall time of several runs (the machine is shared: read
medians), the goal (1.0 s; docs/design/product.md, performance goals: ≤ 2 s at 80k + 80k), the ratio to the authors'
12.6 s, the distortion (area ratios, anisotropy, the minimum Jacobian along the
α path) and the symmetric registration of the defaults and of the authors'
weighting on the same points. ``--all-pairs``: the same figures on all 15 pairs
of the shared sets in both directions, against the issue's goals. Every pair is loaded
as the morph loads it (``io.materials.load_pair``: the 2:1 mossy_bricks_075b is tiled to
its partner's square, so its bricks keep their shape and its contours their density). ``--against DIR``: an
A/B of the 46k + 49k solve against another checkout of the project (e.g. ``git worktree add
/tmp/old REV``), both loaded in this one process and solved old, new, old in turn, so that
the machine's drift (±25% between processes minutes apart here) cancels in each round's ratio.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from matmorpher.matmorpher_addon import transport as tg

AUTHORS_S = 12.6
GOAL_S = 1.0
GOAL_80K_S = 2.0


def synthetic_curves(n: int, seed: int) -> np.ndarray:
    """Points evenly spaced (1 px at 1K) along random closed curves and wavy lines, in UV."""
    rng = np.random.default_rng(seed)
    pts = []
    total = 0
    while total < n:
        if rng.random() < 0.6:
            c, r = rng.random(2), rng.uniform(0.01, 0.12)
            m = max(8, int(2 * np.pi * r * 1024))
            t = np.linspace(0, 2 * np.pi, m, endpoint=False)
            wob = 1 + 0.2 * np.sin(3 * t + rng.random() * 6)
            p = np.stack([c[0] + r * wob * np.cos(t), c[1] + r * wob * np.sin(t)], 1)
        else:
            y0, a, f = rng.random(), rng.uniform(0.005, 0.03), rng.uniform(1, 6)
            x = np.linspace(0, 1, 1024)
            p = np.stack([x, y0 + a * np.sin(2 * np.pi * f * x + rng.random() * 6)], 1)
            if rng.random() < 0.5:
                p = p[:, ::-1]
        p = p[(p >= 0).all(1) & (p <= 1).all(1)]
        pts.append(p)
        total += len(p)
    return np.concatenate(pts)[:n]


def materials_root() -> Path:
    return Path(os.environ.get("MATMORPHER_MATERIALS",
                               Path(__file__).resolve().parents[2].parent / "shared" / "materials"))


class PairPoints:
    """Contour points of shared materials as the morph sees them: each pair loaded onto one working grid
    by ``io.materials.load_pair``, as ``matmorpher morph`` and the sidebar load it (mossy_bricks_075b,
    1024 × 512, is tiled twice to the square of a 1024² partner, so its bricks keep their shape and
    its contours their density), then ``material_contours``; one detection per material and grid."""

    def __init__(self, channels=("height",), caps: dict | None = None):
        self.root = materials_root()
        self.channels = channels
        self.caps = caps or {}
        self._points: dict = {}
        self._pairs: dict = {}   # (a, b) -> (P, Q): the reversed direction reads the same pair, not loads it again

    def available(self, names) -> bool:
        return all((self.root / n).is_dir() for n in names)

    def pair(self, a: str, b: str) -> tuple[np.ndarray, np.ndarray]:
        from matmorpher.matmorpher_addon.contours.extraction import material_contours
        from matmorpher.matmorpher_addon.io.materials import load_pair

        if (b, a) in self._pairs:
            Q, P = self._pairs[(b, a)]
            return P, Q
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")   # the notice that a 2:1 material is tiled to the square
            ma, mb = load_pair(self.root / a, self.root / b)
        out = []
        for name, m in ((a, ma), (b, mb)):
            key = (name, m.resolution)
            if key not in self._points:
                t = time.perf_counter()
                r = material_contours(m, self.channels, max_points=self.caps.get(name))
                print(f"  contours of {name} ({m.resolution[0]}x{m.resolution[1]}): {len(r.points)} points, "
                      f"{'+'.join(r.channels)} ({time.perf_counter() - t:.1f} s)", flush=True)
                self._points[key] = r.points
            out.append(self._points[key])
        self._pairs[(a, b)] = (out[0], out[1])
        return out[0], out[1]


def material_points(names, caps, channels=("height",)):
    """The contour points of a pair of shared materials (capped), or None when the sets are absent."""
    source = PairPoints(channels, dict(zip(names, caps)))
    return list(source.pair(*names)) if source.available(names) else None


def run_case(label, P, Q, runs, goal, authors=True):
    s = tg.TransportSettings()
    times, res = [], None
    cpu = []
    for _ in range(runs):
        c0 = time.process_time()
        res = tg.solve_transport(P, Q, s)
        cpu.append(time.process_time() - c0)
        times.append(res.time_s)
    med = statistics.median(times)
    try:
        load = f", load average after the runs {os.getloadavg()[0]:.1f}"
    except OSError:
        load = ""
    print(f"{label}: {len(P)} + {len(Q)} points, N={s.grid_size}, T={s.iterations} "
          f"(coarse-to-fine: first {max(0, s.iterations - s.fine_iterations)} iterations on 1 point in "
          f"{s.coarse_stride}, first {max(0, s.iterations - s.fine_grid_iterations)} on a "
          f"{s.coarse_grid_size}² grid){load}")
    print(f"  time (median of {runs}): {med:.2f} s  [runs: {', '.join(f'{t:.2f}' for t in times)}; "
          f"CPU median {statistics.median(cpu):.2f} s]")
    print(f"  goal: {goal:.1f} s  -> ratio to goal {med / goal:.2f}x; authors' program {AUTHORS_S} s -> "
          f"{AUTHORS_S / med:.1f}x faster")
    print("  phases (last run): " + ", ".join(f"{k} {v:.2f}" for k, v in res.timings.items()))
    print(f"  default settings: {res.distortion.summary()}; registration {res.registration:.5f} "
          f"(identity {res.registration_identity:.5f})")
    if authors:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ra = tg.solve_transport(P, Q, tg.TransportSettings(weighting="authors"))
        print(f"  authors' weighting: folds {ra.folds} ({100 * ra.folds / (s.grid_size - 1) ** 2:.1f}% of cells), "
              f"min Jacobian {ra.min_jacobian:.2f}, registration {ra.registration:.5f}, time {ra.time_s:.2f} s")
        print(f"  registration default / authors: {res.registration / ra.registration:.3f} (< 1 is better)")
    return med


SHARED_NAMES = ("paving_stones_130", "facade_005", "metal_plates_006", "mossy_bricks_075b",
                "wood_floor_040", "chainmail_004")


def forward_floor(P: np.ndarray, Q: np.ndarray, area_bound: float = 4.0, crushed: float = 0.03,
                  crushed_det: float = 0.05, samples: int = 768) -> float:
    """The least forward term (mean distance of the moved P to Q) that any map whose area ratio stays in
    [1/area_bound, area_bound] on all but ``crushed`` of the area can reach, for a source spread evenly.

    The bathtub principle: the moved points' density is 1/det J, within [1/c, c], and integrates to 1,
    so the mean of the distance D to Q is least with density c on the area nearest Q (area 1/(c + 1))
    and 1/c on the rest; the allowance sits at 1/crushed_det (the α-path margin) nearest of all. It
    needs no smoothness, anisotropy bound nor fold-freeness: it holds for any map, ours or the authors'
    held to the bounds. Dense sources are nearly even at this scale: the floor is scaled by P's real
    identity forward term over the even source's (within 2% on the shared sets).
    """
    from scipy.spatial import cKDTree

    g = (np.arange(samples) + 0.5) / samples
    Y = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    tree = cKDTree(Q)
    D = np.sort(tree.query(Y, workers=-1)[0])
    cum = np.concatenate([[0.0], np.cumsum(D)]) / len(D)   # ∫ D over the nearest k samples' area
    c, lo = area_bound, 1.0 / area_bound
    levels = ((1.0 / crushed_det, crushed), (c, None))      # (density, source mass it may carry)
    pos, mass, total = 0, 0.0, 0.0
    for rho, cap in levels:
        # the area this density can fill: its mass cap, or what leaves 1/c for the rest of the square
        fill = (1.0 - mass - lo * (1.0 - pos / len(D))) / (rho - lo)
        k = int(round(max(0.0, min(fill, cap / rho if cap is not None else fill)) * len(D)))
        total += rho * (cum[pos + k] - cum[pos])
        mass += rho * k / len(D)
        pos += k
    total += lo * (cum[-1] - cum[pos])
    return total / D.mean() * float(tree.query(P, workers=-1)[0].mean())


def projected_onto_bounds(target: np.ndarray) -> np.ndarray:
    """A grid made admissible: the step from the identity to ``target`` projected onto the defaults'
    α-path and distortion bounds, by the same per-vertex projection every solver step goes through."""
    from matmorpher.matmorpher_addon.transport.fold_free import path_safe_step
    from matmorpher.matmorpher_addon.transport.grid_geometry import identity_grid
    from matmorpher.matmorpher_addon.transport.settings import distortion_bounds

    s = tg.TransportSettings()
    N = target.shape[0]
    v, _ = path_safe_step(identity_grid(N).reshape(-1, 2), target.reshape(-1, 2), N, s.fold_margin,
                          distortion_bounds(s))
    return v.reshape(N, N, 2)


def all_pairs(both_directions: bool = True, channels=("height",), markdown: bool = False) -> None:
    """The default transport on every pair of shared sets, both directions: fold-free along the α path,
    distortion, registration against the identity, against the authors' (folding) weighting, against
    the authors' grid projected onto the same bounds (the nearest admissible grid along its own step)
    and the floor any map within the issue's area range allows (:func:`forward_floor`), over the authors'."""
    import itertools

    from matmorpher.matmorpher_addon.transport.grid_geometry import distortion_report
    from matmorpher.matmorpher_addon.transport.grid_geometry import evaluate_grid

    source = PairPoints(channels)
    if not source.available(SHARED_NAMES):
        print("all pairs: shared materials unavailable")
        return
    pairs = list(itertools.combinations(SHARED_NAMES, 2))
    if both_directions:
        pairs += [(b, a) for a, b in pairs]
    rows, lines = [], []
    print(f"  {'pair':40s} {'path folds':>10s} {'path min J':>10s} {'in [1/4,4]':>10s} {'aniso p99':>9s} "
          f"{'reg/identity':>12s} {'reg/authors':>11s} {'reg/projected':>13s} {'floor/authors':>13s} {'time':>6s}")
    sizes = []
    for a, b in pairs:
        P, Q = source.pair(a, b)
        sizes.append((len(P), len(Q)))
        r = tg.solve_transport(P, Q)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ra = tg.solve_transport(P, Q, tg.TransportSettings(weighting="authors"))
        reg_projected = tg.symmetric_registration(evaluate_grid(projected_onto_bounds(ra.target), P), Q)
        # the least symmetric registration any map within [1/4, 4] (3% spared) allows: the forward floor
        # with a perfect reverse term
        floor = 0.5 * forward_floor(P, Q) / ra.registration
        d = r.distortion
        da = distortion_report(ra.target)
        row = (d.path_folds, d.path_min_jacobian, d.area_in_range, d.anisotropy_p99,
               r.registration / r.registration_identity, r.registration / ra.registration,
               r.registration / reg_projected, r.time_s, floor)
        rows.append(row)
        print(f"  {a + ' -> ' + b:40s} {row[0]:10d} {row[1]:10.3f} {100 * row[2]:9.1f}% {row[3]:9.2f} "
              f"{row[4]:12.3f} {row[5]:11.3f} {row[6]:13.3f} {row[8]:13.2f} {row[7]:5.2f}s   (authors: "
              f"{100 * da.area_in_range:.0f}% in range, anisotropy p99 {da.anisotropy_p99:.0f}, "
              f"{da.path_folds} path folds)", flush=True)
        lines.append(f"| {a} → {b} | {row[1]:.3f} | {100 * row[2]:.1f}% | {row[3]:.2f} | {row[4]:.3f} | "
                     f"{row[5]:.3f} | {row[6]:.3f} | {row[8]:.2f} | {100 * da.area_in_range:.0f}%, {da.anisotropy_p99:.0f}, "
                     f"{da.path_folds:,} |")
    r = np.array(rows)
    n = len(rows)
    print(f"  goals: 0 grids with a path fold: {int((r[:, 0] > 0).sum())} of {n} fold; path min J >= 0.05: "
          f"min {r[:, 1].min():.3f}; >= 97% in [1/4, 4]: min {100 * r[:, 2].min():.1f}%; anisotropy p99 <= 8: "
          f"max {r[:, 3].max():.2f}")
    print(f"        registration <= 0.6x identity: {int((r[:, 4] <= 0.6).sum())} of {n} (goal: 2/3 of the pairs); "
          f"<= 1.5x the authors': {int((r[:, 5] <= 1.5).sum())} of {n} (worst {r[:, 5].max():.2f}, median "
          f"{np.median(r[:, 5]):.2f}); median time {np.median(r[:, 7]):.2f} s")
    print(f"        against the authors' grid projected onto the same bounds: better on {int((r[:, 6] < 1).sum())} "
          f"of {n} (ratios {r[:, 6].min():.2f}–{r[:, 6].max():.2f}, median {np.median(r[:, 6]):.2f})")
    over = r[:, 5] > 1.5
    print(f"        the floor of any map within [1/4, 4] (3% spared, a perfect reverse term), over the authors': "
          f"above 1.5 on {int((r[:, 8] > 1.5).sum())} of {n}; on the {int(over.sum())} directions over 1.5x, "
          f"the floor is {r[over, 8].min() if over.any() else 0:.2f}–{r[over, 8].max() if over.any() else 0:.2f}"
          f" and the defaults {r[over, 5].min() if over.any() else 0:.2f}–{r[over, 5].max() if over.any() else 0:.2f}")
    if both_directions:
        # each unordered pair's better direction, each measured in its own direction (its source's
        # points onto its target's): not the figure of a morph A -> B, whose grid is measured A -> B
        half = n // 2
        best = np.minimum(r[:half, 5], r[half:, 5])
        sparse_first = np.array([p <= q for p, q in sizes[:half]])
        sparse_better = np.where(sparse_first, r[:half, 5] <= r[half:, 5], r[half:, 5] <= r[:half, 5])
        print(f"        per unordered pair, the better of its two directions: <= 1.5x the authors' on "
              f"{int((best <= 1.5).sum())} of {half} (worst {best.max():.2f}); the sparser point set as the "
              f"source is the better direction on {int(sparse_better.sum())} of {half}")
    if markdown:
        print("\n".join(["", "README rows (path min J, in [1/4, 4], anisotropy p99, registration / identity, / authors', "
                          "/ authors' projected, floor / authors'; authors': in range, anisotropy p99, path-folding triangles):"] + lines))


def against(other_checkout: str, P: np.ndarray, Q: np.ndarray, rounds: int) -> None:
    """Old, new, old solves of P → Q in one process, the other checkout imported under another name."""
    import importlib
    import tempfile

    root = Path(other_checkout).resolve()
    # the transport package is matmorpher_addon/transport (matmorpher_addon/transport_grid before the
    # pipeline layout)
    package = next((name for name in ("transport", "transport_grid") if (root / "matmorpher_addon" / name).is_dir()),
                   None)
    if package is None:
        print(f"--against {other_checkout}: not a checkout of this project (no matmorpher_addon/transport)")
        return
    link_dir = Path(tempfile.mkdtemp(prefix="matmorpher-against-"))
    link = link_dir / "matmorpher_against"
    link.symlink_to(root, target_is_directory=True)
    sys.path.insert(0, str(link_dir))
    try:   # the link stays until the last solve: Numba loads and saves its cached kernels through it
        old = importlib.import_module(f"matmorpher_against.matmorpher_addon.{package}")
        old.solve_transport(P, Q)   # compile / load both versions' kernels first
        tg.solve_transport(P, Q)
        t_old, t_new, ratios = [], [], []
        for _ in range(rounds):
            a = old.solve_transport(P, Q).time_s
            b = tg.solve_transport(P, Q).time_s
            c = old.solve_transport(P, Q).time_s
            t_old += [a, c]
            t_new.append(b)
            ratios.append(b / (0.5 * (a + c)))
    finally:
        sys.path.remove(str(link_dir))
        link.unlink()
        link_dir.rmdir()
    print(f"A/B against {root} ({rounds} rounds of old, new, old in one process): this code / that one "
          f"{np.median(ratios):.3f} (median paired ratio; quartiles {np.percentile(ratios, 25):.3f}–"
          f"{np.percentile(ratios, 75):.3f}); medians {np.median(t_new):.2f} s here, {np.median(t_old):.2f} s there")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--synthetic", action="store_true", help="use synthetic curve points, not material contours")
    ap.add_argument("--skip-80k", action="store_true")
    ap.add_argument("--all-pairs", action="store_true",
                    help="also solve every pair of the six shared sets (1K contours), both directions")
    ap.add_argument("--channels", default="height",
                    help="contour channels of --all-pairs: height (the issue's figures), auto (the default of "
                         "`matmorpher morph`), or names joined by commas")
    ap.add_argument("--markdown", action="store_true", help="--all-pairs also prints its rows as README table rows")
    ap.add_argument("--against", metavar="DIR",
                    help="also time the 46k + 49k solve against another checkout of the project, in this process")
    args = ap.parse_args(argv)
    try:
        load = os.getloadavg()[0]
        print(f"machine: {os.cpu_count()} CPUs, load average {load:.1f} (shared machine: timings are noisy)")
    except OSError:
        pass
    pts = None if args.synthetic else material_points(("paving_stones_130", "metal_plates_006"), (46000, 49000))
    if pts is None:
        print("  (material contours unavailable: synthetic curve points)")
        pts = [synthetic_curves(46000, 1), synthetic_curves(49000, 2)]
    run_case("transport ~46k + 49k", pts[0], pts[1], args.runs, GOAL_S)
    if args.against:
        against(args.against, pts[0], pts[1], max(3, args.runs * 2))
    if not args.skip_80k:
        pts = None if args.synthetic else material_points(("facade_005", "wood_floor_040"), (80000, 80000))
        if pts is None:
            pts = [synthetic_curves(80000, 3), synthetic_curves(80000, 4)]
        run_case("transport 80k + 80k", pts[0], pts[1], max(1, args.runs // 2), GOAL_80K_S)
    if args.all_pairs:
        print("all pairs of the shared sets, both directions (N=128, T=10, default settings):")
        channels = args.channels if args.channels == "auto" else tuple(args.channels.split(","))
        all_pairs(channels=channels, markdown=args.markdown)
    return 0


if __name__ == "__main__":
    sys.exit(main())
