"""`results_dir`: a run's files land whole (with a manifest) or the folder is left as it was."""

import json

import pytest

from battery_adv_env.evaluation.results_dir import MANIFEST, results_dir, write_file_atomic


def test_a_finished_run_replaces_its_files_and_records_its_settings(tmp_path):
    out = tmp_path / "res"
    (out / "figures").mkdir(parents=True)
    (out / "robustness.csv").write_text("old run")
    (out / "figures" / "stale.png").write_text("old run")
    (out / "other_command.md").write_text("another command's file")
    with results_dir(out, "battery-adv robustness", {"seed": 3, "out": out}) as work:
        assert work.parent == tmp_path
        assert work != out
        (work / "robustness.csv").write_text("new run")
        (work / "figures").mkdir()
        (work / "figures" / "cost.png").write_text("new run")
        assert (out / "robustness.csv").read_text() == "old run"  # untouched while it runs
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([MANIFEST, "figures", "other_command.md", "robustness.csv"])
    assert (out / "robustness.csv").read_text() == "new run"
    assert (out / "other_command.md").read_text() == "another command's file"  # left alone
    assert [p.name for p in (out / "figures").iterdir()] == ["cost.png"]  # the run's folder
    meta = json.loads((out / MANIFEST).read_text())
    assert meta["files"] == ["figures/cost.png", "robustness.csv"]
    assert meta["complete"] is True
    assert meta["command"] == "battery-adv robustness"
    assert meta["settings"] == {"seed": 3, "out": str(out)}
    assert meta["code_version"]
    assert [p.name for p in tmp_path.iterdir()] == ["res"]  # no temporary folder left


@pytest.mark.parametrize("error", [KeyboardInterrupt, RuntimeError])
def test_an_interrupted_run_leaves_the_previous_folder_as_it_was(tmp_path, error):
    out = tmp_path / "res"
    out.mkdir()
    (out / "robustness.csv").write_text("previous run")

    def interrupted_run():
        with results_dir(out, "battery-adv robustness", {}) as work:
            (work / "robustness.csv").write_text("half of a new run")
            raise error

    with pytest.raises(error):
        interrupted_run()
    assert sorted(p.name for p in out.iterdir()) == ["robustness.csv"]
    assert (out / "robustness.csv").read_text() == "previous run"
    assert [p.name for p in tmp_path.iterdir()] == ["res"]


def test_an_existing_file_is_not_a_results_folder(tmp_path):
    out = tmp_path / "res"
    out.write_text("x")
    with pytest.raises(ValueError, match=r"`out` .* must be a folder, got an existing file"):
        results_dir(out, "c", {}).__enter__()


def test_a_failed_file_write_keeps_the_old_file(tmp_path):
    out = tmp_path / "rows.csv"
    out.write_text("old")

    def fail(path):
        path.write_text("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_file_atomic(out, fail, "battery-adv evaluate", {})
    assert out.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["rows.csv"]
