"""REPORT.md: what ran, the tables, the figures and the verdicts on C1-C6, all from the data."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from corract.report import claims as claims_mod
from corract.report.curves import Curves
from corract.report.load import EvalRun
from corract.report.seeds import SEED_METRICS
from corract.report.tables import md_table, ordered_keys

Runs = dict[tuple[str, str], EvalRun]


def _fmt_s(seconds: float | None) -> str:
    if seconds is None or not math.isfinite(seconds):
        return "-"
    return f"{seconds / 60:.1f} min" if seconds >= 120 else f"{seconds:.0f} s"


def _seeds(run: EvalRun) -> str:
    s = np.sort(run.episodes["seed"].unique())
    return f"{s[0]}" if len(s) == 1 else f"{s[0]}..{s[-1]} ({len(s)})"


def runs_table(runs: Runs) -> str:
    headers = ["policy", "scenario", "profile", "episodes", "cells", "seeds", "checkpoint"]
    headers += ["latency ms (steps)", "episode time (sum)", "workers", "elapsed (est.)"]
    rows = []
    for key in ordered_keys(runs):
        run = runs[key]
        e, m = run.episodes, run.metrics
        cells = sorted(e["cell"].unique())
        wall = float(e["wall_seconds"].sum()) if "wall_seconds" in e else None
        workers = m.get("workers")
        lat = "-"
        if "latency_ms" in e:
            lat = f"{e['latency_ms'].iloc[0]:.0f}"
            if "latency_steps" in e:
                lat += f" ({int(e['latency_steps'].iloc[0])})"
        ckpt = ",".join(sorted(e["checkpoint_hash"].unique())) if "checkpoint_hash" in e else "-"
        rows.append(
            [
                run.policy,
                run.scenario,
                str(m.get("profile", "-")),
                str(run.n),
                "-" if cells == [-1] else str(len(cells)),
                _seeds(run),
                ckpt or "-",
                lat,
                _fmt_s(wall),
                str(workers or "-"),
                _fmt_s(wall / workers if wall is not None and workers else None),
            ]
        )
    return md_table(headers, rows)


def training_table(curves: Curves) -> str:
    if not curves.finals and not curves.runs:
        return "No training summaries (models/<policy>.json) or MLflow training runs found.\n"
    headers = ["policy", "profile", "epochs", "steps", "samples/s", "wall", "train loss"]
    headers += ["val loss", "MLflow run"]
    rows = []
    for policy in dict.fromkeys([*curves.finals, *curves.runs]):
        f = curves.finals.get(policy, {})

        def g(k: str, fmt: str, f: dict = f) -> str:
            v = f.get(k)
            return "-" if v is None else f"{v:{fmt}}"

        rows.append(
            [
                policy,
                str(f.get("profile", "-")),
                g("epochs", "d"),
                g("steps", "d"),
                g("samples_per_s", ".1f"),
                _fmt_s(f.get("wall_s")),
                g("train_loss", ".4g"),
                g("val_loss", ".4g"),
                curves.runs.get(policy, "-"),
            ]
        )
    return md_table(headers, rows)


def claims_section(verdicts: list[claims_mod.Verdict]) -> str:
    lines = []
    for v in verdicts:
        lines += [f"### {v.claim}: {v.statement}", "", f"**Verdict: {v.text}.**", ""]
        lines += [f"Method: {v.method}.", ""]
        for p in v.parts:
            why = f" ({p.reason})" if p.reason else ""
            lines.append(f"- {p.label}: {p.status}{why}; {p.detail}")
        for e in v.evidence:
            lines.append(f"- evidence: {e}")
        if v.missing:
            lines.append(f"- missing: {claims_mod.missing_text(v.missing)}")
        lines.append("")
    return "\n".join(lines)


def _seed_mean(values: tuple[float, ...] | None) -> str:
    if not values or not np.isfinite(values).all():
        return "-"
    return f"{float(np.mean(values)):.3g}"


def seeds_section(seeds: dict) -> list[str]:
    """Strict success per training seed (corract.report.seeds), when a seeds sweep has run."""
    if not seeds:
        return []
    rows = []
    for (policy, scenario), r in sorted(seeds.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        lo, hi = r.ci
        triples = zip(r.seeds, r.rates, r.episodes, strict=True)
        per_seed = ", ".join(f"{s}: {100 * x:.0f}% ({n})" for s, x, n in triples)
        spread = f"{100 * r.std:.1f}" if r.n > 1 else "-"
        ci = f"[{100 * lo:.1f}, {100 * hi:.1f}]" if r.n > 1 else "-"
        means = [_seed_mean(r.values.get(m)) for m in SEED_METRICS]
        rows.append(
            [scenario, policy, str(r.n), per_seed, f"{100 * r.mean:.1f}", spread, ci, *means,
             ", ".join(r.sweeps)]
        )  # fmt: skip
    return [
        "## Across training seeds",
        "",
        "Strict success (%) of each training seed (`train.seed`; null is the profile's own, the "
        "pipeline's models) with its episode count, from the seeds sweeps' manifests "
        "(`results/sweeps/`); mean, std and 95% t interval across the seeds; the mean across "
        "seeds of each seed's mean MASD and RMS jerk (over the six joints, rad/s^2 and rad/s^3) "
        "and end-effector cluster divergence (m). C1-C5 compare these where corract and the "
        "baseline have 2 or more seeds.",
        "",
        md_table(
            [
                "scenario",
                "policy",
                "seeds",
                "per seed",
                "mean",
                "std",
                "95% interval",
                "MASD",
                "jerk",
                "divergence",
                "sweep",
            ],
            rows,
        ),
    ]


def competence_section(parts: list[claims_mod.Part]) -> list[str]:
    """How each policy's `standard` success compares with the paper's (claims.competence)."""
    if not parts:
        return []
    lines = ["## Competence", ""]
    lines += [f"- {p.label} on standard: {p.status}; {p.detail}" for p in parts]
    if any(p.status == "below the paper's" for p in parts):
        below = ", ".join(p.label for p in parts if p.status == "below the paper's")
        lines += [
            "",
            f"{below}: the 95% interval lies wholly below the paper's rate for the same policy. "
            "A verdict involving a policy weaker than the paper's own measures this training "
            "and this bench, not the method.",
        ]
    return [*lines, ""]


def render(ctx: dict[str, Any]) -> str:
    """The whole REPORT.md from the build's context (corract.report.build)."""
    runs: Runs = ctx["runs"]
    lim = ctx["masd_limits"]
    lines = [
        "# corract: reproduction report",
        "",
        f"Generated by `corract report` from `{ctx['eval_dir']}`. Every number and verdict below "
        "is computed from the eval outputs there; the paper's numbers come from "
        "`corract/report/paper.py` (its tables and text).",
        "",
        "## Verdicts",
        "",
        md_table(
            ["claim", "verdict"], [[f"{v.claim}: {v.statement}", v.text] for v in ctx["claims"]]
        ),
    ]
    lines += competence_section(ctx["competence"])
    lines += [
        "## What ran",
        "",
        f"- Profile(s) of the evaluations: {', '.join(ctx['profiles']) or 'unknown'}; "
        f"control rate {ctx['control_hz']}.",
        f"- Strict success needs MASD J1 <= {lim.get('j1')} and J2 <= {lim.get('j2')} rad/s^2 "
        "(params `sim.masd_limits`; paper 0.178 / 0.255). MASD is taken at the control rate, "
        "and the paper gives none: the same jitter reads rate^2 larger at a faster rate.",
        f"- Reaction wheels: {ctx['wheel_torque']:g} N m (params `spacecraft.wheel_torque`).",
    ]
    if ctx.get("limits"):
        for j, r in ctx["limits"].get("joints", {}).items():
            lines.append(
                f"- {j}: derived alpha_max {r.get('alpha_max_derived', float('nan')):.3f} rad/s^2 "
                f"(I_eq {r.get('equivalent_inertia_kgm2', float('nan')):.3f} kg m^2), paper "
                f"{r.get('alpha_max_paper')}, used {r.get('masd_limit_used')} "
                f"({ctx['limits_path']})"
            )
    lines.append(
        "- Elapsed time per evaluation is estimated as the episodes' summed wall time over the "
        "worker count."
    )
    lines += ["", runs_table(runs) if runs else "No evaluations found.\n"]
    lines += [
        "### Training",
        "",
        f"Source: {ctx['curves'].source}.",
        "",
        training_table(ctx["curves"]),
    ]
    lines += ["### Missing", ""]
    if ctx["missing"]:
        lines.append(
            "Expected by params `eval.policies` x `eval.scenarios` but not found: "
            + claims_mod.missing_text(ctx["missing"])
            + "."
        )
    else:
        lines.append("Nothing: every policy x scenario of params `eval` was evaluated.")
    for note in ctx["notes"]:
        lines.append(f"- {note}")
    lines += ["", "## Success", "", "Strict and relaxed success (%), 95% Wilson intervals "]
    lines[-1] += "(`success.csv`).\n"
    lines += [ctx["success_md"], *seeds_section(ctx.get("seeds") or {}), "## Oscillation", ""]
    lines.append(
        "Per episode MASD (rad/s^2) and RMS jerk (rad/s^3), the mean over the six arm joints and "
        "J1, J2 alone; averaged over episodes, 95% t intervals (`oscillation.csv`). `Hz`: the "
        "control rate they were measured at.\n"
    )
    lines += [ctx["oscillation_md"], "## Figures", ""]
    for name, entry in ctx["figures"].items():
        if "files" in entry:
            png = next(f for f in entry["files"] if f.endswith(".png"))
            lines += [f"### {name}", "", f"![{name}]({png})", ""]
        else:
            lines += [f"### {name}", "", f"Not drawn: {entry['skipped']}.", ""]
    lines += ["## Claims", "", claims_section(ctx["claims"])]
    lines += [
        "## How the verdicts are decided",
        "",
        "- Rates: Newcombe's 95% interval of the difference (hybrid Wilson score); above 0 "
        "reproduces, below 0 does not, else inconclusive.",
        "- Means (MASD, jerk, divergence): the 95% interval of the ratio of means (delta method "
        "on the log scale); C2 asks for a ratio above 1 against ACT and above "
        f"x{claims_mod.FAR_FACTOR:g} against DP ('far below').",
        f"- C4: 'high success' is a Monte Carlo success rate above {claims_mod.HIGH_SUCCESS:.0%}; "
        f"C6: 'rather than' is more than {claims_mod.MOSTLY:.0%} of DP's relaxed successes failing "
        "on MASD.",
        "- Across training seeds (C1-C5, where a seeds sweep gave corract and the baseline 2 or "
        "more seeds): Welch's 95% interval of the difference of the per-seed values' means "
        "(success; MASD and jerk, DP's scaled by the 'far below' factor; divergence pooled over "
        "the main scenarios); C4: the t interval of corract's mean per-seed Monte Carlo success. "
        "They carry the training's spread, which one run's episodes cannot show; with 3 seeds "
        "t(0.975, 2) = 4.3 makes them wide.",
        "- A claim over several comparisons needs all of them; one confident contradiction is "
        "enough to say it does not reproduce; missing ones leave it inconclusive.",
        "- Episodes of different policies share seeds (paired), but the intervals treat them as "
        "independent: conservative.",
        "",
    ]
    return "\n".join(lines)
