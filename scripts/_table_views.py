"""Two views of the robot's half of the table, from above and from the side, with the arm's mount: the axes the
pictures of hitting points are drawn on (scripts/make_library.py, scripts/plot_hit_points.py)."""

from __future__ import annotations


def table_views(cfg, figsize: tuple[float, float]):
    """(figure, top axes (x, y), side axes (y, z)) with the table's half and the mount drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, side) = plt.subplots(1, 2, figsize=figsize)
    t = cfg.table
    top.add_patch(plt.Rectangle((-t.width / 2, -t.length / 2), t.width, t.length / 2, color="#2a6f4e", alpha=0.25))
    side.add_patch(plt.Rectangle((-t.length / 2, 0), t.length / 2, t.height, color="#2a6f4e", alpha=0.25))
    mx, my, mz = cfg.robot.mount_pos
    top.plot(mx, my, "ks", label="arm mount")
    side.plot(my, mz, "ks")
    return fig, top, side
