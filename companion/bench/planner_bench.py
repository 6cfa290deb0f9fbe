"""``veg bench planner``: grid shortest paths, ours vs skimage vs the pure-Python reference.

Grids of 100², 1000² and 2000² cells, two kinds each: a seeded SITL maze (its ground-truth
walls rasterised onto the grid) and seeded random obstacles (25 % of the cells), start and
goal in opposite corners. Timed, same process, median of repeats: our compiled Dijkstra and
A* (no corner cutting, the vehicle's rule; and with corner cutting, the moves of skimage),
skimage.graph.MCP_Geometric (the field's library; its diagonal may cut corners), and the
pure-Python heapq Dijkstra (on 100² and 1000² only: on 2000² it takes minutes). Costs are
compared for equality where the move sets are the same. Target (issue 7): our planner no
slower than skimage on 1000² with equal cost. Writes results/bench/planner.json and .png.
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from companion.bench.results import RESULTS_DIR, print_provenance, print_table, write_result
from companion.mapping.planner import shortest_path
from companion.mapping.reference import reference_dijkstra


def maze_grid(n: int, seed: int) -> tuple[np.ndarray, tuple[int, int], tuple[int, int]]:
    """An n x n grid of a seeded SITL maze (corridors ~10 cells wide at every size)."""
    from sitl.worlds import maze

    k = max(2, n // 10)
    w = maze(seed, cells=(k, k), cell_m=1.5)
    grid = w.occupancy(w.size_m[0] / n)[:n, :n]
    cell = w.size_m[0] / n
    start = (int(w.start[0] / cell), int(w.start[1] / cell))
    goal = (int(w.goal[0] / cell), int(w.goal[1] / cell))
    return grid, start, goal


def random_grid(n: int, seed: int, density: float = 0.25
                ) -> tuple[np.ndarray, tuple[int, int], tuple[int, int]]:
    """An n x n grid with seeded random obstacles, corners kept free."""
    g = np.random.default_rng(seed).random((n, n)) < density
    g[:3, :3] = False
    g[-3:, -3:] = False
    return g, (1, 1), (n - 2, n - 2)


def _timed(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _skimage_cost(grid, start, goal) -> float:
    from skimage.graph import MCP_Geometric

    costs = np.where(grid, np.inf, 1.0)
    cum, _ = MCP_Geometric(costs).find_costs([start], [goal])
    return float(cum[goal])


def run(quick: bool = False, seed: int = 0) -> dict[str, float]:
    """Measure, print the table, write ``results/bench/planner.json`` and a figure."""
    sizes = (100, 1000) if quick else (100, 1000, 2000)
    repeats = 3 if quick else 5
    m: dict[str, float] = {}
    rows = []
    shown = None
    for n in sizes:
        for kind, make in (("maze", maze_grid), ("random", random_grid)):
            grid, start, goal = make(n, seed)
            tag = f"{kind}{n}"
            res = {}
            for name, fn in (
                ("dijkstra", lambda g=grid, s=start, e=goal: shortest_path(g, s, e, "dijkstra")),
                ("astar", lambda g=grid, s=start, e=goal: shortest_path(g, s, e, "astar")),
                ("astar_cornercut", lambda g=grid, s=start, e=goal: shortest_path(
                    g, s, e, "astar", corner_cut=True)),
                ("dijkstra_cornercut", lambda g=grid, s=start, e=goal: shortest_path(
                    g, s, e, "dijkstra", corner_cut=True)),
            ):
                t, p = _timed(fn, repeats)
                res[name] = (t, math.inf if p is None else p.cost_cells)
                if name == "astar" and n == 1000 and kind == "maze":
                    shown = (grid, p)
            t, c = _timed(lambda g=grid, s=start, e=goal: _skimage_cost(g, s, e), repeats)
            res["skimage_mcp"] = (t, c)
            if n <= 1000 and not (quick and n > 100):
                t, c = _timed(lambda g=grid, s=start, e=goal: reference_dijkstra(g, s, e), 1)
                res["python_reference"] = (t, c)
            for name, (t, c) in res.items():
                m[f"{tag}_{name}_s"] = t
                m[f"{tag}_{name}_cost_cells"] = c
            m[f"{tag}_cost_equal_skimage"] = int(
                abs(res["astar_cornercut"][1] - res["skimage_mcp"][1]) < 1e-6
                and abs(res["dijkstra_cornercut"][1] - res["skimage_mcp"][1]) < 1e-6)
            if "python_reference" in res:
                m[f"{tag}_cost_equal_reference"] = int(
                    abs(res["dijkstra"][1] - res["python_reference"][1]) < 1e-6
                    and abs(res["astar"][1] - res["python_reference"][1]) < 1e-6)
            ref = res.get("python_reference", (math.nan, math.nan))
            rows.append([f"{kind} {n}²", res["dijkstra"][0] * 1e3, res["astar"][0] * 1e3,
                         res["astar_cornercut"][0] * 1e3, res["skimage_mcp"][0] * 1e3,
                         ref[0] * 1e3, res["astar"][1], res["skimage_mcp"][1],
                         "yes" if m[f"{tag}_cost_equal_skimage"] else "NO"])
    m["target_1000_astar_le_skimage"] = int(all(
        m[f"{k}1000_astar_s"] <= m[f"{k}1000_skimage_mcp_s"] for k in ("maze", "random")))
    print_table(
        "veg bench planner: time in ms (median) and path cost in cells",
        ["grid", "Dijkstra", "A*", "A* corner-cut", "skimage MCP", "pure Python",
         "cost A*", "cost skimage", "same cost*"], rows)
    print("* corner-cut A*/Dijkstra vs skimage (the same move set); without corner cutting our"
          " cost is >= skimage's.")
    path = write_result("planner", m, seed)
    _figure(rows, shown, RESULTS_DIR / "bench" / "planner.png")
    print_provenance(seed, path)
    return m


def _figure(rows, shown, out) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 5))
    labels = [r[0] for r in rows]
    names = ["Dijkstra", "A*", "A* corner-cut", "skimage MCP", "pure Python"]
    x = np.arange(len(rows))
    for i, name in enumerate(names):
        vals = [r[1 + i] for r in rows]
        ax.bar(x + (i - 2) * 0.16, [v if math.isfinite(v) else 0 for v in vals], 0.16,
               label=name)
    ax.set_yscale("log")
    ax.set_xticks(x, labels, rotation=20)
    ax.set_ylabel("time [ms] (log)")
    ax.set_title("shortest path, start to opposite corner")
    ax.legend(fontsize=8)
    if shown is not None:
        grid, p = shown
        ax2.imshow(grid, cmap="Greys", origin="lower")
        if p is not None:
            ax2.plot(p.cells[:, 1], p.cells[:, 0], "r-", lw=1)
        ax2.set_title("maze 1000²: A* path")
        ax2.set_xlabel("east [cells]")
        ax2.set_ylabel("north [cells]")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
