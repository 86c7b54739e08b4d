"""manip analyse on real runs through the CLI: every kind, filters, figures, reports, bad files."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import pytest
from analyse_helpers import real_runs
from cli_helpers import assert_bad_input
from scipy.stats import fisher_exact

from manipcli.analysis import analyse, load_runs, write_outputs
from manipcli.errors import BadInput
from manipcli.runs.reader import read_run

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def real(tmp_path_factory) -> Path:
    return real_runs(tmp_path_factory)


def _analyse(manip, cwd, *args):
    r = manip("analyse", *args, "--json", cwd=cwd)
    assert r.returncode == 0, r
    return r.json()


def test_every_kind_is_recognised_and_compared(manip, real):
    out = _analyse(manip, real, "runs")
    assert set(out["kinds"]) == {"model-object", "record-grasp", "precompute-wrt"}
    rg = out["kinds"]["record-grasp"]
    assert rg["keys"] == ["hand"] and rg["common"] == {"object": "box"}
    # the counts are the trial records' own, pooled by hand
    for group in rg["groups"]:
        path = next(p for p in (real / "runs").glob("*record-grasp*") if group["runs"][0] in p.name)
        kept = read_run(path).trial_array("kept", bool)
        assert group["n"] == len(kept) and group["successes"] == int(kept.sum())
        assert group["ci"][0] <= group["success_rate"] <= group["ci"][1]
    (cmp,) = rg["comparisons"]
    a, b = rg["groups"]
    expected = fisher_exact(
        [[a["successes"], a["n"] - a["successes"]], [b["successes"], b["n"] - b["successes"]]]
    )
    assert cmp["key"] == "hand" and cmp["success"]["p_value"] == pytest.approx(expected.pvalue)
    assert "sim_seconds" in cmp["timings"]
    assert out["kinds"]["model-object"]["objects"][0]["name"] == "teabox"
    (wrt_run,) = (real / "runs").glob("*precompute-wrt*")
    assert out["kinds"]["precompute-wrt"]["tables"] == len(read_run(wrt_run).trials) > 0


def test_human_summary_shows_tables(manip, real):
    r = manip("analyse", "runs", cwd=real)
    assert r.returncode == 0, r
    for title in (
        "record-grasp: success (kept)",
        "comparisons",
        "model-object: objects",
        "precompute-wrt: tables",
    ):
        assert title in r.stderr


def test_where_filters_runs_and_trials(manip, real):
    runs = str(real / "runs")
    barrett = load_runs([runs], where=["hand=barrett"])
    assert {lr.kind for lr in barrett} == {"record-grasp", "precompute-wrt"}
    (section, _) = analyse(barrett)
    (group,) = section.data["groups"]
    assert group["label"]["hand"] == "barrett"
    held = analyse(load_runs([runs], where=["kept=true"]))[0].data["groups"]
    assert held and all(g["successes"] == g["n"] for g in held)
    # a config value, by its dotted path or its unique last part
    assert len(load_runs([runs], where=["record_grasp.pregrasp_offset!=-1"])) == 4
    assert len(load_runs([runs], where=["pregrasp_offset!=-1"])) == 4
    r = manip("analyse", "runs", "--where", "hnad=barrett", cwd=real)
    assert_bad_input(r, "hnad")


def test_plots_only_what_the_data_supports(manip, real, tmp_path):
    out = _analyse(manip, real, "runs", "--plots", str(tmp_path / "plots"))
    names = sorted(Path(p).name for p in out["figures"])
    assert "record-grasp-success.png" in names and "record-grasp-timings.png" in names
    assert "record-grasp-failures.png" in names or not any(
        g.get("failures") for g in out["kinds"]["record-grasp"]["groups"]
    )
    # no record-grasp trial counts actions or carries a belief
    assert not any("actions" in n or "belief" in n for n in names)
    for p in out["figures"]:
        assert Path(p).read_bytes().startswith(PNG)


def test_reports_carry_tables_figures_and_provenance(manip, real, tmp_path):
    md = tmp_path / "report.md"
    _analyse(manip, real, "runs", "--report", str(md))
    text = md.read_text()
    assert "| hand | trials | successes |" in text
    assert f"`manip analyse runs --report {md} --json`" in text  # how the report was made
    for path in (real / "runs").glob("*record-grasp*"):
        run = read_run(path)
        assert " ".join(run.argv) in text  # the exact command line that made each run
    assert "manip 0.1.0" in text
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert links and all((md.parent / link).read_bytes().startswith(PNG) for link in links)

    page = tmp_path / "html" / "report.html"
    write_outputs(analyse(load_runs([str(real / "runs")])), report=page)
    html = page.read_text()
    images = re.findall(r"src='data:image/png;base64,([^']+)'", html)
    assert images and all(base64.b64decode(i).startswith(PNG) for i in images)
    assert "src='http" not in html and 'href="http' not in html
    assert [p.name for p in page.parent.iterdir()] == ["report.html"]  # self-contained


def test_truncated_run_is_read_and_reported(manip, real, tmp_path):
    src = next((real / "runs").glob("*record-grasp*"))
    data = src.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.5)])
    r = manip("analyse", str(cut), "--json", cwd=tmp_path)
    assert r.returncode == 0, r
    out = r.json()
    assert out["truncated"] == [str(cut)]
    assert "cut short" in r.stderr and "last complete chunk" in r.stderr
    groups = out["kinds"]["record-grasp"]["groups"]
    assert 0 < sum(g["n"] for g in groups) <= len(read_run(src).trials)


def test_foreign_files_are_refused(manip, tmp_path):
    (tmp_path / "notes.txt").write_text("not a run")
    assert_bad_input(manip("analyse", "notes.txt", cwd=tmp_path), "not an MCAP file")
    from mcap.writer import Writer

    with open(tmp_path / "other.mcap", "wb") as f:
        w = Writer(f)
        w.start()
        w.finish()
    assert_bad_input(manip("analyse", "other.mcap", cwd=tmp_path), "not a manip run")
    with pytest.raises(BadInput, match="no file matches"):
        load_runs([str(tmp_path / "missing" / "*.mcap")])
    with pytest.raises(BadInput, match="not key=value"):
        load_runs([str(tmp_path / "other.mcap")], where=["hand"])
