"""The report's learning curves: which MLflow run they come from."""

from __future__ import annotations


def test_learning_curves_follow_the_run_that_made_the_policy_file(tmp_path):
    """A user's later variant run must not replace the pipeline model's curves in the report."""
    import mlflow
    import torch

    from corract.report.curves import load_curves

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    mlflow.set_tracking_uri(uri)
    mlflow.set_experiment("corract")
    ids = {}
    for name, loss in (("model", 0.5), ("variant", 0.1)):  # the variant is the newer run
        with mlflow.start_run(run_name="train-corract-cpu-s0") as run:
            mlflow.log_params({"policy_name": "corract", "profile": "cpu"})
            mlflow.log_metric("val/loss", loss, step=10)
            ids[name] = run.info.run_id
    models = tmp_path / "models"
    models.mkdir()
    curves = load_curves(uri, "cpu", models)  # no policy file: the newest run
    assert curves.series["corract"]["val_loss"][1].tolist() == [0.1]
    torch.save({"extra": {"mlflow_run_id": ids["model"]}}, models / "corract.ckpt")
    curves = load_curves(uri, "cpu", models)
    assert curves.series["corract"]["val_loss"][1].tolist() == [0.5]
    assert ids["model"] in curves.runs["corract"]


def test_a_store_in_the_working_directory_is_shown_by_its_relative_path(tmp_path, monkeypatch):
    """A committed report must not name the machine's checkout (stop 24's read /work/wt-train)."""
    from corract.report.curves import shown_uri

    monkeypatch.chdir(tmp_path)
    assert shown_uri(f"sqlite:///{tmp_path / 'mlflow.db'}") == "sqlite:///mlflow.db"
    assert shown_uri("sqlite:////elsewhere/m.db") == "sqlite:////elsewhere/m.db"
    assert shown_uri("sqlite:///mlflow.db") == "sqlite:///mlflow.db"  # already relative
    assert shown_uri("http://127.0.0.1:5000") == "http://127.0.0.1:5000"
