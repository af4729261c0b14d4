"""Gains changed on a running controller to parameters of another scaling, as a tuner on the device does:
at the step of the change the output is what the old gains give, and the host C equals the model."""

from __future__ import annotations

import dataclasses
import random
from pathlib import Path

import pytest

from avrpid import model
from avrpid.gen import config, factors, header
from avrpid.model import Layout, PidParams
from avrpid.targets import host
from avrpid.targets.paths import BUILD

BASE = {"sample_period": 0.01, "kp": 2.0, "ti": 0.5, "td": 0.05}
#: The changes AVR221's own tuning procedure and a sample-time change make on a running loop.
CHANGES = {
    "Kp x10": {"kp": 20.0}, "Kp x0.1": {"kp": 0.2}, "Ti x100": {"ti": 50.0},
    "T x10": {"sample_period": 0.1}, "T x0.1": {"sample_period": 0.001},
}
#: One feature set serves every change: a filtered PID with a 64-bit integral, its scaling run-time data.
LAYOUT = Layout(derivative_filter=True, wide_integral=True, fixed_scaling=False)


def params_for(gains: dict[str, float]) -> PidParams:
    """What avrpid gen writes for these gains, with the integral's limits in a 64-bit integral's units (the
    sum's) where the generator's own choice was a 32-bit integral."""
    keys = "\n".join(f"{key} = {value!r}" for key, value in gains.items())
    derived = factors.derive(config.parse(f"[pid]\n{keys}\nn = 10\n[output]\nmin = 0\nmax = 1023\n", "retune"))
    low, high = derived.integral_limits
    shift = derived.layout.sum_shift
    return dataclasses.replace(derived.params, integral_min=low << shift, integral_max=high << shift)


@pytest.fixture(scope="module")
def module() -> object:
    derived = dataclasses.replace(factors.derive(config.parse("[pid]\nsample_period = 0.01\nkp = 2.0\nti = 0.5\n"
                                                              "td = 0.05\nn = 10\n[output]\nmin = 0\nmax = 1023\n",
                                                              "retune")), layout=LAYOUT)
    output = BUILD / "test" / "retune" / "pid_config.h"
    header.write_if_changed(output, header.render(derived, "# host_tests/test_retune.py\n"), create_directory=True)
    assert header.read_layout(output) == dataclasses.replace(LAYOUT, **{
        name: getattr(derived.layout, name) for name in ("sum_shift", "p_shift_down", "d_shift_down",
                                                         "integral_shift_down")})
    return {variant: host.build(output, variant) for variant in host.SANITIZED}


@pytest.mark.parametrize("variant", host.SANITIZED)
@pytest.mark.parametrize("change", CHANGES)
def test_a_change_of_scaling_is_bumpless_and_bit_exact(module: dict, change: str, variant: str) -> None:
    before, after = params_for(BASE), params_for({**BASE, **CHANGES[change]})
    assert before.scaling != after.scaling
    generator = random.Random(f"retune-{change}")
    # A loop near its setpoint, so that neither gains' output sits at a limit: the change shows.
    samples = [(500, 480 + generator.randint(0, 40)) for _ in range(200)]
    changed, unchanged = host.HostPid(module[variant], before), model.Pid(LAYOUT, before)
    reference = model.Pid(LAYOUT, before)
    outputs = []
    for index, sample in enumerate(samples):
        if index == 100:
            assert changed.set_params(after) == reference.set_params(after) == model.PID_OK
        outputs.append((changed.step(*sample), reference.step(*sample), unchanged.step(*sample)))
        assert changed.integral == reference.integral, index
    assert [host_output for host_output, _, _ in outputs] == [model_output for _, model_output, _ in outputs]
    # The step of the change is the old gains' output; the next ones are the new gains'.
    assert outputs[100][0] == outputs[100][2]
    assert [host_output for host_output, _, _ in outputs[101:]] != [old for _, _, old in outputs[101:]]


def test_the_module_is_built_from_the_firmware(module: dict) -> None:
    assert set(module) == set(host.SANITIZED) and all(Path(item.__file__).exists() for item in module.values())
