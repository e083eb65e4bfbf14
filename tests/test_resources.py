"""Attack resources: what every attack declares, and what a resource set accepts."""

import pytest

import rzda_compare as rc
from rzda_compare.registry import available, resolve
from rzda_compare.resources import DISCLOSURE, DISRUPTION, MODEL_KNOWLEDGE, Resources


def test_every_registered_attack_declares_its_resources():
    for name in available("attack"):
        res = resolve("attack", name)().resources()
        assert res.model in MODEL_KNOWLEDGE and set(res.reads) <= set(DISCLOSURE), name
        assert res.writes and set(res.writes) <= set(DISRUPTION), name


def test_a_parameter_moves_the_resources():
    # the robust ZDA reads the reference only to take its operating point from it
    assert rc.RobustZDA().resources() == Resources("nominal", ("reference",), ("actuators",))
    assert rc.RobustZDA(x_star=[10.0, 10.0]).resources().reads == ()
    disclosure = rc.DisclosureZDA(x_star=[10.0, 10.0]).resources()
    assert disclosure.reads == ("y", "u_p")  # its observer and its average of the input
    assert rc.DisclosureZDA().resources().includes(rc.RobustZDA().resources())
    assert not rc.RobustZDA().resources().includes(rc.DisclosureZDA().resources())


@pytest.mark.parametrize("kw, message", [
    ({"model": "oracle"}, "Resources.model: must be one of none, nominal, true"),
    ({"reads": ("x",)}, r"Resources.reads: unknown item\(s\) \['x'\]"),
    ({"writes": ()}, "Resources.writes: an attack writes at least one channel"),
])
def test_an_unknown_resource_is_refused(kw, message):
    with pytest.raises(ValueError, match=message):
        Resources(**kw)


def test_resources_compare_as_sets_and_rank_model_knowledge():
    assert Resources(reads=("u_p", "y")) == Resources(reads=("y", "u_p"))
    assert Resources("true", ("y",), ("actuators", "sensors")).includes(Resources("nominal", (), ("actuators",)))
    assert Resources("nominal", ("y",)).label() == "model nominal; reads y; writes actuators"


def test_knowledge_of_the_controller_and_the_readback_channel():
    steer = rc.ControllerSteering().resources()
    assert steer.label() == "model none; reads y, u_p, reference; writes sensors; knows controller"
    match = rc.StatisticMatching().resources()
    assert match.includes(rc.InputOverride().resources()) and not steer.includes(match)
    assert not Resources(knows=()).includes(Resources(knows=("controller",)))
    assert rc.ReadbackAttack().resources().writes == ("actuators", "readback")
    with pytest.raises(ValueError, match=r"Resources.knows: unknown item\(s\) \['plant'\]"):
        Resources(knows=("plant",))
