"""`corract report` (the reproduction report, `corract.report`) and `corract compare` (MLflow runs).

`corract report` reads whatever eval folders exist under `--eval-dir` (params `paths.eval_dir`)
and writes `--out` (params `paths.report_dir`) atomically: tables, figures, plot data,
summary.json (DVC metrics) and REPORT.md with a verdict on each claim C1-C6. It reads the
training runs' learning curves from MLflow and logs itself as a run `report-<profile>` there
(tracking URI: `--tracking-uri`, else `pipeline.tracking.tracking_uri`); `--no-log` only reads,
`--no-mlflow` does neither (the learning curves then come from models/<policy>.json). An
unusable input (a parquet missing a column, a bad trace) is an error naming the file, exit
status 2, nothing written.
"""

from __future__ import annotations

from pathlib import Path

import typer

from pipeline.commands import params_option, profile_option


def register(app: typer.Typer) -> None:
    """Add `corract report` and `corract compare` to the top-level app."""

    @app.command("report")
    def report_command(
        eval_dir: Path = typer.Option(None, help="eval folders (default params paths.eval_dir)"),
        out: Path = typer.Option(None, help="report folder (default params paths.report_dir)"),
        params_file: Path = params_option(),
        profile: str = profile_option(),
        models_dir: Path = typer.Option(None, help="training summaries (default paths.models_dir)"),
        limits: Path = typer.Option(Path("results/limits.json"), help="`corract limits` output"),
        sweeps: Path = typer.Option(
            Path("results/sweeps"), help="sweep manifests: a seeds sweep's spread feeds C1"
        ),
        tracking_uri: str = typer.Option(None, help="MLflow URI (default: the project's)"),
        mlflow: bool = typer.Option(True, "--mlflow/--no-mlflow", help="read and log MLflow"),
        log: bool = typer.Option(True, "--log/--no-log", help="log the report as an MLflow run"),
    ) -> None:
        """Tables, figures and C1-C6 verdicts from the eval outputs, beside the paper's numbers."""
        from corract.compose import params_from_cli
        from corract.report import build_report
        from pipeline import tracking

        params = params_from_cli(params_file, profile)
        uri = (tracking_uri or tracking.tracking_uri(params)) if mlflow else None
        out = out or Path(params.paths.report_dir)
        summary = build_report(
            eval_dir or Path(params.paths.eval_dir),
            out,
            params,
            models_dir=models_dir,
            limits_path=limits,
            sweeps_dir=sweeps,
            tracking_uri=uri,
            log=log,
        )
        typer.echo(f"{summary['evaluated']} evaluation(s) -> {out}/REPORT.md")
        if summary["missing"]:
            typer.echo(f"missing: {summary['missing']}")
        for claim, verdict in summary["claims"].items():
            typer.echo(f"{claim}: {verdict}")

    @app.command("compare")
    def compare_command(
        experiment: str = typer.Option("corract", help="MLflow experiment"),
        metric: list[str] = typer.Option(
            None, "--metric", help="metric (repeat); default per kind"
        ),
        by: str = typer.Option(
            None,
            help="tags/params to group by, comma-separated (default: policy,scenario for "
            "eval, policy for train)",
        ),
        kind: str = typer.Option("eval", help="eval, train, report or all"),
        all_runs: bool = typer.Option(False, "--all-runs", help="every run, not the newest"),
        tracking_uri: str = typer.Option(None, help="MLflow URI (default: the project's)"),
        csv: Path = typer.Option(None, help="also write the table as CSV"),
        sweep: str = typer.Option(
            None, help="a sweep's id: mean, std and 95% interval across its seeds instead"
        ),
        params_file: Path = params_option(),
    ) -> None:
        """Compare MLflow runs side by side: one row per group (default: policy x scenario)."""
        from corract.report.compare import compare_runs, format_table
        from pipeline import tracking

        if tracking_uri is None:
            from corract.config import load_params

            tracking_uri = tracking.tracking_uri(load_params(params_file))
        if sweep is not None:  # the same table as `corract sweep summary ID`
            from corract.sweep_summary import sweep_summary
            from pipeline.flows import sweep_runs

            table = sweep_summary(sweep_runs(".", sweep))
        else:
            keys = None if by is None else [k.strip() for k in by.split(",") if k.strip()]
            table = compare_runs(tracking_uri, experiment, metric or None, keys, kind, not all_runs)
        typer.echo(format_table(table))
        if csv is not None:
            from corract.data.atomic import atomic_file

            with atomic_file(csv) as tmp:
                table.to_csv(tmp, index=False)
