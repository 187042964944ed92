"""The reproduction report (`corract report`) and run comparison (`corract compare`).

`build_report(eval_dir, out, params)` reads every `corract eval` folder under `eval_dir`
(`<policy>-<scenario>/episodes.parquet`, `metrics.json`, `traces/`), whichever exist, and writes to
`out`, atomically:

- `success.md` / `success.csv`: strict and relaxed success per scenario x policy, 95% Wilson
  intervals, beside the paper's numbers (`corract.report.paper`, the one place they live);
- `oscillation.md` / `oscillation.csv`: MASD and RMS jerk (mean over joints, J1, J2) and the
  control rate they were measured at, beside the paper's table;
- `figures/`: radar chart, trajectory clusters (act vs corract, divergence curve), joint efforts
  around the gripper's closure, Monte Carlo success map, grayscale heat maps, reaction torque
  against the wheel limit, learning curves;
- `plots/`: the data behind DVC plots (CSV);
- `summary.json` (DVC metrics), `claims.json` (every verdict with its parts), `REPORT.md`.

Modules: `load` (reading, validation), `tables`, `stats` (intervals), `claims` (C1-C6),
`figures`, `curves` (learning curves from MLflow or models/*.json), `markdown` (REPORT.md),
`build` (the above, and the MLflow run), `compare` (`corract compare`).
"""

from corract.report.build import build_report
from corract.report.load import ReportInputError

__all__ = ["ReportInputError", "build_report"]
