"""The distributed engine on a tiny reduced-model campaign (ALIP series: no casadi): a local cluster
of two processes, results equal to the same search run in this process, resume, outputs."""

import argparse
import csv

import pytest

pytest.importorskip("dask.distributed")

from stlc.campaign.cli import execute, parse_options
from stlc.campaign.engine import Cell, run_campaign
from stlc.campaign.protocol import run_search
from stlc.campaign.settings import load_settings, model_settings, settings_hash
from stlc.campaign.trials import run_trial

CELLS = [Cell("alip", 90.0, 0.25), Cell("alip-estimate", 180.0, 0.25)]


def _view(iterations=2):
    view = model_settings(load_settings(), "reduced")
    view["protocol"]["iterations"] = iterations
    view["series"] = {k: view["series"][k] for k in ("alip", "alip-estimate")}
    return view


@pytest.mark.slow
def test_tiny_campaign_on_two_processes_matches_the_search_in_this_process_and_resumes(tmp_path):
    view = _view()
    res = run_campaign(view, CELLS, tmp_path, workers=2, progress=False)
    assert res.reused == 0 and res.simulated == sum(res.limits[c].simulations for c in CELLS)
    workers = {r["worker"] for r in res.records}
    assert len(workers) == 2                    # both processes took simulations
    # a second implementation of the same campaign: each cell's search driven here, one trial at a time
    digest = settings_hash(view)
    def in_this_process(cell):
        def trial(force):
            r = run_trial(view, digest, cell.series, cell.direction, cell.phase, force)
            return r["success"], r["reason"]

        return trial

    for c in CELLS:
        here = run_search(in_this_process(c), view["protocol"]["f_max"], 2)
        assert (here.confirmed, here.first_failure, list(here.trials)) == \
            (res.limits[c].confirmed, res.limits[c].first_failure, list(res.limits[c].trials))
    # resume: delete three records; the rerun simulates exactly those three
    files = sorted((tmp_path / "records").glob("*.json"))
    assert len(files) == res.simulated
    for p in files[:3]:
        p.unlink()
    again = run_campaign(view, CELLS, tmp_path, workers=2, progress=False)
    assert (again.simulated, again.reused) == (3, res.simulated - 3)
    assert {c: again.limits[c].confirmed for c in CELLS} == {c: res.limits[c].confirmed for c in CELLS}
    # nothing missing: no simulation, no cluster
    third = run_campaign(view, CELLS, tmp_path, workers=2, progress=False)
    assert third.simulated == 0 and third.reused == res.simulated
    # other settings (another hash): nothing is reused
    other = _view(iterations=1)
    fourth = run_campaign(other, CELLS[:1], tmp_path, workers=1, progress=False)
    assert fourth.reused == 0 and fourth.simulated == fourth.limits[CELLS[0]].simulations


@pytest.mark.slow
def test_campaign_outputs_csv_summary_and_spider(tmp_path, capsys):
    args = argparse.Namespace(model="reduced", phases="0.25", directions="90,180", series="alip,alip-estimate",
                              scheduler=None, workers=1, settings=None, iterations=2, f_max=None, out=str(tmp_path),
                              no_progress=True, unpushed=False)
    opts = parse_options(args)
    _, res = execute(opts)
    with open(tmp_path / "campaign.csv") as fh:
        got = list(csv.DictReader(fh))
    assert [(r["controller"], float(r["direction_deg"])) for r in got] == \
        [("alip", 90.0), ("alip", 180.0), ("alip-estimate", 90.0), ("alip-estimate", 180.0)]
    for r, lim in zip(got, (res.limits[c] for c in opts.cells)):
        assert float(r["confirmed_N"]) == lim.confirmed
        assert float(r["confirmed_Ns"]) == pytest.approx(lim.confirmed * 0.1)
        assert int(r["simulations"]) == lim.simulations
    assert (tmp_path / "spider.png").stat().st_size > 10000
    text = (tmp_path / "summary.txt").read_text()
    assert "ALIP + estimate" in text and "wall median s" in text and "CPU median s" in text and text.strip() in capsys.readouterr().out


@pytest.mark.slow
def test_a_trial_that_raises_ends_the_campaign_with_its_cell_named(tmp_path):
    from stlc.campaign.engine import TrialFailed

    view = _view()
    view["model_settings"]["max_time"] = "six"      # float("six") raises in the worker
    with pytest.raises(TrialFailed, match=r"alip trial at 90 deg, phase 0.25, 600.000 N failed: ValueError"):
        run_campaign(view, CELLS[:1], tmp_path, workers=1, progress=False)
    assert not list((tmp_path / "records").glob("*.json"))


@pytest.mark.slow
def test_a_running_scheduler_is_used_by_address(tmp_path):
    """--scheduler ADDRESS: the campaign connects to a cluster that it did not start (and leaves it up)."""
    from dask.distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster:
        res = run_campaign(_view(iterations=1), CELLS[:1], tmp_path, scheduler=cluster.scheduler_address,
                           progress=False)
        assert res.simulated == res.limits[CELLS[0]].simulations >= 2
        with Client(cluster.scheduler_address) as c:
            assert len(c.scheduler_info()["workers"]) == 1   # still running
