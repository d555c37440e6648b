"""The plant's process stalled in realtime (issue 5, item 1): the states that fell due are
published late (and counted), or skipped after a long stall (counted and said).

The one sleep here is the stall the test injects (the stimulus, not a synchronisation);
nothing asserts how long anything took.
"""

from __future__ import annotations

import time

from pam_arm_reference.node import ReferenceNode
from pam_arm_sim.node import PlantNode


def test_realtime_plant_stalled_counts_late_states_then_skips(
        context, executor, make_probe, params, scripted_controller, spin_until):
    # The fault is the machine stalling the plant's stepping thread: one step is made to take
    # `stall` seconds (that wait is the stimulus, not a synchronisation).
    plant = PlantNode(context=context, parameter_overrides=params(mode="realtime",
                                                                  command_timeout=10.0))
    probe = make_probe()
    for n in (probe, plant, scripted_controller([5.0] * 100000),
              ReferenceNode(context=context)):
        executor.add_node(n)
    assert spin_until(executor, lambda: plant.plant.k > 200, timeout=30)
    step = plant.plant.step
    for stall, what in ((0.03, "late"), (0.3, "skipped")):
        late, skipped, k = plant.pacer.late, plant.pacer.skipped, plant.plant.k
        stalls = [stall]

        def stalled_step(dp, stalls=stalls):
            if stalls:
                time.sleep(stalls.pop())
            step(dp)

        plant.plant.step = stalled_step
        assert spin_until(executor, lambda: not stalls and plant.plant.k > k + 50, timeout=10)
        plant.plant.step = step
        # The plant saw its own stall: no state went out for at least that long.
        assert plant.stats.longest_gap_ns >= stall * 1e9, (plant.stats.longest_gap_ns, stall)
        # At least stall/dt − 1 steps fell due during the stall: published late in a burst
        # when it was short (≤ 100 steps), skipped (and said so) when it was long.
        behind = round(stall / 1e-3) - 1
        if what == "late" and plant.pacer.skipped == skipped:
            assert plant.pacer.late - late >= behind, (plant.pacer.late, late)
        else:
            assert plant.pacer.skipped - skipped >= behind, (plant.pacer.skipped, skipped)
            assert spin_until(executor, lambda: probe.said("pam_arm_sim", "steps late, skipped"),
                              timeout=10)
    assert spin_until(executor, lambda: probe.said("pam_arm_sim", "late > 1 ms"), timeout=10)
