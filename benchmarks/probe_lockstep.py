"""Where lockstep evaluation spends its time: cProfile of the eval benchmark's 32 worlds flown in
lockstep and one at a time (the bound of issue 3; not part of make bench).

Run: .venv/bin/python benchmarks/probe_lockstep.py
"""
import sys, time, tempfile, cProfile, pstats
sys.path.insert(0, "benchmarks")
from pathlib import Path
from avoidcli import gen_world
from avoidcli.evaluate import fly_network_lockstep
from avoidcli.models import NetworkPolicy
from avoidcli.world import load_worlds
from fixtures import bench_config, checkpoint
if __name__=="__main__":
    tmp = Path(tempfile.mkdtemp())
    ck = checkpoint(tmp)
    n = 32
    cfg = bench_config(tmp, "gen_world.test.length_m=30")
    gen_world.run(cfg, tmp / "eval_worlds", kinds=("test",), count=n, seed=77, progress=False)
    worlds = load_worlds(tmp / "eval_worlds")
    policy = NetworkPolicy(ck)
    t=time.perf_counter()
    pr = cProfile.Profile(); pr.enable()
    recs, st = fly_network_lockstep(policy, worlds, [False]*n, cfg, batch_size=64, progress=False)
    pr.disable()
    print("lock", st["decisions"], time.perf_counter()-t)
    pstats.Stats(pr).sort_stats("tottime").print_stats(15)
    t=time.perf_counter()
    pr = cProfile.Profile(); pr.enable()
    d=0
    for w in worlds:
        r, s = fly_network_lockstep(policy, [w], [False], cfg, batch_size=1, progress=False); d+=s["decisions"]
    pr.disable()
    print("single", d, time.perf_counter()-t)
    pstats.Stats(pr).sort_stats("tottime").print_stats(15)
    