"""`wam-tt learn --task cup`: the command's side of a Ball-in-a-Cup learning run (tasks/cup_learning.py)."""

from __future__ import annotations

from pathlib import Path

import typer

from wam_tt.cli_options import LazyProgress, fail, sigterm_as_interrupt


def learn_cup(out: Path, rollouts: int, seed: int, resume: bool, config: list[Path] | None,
              overrides: list[str] | None) -> None:
    from wam_tt import config as config_mod
    from wam_tt.config import ConfigError
    from wam_tt.evaluation import EvalError, format_rate
    from wam_tt.tasks import cup_learning

    try:
        spec = cup_learning.CupLearnSpec(config_mod.load(config, overrides or []), seed=seed, rollouts=rollouts)
        cup_learning.check_spec(spec)
    except (ConfigError, cup_learning.CupLearnError) as exc:
        fail(str(exc))
    progress = LazyProgress("info")

    def on_progress(phase: str, done: int, total: int, rows: list[dict]) -> None:
        last = rows[-cup_learning.REGULAR_WINDOW:]
        info = (f"return {sum(r['return'] for r in last) / len(last):.3f}  caught {sum(r['caught'] for r in rows)}"
                if last else "")
        progress.update(phase, done, total, info=info)

    try:
        with sigterm_as_interrupt():
            summary = cup_learning.learn(spec, out, resume=resume, on_progress=on_progress)
    except (ConfigError, cup_learning.CupLearnError, EvalError) as exc:
        progress.stop()
        fail(str(exc))
    progress.stop()
    if summary is None:
        typer.echo(f"interrupted (checkpoint in {out}); continue with --resume", err=True)
        raise typer.Exit(130)
    first, regular = summary["first_success_rollout"], summary["regular_success_rollout"]
    typer.echo(f"{summary['rollouts']} rollouts: first success {f'at rollout {first}' if first else 'none'}, "
               f"regular success {f'from rollout {regular}' if regular else 'not reached'}")
    typer.echo(f"  final policy over {summary['eval_trials']} trials: caught {format_rate(summary['final_success'])}")
    typer.echo(f"  imitation alone, same trials:  caught {format_rate(summary['imitation_success'])}")
    typer.echo(f"wrote {out} (policy: {out / cup_learning.POLICY_FILE})")
