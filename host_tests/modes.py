"""A scripted run that switches modes, gains and the integral while comparing a controller with the model."""

from __future__ import annotations

import dataclasses
import random

from avrpid import model
from avrpid.model import Layout, PidParams
from avrpid.sim import vectors

Sample = tuple[int, int]


def run_script(controller: object, layout: Layout, params: PidParams, samples: list[Sample],
               generator: random.Random) -> str | None:
    """Step ``controller`` (already initialised with ``params``) and the model through ``samples`` in
    chunks, between them switching to manual and back, changing the parameters and resetting the
    integral. Returns None, or a description of the first difference in an output or the integral."""
    return run_interleaved([(controller, model.Pid(layout, params))], samples, generator)


def run_interleaved(lanes: list[tuple[object, model.Pid]], samples: list[Sample],
                    generator: random.Random) -> str | None:
    """run_script for several controllers of one firmware at once, each with its model: every chunk
    goes to a lane chosen at random, so the controllers' calls interleave as in a real loop."""
    position = 0
    while position < len(samples):
        lane = generator.randrange(len(lanes))
        controller, reference = lanes[lane]
        chunk = samples[position:position + generator.randint(1, 48)]
        action = generator.choice(["none", "none", "manual", "automatic", "params", "reset"])
        if action == "manual":
            output = generator.randint(-32768, 32767)
            reference.set_manual(output)
            controller.set_manual(output)  # type: ignore[attr-defined]
        elif action == "automatic":
            reference.set_automatic()
            controller.set_automatic()  # type: ignore[attr-defined]
        elif action == "params":
            new = vectors.random_params(generator)
            chance = generator.random()
            if chance < 0.5:
                # The scaling in force, which every layout accepts; another, which every layout refuses.
                new = dataclasses.replace(new, scaling=reference.scaling)
            elif chance < 0.75:
                new = dataclasses.replace(new, scaling=vectors.random_scaling(generator))
            expected_status = reference.set_params(new)
            status = controller.set_params(new)  # type: ignore[attr-defined]
            if status is not None and status != expected_status:
                return f"lane {lane}: pid_set_params returned {status}, the model {expected_status}"
        elif action == "reset":
            reference.reset_integrator()
            controller.reset_integrator()  # type: ignore[attr-defined]
        expected = [reference.step(*sample) for sample in chunk]
        actual = steps(controller, chunk)
        if actual != expected or controller.integral != reference.integral:  # type: ignore[attr-defined]
            return (f"lane {lane} {reference.params} after {action} at step {position}: outputs {actual[:8]} vs "
                    f"{expected[:8]}, integral {controller.integral} vs {reference.integral}")  # type: ignore
        position += len(chunk)
    return None


def steps(controller: object, samples: list[Sample]) -> list[int]:
    if hasattr(controller, "run"):  # a simavr.VectorRunner
        return controller.steps(samples)  # type: ignore[attr-defined]
    return controller.steps([s for s, _ in samples], [m for _, m in samples])  # type: ignore[attr-defined]
