"""Where the robot hit: the planned hitting points of an evaluation, coloured by the strike of the library.

    python scripts/plot_hit_points.py DIR [--out PNG] [--title TEXT]

Reads DIR/trials.jsonl (wam-tt eval) and DIR/config.toml, and draws every trial's planned hitting point (the
predicted ball at the hit) from above and from the side, over the table and the arm's mount: coloured by the
strike with the largest share in the stroke, filled where the ball was returned, hollow where it was not.
Prints how many trials each strike played and their return rate.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from wam_tt import evaluation

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _table_views import table_views


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="an evaluation directory (wam-tt eval --out)")
    parser.add_argument("--out", type=Path, default=None, help="PNG (default: RUN/hit_points.png)")
    parser.add_argument("--title", default=None)
    args = parser.parse_args()
    try:
        records = [json.loads(line) for line in (args.run / "trials.jsonl").read_text().splitlines() if line]
        _, cfg = evaluation.read_config_file(args.run / "config.toml")
    except (OSError, ValueError, evaluation.EvalError) as exc:
        parser.exit(2, f"plot_hit_points.py: '{args.run}' is not a readable evaluation: {exc}\n")
    names = [Path(p).stem for p in (cfg.strategy.library or (cfg.strategy.demonstration,))]
    struck = [r for r in records if r.get("hit_point") and r.get("strike_shares")]
    if not struck:
        parser.exit(2, f"plot_hit_points.py: no trial of '{args.run}' records a stroke with its hitting point\n")

    fig, top, side = table_views(cfg, (12, 5))
    from matplotlib import pyplot as plt

    colours = plt.get_cmap("tab10")
    print(f"{'strike':10s} {'trials':>7s} {'returned':>9s}")
    for k, name in enumerate(names):
        mine = [r for r in struck if int(np.argmax(r["strike_shares"])) == k]
        if not mine:
            continue
        for returned in (True, False):
            pts = np.array([r["hit_point"] for r in mine if bool(r["returned"]) == returned]).reshape(-1, 3)
            style = {"color": colours(k % 10), "s": 14}
            style.update({"label": f"{name} ({len(mine)})"} if returned else {"facecolors": "none"})
            if not returned:
                style["edgecolors"] = style.pop("color")
            top.scatter(pts[:, 0], pts[:, 1], **style)
            side.scatter(pts[:, 1], pts[:, 2], **{k2: v for k2, v in style.items() if k2 != "label"})
        print(f"{name:10s} {len(mine):7d} {sum(r['returned'] for r in mine) / len(mine):9.1%}")
    top.set(xlabel="x [m]", ylabel="y [m]", aspect="equal", title="hitting points from above")
    side.set(xlabel="y [m]", ylabel="z [m]", aspect="equal", ylim=(0.5, 1.9), title="from the side")
    top.legend(fontsize=7, loc="upper left", ncol=2)
    returned = sum(r["returned"] for r in records)
    fig.suptitle(args.title or f"{args.run.name}: {len(records)} trials, {returned} returned (filled); "
                 "colour: the strike with the largest share")
    fig.tight_layout()
    out = args.out or args.run / "hit_points.png"
    evaluation.save_figure(fig, out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
