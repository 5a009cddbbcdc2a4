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
    ours = BatchVectorEnv(env_id, n, workers=workers, max_episode_steps=40)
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

    v = BatchVectorEnv("AntBulletEnv-v0", 4, workers=2)
    v.reset(seed=0)
    v._procs[0].kill()
    v._procs[0].join()
    with pytest.raises(CpgbenchError, match="worker process died"):
        v.step(np.zeros((4, 8)))
    v.close()
