"""`build_report`: read every eval folder, compute tables and verdicts, write the report folder.

Everything is read and checked before anything is written; the folder is then built under a
temporary name and renamed into place (`corract.data.atomic.atomic_dir`), so a bad input or a
crash leaves the previous report as it was. With a tracking URI the folder (tables, figures,
summary) is logged as the artifacts of one MLflow run, `report-<profile>`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd

from corract.data.atomic import atomic_dir
from corract.report import figures as fig
from corract.report import markdown
from corract.report.claims import (
    NOT_REPRODUCED,
    REPRODUCES,
    competence,
    evaluate_claims,
    missing_text,
)
from corract.report.curves import load_curves
from corract.report.load import ReportInputError, load_eval_dir
from corract.report.seeds import load_seed_sweeps, spread
from corract.report.tables import (
    headline,
    oscillation_markdown,
    oscillation_table,
    success_markdown,
    success_table,
)


def _limits(path: Path | None) -> dict[str, Any] | None:
    if path is None or not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ReportInputError(f"{path}: not valid JSON: {err}") from err


def limits_disagreement(run: Any, limits: dict[str, float]) -> str | None:
    """A note when strict success in `run` is not relaxed success with MASD within `limits`
    (the eval ran with other limits than these params give)."""
    e = run.episodes
    ok = pd.Series(True, index=e.index)
    for j, lim in limits.items():
        ok &= e[f"masd_{j}"] <= lim
    bad = int((e["success"] != (e["relaxed_success"] & ok)).sum())
    if not bad:
        return None
    return (
        f"{run.path}: strict success of {bad} of {run.n} episodes disagrees with MASD limits "
        f"{limits} (params sim.masd_limits): evaluated with other limits?"
    )


def _figures(ctx: dict[str, Any], tmp: Path, wheel_torque: float) -> dict[str, dict[str, Any]]:
    runs = ctx["runs"]
    figs, plots = tmp / "figures", tmp / "plots"
    out: dict[str, dict[str, Any]] = {}
    grids: list[pd.DataFrame] = []

    def grid(scenario: str, policies: list[str] | None) -> list[Path]:
        table = fig.grid_cells(runs, scenario)
        grids.append(table)
        return fig.grid_map(table, scenario, figs, policies)

    jobs = {
        "radar": lambda: fig.radar(ctx["success"], figs),
        "trajectory clusters": lambda: fig.clusters(runs, figs, plots),
        "torque at closure": lambda: fig.torque(runs, figs),
        "Monte Carlo success map": lambda: grid("monte_carlo", None),
        "grayscale heat maps": lambda: grid("grayscale", ["act", "corract"]),
        "reaction torque": lambda: fig.reaction(runs, wheel_torque, figs),
        "learning curves": lambda: fig.learning(ctx["curves"], figs, plots),
    }
    for name, job in jobs.items():
        try:
            files = job()
        except fig.Skip as why:
            out[name] = {"skipped": str(why)}
        else:
            out[name] = {"files": [str(p.relative_to(tmp)) for p in files]}
    if grids:
        pd.concat(grids, ignore_index=True).to_csv(plots / "grid_cells.csv", index=False)
    return out


def build_report(
    eval_dir: str | Path,
    out: str | Path,
    params: Any,
    *,
    models_dir: str | Path | None = None,
    limits_path: str | Path | None = None,
    sweeps_dir: str | Path | None = None,
    tracking_uri: str | None = None,
    log: bool = True,
) -> dict[str, Any]:
    """Write the report folder `out` (see the package docstring); return summary.json's data.

    `sweeps_dir`: the sweeps' manifests; a seeds sweep there gives the spread across training
    seeds (corract.report.seeds), which C1 then uses. `tracking_uri`: where learning curves are
    read from and, with `log`, the report run goes.
    """
    eval_dir, out = Path(eval_dir), Path(out)
    runs, notes = load_eval_dir(eval_dir)
    limits = dict(params.sim.masd_limits)
    notes += [n for n in (limits_disagreement(r, limits) for r in runs.values()) if n]
    profiles = sorted({str(r.metrics["profile"]) for r in runs.values() if "profile" in r.metrics})
    if len(profiles) > 1:
        notes.append(f"evaluations of different profiles are mixed: {profiles}")
    profile = profiles[0] if len(profiles) == 1 else params.profile
    rates = sorted({float(h) for r in runs.values() for h in r.episodes["control_hz"].unique()})
    models_dir = Path(models_dir or params.paths.models_dir)
    limits_path = Path(limits_path) if limits_path else None
    expected = [(p, s) for p in params.eval.policies for s in params.eval.scenarios]
    seeds, seed_notes = load_seed_sweeps(sweeps_dir, profile)
    notes += seed_notes
    ctx: dict[str, Any] = {
        "eval_dir": str(eval_dir),
        "runs": runs,
        "notes": notes,
        "profiles": profiles,
        "control_hz": ", ".join(f"{h:g} Hz" for h in rates) or "-",
        "masd_limits": limits,
        "wheel_torque": float(params.spacecraft.wheel_torque),
        "limits": _limits(limits_path),
        "limits_path": str(limits_path),
        "missing": [f"{p} on {s}" for p, s in expected if (p, s) not in runs],
        "success": success_table(runs),
        "oscillation": oscillation_table(runs),
        "seeds": seeds,
        "claims": evaluate_claims(runs, seeds),
        "competence": competence(runs),
        "curves": load_curves(tracking_uri, profile, models_dir),
    }
    ctx["success_md"] = success_markdown(ctx["success"])
    ctx["oscillation_md"] = oscillation_markdown(ctx["oscillation"])
    summary = {
        "profile": profile,
        "eval_dir": str(eval_dir),
        "evaluated": len(runs),
        "missing": missing_text(ctx["missing"]),
        "results": headline(runs),
        "claims": {v.claim: v.text for v in ctx["claims"]},
        "claims_reproduced": sum(v.status == REPRODUCES for v in ctx["claims"]),
        "claims_not_reproduced": sum(v.status == NOT_REPRODUCED for v in ctx["claims"]),
        "competence": {p.label: f"{p.status}: {p.detail}" for p in ctx["competence"]},
        "across_seeds": {
            f"{p}/{sc}": {
                "seeds": r.n,
                "mean": r.mean,
                "std": r.std,
                "ci95": list(r.ci),
                "per_seed": dict(zip(r.seeds, r.rates, strict=True)),
                **{m: spread(v)[0] for m, v in r.values.items()},
            }
            for (p, sc), r in seeds.items()
        },
    }
    with atomic_dir(out) as tmp:
        (tmp / "figures").mkdir()
        (tmp / "plots").mkdir()
        s, o = ctx["success"], ctx["oscillation"]
        s.to_csv(tmp / "success.csv", index=False)
        o.to_csv(tmp / "oscillation.csv", index=False)
        (tmp / "success.md").write_text("# Success\n\n" + ctx["success_md"])
        (tmp / "oscillation.md").write_text("# Oscillation\n\n" + ctx["oscillation_md"])
        label = s["scenario"] + "/" + s["policy"]
        pd.DataFrame(
            {
                "label": label,
                "strict_pct": s["success_pct"],
                "relaxed_pct": s["relaxed_pct"],
                "paper_strict_pct": s["paper_success_pct"],
            }
        ).to_csv(tmp / "plots" / "success.csv", index=False)
        pd.DataFrame(
            {
                "label": o["scenario"] + "/" + o["policy"],
                "masd_mean": o["masd_mean"],
                "jerk_mean": o["jerk_mean"],
            }
        ).to_csv(tmp / "plots" / "oscillation.csv", index=False)
        ctx["figures"] = _figures(ctx, tmp, ctx["wheel_torque"])
        summary["figures"] = {
            k: ",".join(v.get("files", [])) or "skipped" for k, v in ctx["figures"].items()
        }
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        (tmp / "claims.json").write_text(
            json.dumps([v.to_dict() for v in ctx["claims"]], indent=2) + "\n"
        )
        (tmp / "REPORT.md").write_text(markdown.render(ctx))
    if tracking_uri and log:
        _track(tracking_uri, profile, out, summary)
    return summary


def _track(uri: str, profile: str, out: Path, summary: dict[str, Any]) -> None:
    import mlflow

    from pipeline import tracking

    tracking.ensure_experiment(uri)
    mlflow.set_tracking_uri(uri)
    mlflow.set_experiment(tracking.EXPERIMENT)
    with mlflow.start_run(run_name=f"report-{profile}"):
        mlflow.set_tags(
            {
                "kind": "report",
                "profile": profile,
                "git_commit": tracking.git_commit() or "unknown",
                **{f"claim.{k}": v[:5000] for k, v in summary["claims"].items()},
            }
        )
        metrics = {}
        for policy, by_s in summary["results"].items():
            for scenario, m in by_s.items():
                for key in ("success", "relaxed_success", "masd_mean", "rms_jerk_mean"):
                    metrics[f"{key}/{policy}/{scenario}"] = float(m[key])
        if metrics:
            mlflow.log_metrics(metrics)
        mlflow.log_artifacts(str(out))
