"""A second robot hand through every stage: the quick per-object flow with ``tri_right`` (the
project's three-finger hand: 9 joints, 4 actuators, 3 fingertips) runs from the scene to the
evaluation, and the RobotTrajectory, Policy and EvalReport carry that hand's sizes."""

import pytest

from artifacts_schema import RobotTrajectoryRecord
from gen2real.config import load_config
from gen2real.control.env import action_size, observation_size
from gen2real.robot.config import RobotConfig
from gen2real.store import ArtifactStore

SECOND = "tri_right"
FAST = ["collision.method=convex_hull", "policy.total_timesteps=1024", "demo_source=ground_truth"]


@pytest.fixture(scope="module")
def second():
    robot = RobotConfig.load(SECOND)
    inspire = RobotConfig.load("inspire_right")
    assert (len(robot.joints), len(robot.actuators)) != (len(inspire.joints), len(inspire.actuators))
    return robot


@pytest.mark.slow  # 75 s: the second hand's environment, retargeting and evaluation have their own plain-tier tests
def test_the_quick_flow_runs_through_evaluate_with_a_second_hand(prefect_harness, home, second):
    from flows.per_object import object_flow
    from flows.stages import planned

    overrides = [*FAST, f"retarget.robot={SECOND}"]
    summary = object_flow(object_id="025_mug", profile="quick", overrides=overrides, seed=0)
    states = {s["name"]: s["state"] for s in summary["stages"]}
    expected = [s.name for s in planned(load_config("quick", overrides))]
    assert list(states) == expected and expected[-2:] == ["evaluate", "rollout"]
    assert set(states.values()) == {"Completed"}, states
    ids = {s["name"]: s["artifact_id"] for s in summary["stages"]}
    store = ArtifactStore(home.store)
    J, A, K = len(second.joints), len(second.actuators), len(second.fingertips)

    traj = store.get(ids["retarget"])
    rec = RobotTrajectoryRecord.read_mcap(traj.path("robot_trajectory.mcap"))
    assert rec.robot == SECOND and rec.joints.shape[1:] == (J,) and rec.actuators.shape[1:] == (A,)
    assert rec.tips.shape[1:] == (K, 3)

    control = load_config("quick", overrides).control
    n_obs, n_act = observation_size(second), action_size(second, control)
    assert (n_obs, n_act) == (3 * J + K + 48, 6 + A) == (78, 10)
    from stable_baselines3 import PPO

    for name in ("policy", "policy_absolute"):
        policy = store.get(ids[name])
        m = policy.manifest.metrics
        assert (m["robot"], m["observation_size"], m["action_size"]) == (SECOND, n_obs, n_act), name
        model = PPO.load(policy.path("policy.zip"), device="cpu")
        assert model.observation_space.shape == (n_obs,) and model.action_space.shape == (n_act,)

    report = store.get(ids["evaluate"])
    assert report.manifest.type == "EvalReport"
    m = report.manifest.metrics
    variants = load_config("quick", overrides).evaluate.variants
    for v in variants:
        assert (m[f"{v}.robot"], m[f"{v}.observation_size"], m[f"{v}.action_size"]) == (SECOND, n_obs, n_act)
        assert m[f"{v}.trials"] == load_config("quick").evaluate.trials
    print(f"{SECOND} EvalReport {report.manifest.id}")
    log = store.get(ids["rollout"])  # the twin drives any hand: its registers are its actuators' ranges
    assert (
        log.manifest.type == "RolloutLog"
        and log.manifest.metrics["residual.trials"] == load_config("quick").rollout.trials
    )
