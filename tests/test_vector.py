import os

import gymnasium
import numpy as np
import pytest

from cpgbench.envs import make_env
from cpgbench.vector import BatchVectorEnv


@pytest.mark.sim
@pytest.mark.parametrize("workers", [0, 2, 3])
def test_batch_vector_env_matches_gymnasium_sync_same_step(workers):
    env_id, n = "AntBulletEnv-v0", 3
    ref = gymnasium.vector.SyncVectorEnv([lambda: make_env(env_id, max_episode_steps=40) for _ in range(n)],
                                         autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP)
    ours = BatchVectorEnv(env_id, n, workers=workers, adaptive=False, max_episode_steps=40)  # the workers' path
    o1, _ = ours.reset(seed=3)
    o2, _ = ref.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(100):  # crosses two time-limit boundaries
        a = rng.uniform(-1, 1, (n, 8))
        s1, s2 = ours.step(a), ref.step(a)
        np.testing.assert_allclose(s1[0], s2[0], atol=1e-6)
        np.testing.assert_allclose(s1[1], s2[1], atol=1e-6)
        np.testing.assert_array_equal(s1[2], s2[2])
        np.testing.assert_array_equal(s1[3], s2[3])
        done = s1[2] | s1[3]
        np.testing.assert_array_equal(s1[4]["_final_obs"], s2[4].get("_final_obs", np.zeros(n, bool)))
        if done.any():
            ended += int(done.sum())
            np.testing.assert_allclose(s1[4]["final_obs"][done], np.stack(s2[4]["final_obs"][done]), atol=1e-6)
    assert ended >= n * 2
    ours.close()
    ref.close()


@pytest.mark.sim
def test_dead_env_worker_is_a_clear_error():
    from cpgbench.errors import CpgbenchError

    v = BatchVectorEnv("AntBulletEnv-v0", 4, workers=2, adaptive=False)
    v.reset(seed=0)
    v._procs[0].kill()
    v._procs[0].join()
    with pytest.raises(CpgbenchError, match="worker process died"):
        v.step(np.zeros((4, 8)))
    v.close()


@pytest.mark.sim
def test_adaptive_switches_at_rebuilds_without_changing_a_single_number(monkeypatch):
    """Stepping in-process instead of on the workers (as beside a busy neighbour) gives the same numbers: the
    switch happens only where every simulation is rebuilt."""
    from cpgbench import vector

    modes = iter([False, True, False, True])  # the next segment on the workers? (forced, as if timed)
    monkeypatch.setattr(vector._Timing, "choose", lambda self, parallel_now, share: next(modes))
    monkeypatch.setattr(vector, "_cores_taken", lambda: 0.0)  # an idle machine: it starts on the workers
    env_id, n = "AntBulletEnv-v0", 4
    ref = BatchVectorEnv(env_id, n, workers=0, max_episode_steps=30)
    ours = BatchVectorEnv(env_id, n, workers=2, max_episode_steps=30)
    rng = np.random.default_rng(1)
    seen = []
    for seg in range(5):
        opts = {"rebuild": seg > 0}
        np.testing.assert_array_equal(ours.reset(seed=10 * seg, options=opts)[0],
                                      ref.reset(seed=10 * seg, options=opts)[0])
        seen.append(ours._all is not None)
        for _ in range(35):  # crosses a time limit
            a = rng.uniform(-1, 1, (n, 8))
            s1, s2 = ours.step(a), ref.step(a)
            for k in range(4):
                np.testing.assert_array_equal(s1[k], s2[k])
            np.testing.assert_array_equal(s1[4]["torque"], s2[4]["torque"])
    assert seen == [False, True, False, True, False] and ours.in_process_segments == 2
    ours.close()
    ref.close()


def test_the_timing_keeps_workers_that_pay_and_leaves_workers_that_wait():
    from cpgbench.vector import _Timing

    t = _Timing()
    for _ in range(50):
        t.add(total=1.0, local=0.9)  # idle cores: the caller's half of the envs takes about the whole step
    assert t.choose(parallel_now=True, share=0.5)
    for _ in range(50):
        t.add(total=3.0, local=0.9)  # a busy neighbour: the caller waits on the worker
    assert not t.choose(parallel_now=True, share=0.5)
    back = [t.choose(parallel_now=False, share=0.5) for _ in range(_Timing.RETRY)]
    assert back == [False] * (_Timing.RETRY - 1) + [True]  # measured again after RETRY segments in-process


@pytest.mark.sim
def test_on_a_busy_machine_it_starts_in_process(monkeypatch):
    from cpgbench import vector

    monkeypatch.setattr(vector, "_cores_taken", lambda: float(os.cpu_count() or 1))  # every core already busy
    v = BatchVectorEnv("AntBulletEnv-v0", 4, workers=2)
    ref = BatchVectorEnv("AntBulletEnv-v0", 4, workers=0)
    np.testing.assert_array_equal(v.reset(seed=5)[0], ref.reset(seed=5)[0])
    a = np.full((4, 8), 0.3)
    np.testing.assert_array_equal(v.step(a)[0], ref.step(a)[0])
    assert v._all is not None and v.in_process_segments == 1
    v.close()
    ref.close()
