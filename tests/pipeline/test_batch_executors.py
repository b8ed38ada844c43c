"""The batch gives identical reports locally, in a process pool and on a Dask cluster."""
import concurrent.futures as cf

import pytest

from pipeline.batch import run_batch
from test_cli_inspect import CONFIG, good_arrays, write_csv


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("batch")
    for seed, kw in enumerate([{}, {"contact": False}, {}]):
        write_csv(d / f"curve{seed}.csv", *good_arrays(**kw))
    (d / "broken.csv").write_text("Z (nm),Deflection (mV),direction\n1,")
    (d / "format.yaml").write_text(CONFIG)
    return d


def _plain(reports):
    return [r.to_dict() for r in reports]


def test_process_pool_equals_local(folder):
    from pipeline.io_text import load_text_config
    cfg = load_text_config(folder / "format.yaml")
    local = run_batch(str(folder / "*.csv"), text_config=cfg)
    with cf.ProcessPoolExecutor(max_workers=2) as ex:
        pooled = run_batch(str(folder / "*.csv"), text_config=cfg, executor=ex)
    assert _plain(local) == _plain(pooled)
    assert [r.status for r in local].count("error") == 1


def test_dask_local_cluster_equals_local(folder):
    distributed = pytest.importorskip("distributed")
    from pipeline.io_text import load_text_config
    cfg = load_text_config(folder / "format.yaml")
    local = run_batch(str(folder / "*.csv"), text_config=cfg)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        remote = run_batch(str(folder / "*.csv"), text_config=cfg, executor=client)
    assert _plain(local) == _plain(remote)
