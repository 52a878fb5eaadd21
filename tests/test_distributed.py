import numpy as np
import pytest
from helpers import SMALL_SWEEP, run_cli
from numpy.testing import assert_array_equal

import gearjax
from gearjax import GearParams

OMEGAS = np.linspace(0.4, 2.8, 10)
KW = dict(n_transient=8, n_record=3, output=gearjax.Output(components=["X", "dX"]))


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    return gearjax.sweep(GearParams(), {"omega": OMEGAS}, **KW, execution=gearjax.Execution(chunk_size=3, devices=1))


@pytest.mark.slow  # a Dask LocalCluster of two worker processes (30 s)
def test_dask_local_cluster_equals_single_process(single, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        with distributed.Client(c) as client:
            out = tmp_path / "dask.h5"
            res = gearjax.sweep(GearParams(), {"omega": OMEGAS}, path=out, **KW,
                                execution=gearjax.Execution(chunk_size=3, scheduler=client))
            workers = client.run(lambda: __import__("os").getpid())
    assert len(workers) == 2
    assert_array_equal(res.poincare, single.poincare)
    loaded = gearjax.load(out)
    assert_array_equal(loaded.poincare, single.poincare)
    assert np.all(loaded.status == 0)


def test_shards_then_merge_equal_single_process(single, tmp_path):
    paths = []
    for i in range(3):
        p = tmp_path / f"part{i}.h5"
        r = gearjax.sweep(GearParams(), {"omega": OMEGAS}, path=p, **KW,
                          execution=gearjax.Execution(chunk_size=3, devices=1, shard=(i, 3)))
        assert np.sum(r.status == 0) < len(OMEGAS)  # each shard runs part of the points
        paths.append(p)
    merged = gearjax.merge(paths, tmp_path / "all.h5")
    assert_array_equal(merged.poincare, single.poincare)
    assert np.all(merged.status == 0)


@pytest.mark.slow
def test_merge_cli_and_mismatch(tmp_path):
    common = ["sweep", "--vary", "omega=1:2:4", *SMALL_SWEEP]
    for i in range(2):
        r = run_cli(*common, "--shard", f"{i}/2", "-o", tmp_path / f"s{i}.h5")
        assert r.returncode == 0, r.stderr
    r = run_cli("merge", tmp_path / "s0.h5", tmp_path / "s1.h5", "-o", tmp_path / "m.h5")
    assert r.returncode == 0, r.stderr
    assert np.all(gearjax.load(tmp_path / "m.h5").status == 0)
    other = tmp_path / "other.h5"
    r = run_cli("sweep", "--vary", "omega=1:2:5", *SMALL_SWEEP, "--shard", "0/2", "-o", other)
    r = run_cli("merge", tmp_path / "s0.h5", other, "-o", tmp_path / "bad.h5")
    assert r.returncode != 0 and "not a shard of the same sweep" in r.stderr
    assert not (tmp_path / "bad.h5").exists()
