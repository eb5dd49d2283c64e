"""The episode log: torn lines dropped, another run's log refused."""


import pytest


def test_the_episode_log_drops_a_torn_line_and_refuses_another_run(tmp_path):
    from mjx_strike.evaluation import episode_log

    path = tmp_path / "r.episodes.jsonl"
    identity = {"scenes": [{"name": "a"}], "replicas": 2}
    log = episode_log.EpisodeLog(path, identity)
    log({"framework": "astar_lowlevel", "name": "a", "replica": 0, "apd": 0.5})
    log.close()
    with open(path, "a") as torn:
        torn.write('{"framework": "astar_lowlevel", "na')
    assert [r["replica"] for r in episode_log.read(path, identity)] == [0]
    log = episode_log.EpisodeLog(path, identity, resume=True)
    log({"framework": "astar_lowlevel", "name": "a", "replica": 1, "apd": 0.25})
    log.close()
    assert [r["replica"] for r in episode_log.read(path, identity)] == [0, 1]
    with pytest.raises(episode_log.EpisodeLogError, match="written by another evaluation"):
        episode_log.read(path, {**identity, "replicas": 3})
    path.write_text("not a log\n")
    with pytest.raises(episode_log.EpisodeLogError, match="not an episode log"):
        episode_log.read(path, identity)
