"""NetworkLink: sampling, delay, jitter, loss, outages, age."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Sine

from continuum_drake.network import LinkParams, NetworkLink


def run_link(params, duration=2.0, period=0.001):
    builder = DiagramBuilder()
    ramp = builder.AddSystem(Sine([1.0], [1e-5], [0.0]))  # sin(1e-5 t) ~ 1e-5 t: a clock
    link = builder.AddSystem(NetworkLink(1, params, initial=[-1.0]))
    builder.Connect(ramp.get_output_port(0), link.GetInputPort("input"))
    out = LogVectorOutput(link.GetOutputPort("output"), builder, period)
    age = LogVectorOutput(link.GetOutputPort("age"), builder, period)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration)
    c = simulator.get_context()
    t = out.FindLog(c).sample_times()
    return t, out.FindLog(c).data()[0] / 1e-5, age.FindLog(c).data()[0], link


def test_delay_and_sampling():
    t, sent, age, _ = run_link(LinkParams(rate=26.0, delay=0.1))
    period = 1 / 26.0
    for ti, si, ai in zip(t, sent, age):
        if ti < 0.1:
            assert si == pytest.approx(-1e5) and ai == pytest.approx(ti)  # nothing delivered yet
            continue
        expected = np.floor((ti - 0.1) / period + 1e-9) * period  # newest sample delivered
        assert si == pytest.approx(expected, abs=1e-6)
        assert ai == pytest.approx(ti - expected, abs=1e-9)
    assert age[t > 0.2].max() <= 0.1 + period + 1e-9


def test_loss_is_seeded_and_at_the_requested_rate():
    link = NetworkLink(1, LinkParams(loss=0.2, jitter=0.03, seed=7))
    fates = [link.packet_fate(k) for k in range(2000)]
    lost = np.mean([f[0] for f in fates])
    assert 0.17 < lost < 0.23
    jitters = np.array([f[1] for f in fates])
    assert (
        jitters.min() >= 0
        and jitters.max() <= 0.03
        and jitters.mean() == pytest.approx(0.015, abs=0.002)
    )
    assert fates == [
        NetworkLink(1, LinkParams(loss=0.2, jitter=0.03, seed=7)).packet_fate(k)
        for k in range(2000)
    ]
    assert fates != [
        NetworkLink(1, LinkParams(loss=0.2, jitter=0.03, seed=8)).packet_fate(k)
        for k in range(2000)
    ]


def test_jitter_never_delivers_an_older_sample_after_a_newer_one():
    t, sent, _, _ = run_link(LinkParams(rate=100.0, delay=0.02, jitter=0.05, seed=3))
    delivered = sent[sent > -1e4]
    assert np.all(np.diff(delivered) >= -1e-12)


def test_outage_holds_the_last_sample_and_age_grows():
    t, sent, age, _ = run_link(LinkParams(rate=26.0, outages=((0.5, 1.5),)), duration=2.0)
    during = (t > 0.55) & (t < 1.5)
    assert np.ptp(sent[during]) == 0.0
    assert sent[during][0] < 0.5
    assert age[(t > 1.45) & (t < 1.5)].min() > 0.9
    assert sent[t > 1.6].min() >= 1.5 - 1e-9


@pytest.mark.parametrize(
    "change, name",
    [
        ({"rate": 0.0}, "rate"),
        ({"delay": -0.1}, "delay"),
        ({"loss": 1.0}, "loss"),
        ({"jitter": float("nan")}, "jitter"),
        ({"outages": ((1.0, 0.5),)}, "outages"),
    ],
)
def test_bad_parameters(change, name):
    with pytest.raises(ValueError, match=name):
        LinkParams(**change)


def test_non_finite_input_raises():
    builder = DiagramBuilder()
    link = builder.AddSystem(NetworkLink(2))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    link.GetInputPort("input").FixValue(link.GetMyContextFromRoot(context), [np.nan, 0.0])
    with pytest.raises(ValueError, match="'input'"):
        Simulator(diagram, context).AdvanceTo(0.1)
