"""What a new user tripped on (issue 13), each checked where it is said: ``--help`` texts, the SDK's
job repr, the settings' documented codes, the README and DEPLOY.md."""

from __future__ import annotations

from pathlib import Path

import pytest

from forcegrasp import api
from forcegrasp.cli import main

REPO = Path(__file__).resolve().parents[1]


def _help(capsys: pytest.CaptureFixture[str], command: str) -> str:
    with pytest.raises(SystemExit):
        main([command, "--help"])
    return " ".join(capsys.readouterr().out.split())


def test_generate_help_and_json_state_one_units_rule(capsys: pytest.CaptureFixture[str]) -> None:
    text = _help(capsys, "generate")
    assert "grasps.json and the PLY files give every length in metres" in text
    assert api.GenerateResponse.model_fields["units"].default == "m"
    readme = " ".join((REPO / "README.md").read_text().split())
    assert "every length is in metres, in the mesh file's frame" in readme


def test_evaluate_help_describes_the_grasps_file(capsys: pytest.CaptureFixture[str]) -> None:
    text = _help(capsys, "evaluate")
    assert "see the command's help" not in text
    for word in ('{"grasps": [{"hand":', '"global_orient"', '"hand_pose"', '"transl"', "metres"):
        assert word in text, word


def test_settings_document_the_code_the_server_returns() -> None:
    from forcegrasp.model.objects import TooManyFacesError
    from forcegrasp.service import settings

    doc = settings.__doc__ or ""
    assert TooManyFacesError.code == "too_many_faces"
    assert "``too_many_faces``" in doc and "mesh_too_large" not in doc


def test_job_repr_before_and_after_a_record() -> None:
    from forcegrasp.client import AsyncJob, Job

    assert repr(Job(None, "dd4c", submitted="queued")) == "Job('dd4c', queued when submitted)"  # type: ignore[arg-type]
    assert "?" not in repr(Job(None, "dd4c"))  # type: ignore[arg-type]
    rec = api.Job.model_validate(
        {
            "id": "dd4c",
            "kind": "grasps",
            "status": "running",
            "progress": 0.4,
            "created_at": 0.0,
        }  # fmt: skip
    )
    assert repr(Job(None, "dd4c", rec)) == "Job('dd4c', running 40%)"  # type: ignore[arg-type]
    assert repr(AsyncJob(None, "dd4c", submitted="queued")).startswith("AsyncJob('dd4c', queued")  # type: ignore[arg-type]


def test_cancel_of_a_finished_job_says_why_in_plain_words() -> None:
    from forcegrasp.service.routes.jobs import finished_message

    assert finished_message("succeeded").startswith("the job has already succeeded: only a")
    assert finished_message("cancelled").startswith("the job was already cancelled")
    assert "already succeeded" in finished_message("succeeded")
    assert "is already" not in finished_message("failed")


def test_readme_says_where_the_cpu_torch_wheel_comes_from() -> None:
    readme = (REPO / "README.md").read_text()
    assert "--extra-index-url https://download.pytorch.org/whl/cpu" in readme


def test_lease_and_reaper_are_settings_and_deploy_states_the_retry_delay() -> None:
    from forcegrasp.service.settings import Settings

    s = Settings.from_env({"FORCEGRASP_JOB_LEASE_S": "6", "FORCEGRASP_REAPER_INTERVAL_S": "1"})
    assert (s.job_lease_s, s.reaper_interval_s) == (6.0, 1.0)
    deploy = " ".join((REPO / "deploy" / "DEPLOY.md").read_text().split())
    assert "FORCEGRASP_REAPER_INTERVAL_S" in deploy and "FORCEGRASP_JOB_LEASE_S" in deploy
    assert "20 to 35 s plus the wait for a worker" in deploy
